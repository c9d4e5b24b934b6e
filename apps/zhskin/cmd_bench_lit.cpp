// zhskin bench's lit cases (docs/lighting.md §8, docs/formats.md "Bench JSON", key "lit"): the
// fast CPU path's `hybrid` mode with one light beside the `sh` mode, measured alternately in the
// same run on the same frames (new pose, map rotation, view and Phong α ∈ [2, 64] each frame):
//   sh            today's shading with the map's SH
//   hybrid_shvis  1 light, V = the SH visibility at its direction (runtime only, no rays)
//   hybrid        1 light, V from the caller's visibility array (filled once by shadow rays,
//                 LightShadows, at one pose; the rays' own per-frame cost is measured apart)
// and, when this zhskin has OpenGL and an OpenGL 4.5 device answers (else "skipped", saying why),
// the same three cases on the GPU path (GpuShadeEngine, docs/gpu.md) with step 1 in the shader and
// on the CPU, a frame ending when the GPU has finished (the shades left in GPU buffers).
#include "bench_lit.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <random>


#include "zhskin/offline/light_shadows.hpp"
#include "zhskin/runtime/lit_shading.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#ifdef ZHSKIN_HAVE_GL
#include "zhskin/gl/gl_context.hpp"
#include "zhskin/gl/gpu_shade.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/threads.hpp"
#endif

namespace zhskin::cli {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

enum class LitCase { sh, hybrid_shvis, hybrid };
const char* lit_case_name(LitCase c) {
  return c == LitCase::sh ? "sh" : c == LitCase::hybrid_shvis ? "hybrid_shvis" : "hybrid";
}

// Everything the frames share: the map's lit environment (1 light) and its Phong chain.
struct LitBench {
  const PoseModel* model = nullptr;
  LitEnvironment base;           // map frame
  PhongPrefilterChain chain;     // of base.residual
  std::vector<float> visibility;  // vertex_count × 1, from rays at one pose
  Box3 box;
};

// Frames of one case for >= seconds; returns fps. Frame generation (the pose) is not timed; the
// map rotation (SH, lights), the view and α are part of the frame, as in the sh cases. shade(pose,
// frame) is one engine's frame (CPU: shade; GPU: shade and finish).
template <class Shade>
double run_lit_frames(const Shade& shade, const LitBench& b, LitCase which, double seconds, std::mt19937& rng) {
  const Character& c = b.model->character;
  std::normal_distribution<double> G(0, 1);
  LitEnvironment env;  // turned per frame, no tables (FastLitFrame reads the chain)
  int frames = 0;
  double busy = 0;
  const auto t_all = Clock::now();
  while (frames < 3 || seconds_since(t_all) < seconds) {
    Pose pose = rest_pose(c);
    if (!c.clips.empty()) {
      const Clip& clip = c.clips[std::uniform_int_distribution<std::size_t>(0, c.clips.size() - 1)(rng)];
      pose = sample_clip(c, clip, std::uniform_real_distribution<double>(0, clip.duration)(rng));
    }
    const auto t0 = Clock::now();
    const Mat3 R = Eigen::Quaterniond(G(rng), G(rng), G(rng), G(rng)).normalized().toRotationMatrix();
    rotate_lit_lighting(b.base, R, env);
    const Vec3 eye = 0.5 * (b.box.min + b.box.max) + 1.5 * b.box.diagonal() * Vec3(G(rng), G(rng), G(rng)).normalized();
    const Brdf brdf = phong_brdf(std::uniform_real_distribution<double>(2, 64)(rng));
    const FastLitFrame lit{.mode = LightingMode::hybrid, .env = &env, .chain = &b.chain,
                           .light_visibility = which == LitCase::hybrid ? std::span<const float>(b.visibility)
                                                                        : std::span<const float>()};
    FastShadeFrame frame{.eye = eye, .brdf = &brdf};
    if (which == LitCase::sh) frame.lighting = env.sh;
    else frame.lit = &lit;
    shade(pose, frame);
    busy += seconds_since(t0);
    ++frames;
  }
  return frames / busy;
}

double median3(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// Three rounds of the three cases alternately (seconds/3 each); the median round of each case.
template <class Shade>
std::array<double, 3> three_cases(const Shade& shade, const LitBench& b, double seconds, std::mt19937& rng) {
  std::vector<double> fps[3];
  for (int round = 0; round < 3; ++round)
    for (LitCase c : {LitCase::sh, LitCase::hybrid_shvis, LitCase::hybrid})
      fps[int(c)].push_back(run_lit_frames(shade, b, c, seconds / 3, rng));
  return {median3(fps[0]), median3(fps[1]), median3(fps[2])};
}

#ifdef ZHSKIN_HAVE_GL
// The GPU's shades against the CPU fast path's on this model (max |Δ| / max |CPU shade| per frame,
// the worst): one pose and map turn, Phong 16, diffuse and translucency 0.5, lights and hybrid,
// the SH visibility and the rays' array. The CPU reads an int8 model as stored (the model's
// floats are exactly its int8 values) and others as float32, as the GPU does (an f16 SH model's
// rows, converted to zonal weights and rounded to half on the CPU, differ by about 1e-4).
double gpu_vs_cpu(gl::GpuShadeEngine& gpu, const LitBench& b) {
  const Character& c = b.model->character;
  const Pose pose = c.clips.empty() ? rest_pose(c) : sample_clip(c, c.clips[0], 0.3 * c.clips[0].duration);
  LitEnvironment env;
  rotate_lit_lighting(b.base, Eigen::AngleAxisd(0.8, Vec3(1, 2, 3).normalized()).toRotationMatrix(), env);
  const Vec3 eye = 0.5 * (b.box.min + b.box.max) + 1.5 * b.box.diagonal() * Vec3(0.3, -0.9, 0.3).normalized();
  const CoefficientStorage storage =
      b.model->storage == CoefficientStorage::i8 ? CoefficientStorage::i8 : CoefficientStorage::f32;
  ShadeEngine cpu(*b.model, ShadeOptions{.storage = storage, .isa = {}});
  std::vector<Eigen::Vector3f> want, got;
  double worst = 0;
  for (const Brdf& brdf : {phong_brdf(16), diffuse_brdf(), translucency_brdf(0.5)})
    for (LightingMode mode : {LightingMode::lights, LightingMode::hybrid})
      for (bool given : {false, true}) {
        const FastLitFrame lit{.mode = mode, .env = &env, .chain = &b.chain,
                               .light_visibility = given ? std::span<const float>(b.visibility) : std::span<const float>()};
        const FastShadeFrame frame{.eye = eye, .brdf = &brdf, .lit = &lit};
        cpu.shade(pose, {}, frame, want);
        gpu.shade(pose, {}, frame, got);
        double d = 0, big = 0;
        for (std::size_t v = 0; v < want.size(); ++v)
          d = std::max(d, double((got[v] - want[v]).cwiseAbs().maxCoeff())),
          big = std::max(big, double(want[v].cwiseAbs().maxCoeff()));
        worst = std::max(worst, d / big);
      }
  return worst;
}
#endif

// The GPU path's sh, hybrid_shvis and hybrid (the "gpu" object of the lit block), or why not.
nlohmann::json gpu_lit_cases(const LitBench& b, double seconds, std::mt19937& rng) {
#ifdef ZHSKIN_HAVE_GL
  std::unique_ptr<gl::HeadlessContext> context;
  try {
    context = gl::HeadlessContext::create();
  } catch (const Error& e) {
    std::printf("lit gpu: skipped: %s\n", e.what());
    return {{"available", false}, {"reason", e.what()}};
  }
  nlohmann::json j = {{"available", true}, {"renderer", context->renderer()}, {"cases", nlohmann::json::array()}};
  for (gl::Synthesis synthesis : {gl::Synthesis::gpu, gl::Synthesis::cpu}) {
    gl::GpuShadeEngine engine(*b.model, {.synthesis = synthesis});
    const auto shade = [&](const Pose& pose, const FastShadeFrame& frame) {
      engine.shade(pose, {}, frame);
      engine.finish();
    };
    const double agreement = gpu_vs_cpu(engine, b);  // also the warm-up (shaders, tables)
    const auto [sh, shvis, hyb] = three_cases(shade, b, seconds, rng);
    j["cases"].push_back({{"synthesis", gl::synthesis_name(synthesis)},
                          {"gpu_vs_cpu", agreement},
                          {"sh_fps", sh},
                          {"hybrid_shvis_fps", shvis},
                          {"hybrid_fps", hyb},
                          {"hybrid_shvis_over_sh", shvis / sh},
                          {"hybrid_over_sh", hyb / sh}});
    std::printf("lit gpu synthesis=%s (%s): sh %.1f fps, hybrid_shvis %.1f fps (%.2fx sh), hybrid (given V) %.1f fps "
                "(%.2fx sh); lit shades = the CPU path's to %.2g\n",
                gl::synthesis_name(synthesis), context->renderer().c_str(), sh, shvis, shvis / sh, hyb, hyb / sh,
                agreement);
  }
  return j;
#else
  (void)b, (void)seconds, (void)rng;
  std::printf("lit gpu: skipped: this zhskin was built without OpenGL (ZHSKIN_BUILD_GL=OFF)\n");
  return {{"available", false}, {"reason", "built without OpenGL"}};
#endif
}

// The rays' per-frame cost (LightShadows, refit + trace of one ray per vertex) at random poses.
nlohmann::json ray_cost(const LitBench& b, std::mt19937& rng) {
  const Character& c = b.model->character;
  Skinner skinner(c);
  SkinnedMesh mesh;
  LightShadows shadows;
  std::vector<float> vis;
  double update = 0, trace = 0, skin = 0;
  const int frames = 20;
  for (int f = 0; f <= frames; ++f) {
    Pose pose = rest_pose(c);
    if (!c.clips.empty()) pose = sample_clip(c, c.clips[0], std::uniform_real_distribution<double>(0, c.clips[0].duration)(rng));
    const auto t0 = Clock::now();
    skinner.skin_pose(pose, mesh);
    const double s = seconds_since(t0);
    shadows.trace(mesh, c.triangles, b.base.lights, vis);
    if (f == 0) continue;  // the first call builds the tree
    skin += s, update += shadows.update_ms, trace += shadows.trace_ms;
  }
  return {{"frames", frames}, {"skin_ms", 1e3 * skin / frames}, {"refit_ms", update / frames},
          {"trace_ms", trace / frames}, {"rays_per_frame", shadows.rays}};
}

}  // namespace

nlohmann::json run_lit_bench(const PoseModel& model, const EnvironmentMap& map, const std::string& map_name, Isa isa,
                             int all_threads, double seconds, bool gpu) {
  LitBench b;
  b.model = &model;
  b.box = bounding_box(model.character.rest_positions);
  const auto t0 = Clock::now();
  b.base = lit_environment(map, {.lights = 1});
  const double extract_s = seconds_since(t0);
  const auto t1 = Clock::now();
  // The chain's levels the frames' α ∈ [2, 64] read (default_phong_chain_alphas() from 1 to 64:
  // 13 of its 20; the levels above 64 are the costly ones to build).
  std::vector<double> alphas;
  for (double a : default_phong_chain_alphas())
    if (a >= 1 && a <= 64) alphas.push_back(a);
  b.chain = phong_prefilter_chain(b.base.residual, alphas);
  const double chain_s = seconds_since(t1);
  // The caller's visibility array, filled once: one shadow ray per vertex at the first clip's start.
  {
    const Character& c = model.character;
    SkinnedMesh mesh;
    Skinner(c).skin_pose(c.clips.empty() ? rest_pose(c) : sample_clip(c, c.clips[0], 0.0), mesh);
    LightShadows shadows;
    shadows.trace(mesh, c.triangles, b.base.lights, b.visibility);
  }
  std::size_t pieces = 0;
  for (const EnvironmentLight& l : b.base.lights) pieces += l.samples.size();
  nlohmann::json j = {{"map", map_name},
                      {"lights", b.base.lights.size()},
                      {"light_pieces", pieces},
                      {"light_share", b.base.lights.empty() ? 0.0 : b.base.lights[0].share},
                      {"chain_levels", b.chain.levels.size()},
                      {"extract_s", extract_s},
                      {"chain_build_s", chain_s},
                      {"isa", isa_name(isa)},
                      {"cases", nlohmann::json::array()}};
  std::printf("lit: %s, 1 light (%zu pieces, %.1f %% of the power), Phong chain of %zu levels built in %.2f s\n",
              map_name.c_str(), pieces, 100 * j["light_share"].get<double>(), b.chain.levels.size(), chain_s);
  ShadeEngine engine(model, ShadeOptions{.storage = {}, .isa = isa});
  std::mt19937 rng(7);
  for (int threads : {1, all_threads}) {
    const ThreadLimit gc(threads);
    std::vector<Eigen::Vector3f> rgb;
    const auto shade = [&](const Pose& pose, const FastShadeFrame& frame) { engine.shade(pose, {}, frame, rgb); };
    const auto [sh, shvis, hyb] = three_cases(shade, b, seconds, rng);
    j["cases"].push_back({{"threads", threads},
                          {"isa", isa_name(engine.isa())},
                          {"sh_fps", sh},
                          {"hybrid_shvis_fps", shvis},
                          {"hybrid_fps", hyb},
                          {"hybrid_shvis_over_sh", shvis / sh},
                          {"hybrid_over_sh", hyb / sh}});
    std::printf("lit threads=%d %-6s: sh %.1f fps, hybrid_shvis %.1f fps (%.2fx sh), hybrid (given V) %.1f fps "
                "(%.2fx sh)\n",
                threads, isa_name(engine.isa()), sh, shvis, shvis / sh, hyb, hyb / sh);
  }
  if (gpu) j["gpu"] = gpu_lit_cases(b, seconds, rng);
  j["rays"] = ray_cost(b, rng);
  std::printf("lit rays (LightShadows, 1 ray per vertex): refit %.3f ms + trace %.3f ms per frame (skinning %.3f ms), "
              "not in the hybrid fps above\n",
              j["rays"]["refit_ms"].get<double>(), j["rays"]["trace_ms"].get<double>(),
              j["rays"]["skin_ms"].get<double>());
  return j;
}

}  // namespace zhskin::cli
