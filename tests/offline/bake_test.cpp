// The visibility bake against closed forms (hemisphere vectors, a closed cavity) and an
// independent Monte Carlo integrator; determinism across threads and resume.
#include "zhskin/offline/bake.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "test_support.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/raycast.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/procedural.hpp"
#include "zhskin/runtime/threads.hpp"

using namespace zhskin;

namespace {

constexpr double kPi = 3.14159265358979323846;

Tube small_tube(bool plane) {
  TubeParams p;
  p.segments = 16;
  p.rings = 13;
  p.clip_keys = 5;
  p.with_plane = plane;
  return make_bending_tube(p);
}

// c skinned at time t of its first clip, its ray scene, and the bake's ray offset (1e-4 of the
// rest pose's bounding-box diagonal).
struct PosedScene {
  PosedScene(const Character& c, double t) {
    Skinner skinner(c);
    skinner.skin_pose(sample_clip(c, c.clips[0], t), mesh);
    scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, c.triangles);
    offset = float(1e-4 * bounding_box(c.rest_positions).diagonal());
  }
  SkinnedMesh mesh;
  RayScene scene;
  float offset = 0;
};

BakeSettings settings(int frames, int rays) {
  BakeSettings s;
  s.frames = frames;
  s.rays = rays;
  return s;
}

ShVector coeffs(const float* v) {
  ShVector r;
  for (int i = 0; i < kShCoeffs; ++i) r(i) = v[i];
  return r;
}

std::string file_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

// Independent integrator: uniform random directions over the hemisphere of n, single rays.
ShVector monte_carlo_visibility(const SkinnedMesh& mesh, const RayScene& scene, std::size_t v, float offset,
                                int samples, bool cosine) {
  std::mt19937 rng(123);
  std::normal_distribution<double> g;
  const Eigen::Vector3d n = mesh.normal(v).cast<double>();
  const Eigen::Matrix3d F = mesh.frame(v).cast<double>();
  ShVector acc = ShVector::Zero();
  for (int k = 0; k < samples; ++k) {
    Vec3 s(g(rng), g(rng), g(rng));
    s.normalize();
    const double c = s.dot(n);
    if (c <= 0) continue;
    const Eigen::Vector3f o = mesh.position(v) + offset * mesh.normal(v);
    if (scene.occluded(o, s.cast<float>(), 0.0f, 1e30f)) continue;
    acc += sh_eval(F.transpose() * s) * (cosine ? c : 1.0);
  }
  return acc * (4 * kPi / samples);
}

}  // namespace

TEST(Bake, UnoccludedConvexVertexHasHemisphereVectors) {
  const Tube tube = small_tube(true);
  const BakeResult r = bake_visibility(tube.character, settings(1, 1024));
  ASSERT_EQ(r.bake.frame_count(), 1u);
  const ShVector v = coeffs(r.bake.vis(0, tube.top_centre()));
  const ShVector c = coeffs(r.bake.vis_cos(0, tube.top_centre()));
  ShVector hv = ShVector::Zero(), hc = ShVector::Zero();
  hv(0) = std::sqrt(kPi), hv(2) = std::sqrt(3 * kPi) / 2, hv(12) = -std::sqrt(7 * kPi) / 8;
  // Cosine-weighted: ∫_{z>0} z y_i: y0 -> √π/2, y2 -> √(π/3), y6 -> √(5π)/8, y12 -> 0.
  hc(0) = std::sqrt(kPi) / 2, hc(2) = std::sqrt(kPi / 3), hc(6) = std::sqrt(5 * kPi) / 8;
  EXPECT_NEAR(v(0), hv(0), 1e-5);  // midpoint rule exact in z for degree <= 1
  EXPECT_NEAR(v(2), hv(2), 1e-5);
  EXPECT_NEAR(c(0), hc(0), 1e-5);
  EXPECT_LT((v - hv).cwiseAbs().maxCoeff(), 1e-2) << v.transpose();  // horizon discontinuity: O(N^-1/2)
  EXPECT_LT((c - hc).cwiseAbs().maxCoeff(), 1e-2) << c.transpose();
}

TEST(Bake, ClosedCavitySeesNothing) {
  const CavityBox box = make_cavity_box(1.0, 0.5, 2);
  const BakeResult r = bake_visibility(box.character, settings(1, 256));
  for (int v : box.cavity_vertices)
    for (int i = 0; i < kShCoeffs; ++i) {
      ASSERT_EQ(r.bake.vis(0, v)[i], 0.0f) << "vertex " << v;
      ASSERT_EQ(r.bake.vis_cos(0, v)[i], 0.0f);
    }
  // The outer surface is convex: every outer vertex sees (at least) most of its hemisphere.
  for (int v : box.outer_vertices) EXPECT_GT(r.bake.vis(0, v)[0], 0.4 * std::sqrt(kPi));
}

TEST(Bake, BendingChangesOnlyVerticesNearTheJoint) {
  const Tube tube = small_tube(false);
  const BakeResult r = bake_visibility(tube.character, settings(5, 512));
  const std::size_t last = r.bake.frame_count() - 1;
  ASSERT_GT(r.bake.frames[last].time, 0.7 * tube.character.clips[0].duration);
  const double crook0 = r.bake.vis(0, tube.crook_inner())[0], crook1 = r.bake.vis(last, tube.crook_inner())[0];
  EXPECT_NEAR(crook0, std::sqrt(kPi), 1e-3);  // straight tube: convex, unoccluded
  EXPECT_LT(crook1, 0.85 * crook0);           // bent: the upper half shadows the crook
  for (int v : {tube.outer_lower(), tube.top_centre(), tube.bottom_centre()})
    for (int i = 0; i < kShCoeffs; ++i)
      EXPECT_NEAR(r.bake.vis(last, v)[i], r.bake.vis(0, v)[i], 1e-5) << "vertex " << v << " coeff " << i;
}

TEST(Bake, AgreesWithIndependentMonteCarlo) {
  const Tube tube = small_tube(true);
  const Character& c = tube.character;
  const PosedScene posed(c, c.clips[0].duration * 0.8);
  const SkinnedMesh& mesh = posed.mesh;
  const RayScene& scene = posed.scene;
  const float offset = posed.offset;
  std::vector<float> vis(mesh.count * kShCoeffs), vcos(mesh.count * kShCoeffs);
  bake_pose(mesh, scene, 4096, offset, 7, vis.data(), vcos.data());
  const int samples = 1 << 17;
  for (int v : {tube.crook_inner(), tube.outer_lower(), tube.side_vertex(2, 4)}) {
    const ShVector mc = monte_carlo_visibility(mesh, scene, v, offset, samples, false);
    const ShVector mcc = monte_carlo_visibility(mesh, scene, v, offset, samples, true);
    // Monte Carlo σ per coefficient <= 4π·max|y|/√samples ≈ 0.009; allow 4σ plus QMC error.
    EXPECT_LT((coeffs(&vis[v * kShCoeffs]) - mc).cwiseAbs().maxCoeff(), 0.04) << "vertex " << v;
    EXPECT_LT((coeffs(&vcos[v * kShCoeffs]) - mcc).cwiseAbs().maxCoeff(), 0.04) << "vertex " << v;
  }
}

TEST(Bake, ErrorFallsAtLeastAsFastAsInverseSqrtN) {
  const Tube tube = small_tube(true);
  const Character& c = tube.character;
  const PosedScene posed(c, c.clips[0].duration);
  const SkinnedMesh& mesh = posed.mesh;
  const RayScene& scene = posed.scene;
  const float offset = posed.offset;
  auto bake_n = [&](int n) {
    std::vector<float> v(mesh.count * kShCoeffs);
    bake_pose(mesh, scene, n, offset, 1, v.data(), nullptr);
    return v;
  };
  const auto ref = bake_n(16384);
  auto rms = [&](const std::vector<float>& v) {
    double s = 0;
    for (std::size_t i = 0; i < v.size(); ++i) s += (v[i] - ref[i]) * (v[i] - ref[i]);
    return std::sqrt(s / v.size());
  };
  const double e64 = rms(bake_n(64)), e256 = rms(bake_n(256)), e1024 = rms(bake_n(1024));
  std::printf("RMS error vs 16k rays: N=64 %.4g, N=256 %.4g, N=1024 %.4g\n", e64, e256, e1024);
  EXPECT_GT(e64 / e256, 2.0 * 0.8);  // N^-1/2 predicts a factor 2 per 4x rays
  EXPECT_GT(e256 / e1024, 2.0 * 0.8);
  EXPECT_GT(e64 / e1024, 4.0);
}

// Clip frames at 256 rays, then 3 perturbed poses at 64 (--augment-rays).
BakeSettings augmented_settings() {
  BakeSettings s = settings(4, 256);
  s.augment = parse_bake_augment("perturb:3:0.3");
  s.augment_rays = 64;
  return s;
}

TEST(Bake, IdenticalForAnyThreadCount) {
  const Tube tube = small_tube(true);
  const std::string dir = zhskin::test::temp_dir();
  // Several frames are baked at once (one per thread): 1, 2 and 3 threads, clip frames
  // and augmented poses at their own ray counts, must give the same bytes.
  BakeResult one;
  for (int threads : {1, 2, 3}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    const BakeResult r = bake_visibility(tube.character, augmented_settings());
    const std::string path = dir + "/t" + std::to_string(threads) + ".zhbake";
    save_bake(path, r.bake);
    if (threads == 1) one = r;
    else EXPECT_EQ(file_bytes(dir + "/t1.zhbake"), file_bytes(path)) << threads << " threads";
  }
  // The file round-trips.
  const Bake back = load_bake(dir + "/t1.zhbake");
  EXPECT_EQ(back.visibility, one.bake.visibility);
  EXPECT_EQ(back.features, one.bake.features);
  EXPECT_EQ(back.frames.size(), 7u);
  save_bake(dir + "/t4.zhbake", back);
  EXPECT_EQ(file_bytes(dir + "/t1.zhbake"), file_bytes(dir + "/t4.zhbake"));
}

TEST(Bake, EveryFrameIsWhatBakePoseGivesItAlone) {
  const Tube tube = small_tube(true);
  const BakeResult r = bake_visibility(tube.character, augmented_settings());
  const Bake& b = r.bake;
  ASSERT_EQ(b.frame_count(), 7u);
  const float offset = float(1e-4 * bounding_box(tube.character.rest_positions).diagonal());
  const std::size_t row = b.vertex_count() * kShCoeffs;
  Skinner skinner(tube.character);
  for (std::size_t f = 0; f < b.frame_count(); ++f) {
    SkinnedMesh mesh;
    skinner.skin_pose(b.poses[f], mesh);
    RayScene scene(bake_scene_options());
    scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, tube.character.triangles);
    std::vector<float> vis(row), vcos(row);
    bake_pose(mesh, scene, b.settings.rays_for(b.frames[f]), offset, b.settings.seed, vis.data(), vcos.data());
    EXPECT_EQ(vis, std::vector<float>(b.vis(f, 0), b.vis(f, 0) + row)) << "frame " << f;
    if (f < b.cos_frame_count())  // the clip frames only
      EXPECT_EQ(vcos, std::vector<float>(b.vis_cos(f, 0), b.vis_cos(f, 0) + row)) << "frame " << f;
  }
}

TEST(Bake, StopAndResumeIsBitIdentical) {
  const Tube tube = small_tube(true);
  const std::string dir = zhskin::test::temp_dir();
  const BakeResult full = bake_visibility(tube.character, settings(6, 256));
  save_bake(dir + "/full.zhbake", full.bake);

  BakeRun run;
  run.checkpoint = dir + "/part.partial";
  run.on_frame = [](std::size_t done, std::size_t) { return done < 2; };
  const BakeResult stopped = bake_visibility(tube.character, settings(6, 256), run);
  EXPECT_FALSE(stopped.complete);
  // A torn record at the end (a kill mid-write) is cut off on resume.
  { std::ofstream(run.checkpoint, std::ios::binary | std::ios::app) << std::string(1000, '\x5a'); }
  run.on_frame = nullptr;
  run.resume = true;
  const BakeResult resumed = bake_visibility(tube.character, settings(6, 256), run);
  EXPECT_TRUE(resumed.complete);
  EXPECT_EQ(resumed.resumed_frames, 2u);
  save_bake(dir + "/resumed.zhbake", resumed.bake);
  EXPECT_EQ(file_bytes(dir + "/full.zhbake"), file_bytes(dir + "/resumed.zhbake"));

  // Resuming with other settings is refused, other augmented-pose rays included.
  EXPECT_THROW(bake_visibility(tube.character, settings(6, 512), run), Error);
  BakeSettings other = settings(6, 256);
  other.augment_rays = 128;
  EXPECT_THROW(bake_visibility(tube.character, other, run), Error);
}

TEST(Bake, StopAndResumeWithSyntheticPosesIsBitIdenticalAndTheirRecordsHoldNoCosineBlock) {
  const Tube tube = small_tube(true);
  const std::string dir = zhskin::test::temp_dir();
  const BakeResult full = bake_visibility(tube.character, augmented_settings());  // 4 clip frames + 3 poses
  save_bake(dir + "/aug_full.zhbake", full.bake);
  BakeRun run;
  run.checkpoint = dir + "/aug.partial";
  const ThreadLimit serial(1);  // one frame at a time: a stop after `stop_at` frames leaves exactly those
  std::size_t stop_at = 0;
  run.on_frame = [&](std::size_t done, std::size_t) { return done < stop_at; };
  for (stop_at = 1; stop_at <= 6; stop_at += 5) {  // one clip frame, then every frame but one
    run.resume = stop_at > 1;
    EXPECT_FALSE(bake_visibility(tube.character, augmented_settings(), run).complete);
  }
  // The records: features (8 bytes each), the visibility and, for a clip frame only, the
  // cosine-weighted block (16 floats per vertex each), a frame index and a checksum.
  const std::size_t nv = full.bake.vertex_count(), fw = full.bake.feature_spec.size();
  const std::size_t clip = 4 + fw * 8 + 2 * nv * 64 + 8, pose = 4 + fw * 8 + nv * 64 + 8;
  EXPECT_EQ(file_bytes(run.checkpoint).size(), 8 + 4 + 8 * 4 + 4 * clip + 2 * pose);
  run.on_frame = nullptr;
  run.resume = true;
  const BakeResult resumed = bake_visibility(tube.character, augmented_settings(), run);
  EXPECT_EQ(resumed.resumed_frames, 6u);
  save_bake(dir + "/aug_resumed.zhbake", resumed.bake);
  EXPECT_EQ(file_bytes(dir + "/aug_full.zhbake"), file_bytes(dir + "/aug_resumed.zhbake"));
}

TEST(Bake, BadSettingsAndFiles) {
  const Tube tube = small_tube(false);
  BakeSettings s = settings(2, 256);
  s.animations = {"no_such_clip"};
  try {
    bake_visibility(tube.character, s);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bend"), std::string::npos) << e.what();  // lists the clips
  }
  EXPECT_THROW(bake_visibility(tube.character, settings(0, 256)), Error);
  EXPECT_THROW(bake_visibility(tube.character, settings(2, 33)), Error);

  const std::string dir = zhskin::test::temp_dir();
  const BakeResult r = bake_visibility(tube.character, settings(2, 64));
  save_bake(dir + "/good.zhbake", r.bake);
  const std::string bytes = file_bytes(dir + "/good.zhbake");
  auto write = [&](const std::string& name, const std::string& b) {
    std::ofstream(dir + "/" + name, std::ios::binary) << b;
    return dir + "/" + name;
  };
  std::string flipped = bytes;
  flipped[bytes.size() / 2] ^= 0x10;
  std::string wrong_magic = bytes;
  wrong_magic[0] = 'X';
  std::string wrong_version = bytes;
  wrong_version[8] = 99;
  for (const std::string& p :
       {write("truncated.zhbake", bytes.substr(0, bytes.size() / 2)), write("flipped.zhbake", flipped),
        write("magic.zhbake", wrong_magic), write("version.zhbake", wrong_version), write("empty.zhbake", ""),
        dir + "/missing.zhbake"}) {
    try {
      load_bake(p);
      FAIL() << p;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
    }
  }
}
