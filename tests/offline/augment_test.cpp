// Training-pose augmentation and the perturb:S hold-out (bake_augment.cpp): poses stay in
// their documented ranges, hold-outs drop augmented poses of held-out frames, the bake
// file keeps every pose, and the perturb:S poses' visibility matches brute-force ray
// casting at those poses (reference skinning, every triangle tested, random directions).
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "test_support.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/holdout.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/offline/raycast.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;

namespace {

constexpr double kPi = 3.14159265358979323846;

Tube small_tube() {
  TubeParams p;
  p.segments = 12;
  p.rings = 9;
  p.clip_keys = 5;
  return make_bending_tube(p);
}

BakeSettings settings(int frames, int rays, const std::string& augment) {
  BakeSettings s;
  s.frames = frames;
  s.rays = rays;
  s.augment = parse_bake_augment(augment);
  return s;
}

// Signed bend angle of the tube's joint 1 about +x relative to its bind rotation, and how
// far its rotation axis is from ±x (0 for a pure x rotation).
struct XAngle {
  double angle, off_axis;
};
XAngle x_angle(const Character& c, const Pose& p) {
  const Quat rel = c.joints[1].bind_local.rotation.conjugate() * p[1].rotation;
  const Eigen::AngleAxisd aa(rel);
  const double a = aa.angle() * (aa.axis().x() >= 0 ? 1 : -1);
  return {std::remainder(a, 2 * kPi), aa.angle() < 1e-9 ? 0.0 : 1 - std::abs(aa.axis().x())};
}

// Möller-Trumbore against every triangle: is the ray o + t s (t > 0) blocked?
bool blocked(const SkinnedMeshD& m, const std::vector<std::uint32_t>& tri, const Eigen::Vector3d& o,
             const Eigen::Vector3d& s) {
  for (std::size_t i = 0; i < tri.size(); i += 3) {
    const Eigen::Vector3d &a = m.positions[tri[i]], &b = m.positions[tri[i + 1]], &c = m.positions[tri[i + 2]];
    const Eigen::Vector3d e1 = b - a, e2 = c - a, h = s.cross(e2);
    const double det = e1.dot(h);
    if (std::abs(det) < 1e-14) continue;
    const Eigen::Vector3d q = o - a;
    const double u = q.dot(h) / det;
    if (u < 0 || u > 1) continue;
    const Eigen::Vector3d r = q.cross(e1);
    const double v = s.dot(r) / det;
    if (v < 0 || u + v > 1) continue;
    if (e2.dot(r) / det > 0) return true;
  }
  return false;
}

}  // namespace

TEST(Augment, SpecsParseAndRejectNonsense) {
  EXPECT_EQ(parse_bake_augment("none").spec(), "none");
  const BakeAugment a = parse_bake_augment("blend:10,mix:20:0.5,perturb:30:0.1");
  EXPECT_EQ(a.blend, 10);
  EXPECT_EQ(a.mix, 20);
  EXPECT_EQ(a.perturb, 30);
  EXPECT_DOUBLE_EQ(a.mix_extend, 0.5);
  EXPECT_DOUBLE_EQ(a.perturb_radians, 0.1);
  EXPECT_EQ(parse_bake_augment(a.spec()).spec(), a.spec());
  const BakeAugment s = parse_bake_augment("box:7,shuffle:5,perturb:3:0.5");
  EXPECT_EQ(s.shuffle, 5);
  EXPECT_EQ(s.box, 7);
  EXPECT_DOUBLE_EQ(s.perturb_radians, 0.5);
  EXPECT_EQ(s.spec(), "perturb:3:0.5,shuffle:5,box:7");
  for (const char* bad : {"mix", "mix:x", "blend:3:0.1", "perturb:5:9", "jitter:4", "mix:4,,", "mix:-1", "box:3:0.1",
                          "shuffle:", "shuffle:2:1"})
    EXPECT_NE(test::expect_error([&] { parse_bake_augment(bad); }), "") << bad;
}

TEST(Augment, PosesStayWithinTheDocumentedRanges) {
  const Tube tube = small_tube();
  Bake b;
  b.character = tube.character;
  b.settings = resolve_bake_settings(b.character, settings(12, 64, "blend:40,mix:60:0.25,perturb:60:0.3"));
  b.feature_spec.joints = moving_joints(b.character, b.settings.animations);
  ASSERT_EQ(b.feature_spec.joints, std::vector<int>{1});
  plan_bake_poses(b);
  ASSERT_EQ(b.frames.size(), 12u + 40 + 60 + 60);
  ASSERT_EQ(b.poses.size(), b.frames.size());
  int counts[4] = {};
  for (std::size_t f = 12; f < b.frames.size(); ++f) {
    const BakeFrame& fr = b.frames[f];
    ASSERT_FALSE(fr.is_clip());
    ASSERT_LT(fr.source[0], 12u);
    ASSERT_LT(fr.source[1], 12u);
    counts[int(fr.kind)]++;
    const XAngle a = x_angle(b.character, b.poses[fr.source[0]]), c = x_angle(b.character, b.poses[fr.source[1]]);
    const XAngle p = x_angle(b.character, b.poses[f]);
    const double lo = std::min(a.angle, c.angle), hi = std::max(a.angle, c.angle);
    if (fr.kind == BakePoseKind::blend) {
      EXPECT_NE(fr.source[0], fr.source[1]);
      EXPECT_LT(p.off_axis, 1e-9);
      EXPECT_GE(p.angle, lo - 1e-9);
      EXPECT_LE(p.angle, hi + 1e-9);
    } else if (fr.kind == BakePoseKind::mix) {
      EXPECT_NE(fr.source[0], fr.source[1]);
      EXPECT_LT(p.off_axis, 1e-9);
      EXPECT_GE(p.angle, lo - 0.25 * (hi - lo) - 1e-9);
      EXPECT_LE(p.angle, hi + 0.25 * (hi - lo) + 1e-9);
    } else {
      ASSERT_EQ(fr.kind, BakePoseKind::perturb);
      EXPECT_EQ(fr.source[0], fr.source[1]);
      const Quat delta = b.poses[fr.source[0]][1].rotation.conjugate() * b.poses[f][1].rotation;
      EXPECT_LE(Eigen::AngleAxisd(delta).angle(), 0.3 + 1e-9);
      EXPECT_TRUE(b.poses[f][0].rotation.isApprox(b.poses[fr.source[0]][0].rotation));  // joint 0 does not move
    }
  }
  EXPECT_EQ(counts[int(BakePoseKind::blend)], 40);
  EXPECT_EQ(counts[int(BakePoseKind::mix)], 60);
  EXPECT_EQ(counts[int(BakePoseKind::perturb)], 60);
  // Mixes reach beyond the clip's own range somewhere (E = 0.25), blends never do.
  double clip_max = 0, mix_max = 0;
  for (std::size_t f = 0; f < b.frames.size(); ++f) {
    const double a = x_angle(b.character, b.poses[f]).angle;
    if (b.frames[f].is_clip()) clip_max = std::max(clip_max, std::abs(a));
    if (b.frames[f].kind == BakePoseKind::mix) mix_max = std::max(mix_max, std::abs(a));
  }
  EXPECT_GT(mix_max, clip_max);
}

TEST(Augment, HoldoutsDropAugmentedPosesOfHeldOutFrames) {
  const Tube tube = small_tube();
  Bake b;
  b.character = tube.character;
  b.settings = resolve_bake_settings(b.character, settings(40, 64, "mix:100"));
  b.feature_spec.joints = moving_joints(b.character, b.settings.animations);
  plan_bake_poses(b);
  for (const char* spec : {"blocks:10", "half", "every:4", "none"}) {
    const Holdout h = make_holdout(b, spec);
    std::vector<bool> held(b.frames.size(), false), train(b.frames.size(), false);
    for (auto f : h.heldout) {
      held[f] = true;
      EXPECT_TRUE(b.frames[f].is_clip()) << spec;
    }
    for (auto f : h.training) train[f] = true;
    std::size_t augmented_training = 0;
    for (std::size_t f = 40; f < b.frames.size(); ++f) {
      const bool ok = !held[b.frames[f].source[0]] && !held[b.frames[f].source[1]];
      EXPECT_EQ(train[f], ok) << spec << " frame " << f;
      augmented_training += train[f];
    }
    if (std::string(spec) == "none") EXPECT_EQ(augmented_training, 100u);
    else EXPECT_GT(augmented_training, 5u) << spec;
  }
}

TEST(Augment, BakeFileKeepsPosesAndReadsVersion1) {
  tbb::global_control one(tbb::global_control::max_allowed_parallelism, 2);
  const Tube tube = small_tube();
  const Bake b = bake_visibility(tube.character, settings(4, 64, "mix:3,perturb:2")).bake;
  ASSERT_EQ(b.frame_count(), 9u);
  const std::string path = test::temp_dir() + "/aug.bake";
  save_bake(path, b);
  const Bake r = load_bake(path);
  ASSERT_EQ(r.frame_count(), b.frame_count());
  EXPECT_EQ(r.settings.augment.spec(), b.settings.augment.spec());
  for (std::size_t f = 0; f < b.frame_count(); ++f) {
    EXPECT_EQ(r.frames[f].kind, b.frames[f].kind);
    EXPECT_EQ(r.frames[f].source[0], b.frames[f].source[0]);
    for (std::size_t j = 0; j < b.poses[f].size(); ++j)
      EXPECT_TRUE(r.pose(f)[j].rotation.isApprox(b.poses[f][j].rotation, 1e-15));
  }
  EXPECT_EQ(r.visibility, b.visibility);
  // The features of every stored pose are the features of that pose.
  for (std::size_t f = 0; f < b.frame_count(); ++f) {
    const std::vector<double> x = pose_features(b.character, b.feature_spec, r.pose(f));
    for (std::size_t k = 0; k < x.size(); ++k) EXPECT_NEAR(x[k], r.frame_features(f)[k], 1e-12);
  }

  // A version-1 file (clip frames, no poses) written field by field as docs/formats.md had it.
  const Bake plain = bake_visibility(tube.character, settings(3, 64, "none")).bake;
  BinaryWriter w;
  w.put_header(kBakeMagic, 1);
  const BakeSettings& s = plain.settings;
  w.put<std::int32_t>(s.frames);
  w.put<std::int32_t>(s.rays);
  w.put(s.offset_fraction);
  w.put(s.seed);
  w.put<std::int32_t>(0);
  w.put<std::uint64_t>(s.animations.size());
  for (const auto& a : s.animations) w.put_string(a);
  write_character(w, plain.character);
  std::vector<std::int32_t> joints(plain.feature_spec.joints.begin(), plain.feature_spec.joints.end());
  w.put_vector(joints);
  w.put<std::int32_t>(0);
  w.put<std::uint64_t>(plain.frames.size());
  for (const BakeFrame& f : plain.frames) w.put(f.animation), w.put(f.index), w.put(f.time);
  w.put_vector(plain.features);
  w.put_vector(plain.visibility);
  w.put_vector(plain.visibility_cos);
  const std::string v1 = test::temp_dir() + "/v1.bake";
  write_checksummed_file_atomic(v1, w);
  const Bake old = load_bake(v1);
  ASSERT_EQ(old.frame_count(), 3u);
  EXPECT_EQ(old.visibility, plain.visibility);
  for (std::size_t f = 0; f < 3; ++f)
    EXPECT_TRUE(old.pose(f)[1].rotation.isApprox(plain.poses[f][1].rotation, 1e-12));
}

TEST(PerturbHoldout, MatchesBruteForceRayCastingAtThePerturbedPoses) {
  tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
  const Tube tube = small_tube();
  const Character& c = tube.character;
  const Bake plain = bake_visibility(c, settings(40, 1024, "none")).bake;
  const double S = 0.4;
  const Bake b = with_holdout_poses(plain, "perturb:0.4");
  const Holdout h = make_holdout(b, "perturb:0.4");
  const Holdout blocks = make_holdout(plain, "blocks:20");
  EXPECT_EQ(h.training, blocks.training);
  ASSERT_EQ(h.heldout.size(), blocks.heldout.size());
  const float offset = float(1e-4 * bounding_box(c.rest_positions).diagonal());
  std::mt19937 rng(99);
  std::normal_distribution<double> g;
  double err2 = 0, ref2 = 0, src_err2 = 0;
  for (std::size_t i = 0; i < h.heldout.size(); i += 5) {
    const std::uint32_t f = h.heldout[i];
    ASSERT_EQ(b.frames[f].kind, BakePoseKind::heldout_perturb);
    const std::uint32_t src = b.frames[f].source[0];
    EXPECT_EQ(src, blocks.heldout[i]);
    const Quat delta = b.poses[src][1].rotation.conjugate() * b.poses[f][1].rotation;
    EXPECT_LE(Eigen::AngleAxisd(delta).angle(), S + 1e-9);
    // Brute force: double-precision reference skinning, every triangle, 32768 random rays.
    const SkinnedMeshD m = skin_reference(c, pose_skinning_matrices(c, b.poses[f]));
    for (int v : {tube.crook_inner(), tube.side_vertex(3, 6), tube.side_vertex(5, 0), tube.outer_lower()}) {
      Eigen::Matrix3d F;
      F << m.tangents[v], m.bitangents[v], m.normals[v];
      const Eigen::Vector3d o = m.positions[v] + double(offset) * m.normals[v];
      ShVector acc = ShVector::Zero();
      const int n = 32768;
      for (int k = 0; k < n; ++k) {
        Eigen::Vector3d s(g(rng), g(rng), g(rng));
        s.normalize();
        if (s.dot(m.normals[v]) <= 0 || blocked(m, c.triangles, o, s)) continue;
        acc += sh_eval(F.transpose() * s);
      }
      acc *= 4 * kPi / n;
      for (int k = 0; k < kShCoeffs; ++k) {
        err2 += std::pow(b.vis(f, v)[k] - acc(k), 2);
        src_err2 += std::pow(b.vis(src, v)[k] - acc(k), 2);
        ref2 += acc(k) * acc(k);
      }
    }
  }
  // 32768 uniform random rays: a relative RMS noise of about 3 %.
  std::printf("perturbed poses vs brute force: relative RMS %.4f (their unperturbed frames: %.4f)\n",
              std::sqrt(err2 / ref2), std::sqrt(src_err2 / ref2));
  EXPECT_LT(std::sqrt(err2 / ref2), 0.045);
  EXPECT_GT(src_err2, 1.5 * err2);  // the perturbation is seen: the source frame's bake is further off
  EXPECT_NE(test::expect_error([&] { make_holdout(plain, "perturb:0.4"); }), "");
  EXPECT_NE(test::expect_error([&] { make_holdout(plain, "perturb:x"); }), "");
}

// ---- synthetic poses drawn from the bake's hold-out (METHOD.md §4) ------------------------

namespace {

// The tube bends linearly in time, so blocks:10 of 40 frames trains on bend angles up to
// frame 29's and holds out frames 30-39, whose angles no training frame reaches.
Bake synthetic_plan(const std::string& holdout, const std::string& augment) {
  const Tube tube = small_tube();
  Bake b;
  b.character = tube.character;
  BakeSettings s = settings(40, 64, augment);
  s.holdout = holdout;
  b.settings = resolve_bake_settings(b.character, s);
  b.feature_spec.joints = moving_joints(b.character, b.settings.animations);
  plan_bake_poses(b);
  return b;
}

}  // namespace

TEST(SyntheticPoses, ShuffleAndBoxUseTrainingFramesOnly) {
  const Bake b = synthetic_plan("blocks:10", "shuffle:50,box:80,perturb:20:0.1");
  const Holdout split = make_holdout(b, "blocks:10");
  std::vector<bool> held(b.frames.size(), false);
  for (auto f : split.heldout) held[f] = true;
  double train_max = 0;
  for (std::uint32_t f = 0; f < 40; ++f)
    if (!held[f]) train_max = std::max(train_max, x_angle(b.character, b.poses[f]).angle);
  ASSERT_LT(train_max + 0.05, x_angle(b.character, b.poses[39]).angle);
  int shuffles = 0, boxes = 0;
  double box_max = 0;
  for (std::size_t f = 40; f < b.frames.size(); ++f) {
    const BakeFrame& fr = b.frames[f];
    EXPECT_TRUE(fr.is_synthetic());
    EXPECT_FALSE(held[fr.source[0]]) << f;  // the rest of the pose comes from a training frame
    if (fr.kind == BakePoseKind::shuffle) {
      ++shuffles;
      // The moving joint's rotation is exactly one training frame's.
      bool from_training = false;
      for (std::uint32_t c = 0; c < 40; ++c)
        if (!held[c] && b.poses[c][1].rotation.coeffs() == b.poses[f][1].rotation.coeffs()) from_training = true;
      EXPECT_TRUE(from_training) << f;
    } else if (fr.kind == BakePoseKind::box) {
      ++boxes;
      const XAngle a = x_angle(b.character, b.poses[f]);
      EXPECT_LT(a.off_axis, 1e-9);  // the training frames' y and z ranges are empty
      EXPECT_GE(a.angle, -1e-9);
      EXPECT_LE(a.angle, train_max + 1e-9);
      box_max = std::max(box_max, a.angle);
    }
  }
  EXPECT_EQ(shuffles, 50);
  EXPECT_EQ(boxes, 80);
  EXPECT_GT(box_max, 0.9 * train_max);  // the box fills its range
  // Under hold-out none the box reaches the angles blocks:10 holds out.
  const Bake all = synthetic_plan("none", "box:80");
  double all_max = 0;
  for (std::size_t f = 40; f < all.frames.size(); ++f) all_max = std::max(all_max, x_angle(all.character, all.poses[f]).angle);
  EXPECT_GT(all_max, train_max + 0.05);
}

TEST(SyntheticPoses, OnlyTheBakesOwnHoldoutMayUseThem) {
  const Bake b = synthetic_plan("blocks:10", "shuffle:10,box:10");
  const Holdout h = make_holdout(b, "blocks:10");
  EXPECT_EQ(h.training.size(), 20u + 20u);
  EXPECT_EQ(h.clip_training.size(), 20u);
  for (const char* other : {"half", "blocks:20", "none"}) {
    const std::string e = test::expect_error([&] { make_holdout(b, other); });
    EXPECT_NE(e.find("blocks:10"), std::string::npos) << e;
  }
  // perturb poses name their source: another hold-out drops those whose source it holds out.
  const Bake p = synthetic_plan("blocks:10", "perturb:30");
  const Holdout half = make_holdout(p, "half");
  for (auto f : half.training)
    if (!p.frames[f].is_clip()) EXPECT_LT(p.frames[p.frames[f].source[0]].index, 20u);
}

TEST(SyntheticPoses, BakedAtTheirOwnRayCountWithoutCosineRows) {
  tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
  const Tube tube = small_tube();
  BakeSettings s = settings(6, 256, "shuffle:3,box:2");
  s.augment_rays = 64;
  s.holdout = "every:3";
  const Bake b = bake_visibility(tube.character, s).bake;
  ASSERT_EQ(b.frame_count(), 11u);
  EXPECT_EQ(b.cos_frame_count(), 6u);
  const std::size_t nv = b.vertex_count();
  const float offset = float(s.offset_fraction * bounding_box(tube.character.rest_positions).diagonal());
  Skinner skinner(tube.character);
  SkinnedMesh mesh;
  RayScene scene(bake_scene_options());  // the bake's own scenes
  for (std::size_t f : {std::size_t(2), std::size_t(7), std::size_t(10)}) {
    skinner.skin_pose(b.poses[f], mesh);
    scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, tube.character.triangles);
    std::vector<float> v(nv * kShCoeffs);
    bake_pose(mesh, scene, f < 6 ? 256 : 64, offset, s.seed, v.data(), nullptr);
    for (std::size_t i = 0; i < v.size(); ++i) ASSERT_EQ(v[i], b.visibility[f * nv * kShCoeffs + i]) << f;
  }
  // The file keeps the settings, the kinds and the cosine rows of the clip frames only.
  const std::string path = test::temp_dir() + "/synthetic.zhbake";
  save_bake(path, b);
  const Bake r = load_bake(path);
  EXPECT_EQ(r.settings.augment_rays, 64);
  EXPECT_EQ(r.settings.holdout, "every:3");
  EXPECT_EQ(r.settings.augment.spec(), "shuffle:3,box:2");
  EXPECT_EQ(r.visibility, b.visibility);
  EXPECT_EQ(r.visibility_cos, b.visibility_cos);
  for (std::size_t f = 0; f < b.frame_count(); ++f) EXPECT_EQ(r.frames[f].kind, b.frames[f].kind);
  // The clip-frame view drops them and keeps everything else.
  const Bake clips = without_synthetic_poses(r);
  EXPECT_EQ(clips.frame_count(), 6u);
  EXPECT_EQ(clips.cos_frame_count(), 6u);
  EXPECT_TRUE(std::equal(clips.visibility.begin(), clips.visibility.end(), r.visibility.begin()));
}
