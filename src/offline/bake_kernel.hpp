// The pieces of the per-pose bake kernel (METHOD.md §2), apart from how its rays are traced:
// the direction table, each vertex's twisted frame and ray origin, and the SH sums of the
// directions that see out. bake_pose (bake.cpp) traces each vertex's rays as one Embree
// stream; bench/bake_bench.cpp plugs other tracing schemes into the same pieces, so every
// scheme it measures computes the same sums in the same order.
#pragma once

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/sh.hpp"

namespace zhskin {
class RayScene;
}

namespace zhskin::bake_kernel {

// The traced half of N spherical Fibonacci directions (z_k = 1 - (2k+1)/N > 0 for k < N/2),
// with their SH values: sh[k*16 + i] = y_i(s_k).
struct DirectionTable {
  int rays = 0, traced = 0;
  std::vector<float> x, y, z;
  std::vector<float> sh;
};
// The table for N rays, cached per thread (the last two N asked for); the caller's copy of
// the pointer keeps it alive while a later call caches another N.
std::shared_ptr<const DirectionTable> direction_table(int rays);

// A vertex's fixed twist φ_p about its normal (splitmix64 of the seed and the vertex index),
// with cos(mφ), sin(mφ) for m = 1..3: the closed-form z-rotation of each band.
struct VertexTwist {
  double phi = 0;
  double cos_m[kShBands] = {}, sin_m[kShBands] = {};  // index m; [0] unused
};
VertexTwist vertex_twist(std::uint64_t seed, std::size_t vertex);

// Where a vertex's rays start (p + ε n) and its frame F = [t b n] turned by φ_p.
struct VertexRays {
  Vec3f origin, t, b, n;
  float c = 1, s = 0;  // cos φ_p, sin φ_p
  // World direction of table direction k: F R_z(φ_p) s_k.
  Vec3f direction(const DirectionTable& dirs, int k) const {
    const float lx = c * dirs.x[k] - s * dirs.y[k], ly = s * dirs.x[k] + c * dirs.y[k], lz = dirs.z[k];
    return lx * t + ly * b + lz * n;
  }
};
VertexRays vertex_rays(const SkinnedMesh& mesh, std::size_t v, float offset, const VertexTwist& twist);

// Running sums over the visible directions, in the untwisted table frame:
// Σ_k V y(s_k) and Σ_k V z_k y(s_k).
struct alignas(64) ShSums {
  float vis[kShCoeffs] = {}, vis_cos[kShCoeffs] = {};
  void add_visible(const DirectionTable& dirs, int k) {
    const float z = dirs.z[k];
    const float* y = &dirs.sh[std::size_t(k) * kShCoeffs];
#pragma omp simd
    for (int i = 0; i < kShCoeffs; ++i) {
      vis[i] += y[i];
      vis_cos[i] += z * y[i];
    }
  }
};
// The sums turned by φ_p and weighted by 4π/N into a vertex's 16 + 16 outputs (either may be null).
void store_sums(const ShSums& sums, const VertexTwist& twist, int rays, float* visibility, float* visibility_cos);

// bake_pose's tracing: one vertex's directions as Embree streams (RayScene::occluded,
// rtcOccluded1M) of up to 512 rays, the visible ones added to sums in order of k.
void trace_vertex_stream(const RayScene& scene, const VertexRays& rays, const DirectionTable& dirs, ShSums& sums);

// Every vertex of a pose, blocks of 16 vertices spread over the threads (oneTBB); each
// vertex independent of the others, so the outputs do not depend on the thread count.
// trace(rays, dirs, sums) adds the vertex's visible directions to sums, in order of k.
template <class TraceVertex>
void bake_vertices(const SkinnedMesh& mesh, int rays, float offset, std::uint64_t seed, float* visibility,
                   float* visibility_cos, const TraceVertex& trace) {
  const std::shared_ptr<const DirectionTable> table = direction_table(rays);
  const DirectionTable& dirs = *table;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, mesh.count, 16), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t v = r.begin(); v != r.end(); ++v) {
      const VertexTwist twist = vertex_twist(seed, v);
      ShSums sums;
      trace(vertex_rays(mesh, v, offset, twist), dirs, sums);
      store_sums(sums, twist, rays, visibility ? visibility + v * kShCoeffs : nullptr,
                 visibility_cos ? visibility_cos + v * kShCoeffs : nullptr);
    }
  });
}

}  // namespace zhskin::bake_kernel

namespace zhskin {

struct Bake;

// The frame loop of bake_visibility and with_holdout_poses: bakes the frames `todo` of
// `bake` (features and visibility rows; bake.poses and the row arrays in place), several
// at once across the threads, each with its own skinned mesh and ray scene, each with
// settings.rays_for(frame) rays. After each frame, on the calling thread and in the
// order of todo, finished(f) is called (checkpoint records, callbacks); when it returns
// false the loop stops (frames already in flight are baked but not reported).
void bake_frames(Bake& bake, const std::vector<std::size_t>& todo, const std::function<bool(std::size_t)>& finished);

}  // namespace zhskin
