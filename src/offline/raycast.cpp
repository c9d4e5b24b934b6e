// Embree 3 scene of one posed triangle mesh.
#include "zhskin/raycast.hpp"

#include <embree3/rtcore.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <mutex>
#include <string>

#include "zhskin/error.hpp"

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

}  // namespace

struct RayScene::Impl {
  RTCScene scene = nullptr;
  ~Impl() {
    if (scene) rtcReleaseScene(scene);
  }
};

RayScene::RayScene() : impl_(std::make_unique<Impl>()) {}
RayScene::~RayScene() = default;

void RayScene::build(const float* px, const float* py, const float* pz, std::size_t n,
                     const std::vector<std::uint32_t>& triangles) {
  if (triangles.size() % 3 != 0) throw Error("ray scene: triangle index count is not a multiple of 3");
  for (std::size_t i = 0; i < n; ++i)
    if (!std::isfinite(px[i]) || !std::isfinite(py[i]) || !std::isfinite(pz[i]))
      throw Error("ray scene: vertex " + std::to_string(i) + " has a non-finite position");
  for (std::uint32_t t : triangles)
    if (t >= n) throw Error("ray scene: triangle index " + std::to_string(t) + " out of range");

  RTCDevice device = shared_device();
  if (impl_->scene) rtcReleaseScene(impl_->scene);
  impl_->scene = rtcNewScene(device);
  rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_MEDIUM);
  rtcSetSceneFlags(impl_->scene, RTC_SCENE_FLAG_ROBUST);
  RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  // Embree reads 16 bytes past the last vertex: allocate one spare.
  auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                        3 * sizeof(float), n + 1));
  for (std::size_t i = 0; i < n; ++i) {
    v[3 * i] = px[i];
    v[3 * i + 1] = py[i];
    v[3 * i + 2] = pz[i];
  }
  v[3 * n] = v[3 * n + 1] = v[3 * n + 2] = 0;
  const std::size_t nt = triangles.size() / 3;
  auto* idx = static_cast<unsigned*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), nt));
  std::memcpy(idx, triangles.data(), triangles.size() * sizeof(unsigned));
  rtcCommitGeometry(geom);
  rtcAttachGeometry(impl_->scene, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(impl_->scene);
  if (rtcGetDeviceError(device) != RTC_ERROR_NONE) throw Error("Embree: building the scene failed");
}

void RayScene::occluded16(const int* valid, RayPacket16& packet) const {
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  rtcOccluded16(valid, impl_->scene, &ctx, reinterpret_cast<RTCRay16*>(&packet));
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
