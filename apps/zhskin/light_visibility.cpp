// The lit modes' light visibility for render and view (light_visibility.hpp).
#include "light_visibility.hpp"

#include <chrono>

#include "zhskin/runtime/error.hpp"
#ifdef ZHSKIN_HAVE_GL
#include "zhskin/gl/shadow_map.hpp"
#include "zhskin/runtime/skinning.hpp"
#endif

namespace zhskin::cli {

LightVisibilityKind parse_light_visibility(const std::string& name) {
  if (name == "rays") return LightVisibilityKind::rays;
  if (name == "shadow-map") return LightVisibilityKind::shadow_map;
  if (name == "sh") return LightVisibilityKind::sh;
  fail("--light-visibility '" + name + "': expected rays, shadow-map or sh");
}

const char* light_visibility_name(LightVisibilityKind kind) {
  switch (kind) {
    case LightVisibilityKind::rays: return "rays";
    case LightVisibilityKind::shadow_map: return "shadow-map";
    case LightVisibilityKind::sh: break;
  }
  return "sh";
}

LightVisibility::LightVisibility(LightVisibilityKind kind, bool have_gl) : kind_(kind) {
  if (kind != LightVisibilityKind::shadow_map) return;
#ifdef ZHSKIN_HAVE_GL
  if (!have_gl) fail("--light-visibility shadow-map needs OpenGL 4.5 (see the message above); use rays or sh");
  maps_ = std::make_unique<gl::ShadowMaps>();
#else
  (void)have_gl;
  fail("--light-visibility shadow-map: this zhskin was built without OpenGL; use rays or sh");
#endif
}

LightVisibility::~LightVisibility() = default;

std::span<const float> LightVisibility::compute(const SkinnedMesh& mesh, const std::vector<std::uint32_t>& triangles,
                                                const std::vector<EnvironmentLight>& lights) {
  const auto t0 = std::chrono::steady_clock::now();
  switch (kind_) {
    case LightVisibilityKind::rays: rays_.trace(mesh, triangles, lights, v_); break;
    case LightVisibilityKind::shadow_map:
#ifdef ZHSKIN_HAVE_GL
      maps_->compute(mesh, triangles, lights, v_);
#endif
      break;
    case LightVisibilityKind::sh: v_.clear(); break;
  }
  last_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return v_;
}

std::string LightVisibility::description() const {
  switch (kind_) {
    case LightVisibilityKind::rays: return "one Embree shadow ray per vertex and light";
    case LightVisibilityKind::shadow_map: {
#ifdef ZHSKIN_HAVE_GL
      const auto& s = maps_->settings();
      const int taps = 2 * s.pcf_radius + 1;
      return "a shadow map per light (" + std::to_string(s.resolution) + "x" + std::to_string(s.resolution) + ", " +
             std::to_string(taps) + "x" + std::to_string(taps) + " PCF)";
#else
      break;
#endif
    }
    case LightVisibilityKind::sh: break;
  }
  return "the SH visibility at each light's direction";
}

}  // namespace zhskin::cli
