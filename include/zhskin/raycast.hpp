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

struct RayHit {
  float t = -1;                  // distance; < 0 when nothing was hit
  std::uint32_t triangle = 0;    // index of the hit triangle
  float u = 0, v = 0;            // barycentrics: p = (1-u-v) p0 + u p1 + v p2
};

class RayScene {
 public:
  RayScene();
  ~RayScene();
  RayScene(const RayScene&) = delete;
  RayScene& operator=(const RayScene&) = delete;

  // (Re)builds the BVH over the triangles of the given positions (SoA floats).
  // Throws Error on non-finite positions or out-of-range indices.
  void build(const float* px, const float* py, const float* pz, std::size_t vertex_count,
             const std::vector<std::uint32_t>& triangles);

  // Occlusion for the rays with valid[k] = -1; an occluded ray gets tfar = -inf.
  void occluded16(const int* valid, RayPacket16& packet) const;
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
