// Shadow maps for the dominant lights (issue 26; docs/lighting.md "Light visibility"): the
// real-time counterpart of light_shadows.hpp's Embree rays, on the OpenGL 4.5 context.
//
// Per light j (direction ω_j, lights.hpp), the skinned mesh's depth is rendered into one
// layer of a depth texture array by an orthographic projection along -ω_j, fitted to the
// mesh's extent across ω_j (a square of side s, `margin_texels` of border) and along it. A
// compute shader then looks every vertex up: the point p + normal_offset·texel·n is projected
// into the map, and V_j = the fraction of the (2r+1)² texels around it (r = pcf_radius, PCF)
// whose stored depth is not nearer to the light than the point's by more than the
// slope-scaled bias (bias + slope_bias·tan θ)·texel, θ = angle(n, ω_j), tan θ clamped to
// max_slope. V_j = 0 when ω_j·n <= 0 (as the rays: no ray below the tangent plane).
// texel = s / resolution, world units.
//
// Output layout: visibility[i * K + j] for vertex i and light j, as LightShadows::trace and
// FastLitFrame::light_visibility (shade_fast.hpp) take it.
//
// Every call needs the OpenGL 4.5 context it was created in to be current. compute() leaves
// the framebuffer binding and viewport as it found them and the depth state at GL's defaults
// (as CharacterDraw::draw).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/lights.hpp"

namespace zhskin::gl {

struct ShadowMapSettings {
  int resolution = 1024;            // texels per side of each light's map (16..8192)
  int pcf_radius = 1;               // PCF taps: (2r+1)² texels (0: one tap, V is 0 or 1); 0..4
  float bias = 1.0f;                // constant depth bias, texels
  float slope_bias = 1.0f;          // slope-scaled depth bias, texels × tan θ
  float max_slope = 8.0f;           // tan θ clamped here (grazing light)
  float normal_offset = 1.0f;       // lookup point moved along n, texels
  int margin_texels = 4;            // border left around the mesh in each map
};

class ShadowMaps {
 public:
  // Compiles the programs. Throws Error for settings out of range (naming the setting) or
  // when the shaders do not compile (the driver's log).
  explicit ShadowMaps(const ShadowMapSettings& settings = {});
  ~ShadowMaps();
  ShadowMaps(const ShadowMaps&) = delete;
  ShadowMaps& operator=(const ShadowMaps&) = delete;

  const ShadowMapSettings& settings() const { return settings_; }

  // Renders one map per light for this pose and looks every vertex up: visibility (resized
  // to mesh.count × lights.size()) as in the header comment. Throws Error for inconsistent
  // mesh arrays, triangle indices out of range, non-finite positions or light directions.
  void compute(const SkinnedMesh& mesh, const std::vector<std::uint32_t>& triangles,
               const std::vector<EnvironmentLight>& lights, std::vector<float>& visibility);

  // Of the last compute(): wall milliseconds of the upload and depth passes (finished) and of
  // the lookup with its read-back; the texel size (world units) of each light's map.
  double render_ms = 0, lookup_ms = 0;
  std::vector<double> texel_size;

  // The depth texture array (one layer per light of the last compute), for debugging views.
  unsigned depth_texture() const { return depth_; }

 private:
  void upload(const SkinnedMesh& mesh, const std::vector<std::uint32_t>& triangles);
  void ensure_maps(std::size_t lights);

  ShadowMapSettings settings_;
  unsigned depth_program_ = 0, lookup_program_ = 0, vao_ = 0, fbo_ = 0, depth_ = 0;
  unsigned positions_ = 0, normals_ = 0, indices_ = 0, params_ = 0, output_ = 0;
  std::size_t layers_ = 0, vertex_capacity_ = 0, output_capacity_ = 0;
  std::vector<std::uint32_t> triangles_;  // the uploaded index buffer's contents
};

}  // namespace zhskin::gl
