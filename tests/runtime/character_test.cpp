// The runtime character: procedural builders, animation sampling (hand-computed
// lerp / slerp), joint matrices, the file form and pose features.
#include <gtest/gtest.h>

#include <cmath>
#include <algorithm>
#include <cstring>
#include <functional>
#include <map>

#include "bind_pose_check.hpp"
#include "test_support.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/procedural.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/error.hpp"

using namespace zhskin;

namespace {

constexpr double kPi = 3.14159265358979323846;

using zhskin::test::expect_error;  // tests/support/test_support.hpp

// Rotation about a unit axis by angle, written out (Rodrigues), not from Eigen.
Eigen::Matrix3d rodrigues(const Eigen::Vector3d& a, double angle) {
  const double c = std::cos(angle), s = std::sin(angle), C = 1 - c;
  Eigen::Matrix3d r;
  r << c + a.x() * a.x() * C, a.x() * a.y() * C - a.z() * s, a.x() * a.z() * C + a.y() * s,  //
      a.y() * a.x() * C + a.z() * s, c + a.y() * a.y() * C, a.y() * a.z() * C - a.x() * s,   //
      a.z() * a.x() * C - a.y() * s, a.z() * a.y() * C + a.x() * s, c + a.z() * a.z() * C;
  return r;
}

Eigen::Matrix3d quat_matrix(const Quat& q) {  // the textbook formula, by hand
  const double w = q.w(), x = q.x(), y = q.y(), z = q.z();
  Eigen::Matrix3d r;
  r << 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),  //
      2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),   //
      2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y);
  return r;
}

// A small character with one hand-made clip: joint 0 root, joint 1 child.
Character two_joint_character() {
  Tube t = make_bending_tube({.segments = 6, .rings = 5, .with_plane = false});
  Character c = t.character;
  Clip clip;
  clip.name = "hand";
  clip.duration = 2.0;
  JointTrack tr;
  tr.joint = 1;
  tr.translation_times = {0.5, 1.5};
  tr.translations = {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(2, -4, 3)};
  tr.rotation_times = {0.0, 1.0};
  tr.rotations = {Quat(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized())),
                  Quat(Eigen::AngleAxisd(-1.1, Eigen::Vector3d(-2, 0.5, 1).normalized()))};
  tr.scale_times = {0.25, 1.25, 1.75};
  tr.scales = {Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(2, 3, 4), Eigen::Vector3d(1, 1, 0.5)};
  clip.tracks.push_back(tr);
  c.clips.push_back(clip);
  c.validate();
  return c;
}

}  // namespace

TEST(Procedural, TubeVerticesAreWhereDocumented) {
  const TubeParams p{.segments = 8, .rings = 9};
  const Tube t = make_bending_tube(p);
  const Character& c = t.character;
  ASSERT_NO_THROW(c.validate());
  const double zj = p.gap + p.length / 2;
  EXPECT_EQ(c.vertex_count(), std::size_t(p.rings * p.segments + 2 * (1 + p.segments) + 4));
  const Vec3f tip = c.rest_positions[t.top_centre()];
  EXPECT_NEAR(tip.z(), p.gap + p.length, 1e-6);
  EXPECT_NEAR(c.rest_normals[t.top_centre()].z(), 1.0f, 1e-6);
  EXPECT_NEAR(c.rest_positions[t.bottom_centre()].z(), p.gap, 1e-6);
  EXPECT_NEAR(c.rest_normals[t.bottom_centre()].z(), -1.0f, 1e-6);
  const Vec3f crook = c.rest_positions[t.crook_inner()];
  EXPECT_NEAR(crook.z(), zj, 1e-6);
  EXPECT_NEAR(crook.y(), -p.radius, 1e-6);
  EXPECT_NEAR(c.rest_normals[t.crook_inner()].y(), -1.0f, 1e-6);
  const Vec3f outer = c.rest_positions[t.outer_lower()];
  EXPECT_NEAR(outer.y(), p.radius, 1e-6);
  EXPECT_LT(outer.z(), zj - p.blend);
  EXPECT_NEAR(c.rest_normals[t.outer_lower()].y(), 1.0f, 1e-6);
  for (int k = 0; k < 4; ++k) EXPECT_EQ(c.rest_positions[t.first_plane_vertex() + k].z(), 0.0f);
  // Weights: 1 on the root below the blend zone, 1 on the bend joint above it, 1/2 at the joint.
  auto weight_on = [&](int v, std::uint32_t bone) {
    for (auto k = c.weights.offsets[v]; k < c.weights.offsets[v + 1]; ++k)
      if (c.weights.bones[k] == bone) return double(c.weights.values[k]);
    return 0.0;
  };
  EXPECT_NEAR(weight_on(t.crook_inner(), 1), 0.5, 1e-6);
  EXPECT_NEAR(weight_on(t.top_centre(), 1), 1.0, 1e-6);
  EXPECT_NEAR(weight_on(t.outer_lower(), 0), 1.0, 1e-6);
  // Closed: every side and cap edge is shared by exactly two triangles (tube only).
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> edges;
  auto pos_key = [&](std::uint32_t v) {  // caps duplicate the end rings: compare positions
    for (std::uint32_t u = 0; u < c.vertex_count(); ++u)
      if ((c.rest_positions[u] - c.rest_positions[v]).norm() < 1e-7f) return u;
    return v;
  };
  const std::size_t tube_tris = c.triangle_count() - 2;
  for (std::size_t f = 0; f < tube_tris; ++f)
    for (int e = 0; e < 3; ++e) {
      auto a = pos_key(c.triangles[3 * f + e]), b = pos_key(c.triangles[3 * f + (e + 1) % 3]);
      edges[{std::min(a, b), std::max(a, b)}]++;
    }
  for (const auto& [e, n] : edges) EXPECT_EQ(n, 2) << e.first << "-" << e.second;
  // Front faces look along the vertex normals.
  for (std::size_t f = 0; f < c.triangle_count(); ++f) {
    const Eigen::Vector3f a = c.rest_positions[c.triangles[3 * f]], b = c.rest_positions[c.triangles[3 * f + 1]],
                          d = c.rest_positions[c.triangles[3 * f + 2]];
    const Eigen::Vector3f n = (b - a).cross(d - a);
    EXPECT_GT(n.dot(c.rest_normals[c.triangles[3 * f]]), 0) << "triangle " << f;
  }
}

TEST(Procedural, CavityBoxIsClosedAndInward) {
  const CavityBox box = make_cavity_box(1.0, 0.5, 2);
  const Character& c = box.character;
  ASSERT_NO_THROW(c.validate());
  EXPECT_EQ(box.cavity_vertices.size(), 6u * 9u);
  EXPECT_EQ(box.outer_vertices.size(), 6u * 9u);
  EXPECT_TRUE(c.clips.empty());
  for (int v : box.cavity_vertices) {
    const Eigen::Vector3f p = c.rest_positions[v];
    EXPECT_NEAR(p.cwiseAbs().maxCoeff(), 0.5f, 1e-6);
    EXPECT_LT(c.rest_normals[v].dot(p), 0) << "cavity normals point to the centre";
  }
  for (int v : box.outer_vertices) {
    EXPECT_NEAR(c.rest_positions[v].cwiseAbs().maxCoeff(), 1.0f, 1e-6);
    EXPECT_GT(c.rest_normals[v].dot(c.rest_positions[v]), 0);
  }
  // Triangles face where their vertex normals point.
  for (std::size_t f = 0; f < c.triangle_count(); ++f) {
    const Eigen::Vector3f a = c.rest_positions[c.triangles[3 * f]], b = c.rest_positions[c.triangles[3 * f + 1]],
                          d = c.rest_positions[c.triangles[3 * f + 2]];
    EXPECT_GT((b - a).cross(d - a).dot(c.rest_normals[c.triangles[3 * f]]), 0) << f;
  }
  // Total signed volume: outer shell 8, cavity shell (inward) -1.
  double vol = 0;
  for (std::size_t f = 0; f < c.triangle_count(); ++f) {
    const Eigen::Vector3d a = c.rest_positions[c.triangles[3 * f]].cast<double>(),
                          b = c.rest_positions[c.triangles[3 * f + 1]].cast<double>(),
                          d = c.rest_positions[c.triangles[3 * f + 2]].cast<double>();
    vol += a.dot(b.cross(d)) / 6;
  }
  EXPECT_NEAR(vol, 8.0 - 1.0, 1e-9);
}

TEST(Sampling, TubeBendIsLinearInAngle) {
  const TubeParams p{.segments = 6, .rings = 5, .bend_degrees = 90, .clip_keys = 4, .duration = 3.0};
  const Tube t = make_bending_tube(p);
  const Clip& clip = t.character.clip("bend");
  for (double time : {0.0, 0.4, 1.0, 1.7, 2.0, 2.999, 3.0, -1.0, 5.0}) {
    const Pose pose = sample_clip(t.character, clip, time);
    const double u = std::clamp(time / p.duration, 0.0, 1.0);
    const Eigen::Matrix3d expect = rodrigues(Eigen::Vector3d::UnitX(), u * kPi / 2);
    EXPECT_LT((quat_matrix(pose[1].rotation) - expect).cwiseAbs().maxCoeff(), 1e-12) << "t=" << time;
    EXPECT_LT((pose[1].translation - Eigen::Vector3d(0, 0, p.gap + p.length / 2)).norm(), 1e-15);
    EXPECT_EQ(pose[0].rotation.coeffs(), Quat::Identity().coeffs());
  }
}

TEST(Sampling, LerpAndSlerpBetweenKeysByHand) {
  const Character c = two_joint_character();
  const Clip& clip = c.clip("hand");
  const auto& tr = clip.tracks[0];
  for (double t : {-0.5, 0.0, 0.25, 0.5, 0.6, 1.0, 1.2, 1.5, 1.6, 1.75, 3.0}) {
    SCOPED_TRACE(t);
    const Pose pose = sample_clip(c, clip, t);
    // translation: keys (0.5, (0,0,1)) and (1.5, (2,-4,3)), clamped outside.
    const double ut = std::clamp((t - 0.5) / 1.0, 0.0, 1.0);
    const Eigen::Vector3d te = Eigen::Vector3d(0, 0, 1) + ut * Eigen::Vector3d(2, -4, 2);
    EXPECT_LT((pose[1].translation - te).norm(), 1e-12);
    // scale: three keys.
    Eigen::Vector3d se;
    if (t <= 0.25) se = {1, 1, 1};
    else if (t <= 1.25) se = Eigen::Vector3d(1, 1, 1) + (t - 0.25) * Eigen::Vector3d(1, 2, 3);
    else if (t <= 1.75) se = Eigen::Vector3d(2, 3, 4) + (t - 1.25) / 0.5 * Eigen::Vector3d(-1, -2, -3.5);
    else se = {1, 1, 0.5};
    EXPECT_LT((pose[1].scale - se).norm(), 1e-12);
    // rotation: slerp(q0, q1, u) = q0 · exp(u log(q0⁻¹ q1)): the relative rotation's
    // angle and axis by hand (acos of the relative quaternion's w).
    const double ur = std::clamp(t, 0.0, 1.0);
    Quat rel = tr.rotations[0].conjugate() * tr.rotations[1];
    if (rel.w() < 0) rel.coeffs() = -rel.coeffs();  // shorter arc
    const double ang = 2 * std::acos(std::min(1.0, rel.w()));
    const Eigen::Vector3d axis = rel.vec().normalized();
    const Eigen::Matrix3d re = quat_matrix(tr.rotations[0]) * rodrigues(axis, ur * ang);
    EXPECT_LT((quat_matrix(pose[1].rotation) - re).cwiseAbs().maxCoeff(), 1e-12);
    // Joint 0 has no track: bind.
    EXPECT_EQ(pose[0].translation, c.joints[0].bind_local.translation);
  }
}

TEST(Sampling, SlerpTakesTheShortPathWhateverTheKeySigns) {
  Character c = two_joint_character();
  Clip& clip = c.clips.back();
  const Pose a = sample_clip(c, clip, 0.37);
  clip.tracks[0].rotations[1].coeffs() *= -1;  // the same rotation, other sign
  const Pose b = sample_clip(c, clip, 0.37);
  EXPECT_LT((quat_matrix(a[1].rotation) - quat_matrix(b[1].rotation)).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(Sampling, GlobalAndSkinningMatricesByHand) {
  const Character c = two_joint_character();
  Pose pose = sample_clip(c, c.clip("hand"), 0.8);
  pose[0].translation = {0.1, 0.2, 0.3};
  pose[0].rotation = Quat(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitY()));
  Character placed = c;
  placed.root_transform.setIdentity();
  placed.root_transform.topLeftCorner<3, 3>() = rodrigues(Eigen::Vector3d(0, 0, 1), 0.9);
  placed.root_transform.topRightCorner<3, 1>() = Eigen::Vector3d(5, -6, 7);
  std::vector<Mat4> g, s;
  global_matrices(placed, pose, g);
  skinning_matrices(placed, g, s);
  auto trs = [](const Transform& t) {  // T·R·S by hand
    Mat4 m = Mat4::Identity();
    m.topLeftCorner<3, 3>() = quat_matrix(t.rotation) * Eigen::DiagonalMatrix<double, 3>(t.scale);
    m.topRightCorner<3, 1>() = t.translation;
    return m;
  };
  const Mat4 g0 = placed.root_transform * trs(pose[0]);
  const Mat4 g1 = g0 * trs(pose[1]);
  EXPECT_LT((g[0] - g0).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((g[1] - g1).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((s[1] - g1 * c.bones[1].inverse_bind).cwiseAbs().maxCoeff(), 1e-12);
  // At bind without placement the skinning matrices are the identity.
  const auto rest = pose_skinning_matrices(c, rest_pose(c));
  for (const auto& m : rest) EXPECT_LT((m - Mat4::Identity()).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(Sampling, ClipTimes) {
  Clip c;
  c.duration = 2;
  const auto t = clip_times(c, 5);
  ASSERT_EQ(t.size(), 5u);
  EXPECT_EQ(t[0], 0.0);
  EXPECT_EQ(t[2], 1.0);
  EXPECT_EQ(t[4], 2.0);
  EXPECT_EQ(clip_times(c, 1), std::vector<double>{0.0});
}

TEST(Character, UnknownClipListsTheNames) {
  const Character c = two_joint_character();
  const std::string e = expect_error([&] { c.clip("nope"); });
  EXPECT_NE(e.find("'nope'"), std::string::npos) << e;
  EXPECT_NE(e.find("'bend'"), std::string::npos) << e;
  EXPECT_NE(e.find("'hand'"), std::string::npos) << e;
}

TEST(Character, TangentsAreTheFrisvadBasis) {
  const Character c = make_bending_tube({.segments = 7, .rings = 4}).character;
  for (std::size_t i = 0; i < c.vertex_count(); ++i) {
    EXPECT_NEAR(c.rest_tangents[i].dot(c.rest_normals[i]), 0, 1e-6);
    EXPECT_NEAR(c.rest_tangents[i].norm(), 1, 1e-6);
  }
}

// ---- the file form ------------------------------------------------------------------

TEST(CharacterFile, RoundTripsBitExactly) {
  const Character c = two_joint_character();
  const std::string p = test::temp_dir() + "/two.zhchar";
  save_character(p, c);
  const auto bytes = read_file(p);
  EXPECT_EQ(std::memcmp(bytes.data(), "ZHSKCHAR", 8), 0);
  const Character d = load_character(p);
  // Field by field, exact.
  ASSERT_EQ(d.vertex_count(), c.vertex_count());
  for (std::size_t i = 0; i < c.vertex_count(); ++i) {
    EXPECT_EQ(std::memcmp(d.rest_positions[i].data(), c.rest_positions[i].data(), 12), 0);
    EXPECT_EQ(std::memcmp(d.rest_normals[i].data(), c.rest_normals[i].data(), 12), 0);
    EXPECT_EQ(std::memcmp(d.rest_tangents[i].data(), c.rest_tangents[i].data(), 12), 0);
  }
  EXPECT_EQ(d.triangles, c.triangles);
  EXPECT_EQ(d.weights.offsets, c.weights.offsets);
  EXPECT_EQ(d.weights.bones, c.weights.bones);
  EXPECT_EQ(d.weights.values, c.weights.values);
  ASSERT_EQ(d.joints.size(), c.joints.size());
  for (std::size_t j = 0; j < c.joints.size(); ++j) {
    EXPECT_EQ(d.joints[j].name, c.joints[j].name);
    EXPECT_EQ(d.joints[j].parent, c.joints[j].parent);
    EXPECT_EQ(d.joints[j].bind_local.rotation.coeffs(), c.joints[j].bind_local.rotation.coeffs());
    EXPECT_EQ(d.joints[j].bind_local.translation, c.joints[j].bind_local.translation);
  }
  ASSERT_EQ(d.clips.size(), c.clips.size());
  EXPECT_EQ(d.clips[1].tracks[0].rotations[1].coeffs(), c.clips[1].tracks[0].rotations[1].coeffs());
  EXPECT_EQ(d.clips[1].tracks[0].scale_times, c.clips[1].tracks[0].scale_times);
  EXPECT_EQ(d.bones[1].inverse_bind, c.bones[1].inverse_bind);
  // And the bytes of a second save are the same bytes.
  BinaryWriter w;
  write_character(w, d);
  EXPECT_EQ(w.bytes(), bytes);
}

TEST(CharacterFile, VersionOneFilesAreStillRead) {
  // Version 2 changed what the rest geometry means (the bind pose), not the layout: a file
  // written as version 1 reads to the same character.
  const Character c = two_joint_character();
  BinaryWriter w;
  write_character(w, c);
  std::uint32_t version;
  std::memcpy(&version, w.bytes().data() + 8, 4);
  EXPECT_EQ(version, 2u);
  version = 1;
  std::memcpy(w.bytes().data() + 8, &version, 4);
  const std::string p = test::temp_dir() + "/v1.zhchar";
  write_file_atomic(p, w.bytes());
  const Character d = load_character(p);
  BinaryWriter again;
  write_character(again, d);
  std::memcpy(again.bytes().data() + 8, &version, 4);
  EXPECT_EQ(again.bytes(), w.bytes());
  // Version 3 is not.
  version = 3;
  std::memcpy(w.bytes().data() + 8, &version, 4);
  write_file_atomic(p, w.bytes());
  EXPECT_NE(expect_error([&] { load_character(p); }).find("character file version 3 is not supported (this zhskin reads 1..2)"),
            std::string::npos);
}

TEST(CharacterFile, EmbedsInALargerFile) {
  const Character c = make_cavity_box().character;
  BinaryWriter w;
  w.put<std::uint32_t>(0xABCD);
  write_character(w, c);
  w.put<std::uint32_t>(0x1234);
  BinaryReader r(w.bytes(), "embedded");
  EXPECT_EQ(r.get<std::uint32_t>(), 0xABCDu);
  const Character d = read_character(r);
  EXPECT_EQ(r.get<std::uint32_t>(), 0x1234u);
  EXPECT_EQ(r.remaining(), 0u);
  EXPECT_EQ(d.triangles, c.triangles);
}

TEST(CharacterFile, BadFilesAreOneLineErrors) {
  const Character c = two_joint_character();
  BinaryWriter w;
  write_character(w, c);
  const auto good = w.bytes();
  const std::string dir = test::temp_dir();
  auto load_bytes = [&](const std::vector<std::uint8_t>& b, const std::string& name) {
    const std::string p = dir + "/" + name;
    write_file_atomic(p, b);
    const std::string e = expect_error([&] { load_character(p); });
    EXPECT_NE(e.find(p), std::string::npos) << e;
    EXPECT_EQ(e.find('\n'), std::string::npos) << e;
    return e;
  };
  // Every truncation length (a prefix of every size) fails cleanly.
  for (std::size_t n = 0; n < good.size(); n += (n < 64 ? 1 : 97))
    load_bytes(std::vector<std::uint8_t>(good.begin(), good.begin() + n), "trunc.zhchar");
  EXPECT_NE(load_bytes({good.begin(), good.end() - 1}, "trunc1.zhchar").find("truncated"), std::string::npos);
  // Garbage, wrong magic, future version, trailing bytes.
  std::vector<std::uint8_t> garbage(500);
  for (std::size_t i = 0; i < garbage.size(); ++i) garbage[i] = std::uint8_t(i * 31 + 7);
  EXPECT_NE(load_bytes(garbage, "garbage.zhchar").find("not a zhskin character"), std::string::npos);
  auto v3 = good;
  v3[8] = 3;
  EXPECT_NE(load_bytes(v3, "v3.zhchar").find("version 3"), std::string::npos);
  auto trailing = good;
  trailing.push_back(0);
  load_bytes(trailing, "trailing.zhchar");
  // Semantic corruption: a triangle index out of range, a NaN position.
  {
    Character bad = c;
    bad.triangles[4] = 99999;
    BinaryWriter bw;
    write_character(bw, bad);
    EXPECT_NE(load_bytes(bw.bytes(), "index.zhchar").find("indexes vertex 99999"), std::string::npos);
  }
  {
    Character bad = c;
    bad.rest_positions[3].x() = std::nanf("");
    BinaryWriter bw;
    write_character(bw, bad);
    EXPECT_NE(load_bytes(bw.bytes(), "nan.zhchar").find("non-finite"), std::string::npos);
  }
  {
    Character bad = c;
    bad.joints[1].parent = 1;
    BinaryWriter bw;
    write_character(bw, bad);
    EXPECT_NE(load_bytes(bw.bytes(), "parent.zhchar").find("parent"), std::string::npos);
  }
  // Missing file.
  const std::string missing = dir + "/missing.zhchar";
  EXPECT_NE(expect_error([&] { load_character(missing); }).find(missing), std::string::npos);
}

// ---- pose features ----------------------------------------------------------------------

TEST(Features, MovingJointsAndSkeletonRoot) {
  const Tube t = make_bending_tube({.segments = 6, .rings = 5});
  EXPECT_EQ(skeleton_root(t.character), 0);
  EXPECT_EQ(moving_joints(t.character), std::vector<int>{1});
  // A bend below the threshold does not move.
  const Tube still = make_bending_tube({.segments = 6, .rings = 5, .bend_degrees = 0.2});
  EXPECT_TRUE(moving_joints(still.character).empty());
  EXPECT_EQ(moving_joints(still.character, {}, 0.1 * kPi / 180), std::vector<int>{1});
  EXPECT_TRUE(moving_joints(make_cavity_box().character).empty());
  EXPECT_EQ(skeleton_root(make_cavity_box().character), 0);
  const std::string e = expect_error([&] { moving_joints(t.character, {"nope"}); });
  EXPECT_NE(e.find("'bend'"), std::string::npos);
}

TEST(Features, ValuesByHandForEachEncoding) {
  const TubeParams p{.segments = 6, .rings = 5, .bend_degrees = 90, .duration = 1.0};
  const Tube t = make_bending_tube(p);
  const Character& c = t.character;
  for (double time : {0.0, 0.25, 0.6, 1.0}) {
    const Pose pose = sample_clip(c, c.clip("bend"), time);
    const double a = time * kPi / 2;
    PoseFeatureSpec spec{{1}, FeatureEncoding::axis_angle};
    auto f = pose_features(c, spec, pose);
    ASSERT_EQ(f.size(), 4u);
    EXPECT_NEAR(f[0], a, 1e-12);
    EXPECT_NEAR(f[1], 0, 1e-12);
    EXPECT_NEAR(f[2], 0, 1e-12);
    EXPECT_EQ(f[3], 1.0);
    spec.encoding = FeatureEncoding::quaternion;
    f = pose_features(c, spec, pose);
    ASSERT_EQ(f.size(), 5u);
    EXPECT_NEAR(f[0], std::sin(a / 2), 1e-12);
    EXPECT_NEAR(f[3], std::cos(a / 2), 1e-12);
    spec.encoding = FeatureEncoding::matrix;
    f = pose_features(c, spec, pose);
    ASSERT_EQ(f.size(), 10u);
    const Eigen::Matrix3d r = rodrigues(Eigen::Vector3d::UnitX(), a);
    for (int i = 0; i < 9; ++i) EXPECT_NEAR(f[i], r(i / 3, i % 3), 1e-12);
    EXPECT_EQ(f[9], 1.0);
  }
}

TEST(Features, GeometricByHandOnAChain) {
  // A chain root(0) -> a(1) -> b(2) -> c(3), features of a, b and c: their origins and
  // rotations in the root's frame, minus the bind pose's, origins divided by the largest bind
  // distance from the root (c's, here). Computed here from the rotations by hand.
  Character ch;
  ch.joints.resize(4);
  const Eigen::Vector3d off_a(0, 0, 1), off_b(0, 1, 1), off_c(1, 0, 0);
  ch.joints[0].name = "root";
  ch.joints[0].bind_local.translation = Eigen::Vector3d(5, 6, 7);  // placement: no feature sees it
  ch.joints[1] = {"a", 0, {}};
  ch.joints[1].bind_local.translation = off_a;
  ch.joints[2] = {"b", 1, {}};
  ch.joints[2].bind_local.translation = off_b;
  const Quat bind_b(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()));
  ch.joints[2].bind_local.rotation = bind_b;
  ch.joints[3] = {"c", 2, {}};
  ch.joints[3].bind_local.translation = off_c;
  const double scale = (off_a + off_b + bind_b * off_c).norm();
  const PoseFeatureSpec spec{{1, 2, 3}, FeatureEncoding::geometric};
  EXPECT_EQ(spec.size(), 37u);
  const auto zero = pose_features(ch, spec, rest_pose(ch));
  for (int i = 0; i < 36; ++i) EXPECT_NEAR(zero[i], 0, 1e-15);
  EXPECT_EQ(zero[36], 1.0);

  Pose pose = rest_pose(ch);
  const Eigen::Matrix3d Ra = rodrigues(Eigen::Vector3d::UnitX(), 0.9);
  const Eigen::Matrix3d Rb = rodrigues(Eigen::Vector3d(1, 2, 0).normalized(), -0.5);
  pose[0].rotation = Quat(rodrigues(Eigen::Vector3d::UnitY(), 1.2));  // turning the root changes nothing
  pose[1].rotation = Quat(Ra);
  pose[2].rotation = bind_b * Quat(Rb);
  const Eigen::Matrix3d Bb = bind_b.toRotationMatrix();
  const Eigen::Vector3d pa = off_a, pb = off_a + Ra * off_b, pc = pb + Ra * Bb * Rb * off_c;
  const Eigen::Vector3d pa0 = off_a, pb0 = off_a + off_b, pc0 = pb0 + Bb * off_c;
  const Eigen::Matrix3d Ga = Ra, Gb = Ra * Bb * Rb, Gc = Gb;  // c's local rotation is the identity
  const Eigen::Matrix3d Ga0 = Eigen::Matrix3d::Identity(), Gb0 = Bb, Gc0 = Bb;
  const auto f = pose_features(ch, spec, pose);
  const Eigen::Vector3d p[3] = {pa - pa0, pb - pb0, pc - pc0};
  const Eigen::Matrix3d g[3] = {Ga - Ga0, Gb - Gb0, Gc - Gc0};
  for (int k = 0; k < 3; ++k) {
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(f[12 * k + i], p[k][i] / scale, 1e-12) << "joint " << k << " origin " << i;
    for (int i = 0; i < 9; ++i) EXPECT_NEAR(f[12 * k + 3 + i], g[k](i / 3, i % 3), 1e-12) << "joint " << k << " rotation";
  }
  // Scale in the skeleton (a centimetre rig) leaves the features unchanged.
  Character big = ch;
  for (auto& j : big.joints) j.bind_local.translation *= 100;
  Pose big_pose = pose;
  for (std::size_t j = 0; j < pose.size(); ++j) big_pose[j].translation = big.joints[j].bind_local.translation;
  const auto fb = pose_features(big, spec, big_pose);
  for (int i = 0; i < 37; ++i) EXPECT_NEAR(fb[i], f[i], 1e-12);
}

TEST(Features, EncodingNamesRoundTrip) {
  for (auto e : {FeatureEncoding::axis_angle, FeatureEncoding::quaternion, FeatureEncoding::matrix,
                 FeatureEncoding::geometric})
    EXPECT_EQ(parse_feature_encoding(feature_encoding_name(e)), e);
  EXPECT_NE(expect_error([] { parse_feature_encoding("euler"); }).find("'euler'"), std::string::npos);
}

TEST(Features, RelativeToBindAndSignFree) {
  // A joint whose bind rotation is not the identity: q_rel = q_bind⁻¹ q_pose.
  Character c = two_joint_character();
  const Quat bind(Eigen::AngleAxisd(0.7, Eigen::Vector3d(0, 1, 1).normalized()));
  c.joints[1].bind_local.rotation = bind;
  Pose pose = rest_pose(c);
  const Eigen::Vector3d axis = Eigen::Vector3d(1, -2, 0.5).normalized();
  pose[1].rotation = bind * Quat(Eigen::AngleAxisd(1.3, axis));
  const PoseFeatureSpec spec{{1}, FeatureEncoding::axis_angle};
  const auto f = pose_features(c, spec, pose);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(f[i], 1.3 * axis[i], 1e-12);
  // At the bind pose the features are zero; q and -q give the same features.
  const auto f0 = pose_features(c, spec, rest_pose(c));
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(f0[i], 0, 1e-15);
  pose[1].rotation.coeffs() *= -1;
  const auto g = pose_features(c, spec, pose);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(g[i], f[i], 1e-12);
  // Continuity near π: angles just below π on either side of the double cover agree.
  pose[1].rotation = bind * Quat(Eigen::AngleAxisd(kPi - 1e-6, axis));
  const auto h = pose_features(c, spec, pose);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(h[i], (kPi - 1e-6) * axis[i], 1e-9);
}

TEST(Features, InvariantToGlobalPlacement) {
  // Moving and turning the whole character (its root transform, and the root joint's
  // own transform) changes no feature, while the skinned mesh moves rigidly with it.
  const Tube t = make_bending_tube({.segments = 6, .rings = 5});
  const Character& c = t.character;
  const PoseFeatureSpec spec{moving_joints(c), FeatureEncoding::axis_angle};
  Pose pose = sample_clip(c, c.clip("bend"), 0.55);
  const auto f = pose_features(c, spec, pose);
  const auto s0 = skin_reference(c, pose_skinning_matrices(c, pose));
  Character moved = c;
  const Eigen::Matrix3d r = rodrigues(Eigen::Vector3d(1, 1, 0).normalized(), 2.0);
  moved.root_transform.topLeftCorner<3, 3>() = r;
  moved.root_transform.topRightCorner<3, 1>() = Eigen::Vector3d(3, -1, 8);
  Pose turned = pose;
  const Eigen::Matrix3d r0 = rodrigues(Eigen::Vector3d(0, 0, 1), -0.8);
  turned[0].rotation = Quat(r0);
  turned[0].translation = Eigen::Vector3d(0.5, 0.25, -2);
  EXPECT_EQ(pose_features(moved, spec, turned), f);
  const PoseFeatureSpec geometric{spec.joints, FeatureEncoding::geometric};
  const auto fg = pose_features(c, geometric, pose), gg = pose_features(moved, geometric, turned);
  ASSERT_EQ(fg.size(), gg.size());
  for (std::size_t i = 0; i < fg.size(); ++i) EXPECT_NEAR(gg[i], fg[i], 1e-12);
  const auto s1 = skin_reference(moved, pose_skinning_matrices(moved, turned));
  for (std::size_t i = 0; i < c.vertex_count(); ++i) {
    const Eigen::Vector3d expect = r * (r0 * s0.positions[i] + Eigen::Vector3d(0.5, 0.25, -2)) + Eigen::Vector3d(3, -1, 8);
    EXPECT_LT((s1.positions[i] - expect).norm(), 1e-12);
  }
}

// ---- the stored rest geometry is the bind pose (issue 24) -----------------------------

TEST(BindPose, ProceduralCharactersSkinToTheirRestGeometry) {
  struct Case {
    const char* name;
    Character c;
  };
  const Case cases[] = {{"tube", make_bending_tube().character},
                        {"tube without plane", make_bending_tube({.with_plane = false}).character},
                        {"small tube", make_bending_tube({.segments = 6, .rings = 5, .with_plane = false}).character},
                        {"cavity box", make_cavity_box().character},
                        {"two-joint character", two_joint_character()}};
  for (const Case& k : cases) {
    const test::BindPoseError e = test::bind_pose_error(k.c);
    std::printf("%s: bind pose vs stored rest: position %.3g of the diagonal %.3g, normal %.3g rad, tangent %.3g rad\n",
                k.name, e.position, e.diagonal, e.normal, e.tangent);
    EXPECT_LT(e.position, test::kBindPositionTolerance) << k.name;
    EXPECT_LT(e.normal, test::kBindAngleTolerance) << k.name;
    EXPECT_LT(e.tangent, test::kBindAngleTolerance) << k.name;
  }
}

TEST(BindPose, TheCheckSeesRestGeometryThatIsNotTheBindPose) {
  // What issue 24 found in the import: rest positions carrying a transform (here a quarter
  // turn about x) that the inverse binds fold back out. Skinning is the same at every pose,
  // but the stored geometry is not what the rest pose shows: the check must say so.
  Character c = make_bending_tube({.with_plane = false}).character;
  Mat4 turn = Mat4::Identity();
  turn.topLeftCorner<3, 3>() = rodrigues(Eigen::Vector3d::UnitX(), kPi / 2);
  for (auto& p : c.rest_positions) p = (turn.topLeftCorner<3, 3>() * p.cast<double>()).cast<float>();
  for (auto& n : c.rest_normals) n = (turn.topLeftCorner<3, 3>() * n.cast<double>()).cast<float>();
  compute_rest_tangents(c);
  for (auto& b : c.bones) b.inverse_bind = b.inverse_bind * turn.inverse();
  const test::BindPoseError e = test::bind_pose_error(c);
  EXPECT_GT(e.position, 0.1);
  EXPECT_GT(e.normal, 1.0);
}
