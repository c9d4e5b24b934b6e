// `zhskin shade` on a hand-built tube model: its CSV and .npy output against the scalar
// double reference shade_reference (itself tested against quadrature), and bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>

#include "shading_cases.hpp"
#include "test_support.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/offline/eval.hpp"
#include "zhskin/offline/fit.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/lighting.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/offline/raycast.hpp"
#include "zhskin/runtime/shade_reference.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;
using zhskin::test::cli_path;
using zhskin::test::run_command;

namespace {

std::string shq(const std::string& s) { return "'" + s + "'"; }

PoseModel tube_model() {
  const Tube tube = make_bending_tube({.segments = 10, .rings = 7});
  PoseModel m;
  m.character = tube.character;
  m.feature_spec = {moving_joints(m.character), FeatureEncoding::axis_angle};
  m.lobes = 2;
  m.encoding = ZhAxisEncoding::kHemisphereXY;
  m.params_per_vertex = 11;
  const std::size_t nv = m.vertex_count(), F = m.feature_count();
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> U(-1, 1);
  for (std::size_t p = 0; p < nv; ++p) {
    m.feature_offsets.push_back(static_cast<std::uint32_t>(p * F));
    for (std::size_t j = 0; j < F; ++j) {
      m.feature_index.push_back(static_cast<std::uint16_t>(j));
      const bool constant = j + 1 == F;
      for (int q = 0; q < 11; ++q) {
        const bool g0 = q == 2;
        m.coefficients.push_back(float(constant ? (g0 ? 1.6 : 0.5 * U(rng)) : 0.1 * U(rng)));
      }
    }
  }
  m.feature_offsets.push_back(static_cast<std::uint32_t>(nv * F));
  return m;
}

struct Fixture {
  std::string dir = zhskin::test::temp_dir();
  std::string model_path = dir + "/tube.zhmodel";
  PoseModel model = tube_model();
  Fixture() { save_model(model_path, model); }
};

std::vector<Eigen::Vector3f> read_csv(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "r,g,b");
  std::vector<Eigen::Vector3f> out;
  while (std::getline(in, line)) {
    Eigen::Vector3f v;
    char c1, c2;
    std::istringstream ss(line);
    ss >> v.x() >> c1 >> v.y() >> c2 >> v.z();
    out.push_back(v);
  }
  return out;
}

std::vector<Eigen::Vector3f> read_npy(const std::string& path, std::size_t n) {
  const std::vector<std::uint8_t> b = read_file(path);
  EXPECT_EQ(std::memcmp(b.data(), "\x93NUMPY\x01\x00", 8), 0);
  const std::size_t hl = b[8] | (std::size_t(b[9]) << 8);
  const std::string header(b.begin() + 10, b.begin() + 10 + hl);
  EXPECT_NE(header.find("'<f4'"), std::string::npos) << header;
  EXPECT_NE(header.find("(" + std::to_string(n) + ", 3)"), std::string::npos) << header;
  EXPECT_EQ((10 + hl) % 64, 0u);
  EXPECT_EQ(b.size(), 10 + hl + n * 12);
  std::vector<Eigen::Vector3f> out(n);
  for (std::size_t i = 0; i < n; ++i) std::memcpy(out[i].data(), b.data() + 10 + hl + i * 12, 12);
  return out;
}

using zhskin::test::relative_error;

}  // namespace

TEST(ShadeCli, CsvAndNpyMatchReference) {
  ASSERT_FALSE(cli_path().empty());
  Fixture fx;
  const std::string env = zhskin::test::blender_world("forest.exr");
  const ShLighting L = project_environment(load_environment(env));
  const Character& c = fx.model.character;
  for (const std::string& brdf : {std::string("phong:8"), std::string("diffuse"), std::string("translucency:0.4")}) {
    const std::string csv = fx.dir + "/out.csv", npy = fx.dir + "/out.npy";
    const std::string args = " shade " + shq(fx.model_path) + " --time 0.6 --animation bend --env " + shq(env) +
                             " --brdf " + brdf + " --camera 0.8,-2.5,1.2,0,0,0.5";
    const auto r1 = run_command(shq(cli_path()) + args + " -o " + shq(csv));
    ASSERT_EQ(r1.status, 0) << r1.output;
    const auto r2 = run_command(shq(cli_path()) + args + " -o " + shq(npy));
    ASSERT_EQ(r2.status, 0) << r2.output;

    ShadeInput in;
    in.model = &fx.model;
    in.pose = sample_clip(c, c.clip("bend"), 0.6);
    in.lighting = L;
    in.camera.eye = Vec3(0.8, -2.5, 1.2);
    in.brdf = parse_brdf(brdf);
    const std::vector<Eigen::Vector3f> ref = shade_reference(in);
    EXPECT_LT(relative_error(read_csv(csv), ref), 1e-4) << brdf;
    EXPECT_LT(relative_error(read_npy(npy, ref.size()), ref), 1e-4) << brdf;
  }
}

TEST(ShadeCli, BadInput) {
  ASSERT_FALSE(cli_path().empty());
  Fixture fx;
  const std::string base = shq(cli_path()) + " shade " + shq(fx.model_path) + " --time 0.2 ";
  const auto expect_fail = [&](const std::string& args, const std::string& needle) {
    const auto r = run_command(base + args);
    EXPECT_NE(r.status, 0) << args;
    EXPECT_NE(r.output.find(needle), std::string::npos) << args << "\n" << r.output;
  };
  expect_fail("--animation nope -o " + shq(fx.dir + "/a.csv"), "nope");
  expect_fail("--brdf phong:-3 -o " + shq(fx.dir + "/a.csv"), "brdf");
  expect_fail("--camera 1,2,3 -o " + shq(fx.dir + "/a.csv"), "camera");
  expect_fail("-o " + shq(fx.dir + "/a.txt"), ".csv or .npy");
  // A corrupt model file: one byte flipped in the middle.
  std::vector<std::uint8_t> bytes = read_file(fx.model_path);
  bytes[bytes.size() / 2] ^= 0x5a;
  const std::string bad = fx.dir + "/bad.zhmodel";
  write_file_atomic(bad, bytes);
  const auto r = run_command(shq(cli_path()) + " shade " + shq(bad) + " --time 0 -o " + shq(fx.dir + "/b.csv"));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("bad.zhmodel"), std::string::npos) << r.output;
}

// A held-out frame of a baked and fitted tube (with its ground plane): `zhskin shade` (diffuse)
// against ray-traced ground truth (eval.hpp's ground_truth, 2048 fresh rays, SH lighting), beside
// the error of shading the bake's own SH visibility of that frame and of shading unshadowed.
TEST(ShadeCli, HeldOutFrameNearRayTracedTruth) {
  ASSERT_FALSE(cli_path().empty());
  const Tube tube = make_bending_tube({.segments = 16, .rings = 13});
  const Character& c = tube.character;
  BakeSettings bs;
  bs.frames = 40;
  bs.rays = 512;
  const Bake bake = bake_visibility(c, bs).bake;
  const PoseModel model = fit_model(bake, FitSettings{});
  ASSERT_FALSE(model.heldout_frames.empty());
  const std::string dir = zhskin::test::temp_dir(), path = dir + "/tube_fit.zhmodel", out = dir + "/held.npy";
  save_model(path, model);
  const std::uint32_t h = model.heldout_frames[model.heldout_frames.size() / 2];
  const double time = bake.frames[h].time;
  const std::string env = zhskin::test::blender_world("forest.exr");
  char tbuf[64];
  std::snprintf(tbuf, sizeof tbuf, "%.17g", time);
  const auto shade_cli = [&](const std::string& extra) {
    const auto r = run_command(shq(cli_path()) + " shade " + shq(path) + " --time " + tbuf +
                               " --animation bend --env " + shq(env) + " --brdf diffuse " + extra +
                               " --camera 0.8,-2.5,1.2,0,0,0.5 -o " + shq(out));
    EXPECT_EQ(r.status, 0) << r.output;
    return read_npy(out, c.vertex_count());
  };
  const std::vector<Eigen::Vector3f> fast = shade_cli(""), unshadowed = shade_cli("--no-shadows");

  const ShLighting L = project_environment(load_environment(env));
  SkinnedMesh mesh;
  Skinner(c).skin_pose(sample_clip(c, c.clip("bend"), time), mesh);
  RayScene scene;
  scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, c.triangles);
  const Vec3 eye(0.8, -2.5, 1.2);
  const TruthKernel kernels[1] = {phong_truth(1, BrdfAxis::kNormal)};  // diffuse
  TruthSettings ts;
  ts.rays = 2048;
  ts.offset = float(bs.offset_fraction * bounding_box(c.rest_positions).diagonal());
  const std::vector<Eigen::Vector3f> truth = ground_truth(mesh, scene, eye, kernels, &L, nullptr, ts).sh[0];
  ShShadeOp op;
  op.op = phong_operator(1);
  op.axis = BrdfAxis::kNormal;
  const std::vector<Eigen::Vector3f> baked =
      shade_sh_mesh(mesh, &bake.visibility[std::size_t(h) * c.vertex_count() * 16], L, eye, op);
  const auto rel_rms = [&](const std::vector<Eigen::Vector3f>& a) {
    double num = 0, den = 0;
    for (std::size_t i = 0; i < truth.size(); ++i) {
      num += (a[i] - truth[i]).squaredNorm();
      den += truth[i].squaredNorm();
    }
    return std::sqrt(num / den);
  };
  const double e_fast = rel_rms(fast), e_baked = rel_rms(baked), e_unshadowed = rel_rms(unshadowed);
  std::printf("held-out frame %u, diffuse: relative RMS vs ray tracing: zhskin shade %.4f, baked SH visibility "
              "%.4f, unshadowed %.4f\n",
              h, e_fast, e_baked, e_unshadowed);
  // The bound is the eval's own reported figure for this model: zhskin eval's diffuse shading
  // error of the model against ray-traced truth over its held-out frames (mean + 2 std, plus the
  // truth's Monte Carlo noise at this ray count).
  EvalSettings es;
  es.rays = 1024;
  const EvalReport rep = evaluate(model, double(model_file_bytes(path)) / 1e6, bake, load_environment(env), es);
  const auto zhc = std::find_if(rep.methods.begin(), rep.methods.end(), [](const MethodEval& m) { return m.name == "model"; });
  ASSERT_NE(zhc, rep.methods.end());
  ASSERT_TRUE(zhc->shading_sh[0].has_value());  // kEvalKernelNames[0] = phong_1, the diffuse kernel
  const double reported = zhc->shading_sh[0]->mean + 2 * zhc->shading_sh[0]->std + 0.01;
  std::printf("eval's reported model diffuse error: %.4f +- %.4f -> bound %.4f\n", zhc->shading_sh[0]->mean,
              zhc->shading_sh[0]->std, reported);
  EXPECT_LT(e_fast, reported);
  EXPECT_LT(e_fast, 0.25 * e_unshadowed);  // the synthesized shadows remove most of the unshadowed error
  EXPECT_LT(e_baked, e_fast);  // the order-4 bake itself is closer (the test sees the model's error)
  EXPECT_GT(e_fast, 0.0);
}
