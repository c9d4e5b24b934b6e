// subdivide (procedural.hpp): the counts follow Euler's relations, the input's vertices keep
// their indices, the surface is the same (area and enclosed volume, computed independently of
// the split), the midpoints' weights are the blend of their edge's ends, and a posed midpoint
// of a rigid edge stays the midpoint of its posed ends (linear blend skinning is linear).
#include <gtest/gtest.h>

#include <map>
#include <set>

#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/procedural.hpp"
#include "zhskin/runtime/skinning.hpp"

using namespace zhskin;

namespace {

struct Measure {
  double area = 0, volume = 0;  // volume: the divergence theorem, Σ (a · (b × c)) / 6
};
Measure measure(const Character& c) {
  Measure m;
  for (std::size_t t = 0; t < c.triangles.size(); t += 3) {
    const Eigen::Vector3d a = c.rest_positions[c.triangles[t]].cast<double>();
    const Eigen::Vector3d b = c.rest_positions[c.triangles[t + 1]].cast<double>();
    const Eigen::Vector3d d = c.rest_positions[c.triangles[t + 2]].cast<double>();
    m.area += 0.5 * (b - a).cross(d - a).norm();
    m.volume += a.dot(b.cross(d)) / 6;
  }
  return m;
}

std::size_t edge_count(const Character& c) {
  std::set<std::pair<std::uint32_t, std::uint32_t>> edges;
  for (std::size_t t = 0; t < c.triangles.size(); t += 3)
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t a = c.triangles[t + k], b = c.triangles[t + (k + 1) % 3];
      edges.insert({std::min(a, b), std::max(a, b)});
    }
  return edges.size();
}

Tube small_tube() {
  TubeParams p;
  p.segments = 8;
  p.rings = 5;
  p.with_plane = false;  // a closed surface: its volume is defined
  return make_bending_tube(p);
}

}  // namespace

TEST(Subdivide, CountsKeptVerticesAndTheSameSurface) {
  const Character c = small_tube().character;
  const Measure m0 = measure(c);
  Character prev = c;
  for (int levels = 1; levels <= 3; ++levels) {
    SCOPED_TRACE(levels);
    const Character s = subdivide(c, levels);
    // Each level adds one vertex per edge and splits every triangle in four.
    EXPECT_EQ(s.vertex_count(), prev.vertex_count() + edge_count(prev));
    EXPECT_EQ(s.triangle_count(), prev.triangle_count() * 4);
    for (std::size_t v = 0; v < c.vertex_count(); ++v) {
      ASSERT_EQ(s.rest_positions[v], c.rest_positions[v]) << v;
      ASSERT_EQ(s.rest_normals[v], c.rest_normals[v]) << v;
    }
    const Measure m = measure(s);
    EXPECT_NEAR(m.area, m0.area, 1e-5 * m0.area);
    EXPECT_NEAR(m.volume, m0.volume, 1e-5 * std::abs(m0.volume));  // the winding kept too
    EXPECT_LE(s.weights.max_influences(), 4u);
    EXPECT_EQ(s.clips.size(), c.clips.size());
    EXPECT_EQ(s.joints.size(), c.joints.size());
    prev = s;
  }
  EXPECT_EQ(subdivide(c, 0).vertex_count(), c.vertex_count());
  EXPECT_THROW(subdivide(c, -1), Error);
}

TEST(Subdivide, MidpointsBlendTheirEdgesAndSkinLikeThem) {
  const Tube tube = small_tube();
  const Character& c = tube.character;
  const Character s = subdivide(c, 1);
  // Which edge each new vertex came from, found by position (independently of the split's map).
  std::map<std::uint32_t, std::pair<std::uint32_t, std::uint32_t>> source;
  for (std::size_t t = 0; t < c.triangles.size(); t += 3)
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t a = c.triangles[t + k], b = c.triangles[t + (k + 1) % 3];
      const Vec3f mid = 0.5f * (c.rest_positions[a] + c.rest_positions[b]);
      for (std::uint32_t v = std::uint32_t(c.vertex_count()); v < s.vertex_count(); ++v)
        if ((s.rest_positions[v] - mid).norm() < 1e-7f) source[v] = {a, b};
    }
  ASSERT_EQ(source.size(), s.vertex_count() - c.vertex_count()) << "a new vertex is no edge's midpoint";
  auto weight_of = [](const Character& ch, std::uint32_t v, std::uint32_t bone) {
    for (std::uint32_t k = ch.weights.offsets[v]; k < ch.weights.offsets[v + 1]; ++k)
      if (ch.weights.bones[k] == bone) return double(ch.weights.values[k]);
    return 0.0;
  };
  for (const auto& [v, e] : source)  // the tube has at most 2 bones: nothing is dropped, 0.5 + 0.5
    for (std::uint32_t bone = 0; bone < c.bones.size(); ++bone)
      EXPECT_NEAR(weight_of(s, v, bone), 0.5 * (weight_of(c, e.first, bone) + weight_of(c, e.second, bone)), 1e-6);
  // Bent: a midpoint's skinned position is the mean of its ends' when the blend is linear in
  // the weights, i.e. when both ends have the same weights (a rigid part of the tube).
  const Pose bent = sample_clip(c, c.clips.front(), c.clips.front().duration);
  SkinnedMesh sc, ss;
  Skinner(c).skin_pose(bent, sc);
  Skinner(s).skin_pose(bent, ss);
  int rigid = 0;
  for (const auto& [v, e] : source) {
    bool same = true;
    for (std::uint32_t bone = 0; bone < c.bones.size(); ++bone)
      same = same && weight_of(c, e.first, bone) == weight_of(c, e.second, bone);
    if (!same) continue;
    ++rigid;
    const auto [a, b] = e;
    EXPECT_NEAR(ss.px[v], 0.5f * (sc.px[a] + sc.px[b]), 1e-5f);
    EXPECT_NEAR(ss.py[v], 0.5f * (sc.py[a] + sc.py[b]), 1e-5f);
    EXPECT_NEAR(ss.pz[v], 0.5f * (sc.pz[a] + sc.pz[b]), 1e-5f);
  }
  EXPECT_GT(rigid, 20);
  for (std::size_t v = 0; v < c.vertex_count(); ++v) EXPECT_NEAR(ss.px[v], sc.px[v], 1e-6f);  // kept vertices skin alike
}
