// The pipeline stages as plain functions, shared by their own subcommands and `zhskin demo`.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "zhskin/offline/bake.hpp"
#include "zhskin/offline/eval_lighting.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/measures.hpp"
#include "zhskin/offline/pipeline.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/lighting.hpp"
#include "zhskin/runtime/lights.hpp"
#include "zhskin/runtime/software_render.hpp"

namespace zhskin::cli {

// zhskin info: what a character file holds (text form), with the --clip sub-clips added.
void run_info(const std::string& file, const std::vector<std::string>& clips = {});

// zhskin light: prints the 16 RGB SH coefficients of MAP; writes map | reconstruction PNG. With
// lights.lights > 0 it takes out that many dominant lights first, prints them and the residual's
// SH, and adds the residual's reconstruction to the PNG.
void run_light(const std::string& map_path, const std::string& png, int width,
               const LightExtractionSettings& lights = {.lights = 0});

struct BakeSummary {
  double seconds = 0;
  std::size_t frames = 0, vertices = 0, resumed_frames = 0;
  double rays_per_second = 0;
};
// zhskin bake: loads the character, adds the --clip sub-clips (zhskin/runtime/sub_clip.hpp; with
// sub-clips and no animations named, the sub-clips alone are baked), bakes (threads = 0: all
// cores), writes output atomically (checkpointing to output.partial, resuming from it when
// asked).
BakeSummary run_bake(const std::string& input, const BakeSettings& settings, int threads, bool resume,
                     const std::string& output, bool quiet, const std::vector<std::string>& clips = {});

struct FitSummary {
  double seconds = 0, model_mb = 0;
  HeldOutFigures held_out;  // zhskin/offline/pipeline.hpp
};
std::vector<int> parse_widths(const std::string& text);  // --hidden 256,256
// zhskin fit: fits and writes the model; prints and returns the held-out figures.
FitSummary run_fit(const std::string& bake_path, const FitSettings& settings, int threads, const std::string& output,
                   bool quiet);

// zhskin ambient: baked ambient visibility at a few frames (default: three spread over the
// bake), ray-cast, side by side. front: view axis (0 auto, ±1..±3).
void run_ambient(const std::string& bake_path, const std::string& png, std::vector<int> frames, int size, int front);

// zhskin eval (cmd_eval.cpp): evaluates MODEL against BAKE (zhskin/offline/eval.hpp): refits the
// comparison methods, ray-traces ground truth at up to settings.shading_frames held-out frames
// with settings.rays rays per vertex and kernel; env "" = Blender's forest.exr; json / plots "" = none.
// Prints the error table unless quiet; returns it (Markdown) with the model size and time.
struct EvalSummary {
  std::string table;
  double model_mb = 0, seconds = 0;
};
// modes: the shading modes' maps and lights (eval_lighting.hpp); no maps: not measured.
EvalSummary run_eval(const std::string& model_path, const std::string& bake_path, const std::string& env_path,
                     const std::string& json_path, const std::string& plots_dir, const EvalSettings& settings,
                     int threads, bool quiet, const ShadingModesSettings& modes = {});

// zhskin bench (cmd_bench.cpp): frames per second of the shading paths beside the machine's
// own limits; model "" = the default character, baked and fitted once into out/bench-cache.
struct BenchArgs {
  std::string model, json, env = kDefaultEnvironmentMap;
  std::string baseline;            // a second model measured alternately with `model` ("" = none)
  double seconds = 1.0;            // per case (at least)
  std::string paths = "cpu,gpu";   // which shading paths to measure
};
void run_bench(const BenchArgs& args);
// A fingerprint of every field (the demo's bench stage key).
inline std::uint64_t fingerprint(const BenchArgs& a) {
  static_assert(sizeof(BenchArgs) == 168, "BenchArgs changed: fingerprint the new field");
  BinaryWriter w;
  w.put_string("BenchArgs 1");
  for (const std::string* s : {&a.model, &a.json, &a.env, &a.baseline, &a.paths}) w.put_string(*s);
  w.put(a.seconds);
  return fnv1a64(w.bytes().data(), w.bytes().size());
}

// zhskin render (cmd_render.cpp): OpenGL (or software) pictures of a model's character with
// its per-vertex shades; --compare puts unshadowed | zhskin | ray-traced truth side by side.
struct RenderArgs {
  std::string baseline;  // --compare: a second model (the paper's) in the first panel instead of unshadowed
  std::string model, animation, env = kDefaultEnvironmentMap,
                                brdf = "phong:16", camera, up, output;
  double time = 0;
  int frames = 0;  // 0: one image at --time
  int width = 512, height = 512;
  bool compare = false, no_shadows = false, software = false;
  std::string path = "cpu";  // where steps 0-5 run: cpu | gpu
  std::string mode = "sh";   // shading mode (lit_shading.hpp): sh | lights | hybrid (CPU path)
  int mode_lights = 1;       // lights taken out of the map for lights / hybrid
  std::string light_visibility;  // lit modes: rays | shadow-map | sh (empty: rays)
  int rays = 1024;
  float exposure = 0;  // 0: automatic
  double fps = 24;
  std::uint64_t seed = 1;
};
void run_render(const RenderArgs& args);
// A fingerprint of every field (the demo's picture stage keys).
inline std::uint64_t fingerprint(const RenderArgs& a) {
  static_assert(sizeof(RenderArgs) == 408, "RenderArgs changed: fingerprint the new field");
  BinaryWriter w;
  w.put_string("RenderArgs 1");
  for (const std::string* s : {&a.baseline, &a.model, &a.animation, &a.env, &a.brdf, &a.camera, &a.up, &a.output,
                               &a.path, &a.mode, &a.light_visibility})
    w.put_string(*s);
  w.put(a.time), w.put(a.frames), w.put(a.width), w.put(a.height), w.put(a.compare), w.put(a.no_shadows);
  w.put(a.software), w.put(a.mode_lights), w.put(a.rays), w.put(a.exposure), w.put(a.fps), w.put(a.seed);
  return fnv1a64(w.bytes().data(), w.bytes().size());
}

// --camera EYE_X,EYE_Y,EYE_Z,TGT_X,TGT_Y,TGT_Z[,FOV_Y_DEGREES] of render and shade; `up` is the
// world up (another axis when the view looks along it). Throws Error naming the problem.
Camera parse_camera_option(const std::string& spec, const Eigen::Vector3d& up);

}  // namespace zhskin::cli
