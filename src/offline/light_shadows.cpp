// Shadow rays for the dominant lights (light_shadows.hpp, docs/lighting.md §5).
#include "zhskin/offline/light_shadows.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/skinning.hpp"

namespace zhskin {
namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// N directions over the cap of angular radius `radius` about +z, area-uniform (Fibonacci).
std::vector<Vec3> cap_directions(int N, double radius) {
  std::vector<Vec3> d(N);
  const double c0 = std::cos(radius);
  for (int i = 0; i < N; ++i) {
    const double z = 1 - (1 - c0) * (i + 0.5) / N, r = std::sqrt(std::max(0.0, 1 - z * z));
    const double ph = 2 * 3.14159265358979323846 * std::fmod(i * 0.6180339887498949, 1.0);
    d[i] = Vec3(r * std::cos(ph), r * std::sin(ph), z);
  }
  return d;
}

}  // namespace

LightShadows::LightShadows(const LightShadowSettings& settings)
    : settings_(settings), scene_(RaySceneOptions{settings.quality, true}) {
  if (settings.rays_per_light < 1) throw Error("light shadows: rays per light must be >= 1");
  if (!(settings.offset >= 0) || !std::isfinite(settings.offset)) throw Error("light shadows: offset must be >= 0");
}

void LightShadows::trace(const SkinnedMesh& mesh, const std::vector<std::uint32_t>& triangles,
                         const std::vector<EnvironmentLight>& lights, std::vector<float>& visibility) {
  const std::size_t n = mesh.count, K = lights.size();
  for (const auto* a : {&mesh.px, &mesh.py, &mesh.pz, &mesh.nx, &mesh.ny, &mesh.nz})
    if (a->size() != n) throw Error("light shadows: skinned mesh arrays disagree with its vertex count");
  auto t0 = Clock::now();
  scene_.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), n, triangles);
  update_ms = ms_since(t0);
  t0 = Clock::now();
  visibility.assign(n * K, 0.0f);
  const int R = settings_.rays_per_light;
  // Per light, the ray directions (world): the light's direction, or a cap about it.
  std::vector<std::vector<Eigen::Vector3f>> dirs(K);
  for (std::size_t j = 0; j < K; ++j) {
    if (R == 1) {
      dirs[j] = {lights[j].direction.cast<float>()};
      continue;
    }
    const Mat3 T = frame_from_z(lights[j].direction);
    for (const Vec3& d : cap_directions(R, std::max(lights[j].radius, 1e-6))) dirs[j].push_back((T * d).cast<float>());
  }
  std::atomic<std::size_t> traced{0};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 64), [&](const tbb::blocked_range<std::size_t>& r) {
    std::vector<OcclusionRay> rays;
    std::vector<std::size_t> slot;  // visibility index of each ray
    rays.reserve(r.size() * K * R);
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      const Eigen::Vector3f p = mesh.position(i), nrm = mesh.normal(i).normalized();
      const Eigen::Vector3f o = p + settings_.offset * nrm;
      for (std::size_t j = 0; j < K; ++j)
        for (const Eigen::Vector3f& d : dirs[j]) {
          if (!(d.dot(nrm) > 0)) continue;  // below the tangent plane: V = 0 by definition
          OcclusionRay ray{};
          ray.ox = o.x(), ray.oy = o.y(), ray.oz = o.z(), ray.tnear = 0;
          ray.dx = d.x(), ray.dy = d.y(), ray.dz = d.z(), ray.time = 0;
          ray.tfar = std::numeric_limits<float>::infinity(), ray.mask = 0xFFFFFFFFu;
          ray.id = std::uint32_t(rays.size()), ray.flags = 0;
          rays.push_back(ray);
          slot.push_back(i * K + j);
        }
    }
    if (!rays.empty()) scene_.occluded(rays.data(), rays.size());
    for (std::size_t k = 0; k < rays.size(); ++k)
      if (rays[k].tfar >= 0) visibility[slot[k]] += 1.0f / float(R);
    traced += rays.size();
  });
  rays = traced;
  trace_ms = ms_since(t0);
}

}  // namespace zhskin
