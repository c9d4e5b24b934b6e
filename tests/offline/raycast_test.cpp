// RayScene's options and queries against each other (issue 25): the stream query against
// single rays, every robust BVH quality against medium, a refitted BVH against a fresh build.
#include "zhskin/offline/raycast.hpp"

#include <gtest/gtest.h>

#include <random>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;

namespace {

// The bent tube over its plane at time t of its clip, skinned.
SkinnedMesh tube_at(const Tube& tube, double t) {
  SkinnedMesh mesh;
  Skinner(tube.character).skin_pose(sample_clip(tube.character, tube.character.clips[0], t), mesh);
  return mesh;
}

Tube test_tube() {
  TubeParams p;
  p.segments = 16;
  p.rings = 13;
  return make_bending_tube(p);
}

// 64 rays from every vertex (offset along its normal), random directions over the sphere.
std::vector<OcclusionRay> probe_rays(const SkinnedMesh& mesh) {
  std::mt19937 rng(5);
  std::normal_distribution<float> g;
  std::vector<OcclusionRay> rays;
  for (std::size_t v = 0; v < mesh.count; ++v)
    for (int k = 0; k < 64; ++k) {
      const Vec3f o = mesh.position(v) + 1e-4f * mesh.normal(v);
      const Vec3f d = Vec3f(g(rng), g(rng), g(rng)).normalized();
      rays.push_back({o.x(), o.y(), o.z(), 0.0f, d.x(), d.y(), d.z(), 0.0f, 1e30f, ~0u, std::uint32_t(k), 0u});
    }
  return rays;
}

RayScene scene_of(const SkinnedMesh& mesh, const Tube& tube, RaySceneOptions options = {}) {
  RayScene scene(options);
  scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, tube.character.triangles);
  return scene;
}

// Which rays are occluded, by the stream query.
std::vector<bool> occluded_by_stream(const RayScene& scene, std::vector<OcclusionRay> rays) {
  scene.occluded(rays.data(), rays.size());
  std::vector<bool> hit;
  for (const OcclusionRay& r : rays) hit.push_back(r.tfar < 0);
  return hit;
}

}  // namespace

TEST(RayScene, StreamAnswersAsSingleRays) {
  const Tube tube = test_tube();
  const SkinnedMesh mesh = tube_at(tube, 0.8);
  const RayScene scene = scene_of(mesh, tube);
  const std::vector<OcclusionRay> rays = probe_rays(mesh);
  const std::vector<bool> stream = occluded_by_stream(scene, rays);
  std::size_t hits = 0;
  for (std::size_t i = 0; i < rays.size(); ++i) {
    const OcclusionRay& r = rays[i];
    ASSERT_EQ(stream[i], scene.occluded({r.ox, r.oy, r.oz}, {r.dx, r.dy, r.dz}, r.tnear, r.tfar)) << "ray " << i;
    hits += stream[i];
  }
  EXPECT_GT(hits, rays.size() / 4);  // the plane and the bent tube occlude a good share
  EXPECT_LT(hits, rays.size() * 3 / 4);
}

TEST(RayScene, EveryRobustQualityAnswersAlike) {
  const Tube tube = test_tube();
  const SkinnedMesh mesh = tube_at(tube, 0.6);
  const std::vector<OcclusionRay> rays = probe_rays(mesh);
  const std::vector<bool> medium = occluded_by_stream(scene_of(mesh, tube), rays);
  for (BvhQuality q : {BvhQuality::low, BvhQuality::high, BvhQuality::refit})
    EXPECT_EQ(occluded_by_stream(scene_of(mesh, tube, {q, true}), rays), medium) << int(q);
}

TEST(RayScene, RefitFollowsTheNewPositions) {
  const Tube tube = test_tube();
  const SkinnedMesh straight = tube_at(tube, 0.0), bent = tube_at(tube, 0.9);
  RayScene refit({BvhQuality::refit, true});
  refit.build(straight.px.data(), straight.py.data(), straight.pz.data(), straight.count, tube.character.triangles);
  refit.build(bent.px.data(), bent.py.data(), bent.pz.data(), bent.count, tube.character.triangles);
  const std::vector<OcclusionRay> rays = probe_rays(bent);
  const std::vector<bool> fresh = occluded_by_stream(scene_of(bent, tube), rays);
  EXPECT_EQ(occluded_by_stream(refit, rays), fresh);
  EXPECT_NE(occluded_by_stream(scene_of(straight, tube), rays), fresh);  // the poses do differ
}

TEST(RayScene, BadMeshesThrow) {
  const Tube tube = test_tube();
  SkinnedMesh mesh = tube_at(tube, 0.0);
  RayScene scene({BvhQuality::refit, true});
  scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, tube.character.triangles);
  mesh.px[3] = std::numeric_limits<float>::quiet_NaN();  // a refit checks its positions too
  EXPECT_THROW(scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, tube.character.triangles), Error);
  std::vector<std::uint32_t> bad = tube.character.triangles;
  bad[0] = std::uint32_t(mesh.count);
  mesh.px[3] = 0;
  EXPECT_THROW(scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, bad), Error);
}
