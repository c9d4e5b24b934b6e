// The viewer's shading modes sh / lights / hybrid (view_modes.hpp).
#include "view_modes.hpp"

#ifdef ZHSKIN_HAVE_VIEWER
#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <imgui.h>

#include <chrono>
#include <cstdio>
#include <thread>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/prefilter.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"

namespace zhskin::cli {
namespace {

using Clock = std::chrono::steady_clock;

// The chain's levels for the viewer's Phong α ∈ [1, 256] (and α = 1 for diffuse and
// translucency): default_phong_chain_alphas() up to 256.
std::vector<double> chain_alphas() {
  std::vector<double> a;
  for (double x : default_phong_chain_alphas())
    if (x <= 256) a.push_back(x);
  return a;
}

}  // namespace

ViewModes::~ViewModes() {
  for (auto& [path, m] : maps_)
    if (m->building.valid()) m->building.wait();
}

ViewModes::Map& ViewModes::map_for(const std::string& path) {
  auto& m = maps_[path];
  if (!m) {
    m = std::make_unique<Map>();
    m->base = lit_environment(load_environment(path), {.lights = lights_});  // Error for a bad map
  }
  return *m;
}

const PhongPrefilterChain* ViewModes::chain_for(Map& m) {
  if (m.chain) return &*m.chain;
  if (!m.building.valid()) {
    const EnvironmentMap* residual = &m.base.residual;  // stable: the Map lives in a unique_ptr
    double* seconds = &m.chain_s;
    m.building = std::async(std::launch::async, [residual, seconds] {
      const auto t0 = Clock::now();
      PhongPrefilterChain chain = phong_prefilter_chain(*residual, chain_alphas());
      *seconds = std::chrono::duration<double>(Clock::now() - t0).count();
      return chain;
    });
  }
  if (wait_ || m.building.wait_for(std::chrono::seconds(0)) == std::future_status::ready) {
    m.chain = m.building.get();
    std::fprintf(stderr, "zhskin view: hybrid's Phong prefilter chain (%zu levels) built in %.1f s\n",
                 m.chain->levels.size(), m.chain_s);
    return &*m.chain;
  }
  return nullptr;
}

const FastLitFrame* ViewModes::prepare(const std::string& map_path, const Mat3& R, const Brdf& brdf,
                                       const Character& c, const Pose& pose, bool shadows) {
  status.clear();
  if (mode == 0) return nullptr;
  if (brdf.mode == BrdfMode::kKernel) {
    status = "lights / hybrid shade Phong, diffuse or translucency: the sh mode for a kernel";
    return nullptr;
  }
  Map& m = map_for(map_path);
  rotate_lit_lighting(m.base, R, rotated_);  // the lights follow the map
  lit_ = FastLitFrame{.mode = LightingMode::lights, .env = &rotated_};
  if (mode == 2) {
    if (const PhongPrefilterChain* chain = chain_for(m)) {
      lit_.mode = LightingMode::hybrid;
      lit_.chain = chain;
    } else {
      status = "hybrid: building the Phong prefilter chain of this map on a worker thread (once; tens of "
               "seconds); the lights mode until then";
    }
  }
  if (shadows) {
    if (!visibility_) visibility_ = std::make_unique<LightVisibility>(LightVisibilityKind::shadow_map, true);
    if (skinned_for_ != &c) skinner_ = std::make_unique<Skinner>(c), skinned_for_ = &c;
    skinner_->skin_pose(pose, mesh_);
    lit_.light_visibility = visibility_->compute(mesh_, c.triangles, rotated_.lights);
    visibility_ms = visibility_ms == 0 ? visibility_->last_ms : 0.9 * visibility_ms + 0.1 * visibility_->last_ms;
  }
  if (status.empty()) {
    char text[160];
    std::snprintf(text, sizeof text, "%zu light%s (%.0f %% of the power), shadow maps %.2f ms", rotated_.lights.size(),
                  rotated_.lights.size() == 1 ? "" : "s",
                  rotated_.lights.empty() ? 0.0 : 100 * rotated_.lights[0].share, shadows ? visibility_ms : 0.0);
    status = text;
  }
  return &lit_;
}

void mode_controls(ViewModes& v) {
  const char* names[] = {"sh", "lights", "hybrid"};
  if (!ImGui::GetIO().WantCaptureKeyboard) {  // ImGui 1.86: key indices are GLFW's
    if (ImGui::IsKeyPressed(GLFW_KEY_1, false)) v.mode = 0;
    if (ImGui::IsKeyPressed(GLFW_KEY_2, false)) v.mode = 1;
    if (ImGui::IsKeyPressed(GLFW_KEY_3, false)) v.mode = 2;
    if (ImGui::IsKeyPressed(GLFW_KEY_M, false)) v.mode = (v.mode + 1) % 3;
  }
  ImGui::Combo("mode", &v.mode, names, 3);
  ImGui::TextDisabled("keys 1 2 3, M: next (lit modes: CPU)");
  if (!v.status.empty()) ImGui::TextWrapped("%s", v.status.c_str());
}

}  // namespace zhskin::cli
#endif  // ZHSKIN_HAVE_VIEWER
