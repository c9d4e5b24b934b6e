// zhskin render MODEL -o OUT.png|DIR: pictures of the skinned character with its per-vertex
// shades (METHOD.md §5 steps 0-5 on the fast CPU path), drawn by OpenGL through EGL
// (zhskin/gl/gl_render.hpp: skinning in the vertex shader) or, without OpenGL 4.5, by the
// software rasteriser (zhskin/runtime/software_render.hpp). --frames N: an image sequence over the clip, and
// an .mp4 when ffmpeg is installed. --compare: unshadowed | zhskin | ray-traced ground truth
// (METHOD.md §5 integrated per vertex with fresh rays at that pose, eval.hpp) side by side,
// drawn the same way, with the error numbers under them. docs/rendering.md has the details.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "command.hpp"
#include "light_visibility.hpp"
#include "picture_text.hpp"
#include "stages.hpp"
#include "video_encode.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/camera.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/eval.hpp"
#include "zhskin/runtime/image.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/offline/light_shadows.hpp"
#include "zhskin/offline/raycast.hpp"
#include "zhskin/runtime/software_render.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "shading_backend.hpp"
#ifdef ZHSKIN_HAVE_GL
#include "zhskin/gl/gl_context.hpp"
#include "zhskin/gl/gl_render.hpp"
#endif

namespace zhskin::cli {
namespace {

namespace fs = std::filesystem;


bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// "EX,EY,EZ,TX,TY,TZ[,FOV]": eye then target (world space), optionally the vertical field of
// view; up is `up` (the character's tallest axis) unless the view is nearly along it.

// One picture (OUT.png, or a device / FIFO / /dev/stdout written through), else a directory.
bool single_picture(const std::string& output) { return ends_with(output, ".png") || writes_through(output); }

// Fails early (before any work) when the output cannot be written; makes the directory of a
// sequence.
void check_output(const RenderArgs& a) {
  if (a.output.empty()) fail("no output given (-o OUT.png or -o DIR)");
  if (!single_picture(a.output)) return prepare_output_directory(a.output);
  if (a.frames > 1) fail(a.output, "--frames N writes an image sequence: give a directory, not a .png");
  check_output_file(a.output);
}

// ---- drawing: OpenGL or the software rasteriser ----------------------------------------

// Draws n colour sets of one skinned pose as n panels side by side.
class PanelDrawer {
 public:
  PanelDrawer(const Character& c, bool software) : character_(c) {
#ifdef ZHSKIN_HAVE_GL
    if (!software) {
      try {
        context_ = gl::HeadlessContext::create();
        draw_ = std::make_unique<gl::CharacterDraw>(c);
      } catch (const Error& e) {
        std::fprintf(stderr, "zhskin render: %s; falling back to the software rasteriser\n", e.what());
        draw_.reset();
        context_.reset();
      }
    }
#else
    if (!software) std::fprintf(stderr, "zhskin render: built without OpenGL; using the software rasteriser\n");
#endif
  }
  bool has_gl() const {
#ifdef ZHSKIN_HAVE_GL
    return context_ != nullptr;
#else
    return false;
#endif
  }
  std::string backend() const {
#ifdef ZHSKIN_HAVE_GL
    if (context_) return "OpenGL (" + context_->renderer() + ", " + context_->platform() + ")";
#endif
    return "software rasteriser";
  }

  ImageRGB8 draw(const std::vector<Mat4>& skinning, const std::vector<Vec3f>& positions,
                 const std::vector<std::vector<Eigen::Vector3f>>& colour_sets, const Camera& cam, int w, int h,
                 float exposure, const Eigen::Vector3f& background) {
    const int n = int(colour_sets.size());
#ifdef ZHSKIN_HAVE_GL
    if (draw_) {
      if (!target_ || target_->width() != n * w || target_->height() != h)
        target_ = std::make_unique<gl::OffscreenTarget>(n * w, h, 4);
      draw_->set_skinning(skinning);
      target_->begin(background);
      for (int k = 0; k < n; ++k) {
        draw_->set_colours(colour_sets[k]);
        draw_->draw(cam, k * w, 0, w, h, {.exposure = exposure});
      }
      return target_->read();
    }
#endif
    ImageRGB8 out(n * w, h);
    for (int k = 0; k < n; ++k) {
      std::vector<Vec3f> display(colour_sets[k].size());
      for (std::size_t i = 0; i < display.size(); ++i)  // tone mapped per vertex, interpolated as is
        display[i] = tonemap_rgb(colour_sets[k][i], exposure).cast<float>() / 255.0f;
      out.paste(render_mesh(positions, display, character_.triangles, cam, w, h, background), k * w, 0);
    }
    return out;
  }

 private:
  const Character& character_;
#ifdef ZHSKIN_HAVE_GL
  std::unique_ptr<gl::HeadlessContext> context_;
  std::unique_ptr<gl::CharacterDraw> draw_;
  std::unique_ptr<gl::OffscreenTarget> target_;
#endif
};

// ---- ground truth (eval.hpp) ---------------------------------------------------------------

TruthKernel truth_kernel(const RenderArgs& a, const Brdf& brdf) {
  switch (brdf.mode) {
    case BrdfMode::kPhong: return phong_truth(brdf.alpha, BrdfAxis::kReflection);
    case BrdfMode::kDiffuse: return phong_truth(1.0, BrdfAxis::kNormal);
    case BrdfMode::kTranslucency: return translucency_truth(brdf.tau);
    case BrdfMode::kKernel: break;
  }
  // "kernel:FILE[:normal|:reflection]"
  std::string file = a.brdf.substr(std::string("kernel:").size());
  for (const char* suffix : {":normal", ":reflection"})
    if (ends_with(file, suffix)) file.resize(file.size() - std::string(suffix).size());
  const KernelTable table = load_kernel_table(file);
  if (table.domain != KernelDomain::kHemisphere)
    fail(file, "--compare: the ray-traced truth takes hemisphere kernels only (this one is 'domain sphere')");
  return kernel_truth(file, table, brdf.axis);
}

// Relative RMS difference over vertices: sqrt(Σ ||x - g||² / Σ ||g||²).
double relative_rms(const std::vector<Eigen::Vector3f>& x, const std::vector<Eigen::Vector3f>& g) {
  double num = 0, den = 0;
  for (std::size_t i = 0; i < g.size(); ++i) {
    num += (x[i] - g[i]).cast<double>().squaredNorm();
    den += g[i].cast<double>().squaredNorm();
  }
  return den > 0 ? std::sqrt(num / den) : 0.0;
}

// A panel caption for a model: "SH pose code", "2 ZH lobes, linear", ...
std::string model_caption(const PoseModel& m) {
  const std::string what = m.target == ModelTarget::sh ? "SH" : std::to_string(m.lobes) + " ZH lobes";
  return what + ", " + (m.is_pose_code() ? "pose code" : "linear");
}

// ---- the command ------------------------------------------------------------------------------

// Everything run_render loads and derives before the first frame. Not copyable: `lit` points
// into `lit_env`.
struct RenderScene {
  Brdf brdf;
  EnvironmentMap env_map;
  ShLighting lighting;
  LightingMode mode = LightingMode::sh;
  bool lit_mode = false;
  LightVisibilityKind light_kind = LightVisibilityKind::rays;
  LitEnvironment lit_env;
  FastLitFrame lit;
  PoseModel model;
  std::unique_ptr<PoseModel> baseline;  // --baseline: another model of the character (the first panel)
  std::optional<TruthKernel> kernel;    // --compare
  std::vector<double> times;            // one (--time) or --frames N spread over the clip
  std::vector<Pose> poses;
  std::vector<SkinnedMesh> meshes;  // CPU skinning of every pose: the camera, the truth and the fallback
  Camera cam;

  RenderScene() = default;
  RenderScene(const RenderScene&) = delete;
  RenderScene& operator=(const RenderScene&) = delete;
};

// The checks that need nothing loaded (before any work).
void check_render_options(const RenderArgs& a) {
  if (a.width < 16 || a.height < 16 || a.width > 8192 || a.height > 8192)
    fail("--width and --height must be in 16..8192");
  if (!std::isfinite(a.time)) fail("--time is not finite");
  if (a.compare && a.rays < 16) fail("--rays must be >= 16");
  if (!(a.exposure >= 0) || !std::isfinite(a.exposure)) fail("--exposure must be >= 0 (0: automatic)");
  if (a.compare && a.no_shadows) fail("--compare already shows the unshadowed panel; drop --no-shadows");
  check_output(a);
}

// The BRDF, the map and its SH, and the shading mode.
// --mode lights | hybrid: the fast path's lit modes (docs/lighting.md §8), the kernel's own
// prefiltered residual for hybrid, each light's visibility by --light-visibility: one shadow
// ray per vertex (LightShadows, the default), a shadow map per light (OpenGL) or the SH's.
// With --compare the truth is lit by the full map (not its SH projection) and the first panel
// is the same model in the sh mode (or the --baseline model, SH-lit).
void load_lighting(const RenderArgs& a, RenderScene& s) {
  s.brdf = parse_brdf(a.brdf);
  s.env_map = load_environment(a.env);
  s.lighting = project_environment(s.env_map);
  s.mode = parse_lighting_mode(a.mode);
  s.lit_mode = s.mode != LightingMode::sh;
  if (s.lit_mode && a.path == "gpu") fail("--mode " + a.mode + ": the GPU path has only sh (use --path cpu)");
  if (a.mode_lights < 1 || a.mode_lights > kMaxFastLights) fail("--mode-lights must be in 1..8");
  if (!a.light_visibility.empty() && !s.lit_mode) fail("--light-visibility goes with --mode lights or hybrid");
  s.light_kind = parse_light_visibility(a.light_visibility.empty() ? std::string("rays") : a.light_visibility);
  s.lit = FastLitFrame{.mode = s.mode};
  if (s.lit_mode) {
    s.lit_env = lit_environment(s.env_map, {.lights = a.mode_lights});
    const LitKernel kernel = lit_kernel(s.brdf);  // Error for a kernel BRDF
    if (s.mode == LightingMode::hybrid) add_prefiltered(s.lit_env, kernel);
    s.lit.env = &s.lit_env;
    if (s.mode == LightingMode::hybrid) s.lit.prefiltered = &s.lit_env.prefiltered_for(kernel);
  }
}

// The model, the --baseline model and the truth's kernel.
void load_models(const RenderArgs& a, RenderScene& s) {
  s.model = load_model(a.model);
  const Character& c = s.model.character;
  if (!a.baseline.empty()) {
    if (!a.compare) fail("--baseline goes with --compare (it is the first panel)");
    s.baseline = std::make_unique<PoseModel>(load_model(a.baseline));
    if (s.baseline->vertex_count() != c.vertex_count() || s.baseline->character.joints.size() != c.joints.size())
      fail(a.baseline, "the baseline model is of another character than " + a.model);
  }
  if (a.compare) s.kernel = truth_kernel(a, s.brdf);
}

// The times, the poses, their skinned meshes and the camera that frames them all.
void pose_and_frame(const RenderArgs& a, RenderScene& s) {
  const Character& c = s.model.character;
  const Clip* clip = nullptr;
  if (!a.animation.empty()) clip = &c.clip(a.animation);
  else if (!c.clips.empty()) clip = &c.clips.front();
  if (!clip && a.frames > 1) fail(a.model, "--frames: the character has no animation clip");
  s.times = {a.time};
  if (a.frames >= 1) s.times = clip ? clip_times(*clip, std::size_t(a.frames)) : std::vector<double>{0.0};
  for (double t : s.times) s.poses.push_back(clip ? sample_clip(c, *clip, t) : rest_pose(c));

  const Skinner skinner(c);
  s.meshes.resize(s.poses.size());
  Box3 box;
  for (std::size_t f = 0; f < s.poses.size(); ++f) {
    skinner.skin_pose(s.poses[f], s.meshes[f]);
    const Box3 b = bounding_box(s.meshes[f].positions());
    box = f == 0 ? b : Box3{box.min.cwiseMin(b.min), box.max.cwiseMax(b.max)};
  }
  Eigen::Vector3d up = Eigen::Vector3d::Zero();  // --up, else the tallest axis as character_camera
  const Eigen::Vector3d extent = box.max - box.min;
  if (a.up.empty()) up[int(std::max_element(extent.data(), extent.data() + 3) - extent.data())] = 1;
  else up[a.up[0] - 'x'] = 1;
  s.cam = a.camera.empty() ? character_camera(box, 0, double(a.width) / a.height) : parse_camera_option(a.camera, up);
}

// The shades of one frame: the model's, the first panel's (baseline or sh mode) and the
// unshadowed ones (--compare, or the automatic exposure, fixed on the first frame).
struct FrameShades {
  std::vector<Eigen::Vector3f> shadowed, unshadowed, base;
};

// What shades the frames: the model by --path, the --baseline model on the CPU path, and the lit
// modes' light visibility (none with --no-shadows).
struct RenderShaders {
  std::unique_ptr<ShadingBackend> model;
  std::unique_ptr<ShadingBackend> baseline;
  std::unique_ptr<LightVisibility> light_vis;
};

// Steps 0-5 for frame f into `out`; the automatic exposure (0) is set on the first frame.
void shade_frame(const RenderArgs& a, RenderScene& s, RenderShaders& sh, std::size_t f, float& exposure,
                 FrameShades& out) {
  if (sh.light_vis)
    s.lit.light_visibility = sh.light_vis->compute(s.meshes[f], s.model.character.triangles, s.lit_env.lights);
  const FastShadeFrame frame{.lighting = s.lighting, .eye = s.cam.eye, .brdf = &s.brdf, .shadows = !a.no_shadows,
                             .lit = s.lit_mode ? &s.lit : nullptr};
  sh.model->shade(s.poses[f], frame, out.shadowed);
  FastShadeFrame sh_frame = frame;  // the sh mode, SH-lit: the first panel of a lit --compare
  sh_frame.lit = nullptr;
  if (sh.baseline) sh.baseline->shade(s.poses[f], sh_frame, out.base);
  else if (s.lit_mode && a.compare) sh.model->shade(s.poses[f], sh_frame, out.base);
  if (a.compare || exposure == 0) {
    FastShadeFrame open = frame;
    open.shadows = false;
    sh.model->shade(s.poses[f], open, out.unshadowed);
  }
  if (exposure == 0) {  // automatic, once: the mean unshadowed luminance maps to 0.3 / 1.3
    exposure = auto_exposure(out.unshadowed);  // camera.hpp
  }
}

// The ray-traced truth of frame f (METHOD.md §5 per vertex with fresh rays) and its noise.
struct FrameTruth {
  std::vector<Eigen::Vector3f> g;
  double noise = 0;
};

FrameTruth frame_truth(const RenderArgs& a, const RenderScene& s, std::size_t f) {
  const Character& c = s.model.character;
  RayScene scene;
  const SkinnedMesh& m = s.meshes[f];
  scene.build(m.px.data(), m.py.data(), m.pz.data(), m.count, c.triangles);
  TruthSettings ts;
  ts.rays = a.rays;
  // The bake's default origin offset (BakeSettings::offset_fraction × the rest diagonal), as eval.
  ts.offset = float(BakeSettings{}.offset_fraction * bounding_box(c.rest_positions).diagonal());
  ts.seed = a.seed + 7919 * f;  // fresh rays per frame
  const TruthKernel kernels[] = {*s.kernel};
  // The sh mode's truth is lit by the map's SH; the lit modes' by the full map (MIS).
  const TruthFrame truth = s.lit_mode ? ground_truth(m, scene, s.cam.eye, kernels, nullptr, &s.env_map, ts)
                                      : ground_truth(m, scene, s.cam.eye, kernels, &s.lighting, nullptr, ts);
  FrameTruth out;
  out.g = s.lit_mode ? truth.env[0] : truth.sh[0];
  const auto& g_var = s.lit_mode ? truth.env_var[0] : truth.sh_var[0];
  double var = 0, energy = 0;
  for (std::size_t i = 0; i < out.g.size(); ++i) var += g_var[i].sum(), energy += out.g[i].squaredNorm();
  out.noise = energy > 0 ? std::sqrt(var / energy) : 0.0;
  return out;
}

// Under each panel its name and its number; then one line saying what the numbers are.
ImageRGB8 captioned(const RenderArgs& a, const RenderScene& s, const ImageRGB8& panels, const double errors[2],
                    double noise, double time) {
  const int scale = std::max(1, (a.width + 120) / 220), line = 12 * scale;
  ImageRGB8 image(panels.width, panels.height + 3 * line + line / 2, 255);
  image.paste(panels, 0, 0);
  char num[3][96];
  std::snprintf(num[0], sizeof num[0], "error %.3f", errors[0]);
  std::snprintf(num[1], sizeof num[1], "error %.3f", errors[1]);
  std::snprintf(num[2], sizeof num[2], "noise %.3f (%d rays)", noise, a.rays);
  const std::string first = s.baseline ? "paper (" + model_caption(*s.baseline) + ")"
                            : s.lit_mode ? "zhskin, SH lighting" : "unshadowed";
  const std::string ours = s.lit_mode ? "zhskin, " + a.mode + " mode" : "zhskin (" + model_caption(s.model) + ")";
  const char* truth = s.lit_mode ? "ray-traced truth, full map" : "ray-traced truth";
  const char* captions[3] = {first.c_str(), ours.c_str(), truth};
  for (int k = 0; k < 3; ++k) {
    draw_text(image, k * a.width + (a.width - text_width(captions[k], scale)) / 2, panels.height + line / 3,
              captions[k], scale, 0);
    draw_text(image, k * a.width + (a.width - text_width(num[k], scale)) / 2, panels.height + line + line / 3, num[k],
              scale, 0);
  }
  char text[256];
  std::snprintf(text, sizeof text, "%s  t = %.2f s  error: relative RMS vs truth over vertices", s.brdf.spec.c_str(),
                time);
  const int small = std::max(1, scale - (text_width(text, scale) > image.width - 8 ? 1 : 0));
  draw_text(image, (image.width - text_width(text, small)) / 2, panels.height + 2 * line + line / 2, text, small, 90);
  return image;
}

// --compare: the three panels of frame f with their errors, the numbers also printed.
ImageRGB8 compare_picture(const RenderArgs& a, const RenderScene& s, PanelDrawer& drawer, std::size_t f,
                          const FrameShades& sh, const std::vector<Mat4>& skinning,
                          const std::vector<Vec3f>& positions, float exposure, const Eigen::Vector3f& background) {
  const FrameTruth truth = frame_truth(a, s, f);
  const std::vector<Eigen::Vector3f>& g = truth.g;
  const double e_open = relative_rms(sh.unshadowed, g), e_zh = relative_rms(sh.shadowed, g);
  const bool first_is_base = s.baseline || s.lit_mode;
  const double e_first = first_is_base ? relative_rms(sh.base, g) : e_open;
  const ImageRGB8 panels = drawer.draw(skinning, positions, {first_is_base ? sh.base : sh.unshadowed, sh.shadowed, g},
                                       s.cam, a.width, a.height, exposure, background);
  const double errors[2] = {e_first, e_zh};
  ImageRGB8 image = captioned(a, s, panels, errors, truth.noise, s.times[f]);
  std::printf("frame %zu (t = %.3f s): relative RMS error vs ray-traced truth: unshadowed %.4f, zhskin %.4f "
              "(truth noise %.4f)", f, s.times[f], e_open, e_zh, truth.noise);
  if (s.baseline) std::printf(", baseline %s %.4f", a.baseline.c_str(), e_first);
  else if (s.lit_mode)
    std::printf(", sh mode %.4f (truth lit by the full map; zhskin in the %s mode)", e_first, a.mode.c_str());
  std::printf("\n");
  return image;
}

}  // namespace

Camera parse_camera_option(const std::string& spec, const Eigen::Vector3d& up) {
  std::vector<double> v;
  std::stringstream ss(spec);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    double x = 0;
    try {
      x = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != item.size() || !std::isfinite(x))
      fail("--camera '" + spec + "': '" + item + "' is not a finite number");
    v.push_back(x);
  }
  if (v.size() != 6 && v.size() != 7)
    fail("--camera '" + spec + "': want EYE_X,EYE_Y,EYE_Z,TGT_X,TGT_Y,TGT_Z[,FOV_Y_DEGREES]");
  Camera c;
  c.eye = Eigen::Vector3d(v[0], v[1], v[2]);
  c.target = Eigen::Vector3d(v[3], v[4], v[5]);
  if ((c.eye - c.target).norm() == 0) fail("--camera '" + spec + "': eye equals target");
  if (v.size() == 7) {
    if (!(v[6] > 1 && v[6] < 170)) fail("--camera '" + spec + "': field of view outside (1, 170) degrees");
    c.fov_y_degrees = v[6];
  }
  const Eigen::Vector3d f = (c.target - c.eye).normalized();
  c.up = up;
  if (std::abs(f.dot(up)) > 0.99) c.up = Eigen::Vector3d(up.z(), up.x(), up.y());  // another axis
  c.near_plane = std::max(1e-6, 1e-4 * (c.eye - c.target).norm());
  return c;
}

void run_render(const RenderArgs& a) {
  check_render_options(a);
  RenderScene s;
  load_lighting(a, s);
  load_models(a, s);
  pose_and_frame(a, s);
  const Character& c = s.model.character;

  PanelDrawer drawer(c, a.software);
  // --path gpu: steps 0-5 by the OpenGL compute path (gpu_shade.hpp) in the drawer's context,
  // read back (the error numbers and the software fall-back need the values on the CPU).
  const ShadingKind kind = parse_shading_kind(a.path);
  require_shading_backend(kind);
  if (kind == ShadingKind::gpu && !drawer.has_gl())
    fail("--path gpu needs OpenGL 4.5 (see the message above); use --path cpu");
  RenderShaders shaders;
  shaders.model = make_shading_backend(kind, s.model);
  if (s.baseline) shaders.baseline = make_shading_backend(ShadingKind::cpu, *s.baseline);
  // The lights' visibility, in the drawer's context for the shadow maps (none with --no-shadows).
  if (s.lit_mode && !a.no_shadows) shaders.light_vis = std::make_unique<LightVisibility>(s.light_kind, drawer.has_gl());
  const bool sequence = !single_picture(a.output);
  std::printf("render %s (%zu vertices, %s, %s): shading on the %s, drawn with %s, %zu frame%s\n", a.model.c_str(),
              c.vertex_count(), s.brdf.spec.c_str(), a.env.c_str(), shaders.model->name(), drawer.backend().c_str(),
              s.times.size(), s.times.size() > 1 ? "s" : "");
  if (shaders.light_vis) std::printf("light visibility: %s\n", shaders.light_vis->description().c_str());
  float exposure = a.exposure;
  const Eigen::Vector3f background(0.32f, 0.33f, 0.35f);  // a neutral grey behind the figure
  const auto t0 = std::chrono::steady_clock::now();
  FrameShades shades;
  for (std::size_t f = 0; f < s.poses.size(); ++f) {
    shade_frame(a, s, shaders, f, exposure, shades);
    const std::vector<Mat4> skinning = pose_skinning_matrices(c, s.poses[f]);
    const std::vector<Vec3f> positions = s.meshes[f].positions();
    const ImageRGB8 image =
        a.compare ? compare_picture(a, s, drawer, f, shades, skinning, positions, exposure, background)
                  : drawer.draw(skinning, positions, {shades.shadowed}, s.cam, a.width, a.height, exposure, background);
    char name[64];
    std::snprintf(name, sizeof name, "frame_%04zu.png", f);
    const std::string path = sequence ? (fs::path(a.output) / name).string() : a.output;
    write_png(path, image);
    if (!sequence) std::printf("wrote %s (%dx%d)\n", path.c_str(), image.width, image.height);
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (sequence) {
    std::printf("wrote %zu frames to %s/frame_NNNN.png in %.1f s\n", s.times.size(), a.output.c_str(), secs);
    encode_frames_to_mp4(a.output, a.fps);
  }
}

namespace {

ZHSKIN_COMMAND([](CLI::App& app) {
  auto* cmd = app.add_subcommand("render", "Pictures of the shaded character (OpenGL, headless): PNG, sequences, "
                                           "--compare with ray-traced truth");
  auto a = std::make_shared<RenderArgs>();
  cmd->add_option("MODEL", a->model, "Model file from `zhskin fit`")->required();
  cmd->add_option("-o,--output", a->output, "OUT.png, or a directory for --frames (frame_NNNN.png, animation.mp4)")
      ->required();
  cmd->add_option("--env", a->env, "Environment map (.exr/.hdr)")->capture_default_str();
  cmd->add_option("--brdf", a->brdf, brdf_syntax())->capture_default_str();
  cmd->add_option("--camera", a->camera,
                  "EYE_X,EYE_Y,EYE_Z,TGT_X,TGT_Y,TGT_Z[,FOV_Y] (default: framing the character from the front)");
  cmd->add_option("--up", a->up, "World up axis of --camera (default: the character's tallest axis)")
      ->check(CLI::IsMember({"x", "y", "z"}));
  cmd->add_option("--animation", a->animation, "Clip name (default: the first clip)");
  auto* time = cmd->add_option("--time", a->time, "Clip time in seconds (clamped to the clip)")->capture_default_str();
  auto* frames = cmd->add_option("--frames", a->frames, "N frames spread over the clip (an image sequence)")
                     ->check(CLI::Range(1, 100000));
  time->excludes(frames);
  cmd->add_option("--width", a->width, "Width of one panel in pixels")->capture_default_str();
  cmd->add_option("--height", a->height, "Height of one panel in pixels")->capture_default_str();
  cmd->add_flag("--compare", a->compare, "Unshadowed | zhskin | ray-traced truth side by side, with the errors");
  cmd->add_option("--baseline", a->baseline,
                  "With --compare: a second model of the character (e.g. the paper's linear one) in the first panel "
                  "instead of the unshadowed shade");
  cmd->add_option("--rays", a->rays, "Ground-truth rays per vertex (--compare)")->capture_default_str();
  cmd->add_option("--seed", a->seed, "Ground-truth ray seed (--compare)")->capture_default_str();
  cmd->add_flag("--no-shadows", a->no_shadows, "The unoccluded hemisphere instead of the model's visibility");
  cmd->add_option("--mode", a->mode,
                  "Shading mode (docs/lighting.md): sh, lights (the map's brightest lights shaded exactly, shadowed "
                  "by --light-visibility, the residual in SH) or hybrid (lights + the prefiltered residual x the SH "
                  "ratio); CPU path. With --compare: the sh mode | this mode | truth lit by the full map")
      ->capture_default_str()
      ->check(CLI::IsMember({"sh", "lights", "hybrid"}));
  cmd->add_option("--mode-lights", a->mode_lights, "Lights taken out of the map for --mode lights / hybrid")
      ->capture_default_str();
  cmd->add_option("--light-visibility", a->light_visibility,
                  "Each light's visibility in --mode lights / hybrid: rays (one Embree shadow ray per vertex and "
                  "light, the default), shadow-map (a shadow map per light, OpenGL) or sh (the SH visibility at the "
                  "light's direction)")
      ->check(CLI::IsMember({"rays", "shadow-map", "sh"}));
  cmd->add_option("--exposure", a->exposure, "Tone-map exposure (0: automatic, from the unshadowed mean)")
      ->capture_default_str();
  cmd->add_option("--fps", a->fps, "Frame rate of the .mp4")->capture_default_str()->check(CLI::Range(1.0, 240.0));
  cmd->add_flag("--software", a->software, "Use the software rasteriser instead of OpenGL");
  cmd->add_option("--path", a->path, "Where steps 0-5 run: cpu (ShadeEngine) or gpu (OpenGL compute, gpu_shade.hpp)")
      ->capture_default_str()
      ->check(CLI::IsMember({"cpu", "gpu"}));
  cmd->callback([a] { run_render(*a); });
});

}  // namespace
}  // namespace zhskin::cli
