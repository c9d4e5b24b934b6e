// Embree 3 scene of one posed triangle mesh.
#include "zhskin/offline/raycast.hpp"

#include <embree3/rtcore.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <mutex>
#include <string>

#include "zhskin/runtime/error.hpp"

namespace zhskin {
namespace {

static_assert(sizeof(RayPacket16) == sizeof(RTCRay16), "RayPacket16 must mirror RTCRay16");

void embree_error(void*, RTCError code, const char* str) {
  // Reported through rtcGetDeviceError at the call sites that can fail; nothing to do here.
  (void)code;
  (void)str;
}

RTCDevice shared_device() {
  static RTCDevice device = [] {
    RTCDevice d = rtcNewDevice("verbose=0");
    if (!d) throw Error("Embree: cannot create a ray-tracing device");
    rtcSetDeviceErrorFunction(d, embree_error, nullptr);
    return d;
  }();
  return device;
}

RTCBuildQuality scene_quality(BvhQuality q) {
  switch (q) {
    case BvhQuality::low: return RTC_BUILD_QUALITY_LOW;
    case BvhQuality::high: return RTC_BUILD_QUALITY_HIGH;
    case BvhQuality::refit: return RTC_BUILD_QUALITY_LOW;  // a two-level scene: its geometry refits
    case BvhQuality::medium: break;
  }
  return RTC_BUILD_QUALITY_MEDIUM;
}

void validate_mesh(const float* px, const float* py, const float* pz, std::size_t n,
                   const std::vector<std::uint32_t>& triangles) {
  if (triangles.size() % 3 != 0) throw Error("ray scene: triangle index count is not a multiple of 3");
  for (std::size_t i = 0; i < n; ++i)
    if (!std::isfinite(px[i]) || !std::isfinite(py[i]) || !std::isfinite(pz[i]))
      throw Error("ray scene: vertex " + std::to_string(i) + " has a non-finite position");
  for (std::uint32_t t : triangles)
    if (t >= n) throw Error("ray scene: triangle index " + std::to_string(t) + " out of range");
}

// Interleaves the positions into Embree's vertex buffer (n + 1 entries: Embree reads 16
// bytes past the last vertex).
void fill_vertices(float* v, const float* px, const float* py, const float* pz, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) {
    v[3 * i] = px[i];
    v[3 * i + 1] = py[i];
    v[3 * i + 2] = pz[i];
  }
  v[3 * n] = v[3 * n + 1] = v[3 * n + 2] = 0;
}

}  // namespace

struct RayScene::Impl {
  RaySceneOptions options;
  RTCScene scene = nullptr;
  RTCGeometry geometry = nullptr;        // kept for refits
  std::size_t vertices = 0;
  std::vector<std::uint32_t> triangles;  // of the last build, for refits
  ~Impl() { release(); }
  void release() {
    if (geometry) rtcReleaseGeometry(geometry);
    if (scene) rtcReleaseScene(scene);
    geometry = nullptr;
    scene = nullptr;
  }
  bool can_refit(std::size_t n, const std::vector<std::uint32_t>& tris) const {
    return options.quality == BvhQuality::refit && scene && n == vertices && tris == triangles;
  }
  void create(const float* px, const float* py, const float* pz, std::size_t n, const std::vector<std::uint32_t>& tris);
  void refit(const float* px, const float* py, const float* pz);
};

void RayScene::Impl::create(const float* px, const float* py, const float* pz, std::size_t n,
                            const std::vector<std::uint32_t>& tris) {
  release();
  RTCDevice device = shared_device();
  scene = rtcNewScene(device);
  rtcSetSceneBuildQuality(scene, scene_quality(options.quality));
  int flags = options.robust ? RTC_SCENE_FLAG_ROBUST : RTC_SCENE_FLAG_NONE;
  if (options.quality == BvhQuality::refit) flags |= RTC_SCENE_FLAG_DYNAMIC;
  rtcSetSceneFlags(scene, static_cast<RTCSceneFlags>(flags));
  geometry = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  if (options.quality == BvhQuality::refit) rtcSetGeometryBuildQuality(geometry, RTC_BUILD_QUALITY_REFIT);
  auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(geometry, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                        3 * sizeof(float), n + 1));
  fill_vertices(v, px, py, pz, n);
  const std::size_t nt = tris.size() / 3;
  auto* idx = static_cast<unsigned*>(
      rtcSetNewGeometryBuffer(geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), nt));
  std::memcpy(idx, tris.data(), tris.size() * sizeof(unsigned));
  rtcCommitGeometry(geometry);
  rtcAttachGeometry(scene, geometry);
  rtcCommitScene(scene);
  vertices = n;
  triangles = tris;
}

void RayScene::Impl::refit(const float* px, const float* py, const float* pz) {
  auto* v = static_cast<float*>(rtcGetGeometryBufferData(geometry, RTC_BUFFER_TYPE_VERTEX, 0));
  fill_vertices(v, px, py, pz, vertices);
  rtcUpdateGeometryBuffer(geometry, RTC_BUFFER_TYPE_VERTEX, 0);
  rtcCommitGeometry(geometry);
  rtcCommitScene(scene);
}

RayScene::RayScene(RaySceneOptions options) : impl_(std::make_unique<Impl>()) { impl_->options = options; }
RayScene::~RayScene() = default;
RayScene::RayScene(RayScene&&) noexcept = default;
RayScene& RayScene::operator=(RayScene&&) noexcept = default;

void RayScene::build(const float* px, const float* py, const float* pz, std::size_t n,
                     const std::vector<std::uint32_t>& triangles) {
  validate_mesh(px, py, pz, n, triangles);
  if (impl_->can_refit(n, triangles)) impl_->refit(px, py, pz);
  else impl_->create(px, py, pz, n, triangles);
  if (rtcGetDeviceError(shared_device()) != RTC_ERROR_NONE) throw Error("Embree: building the scene failed");
}

void RayScene::occluded16(const int* valid, RayPacket16& packet) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  rtcOccluded16(valid, impl_->scene, &ctx, reinterpret_cast<RTCRay16*>(&packet));
}

void RayScene::occluded(OcclusionRay* rays, std::size_t count) const {
  static_assert(sizeof(OcclusionRay) == sizeof(RTCRay), "OcclusionRay must mirror RTCRay");
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);  // incoherent by default: the stream is regrouped by direction
  rtcOccluded1M(impl_->scene, &ctx, reinterpret_cast<RTCRay*>(rays), static_cast<unsigned>(count),
                sizeof(OcclusionRay));
}

bool RayScene::occluded(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float tnear, float tfar) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRay ray{};
  ray.org_x = o.x(), ray.org_y = o.y(), ray.org_z = o.z();
  ray.dir_x = d.x(), ray.dir_y = d.y(), ray.dir_z = d.z();
  ray.tnear = tnear, ray.tfar = tfar, ray.mask = 0xFFFFFFFFu, ray.flags = 0, ray.time = 0;
  rtcOccluded1(impl_->scene, &ctx, &ray);
  return ray.tfar < 0;
}

RayHit RayScene::intersect(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float tnear, float tfar) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  RTCRayHit rh{};
  rh.ray.org_x = o.x(), rh.ray.org_y = o.y(), rh.ray.org_z = o.z();
  rh.ray.dir_x = d.x(), rh.ray.dir_y = d.y(), rh.ray.dir_z = d.z();
  rh.ray.tnear = tnear, rh.ray.tfar = tfar, rh.ray.mask = 0xFFFFFFFFu;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(impl_->scene, &ctx, &rh);
  RayHit hit;
  if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID) {
    hit.t = rh.ray.tfar;
    hit.triangle = rh.hit.primID;
    hit.u = rh.hit.u;
    hit.v = rh.hit.v;
  }
  return hit;
}

}  // namespace zhskin
