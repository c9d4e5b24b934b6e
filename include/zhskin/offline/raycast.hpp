// Ray casting against a posed triangle mesh (offline: Embree 3). Used by the bake, the
// ground-truth integrator and the ray-cast pictures. One RayScene per thread of
// control; its queries are thread-safe once built.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

namespace zhskin {

// 16 rays in structure-of-arrays form, laid out exactly as Embree's RTCRay16.
struct alignas(64) RayPacket16 {
  float ox[16], oy[16], oz[16], tnear[16];
  float dx[16], dy[16], dz[16], time[16];
  float tfar[16];
  std::uint32_t mask[16], id[16], flags[16];
};

// One ray laid out exactly as Embree's RTCRay, for the stream query (RayScene::occluded).
struct alignas(16) OcclusionRay {
  float ox, oy, oz, tnear;
  float dx, dy, dz, time;
  float tfar;
  std::uint32_t mask, id, flags;
};

// How the BVH is built (rtcSetSceneBuildQuality). With the robust flag Embree uses the
// same primitives and watertight triangle test for low, medium and high, so all three
// give the same answers; refit keeps one tree and refits its boxes when build() is given
// new positions for the same triangles (RTC_BUILD_QUALITY_REFIT, two-level scene).
enum class BvhQuality { low, medium, high, refit };

struct RaySceneOptions {
  BvhQuality quality = BvhQuality::medium;
  // RTC_SCENE_FLAG_ROBUST: watertight (Pluecker) triangle test and conservative box tests,
  // so no ray slips through the shared edge of two triangles. Off: Embree's faster
  // Moeller-Trumbore test, which can.
  bool robust = true;
};

struct RayHit {
  float t = -1;                  // distance; < 0 when nothing was hit
  std::uint32_t triangle = 0;    // index of the hit triangle
  float u = 0, v = 0;            // barycentrics: p = (1-u-v) p0 + u p1 + v p2
};

class RayScene {
 public:
  explicit RayScene(RaySceneOptions options = {});
  ~RayScene();
  RayScene(const RayScene&) = delete;
  RayScene& operator=(const RayScene&) = delete;
  RayScene(RayScene&&) noexcept;
  RayScene& operator=(RayScene&&) noexcept;

  // (Re)builds the BVH over the triangles of the given positions (SoA floats); with
  // BvhQuality::refit and the same triangles as the last build, refits it instead.
  // Throws Error on non-finite positions or out-of-range indices.
  void build(const float* px, const float* py, const float* pz, std::size_t vertex_count,
             const std::vector<std::uint32_t>& triangles);

  // Occlusion for the rays with valid[k] = -1; an occluded ray gets tfar = -inf.
  void occluded16(const int* valid, RayPacket16& packet) const;
  // Occlusion of a stream of rays (rtcOccluded1M, incoherent: Embree regroups them into
  // packets of like direction); an occluded ray gets tfar = -inf.
  void occluded(OcclusionRay* rays, std::size_t count) const;
  // Single-ray occlusion: true when something lies in (tnear, tfar).
  bool occluded(const Eigen::Vector3f& origin, const Eigen::Vector3f& direction, float tnear, float tfar) const;
  // Closest hit.
  RayHit intersect(const Eigen::Vector3f& origin, const Eigen::Vector3f& direction, float tnear = 0,
                   float tfar = 1e30f) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace zhskin

#include "zhskin/runtime/image.hpp"
#include "zhskin/runtime/camera.hpp"
#include "zhskin/runtime/software_render.hpp"

namespace zhskin {

// One camera ray per pixel against the scene; a hit's colour interpolates the per-vertex
// colours (linear RGB in [0,1], sRGB-encoded on output) with the hit's barycentrics.
ImageRGB8 raycast_image(const RayScene& scene, const std::vector<std::uint32_t>& triangles,
                        const std::vector<Vec3f>& vertex_colours, const Camera& camera, int width, int height,
                        const Vec3f& background = Vec3f(1, 1, 1));

}  // namespace zhskin
