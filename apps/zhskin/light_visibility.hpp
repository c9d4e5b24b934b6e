// The lit modes' light visibility V_j per vertex and light (docs/lighting.md "Light
// visibility"), for `zhskin render --light-visibility` and the viewer: one Embree shadow ray
// per vertex and light (light_shadows.hpp), a shadow map per light on the current OpenGL 4.5
// context (shadow_map.hpp), or none (the SH visibility at each light's direction).
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "zhskin/runtime/skinning.hpp"
#include "zhskin/offline/light_shadows.hpp"
#include "zhskin/runtime/lights.hpp"

namespace zhskin::gl {
class ShadowMaps;
}

namespace zhskin::cli {

enum class LightVisibilityKind { rays, shadow_map, sh };
// "rays", "shadow-map", "sh"; Error "--light-visibility 'x': expected rays, shadow-map or sh".
LightVisibilityKind parse_light_visibility(const std::string& name);
const char* light_visibility_name(LightVisibilityKind kind);

class LightVisibility {
 public:
  // shadow_map needs this build's OpenGL library and a current OpenGL 4.5 context (have_gl):
  // Error naming the option otherwise.
  LightVisibility(LightVisibilityKind kind, bool have_gl);
  ~LightVisibility();
  LightVisibilityKind kind() const { return kind_; }

  // V for these lights at this pose (vertex after vertex, FastLitFrame::light_visibility's
  // layout), valid until the next call; empty for sh.
  std::span<const float> compute(const SkinnedMesh& mesh, const std::vector<std::uint32_t>& triangles,
                                 const std::vector<EnvironmentLight>& lights);
  double last_ms = 0;         // wall milliseconds of the last compute()
  std::string description() const;  // e.g. "shadow maps (1024², 3x3 PCF)"

 private:
  LightVisibilityKind kind_;
  LightShadows rays_;
  std::unique_ptr<gl::ShadowMaps> maps_;
  std::vector<float> v_;
};

}  // namespace zhskin::cli
