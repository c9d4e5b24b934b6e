// Shadow rays for the dominant lights (issue 26; docs/lighting.md §5): one ray per vertex and
// light against the skinned mesh, the BVH refitted per frame (Embree 3; offline library).
// The runtime shades without it, with the SH visibility at each light's direction
// (lit_shading.hpp); this is the optional component that makes the light terms' shadows exact.
#pragma once

#include <cstdint>
#include <vector>

#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/lights.hpp"
#include "zhskin/offline/raycast.hpp"

namespace zhskin {

struct LightShadowSettings {
  float offset = 1e-4f;   // ray origin p + offset·n (world units)
  int rays_per_light = 1;  // 1: one ray along the light's direction; N > 1: N directions spread
                           // over the cap of the light's radius (spherical Fibonacci), V = the
                           // unblocked fraction
  BvhQuality quality = BvhQuality::refit;  // refit: one tree per character, refitted per frame
};

class LightShadows {
 public:
  explicit LightShadows(const LightShadowSettings& settings = {});

  // Updates the tree for this pose (a refit after the first call with BvhQuality::refit and the
  // same triangles, a build otherwise), then traces: visibility[i * K + j] for vertex i and light
  // j, 1 when unblocked, 0 when blocked or ω_j·n <= 0 (no ray). Throws Error for inconsistent
  // mesh arrays, bad triangles or non-finite positions (RayScene::build's errors).
  void trace(const SkinnedMesh& mesh, const std::vector<std::uint32_t>& triangles,
             const std::vector<EnvironmentLight>& lights, std::vector<float>& visibility);

  // Of the last trace(): wall milliseconds of the tree update and of the rays, rays traced.
  double update_ms = 0, trace_ms = 0;
  std::size_t rays = 0;

 private:
  LightShadowSettings settings_;
  RayScene scene_;
};

}  // namespace zhskin
