// The interactive viewer (view_app.hpp): a GLFW window with an OpenGL 4.5 core context, the
// character drawn by gl_render.hpp's CharacterDraw from per-vertex shades computed every frame
// (METHOD.md §5 steps 0-5: ShadeEngine on the CPU, or the GPU compute path when this build has
// it), Dear ImGui controls on the left. docs/viewer.md lists the controls.
#include "view_app.hpp"
#include "view_modes.hpp"
#include "view_window.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "zhskin/runtime/camera.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/image.hpp"
#include "zhskin/runtime/lighting.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/offline/raycast.hpp"
#include "zhskin/runtime/software_render.hpp"
#include "zhskin/runtime/shade_reference.hpp"
#include "zhskin/runtime/shade_fast.hpp"

#ifdef ZHSKIN_HAVE_VIEWER
#include <epoxy/gl.h>
#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_opengl3.h>
#include <imgui.h>

#include "shading_backend.hpp"
#include "zhskin/gl/gl_render.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#endif

namespace zhskin::cli {

#ifndef ZHSKIN_HAVE_VIEWER
void run_view(const ViewOptions&) {
  fail("this zhskin was built without the viewer (needs GLFW and Dear ImGui: libglfw3-dev, libimgui-dev, and "
           "OpenGL); draw pictures with `zhskin render`");
}
#else

namespace {

namespace fs = std::filesystem;
constexpr double kPi = 3.14159265358979323846;
const char* kWorldDir = "/usr/share/blender/datafiles/studiolights/world";
constexpr float kPanelWidth = 330;

// The model with only its first `lobes` lobes (lobe 1 first in every encoding, zh.hpp): the
// first zh_param_count(lobes) columns of each coefficient row.
std::unique_ptr<PoseModel> first_lobes(const PoseModel& m, int lobes) {
  auto out = std::make_unique<PoseModel>(m);
  const int d = m.params_per_vertex, d1 = zh_param_count(lobes, m.encoding);
  out->lobes = lobes;
  out->params_per_vertex = d1;
  out->coefficients.clear();
  const std::size_t rows = m.coefficients.size() / std::size_t(d);
  out->coefficients.reserve(rows * d1);
  for (std::size_t r = 0; r < rows; ++r)
    out->coefficients.insert(out->coefficients.end(), m.coefficients.begin() + r * d,
                             m.coefficients.begin() + r * d + d1);
  out->validate("model (first lobes)");
  return out;
}

// Orbit camera about a target: direction from the target to the eye, distance, world up.
struct Orbit {
  Eigen::Vector3d target = Eigen::Vector3d::Zero(), dir = Eigen::Vector3d::UnitZ(), up = Eigen::Vector3d::UnitY();
  double distance = 3, fov = 30;
  Camera camera() const {
    Camera c;
    c.target = target;
    c.eye = target + distance * dir;
    c.up = up;
    c.fov_y_degrees = fov;
    c.near_plane = std::max(1e-6, 1e-3 * distance);
    return c;
  }
  void rotate(double yaw, double pitch) {
    dir = Eigen::AngleAxisd(-yaw, up) * dir;
    const Eigen::Vector3d right = up.cross(dir).normalized();
    const Eigen::Vector3d d = Eigen::AngleAxisd(pitch, right) * dir;
    if (std::abs(d.dot(up)) < 0.98) dir = d;
    dir.normalize();
  }
  void pan(double dx, double dy) {
    const Eigen::Vector3d right = up.cross(dir).normalized(), cam_up = dir.cross(right);
    target += distance * (-dx * right + dy * cam_up);
  }
};

struct EnvChoice {
  std::string path;
  std::optional<ShLighting> lighting;  // projected on first use
};

struct Viewer {
  const ViewOptions& opt;
  std::unique_ptr<PoseModel> model;
  std::map<int, std::unique_ptr<PoseModel>> lobe_models;  // lobes -> model (lobes < model->lobes)
  std::map<int, std::unique_ptr<ShadingBackend>> engines;      // lobes -> CPU path
  std::map<int, std::unique_ptr<ShadingBackend>> gpu_engines;  // lobes -> GPU path (in the window's context)
  std::unique_ptr<gl::CharacterDraw> draw;
  std::unique_ptr<ViewModes> modes;  // sh / lights / hybrid (view_modes.hpp)
  Box3 box;
  Eigen::Vector3d up = Eigen::Vector3d::UnitY();

  // Controls.
  int clip = 0;
  double time = 0;
  bool playing = true;
  float speed = 1;
  std::vector<EnvChoice> envs;
  int env = 0;
  float env_yaw = 0, env_pitch = 0;  // degrees
  Orbit orbit, orbit_home;
  int mode = 0;  // 0 Phong, 1 diffuse, 2 translucency, 3 kernel
  float alpha = 16, tau = float(kDefaultTranslucency), exposure = 1;
  char kernel_path[512] = "";
  bool kernel_normal = false;
  std::optional<Brdf> kernel;
  int lobes = 2;
  bool shadows = true, split = false;
  int path = 0;  // 0 CPU, 1 GPU
  std::string message;

  // Stats (smoothed).
  double frame_ms = 0, shade_ms = 0;
  std::vector<Eigen::Vector3f> rgb, rgb_open;

  explicit Viewer(const ViewOptions& o) : opt(o) {}

  ShadingBackend& cpu_engine() {
    auto& e = engines[lobes];
    if (!e) e = make_shading_backend(ShadingKind::cpu, model_for(lobes));
    return *e;
  }
  const PoseModel& model_for(int n) {
    if (model->target == ModelTarget::sh || n >= model->lobes) return *model;
    auto& m = lobe_models[n];
    if (!m) m = first_lobes(*model, n);
    return *m;
  }

  Brdf current_brdf() {
    switch (mode) {
      case 0: return phong_brdf(alpha);
      case 1: return diffuse_brdf();
      case 2: return translucency_brdf(tau);
      default: break;
    }
    if (kernel) return *kernel;
    return phong_brdf(alpha);
  }

  const ShLighting& base_lighting() {
    EnvChoice& e = envs[env];
    if (!e.lighting) {
      try {
        e.lighting = project_environment(load_environment(e.path));
      } catch (const Error& err) {
        message = err.what();
        envs.erase(envs.begin() + env);
        env = 0;
        return base_lighting();
      }
    }
    return *e.lighting;
  }
  Mat3 map_rotation() const {
    const Eigen::Vector3d right = up.unitOrthogonal();
    return (Eigen::AngleAxisd(env_yaw * kPi / 180, up) * Eigen::AngleAxisd(env_pitch * kPi / 180, right))
        .toRotationMatrix();
  }
  ShLighting lighting() { return rotate_lighting(base_lighting(), map_rotation()); }

  void shade(const Pose& pose, const FastShadeFrame& frame, bool need_open) {
    FastShadeFrame open = frame;
    open.shadows = false;
    FastLitFrame open_lit;  // the lit modes unshadowed: no light visibility either
    if (frame.lit) open_lit = *frame.lit, open_lit.light_visibility = {}, open.lit = &open_lit;
    if (path == 1 && !frame.lit) {  // the lit modes shade on the CPU path
      try {
        auto& g = gpu_engines[lobes];
        if (!g) g = make_shading_backend(ShadingKind::gpu, model_for(lobes));
        if (need_open) g->shade(pose, open, rgb_open);  // read back: drawn from the CPU copy
        draw->use_colour_buffer(g->shade_for_draw(pose, frame, rgb), 4);
        return;
      } catch (const Error& e) {
        message = std::string("GPU path: ") + e.what() + "; back to the CPU path";
        path = 0;
      }
    }
    ShadingBackend& e = cpu_engine();
    if (need_open) e.shade(pose, open, rgb_open);
    e.shade(pose, frame, rgb);
    draw->set_colours(rgb);
  }
};

bool slider_log(const char* label, float* v, float lo, float hi, const char* fmt) {
  return ImGui::SliderFloat(label, v, lo, hi, fmt, ImGuiSliderFlags_Logarithmic);
}

void controls(Viewer& v, const Character& c) {
  ImGui::SetNextWindowPos(ImVec2(0, 0));
  ImGui::SetNextWindowSize(ImVec2(kPanelWidth, ImGui::GetIO().DisplaySize.y));
  ImGui::Begin("zhskin", nullptr, ImGuiWindowFlags_NoMove | ImGuiWindowFlags_NoResize | ImGuiWindowFlags_NoCollapse);
  if (v.model->target == ModelTarget::sh)  // no lobes to choose among: the 16 SH coefficients themselves
    ImGui::Text("%s: %zu vertices, SH model", c.name.c_str(), c.vertex_count());
  else
    ImGui::Text("%s: %zu vertices, %d lobe%s", c.name.c_str(), c.vertex_count(), v.model->lobes,
                v.model->lobes > 1 ? "s" : "");
  ImGui::Text("step 1: %s, %zu inputs", v.model->kind_name(), v.model->input_count());
  ImGui::Text("frame %.2f ms (%.0f fps)", v.frame_ms, v.frame_ms > 0 ? 1000.0 / v.frame_ms : 0.0);
  ImGui::Text("runtime (steps 0-5, %s) %.3f ms", v.path == 1 ? "GPU" : "CPU", v.shade_ms);

  if (ImGui::CollapsingHeader("Mode", ImGuiTreeNodeFlags_DefaultOpen)) mode_controls(*v.modes);
  if (ImGui::CollapsingHeader("Animation", ImGuiTreeNodeFlags_DefaultOpen) && !c.clips.empty()) {
    if (ImGui::BeginCombo("clip", c.clips[v.clip].name.c_str())) {
      for (int k = 0; k < int(c.clips.size()); ++k)
        if (ImGui::Selectable(c.clips[k].name.c_str(), k == v.clip)) v.clip = k, v.time = 0;
      ImGui::EndCombo();
    }
    if (ImGui::Button(v.playing ? "pause" : "play")) v.playing = !v.playing;
    ImGui::SameLine();
    ImGui::SetNextItemWidth(150);
    ImGui::SliderFloat("speed", &v.speed, 0.0f, 4.0f, "%.2fx");
    float t = float(v.time);
    if (ImGui::SliderFloat("time", &t, 0.0f, float(c.clips[v.clip].duration), "%.3f s")) v.time = t, v.playing = false;
  }
  if (ImGui::CollapsingHeader("Lighting", ImGuiTreeNodeFlags_DefaultOpen)) {
    const std::string name = fs::path(v.envs[v.env].path).filename().string();
    if (ImGui::BeginCombo("map", name.c_str())) {
      for (int k = 0; k < int(v.envs.size()); ++k)
        if (ImGui::Selectable(fs::path(v.envs[k].path).filename().string().c_str(), k == v.env)) v.env = k;
      ImGui::EndCombo();
    }
    ImGui::SliderFloat("yaw", &v.env_yaw, -180, 180, "%.0f deg");
    ImGui::SliderFloat("pitch", &v.env_pitch, -90, 90, "%.0f deg");
    ImGui::TextDisabled("right-drag in the view turns the map");
    slider_log("exposure", &v.exposure, 0.01f, 100.0f, "%.3f");
  }
  if (ImGui::CollapsingHeader("Camera", ImGuiTreeNodeFlags_DefaultOpen)) {
    ImGui::TextDisabled("left-drag orbit, middle or shift+left pan, wheel zoom");
    if (ImGui::Button("reset camera")) v.orbit = v.orbit_home;
  }
  if (ImGui::CollapsingHeader("BRDF", ImGuiTreeNodeFlags_DefaultOpen)) {
    ImGui::RadioButton("Phong", &v.mode, 0);
    ImGui::SameLine();
    ImGui::RadioButton("diffuse", &v.mode, 1);
    ImGui::SameLine();
    ImGui::RadioButton("transl.", &v.mode, 2);
    ImGui::SameLine();
    ImGui::RadioButton("kernel", &v.mode, 3);
    if (v.mode == 0) slider_log("alpha", &v.alpha, 1.0f, 256.0f, "%.1f");
    if (v.mode == 2) ImGui::SliderFloat("tau", &v.tau, 0.0f, 1.0f, "%.2f");
    if (v.mode == 3) {
      ImGui::InputText("file", v.kernel_path, sizeof v.kernel_path);
      ImGui::Checkbox("about n (else r)", &v.kernel_normal);
      ImGui::SameLine();
      if (ImGui::Button("load")) {
        try {
          v.kernel = parse_brdf(std::string("kernel:") + v.kernel_path + (v.kernel_normal ? ":normal" : ""));
          v.message = "loaded " + v.kernel->spec;
        } catch (const Error& e) {
          v.message = e.what();
        }
      }
      ImGui::Text("%s", v.kernel ? v.kernel->spec.c_str() : "(no kernel loaded: Phong)");
    }
  }
  if (ImGui::CollapsingHeader("Shadows", ImGuiTreeNodeFlags_DefaultOpen)) {
    if (v.model->target == ModelTarget::lobes && v.model->lobes > 1) {  // SH models have no lobe selector
      for (int n = 1; n <= v.model->lobes; ++n) {
        char label[32];
        std::snprintf(label, sizeof label, "%d lobe%s", n, n > 1 ? "s" : "");
        if (n > 1) ImGui::SameLine();
        ImGui::RadioButton(label, &v.lobes, n);
      }
    }
    ImGui::Checkbox("shadows", &v.shadows);
    ImGui::SameLine();
    ImGui::Checkbox("split vs unshadowed", &v.split);
  }
  if (ImGui::CollapsingHeader("Path", ImGuiTreeNodeFlags_DefaultOpen)) {
    ImGui::RadioButton("CPU", &v.path, 0);
    ImGui::SameLine();
    if (gpu_shading_built()) {
      ImGui::RadioButton("GPU (compute)", &v.path, 1);
    } else {
      ImGui::BeginDisabled();
      int none = 0;
      ImGui::RadioButton("GPU (not in this build)", &none, 1);
      ImGui::EndDisabled();
    }
  }
  if (!v.message.empty()) ImGui::TextWrapped("%s", v.message.c_str());
  ImGui::End();
}

// Mouse in the 3D view (not over the panel): orbit, pan, zoom, turn the map.
void mouse(Viewer& v) {
  const ImGuiIO& io = ImGui::GetIO();
  if (io.WantCaptureMouse) return;
  const double k = 0.008;
  const bool shift = io.KeyShift;
  if (io.MouseDown[0] && !shift) v.orbit.rotate(k * io.MouseDelta.x, -k * io.MouseDelta.y);
  if (io.MouseDown[2] || (io.MouseDown[0] && shift))
    v.orbit.pan(io.MouseDelta.x / std::max(1.0f, io.DisplaySize.y), io.MouseDelta.y / std::max(1.0f, io.DisplaySize.y));
  if (io.MouseDown[1]) {
    v.env_yaw = std::remainder(v.env_yaw + 0.4f * io.MouseDelta.x, 360.0f);
    v.env_pitch = std::clamp(v.env_pitch + 0.4f * io.MouseDelta.y, -90.0f, 90.0f);
  }
  if (io.MouseWheel != 0) v.orbit.distance *= std::pow(0.9, double(io.MouseWheel));
}

void check_screenshot_path(const std::string& path) {
  if (path.empty()) return;
  if (path.size() < 4 || path.compare(path.size() - 4, 4, ".png") != 0) fail(path, "--screenshot must end in .png");
  const fs::path parent = fs::path(path).parent_path().empty() ? fs::path(".") : fs::path(path).parent_path();
  std::error_code ec;
  if (!fs::is_directory(parent, ec)) fail(path, "cannot write: directory " + parent.string() + " does not exist");
}

// Before any window opens: a writable screenshot path and a display.
void check_view_options(const ViewOptions& o) {
  check_screenshot_path(o.screenshot);
  const char* display = std::getenv("DISPLAY");
  const char* wayland = std::getenv("WAYLAND_DISPLAY");
  if ((!display || !*display) && (!wayland || !*wayland))
    fail("no display (DISPLAY is not set): `zhskin view` needs a window; draw pictures headless with "
             "`zhskin render` (or run the viewer under xvfb-run)");
}

// Everything that can fail on bad input, before any window opens: the model, the first map and
// the other maps found beside Blender's (projected on first use), the starting controls.
void load_assets(Viewer& v, const ViewOptions& o) {
  v.model = std::make_unique<PoseModel>(load_model(o.model));
  const Character& c = v.model->character;
  const std::string first_map = o.env.empty() ? std::string(kDefaultEnvironmentMap) : o.env;
  v.envs.push_back({first_map, project_environment(load_environment(first_map))});
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(kWorldDir, ec))
    if (e.path().extension() == ".exr" && fs::absolute(e.path()) != fs::absolute(first_map))
      v.envs.push_back({e.path().string(), std::nullopt});
  std::sort(v.envs.begin() + 1, v.envs.end(), [](const EnvChoice& a, const EnvChoice& b) { return a.path < b.path; });
  const Brdf start = parse_brdf(o.brdf);
  v.mode = start.mode == BrdfMode::kPhong ? 0 : start.mode == BrdfMode::kDiffuse ? 1
         : start.mode == BrdfMode::kTranslucency ? 2 : 3;
  v.alpha = float(std::clamp(start.alpha, 1.0, 256.0));
  v.tau = float(start.tau);
  if (start.mode == BrdfMode::kKernel) v.kernel = start;
  if (!o.animation.empty()) v.clip = int(&c.clip(o.animation) - c.clips.data());
  v.time = o.time;
  v.playing = !o.paused;
  v.shadows = !o.no_shadows;
  v.split = o.split;
  v.lobes = v.model->lobes;
  const ShadingKind kind = parse_shading_kind(o.path);
  v.path = kind == ShadingKind::gpu ? 1 : 0;
  if (o.mode_lights < 1 || o.mode_lights > kMaxFastLights) fail("--mode-lights must be in 1..8");
  v.modes = std::make_unique<ViewModes>(o.mode_lights, !o.screenshot.empty());
  v.modes->mode = int(parse_lighting_mode(o.mode));
  require_shading_backend(kind);
}

// Framing: the starting pose's box, up its tallest axis (or --up), from the front (as zhskin
// render), then a three-quarter orbit. Returns the front camera.
Camera frame_character(Viewer& v, const ViewOptions& o, GLFWwindow* window) {
  const Character& c = v.model->character;
  SkinnedMesh rest;
  Skinner(c).skin_pose(c.clips.empty() ? rest_pose(c) : sample_clip(c, c.clips[v.clip], v.time), rest);
  v.box = bounding_box(rest.positions());
  const Eigen::Vector3d ext = v.box.max - v.box.min;
  v.up = Eigen::Vector3d::Zero();
  if (o.up.empty()) v.up[int(std::max_element(ext.data(), ext.data() + 3) - ext.data())] = 1;
  else v.up[o.up[0] - 'x'] = 1;
  int fw = 0, fh = 0;
  glfwGetFramebufferSize(window, &fw, &fh);
  const double aspect = std::max(1.0, double(fw - kPanelWidth)) / std::max(1, fh);
  Camera home = character_camera(v.box, 0, aspect);
  if (!o.up.empty()) {  // from the front (the shorter horizontal axis) about the given up
    const int u = o.up[0] - 'x', h1 = (u + 1) % 3, h2 = (u + 2) % 3;
    Eigen::Vector3d view = Eigen::Vector3d::Zero();
    view[ext[h1] < ext[h2] ? h1 : h2] = 1;
    home = camera_framing(v.box, view, v.up, 30, aspect);
  }
  v.orbit.target = home.target;
  v.orbit.up = home.up;
  v.orbit.distance = (home.eye - home.target).norm();
  v.orbit.dir = (home.eye - home.target) / v.orbit.distance;
  v.orbit.rotate(0.35, 0.12);  // a three-quarter view, a little farther so the box still fits
  v.orbit.distance *= 1.1;
  v.orbit.fov = home.fov_y_degrees;
  v.orbit_home = v.orbit;
  return home;
}

// Exposure as zhskin render: 0.3 / the mean unshadowed luminance of the starting pose.
void start_exposure(Viewer& v, const Camera& home) {
  const Character& c = v.model->character;
  const Brdf b = v.current_brdf();
  std::vector<Eigen::Vector3f> open;
  const Pose start_pose = c.clips.empty() ? rest_pose(c) : sample_clip(c, c.clips[v.clip], v.time);
  v.cpu_engine().shade(start_pose, {.lighting = v.lighting(), .eye = home.eye, .brdf = &b, .shadows = false}, open);
  v.exposure = auto_exposure(open);  // camera.hpp: the mean luminance maps to 0.3
}

// Pose: playing advances the clip (a fixed 1/30 s a frame for screenshots, so they do not
// depend on the machine's speed), wrapping at its end.
void advance_pose(Viewer& v, const ViewOptions& o, double dt, Pose& pose) {
  const Character& c = v.model->character;
  if (c.clips.empty()) return;
  const Clip& clip = c.clips[v.clip];
  if (v.playing) {
    v.time += v.speed * (o.screenshot.empty() ? dt : 1.0 / 30);
    if (clip.duration > 0 && v.time > clip.duration) v.time = std::fmod(v.time, clip.duration);
  }
  v.time = std::clamp(v.time, 0.0, clip.duration);
  sample_clip(c, clip, v.time, pose);
}

// Steps 0-5 for this frame (the lit modes' lights and shadow maps timed apart), into the
// drawer's colours. Returns the frame as shaded (its lit part null in the sh mode).
FastShadeFrame shade_view(Viewer& v, const Pose& pose, const Camera& cam, const Brdf& brdf, bool first) {
  const Character& c = v.model->character;
  FastShadeFrame sf{.lighting = v.lighting(), .eye = cam.eye, .brdf = &brdf, .shadows = v.shadows};
  try {
    sf.lit = v.modes->prepare(v.envs[v.env].path, v.map_rotation(), brdf, c, pose, v.shadows);
  } catch (const Error& e) {
    v.message = e.what();
    v.modes->mode = 0;
  }
  const auto t0 = std::chrono::steady_clock::now();
  try {
    v.shade(pose, sf, v.split);
  } catch (const Error& e) {
    v.message = e.what();
  }
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  v.shade_ms = first ? ms : 0.9 * v.shade_ms + 0.1 * ms;
  return sf;
}

// The character in the 3D view right of the panel: whole, or split zhskin | unshadowed.
void draw_view(Viewer& v, const Pose& pose, const Camera& cam, int fw, int fh) {
  const Character& c = v.model->character;
  const int x0 = std::min(fw - 1, int(kPanelWidth)), w3 = std::max(1, fw - x0), h3 = std::max(1, fh);
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  glViewport(0, 0, fw, fh);
  glDisable(GL_SCISSOR_TEST);
  gl::clear_for_draw(Eigen::Vector3f(0.32f, 0.33f, 0.35f));
  v.draw->set_skinning(pose_skinning_matrices(c, pose));
  const gl::DrawStyle style{.exposure = v.exposure};
  if (v.split) {  // left half: zhskin (as the shadows box says); right half: unshadowed
    glEnable(GL_SCISSOR_TEST);
    glScissor(x0, 0, w3 / 2, h3);
    v.draw->draw(cam, x0, 0, w3, h3, style);
    v.draw->set_colours(v.rgb_open);
    glScissor(x0 + w3 / 2, 0, w3 - w3 / 2, h3);
    v.draw->draw(cam, x0, 0, w3, h3, style);
    glDisable(GL_SCISSOR_TEST);
    ImDrawList* dl = ImGui::GetBackgroundDrawList();
    const float sx = float(x0 + w3 / 2) * ImGui::GetIO().DisplaySize.x / float(fw);
    dl->AddLine(ImVec2(sx, 0), ImVec2(sx, ImGui::GetIO().DisplaySize.y), IM_COL32(255, 255, 255, 200), 2);
    dl->AddText(ImVec2(sx - 110, 10), IM_COL32(255, 255, 255, 255), v.shadows ? "zhskin shadows" : "shadows off");
    dl->AddText(ImVec2(sx + 12, 10), IM_COL32(255, 255, 255, 255), "unshadowed");
  } else {
    v.draw->draw(cam, x0, 0, w3, h3, style);
  }
  glViewport(0, 0, fw, fh);
}

// The frame loop, until the window closes or (--screenshot) the screenshot is written.
void frame_loop(Viewer& v, const ViewOptions& o, GLFWwindow* window) {
  const Character& c = v.model->character;
  auto last = std::chrono::steady_clock::now();
  Pose pose = rest_pose(c);
  for (int frame = 0; !glfwWindowShouldClose(window); ++frame) {
    glfwPollEvents();
    const auto now = std::chrono::steady_clock::now();
    const double dt = std::chrono::duration<double>(now - last).count();
    last = now;
    v.frame_ms = frame == 0 ? dt * 1e3 : 0.9 * v.frame_ms + 0.1 * dt * 1e3;
    ImGui_ImplOpenGL3_NewFrame();
    ImGui_ImplGlfw_NewFrame();
    ImGui::NewFrame();
    controls(v, c);
    mouse(v);
    advance_pose(v, o, dt, pose);
    int fw = 0, fh = 0;
    glfwGetFramebufferSize(window, &fw, &fh);
    const Camera cam = v.orbit.camera();
    const Brdf brdf = v.current_brdf();
    const FastShadeFrame sf = shade_view(v, pose, cam, brdf, frame == 0);
    draw_view(v, pose, cam, fw, fh);
    ImGui::Render();
    ImGui_ImplOpenGL3_RenderDrawData(ImGui::GetDrawData());
    if (!o.screenshot.empty() && frame + 1 >= o.frames) {
      write_png(o.screenshot, read_back_buffer(fw, fh));
      std::printf("wrote %s (%dx%d) after %d frames, shading on the %s, mode %s\n", o.screenshot.c_str(), fw, fh,
                  frame + 1, v.path == 1 && !sf.lit ? "GPU" : "CPU", sf.lit ? lighting_mode_name(sf.lit->mode) : "sh");
      if (!v.modes->status.empty()) std::printf("%s\n", v.modes->status.c_str());
      if (!v.message.empty()) std::printf("%s\n", v.message.c_str());
      break;
    }
    glfwSwapBuffers(window);
  }
}

}  // namespace

void run_view(const ViewOptions& o) {
  check_view_options(o);
  Viewer v(o);
  load_assets(v, o);
  const ViewWindow window(o, "zhskin view: " + v.model->character.name);
  // The GL objects must go before the context (also when the loop throws).
  struct ReleaseGl {
    Viewer& v;
    ~ReleaseGl() {
      v.gpu_engines.clear();
      v.modes.reset();  // its shadow maps
      v.draw.reset();
    }
  } release{v};
  v.draw = std::make_unique<gl::CharacterDraw>(v.model->character);
  start_exposure(v, frame_character(v, o, window.get()));
  frame_loop(v, o, window.get());
}

#endif  // ZHSKIN_HAVE_VIEWER

}  // namespace zhskin::cli
