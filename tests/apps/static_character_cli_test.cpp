// Static characters end to end (issue 20 item 2): a procedural mesh with no joints at all, a
// cube hovering 1 cm over a ground plate, written as an OBJ, goes through info, bake, fit, eval,
// shade, render, view and demo from the CLI. Each stage exits 0 with at most one warning line;
// the baked visibility is checked against what the geometry implies (the cube's top sees the
// whole upper hemisphere, v_00 = √π; its bottom faces the plate, v_00 ≈ 0) and the model is that
// one pose's visibility (the constant model reproduces the bake).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "test_support.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/sh_axes.hpp"

using zhskin::test::cli_path;
using zhskin::test::run_command;

namespace {

namespace fs = std::filesystem;

std::string shq(const std::string& s) { return "'" + s + "'"; }

// A unit cube over [-0.5, 0.5]² × [0.01, 1.01] (z up) above a 6 × 6 plate at z = 0, split into
// 8 × 8 quads so the plate has vertices near the cube. Flat normals, one vertex per face corner.
std::string write_scene(const std::string& dir) {
  const std::string path = dir + "/cube_on_plate.obj";
  std::ofstream f(path);
  f << "# cube over a plate (tests/apps/static_character_cli_test.cpp)\n";
  int v = 0;
  const auto quad = [&](const double (&p)[4][3], const double (&n)[3]) {
    for (const auto& q : p) f << "v " << q[0] << ' ' << q[1] << ' ' << q[2] << '\n';
    f << "vn " << n[0] << ' ' << n[1] << ' ' << n[2] << '\n';
    static int normal = 0;
    ++normal;
    f << "f";
    for (int k = 1; k <= 4; ++k) f << ' ' << v + k << "//" << normal;
    f << '\n';
    v += 4;
  };
  const double z0 = 0.01, z1 = 1.01;
  quad({{-.5, -.5, z1}, {.5, -.5, z1}, {.5, .5, z1}, {-.5, .5, z1}}, {0, 0, 1});     // top
  quad({{-.5, -.5, z0}, {-.5, .5, z0}, {.5, .5, z0}, {.5, -.5, z0}}, {0, 0, -1});    // bottom
  quad({{-.5, -.5, z0}, {.5, -.5, z0}, {.5, -.5, z1}, {-.5, -.5, z1}}, {0, -1, 0});  // sides
  quad({{.5, .5, z0}, {-.5, .5, z0}, {-.5, .5, z1}, {.5, .5, z1}}, {0, 1, 0});
  quad({{.5, -.5, z0}, {.5, .5, z0}, {.5, .5, z1}, {.5, -.5, z1}}, {1, 0, 0});
  quad({{-.5, .5, z0}, {-.5, -.5, z0}, {-.5, -.5, z1}, {-.5, .5, z1}}, {-1, 0, 0});
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) {
      const double x0 = -3 + 0.75 * i, y0 = -3 + 0.75 * j, x1 = x0 + 0.75, y1 = y0 + 0.75;
      quad({{x0, y0, 0}, {x1, y0, 0}, {x1, y1, 0}, {x0, y1, 0}}, {0, 0, 1});
    }
  return path;
}

int warning_lines(const std::string& out) {
  int n = 0;
  for (std::size_t p = out.find("warning"); p != std::string::npos; p = out.find("warning", p + 1)) ++n;
  return n;
}

struct StaticScene : ::testing::Test {
  static void SetUpTestSuite() {
    dir = zhskin::test::temp_dir() + "/static";
    fs::create_directories(dir);
    obj = write_scene(dir);
  }
  static inline std::string dir, obj;
  static zhskin::test::CommandResult cli(const std::string& args) {
    return run_command(shq(cli_path()) + " " + args + " 2>&1");
  }
};

TEST_F(StaticScene, EveryCommandWorksAndTheModelIsTheBakedPose) {
  ASSERT_FALSE(cli_path().empty());
  const std::string bake = dir + "/s.zhbake", model = dir + "/s.zhmodel";

  auto r = cli("info " + shq(obj));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("moving joints: 0"), std::string::npos) << r.output;

  // Bake with the shipped synthetic-pose default: skipped, with one warning line.
  r = cli("bake " + shq(obj) + " --frames 4 --rays 256 -o " + shq(bake));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(warning_lines(r.output), 1) << r.output;
  EXPECT_NE(r.output.find("static"), std::string::npos) << r.output;

  const zhskin::Bake b = zhskin::load_bake(bake);
  ASSERT_GE(b.frame_count(), 1u);
  // The geometry's answer, independent of the bake: the top face sees the upper hemisphere
  // (∫_H Y_00 = 2π / (2√π) = √π); the bottom face looks at the plate 1 cm away (≈ 0).
  int top = 0, bottom = 0;
  for (std::size_t i = 0; i < b.vertex_count(); ++i) {
    const zhskin::Vec3f p = b.character.rest_positions[i], n = b.character.rest_normals[i];
    const float v0 = b.vis(0, i)[0];
    if (std::abs(p.z() - 1.01f) < 1e-4f && n.z() > 0.99f) {
      EXPECT_NEAR(v0, std::sqrt(M_PI), 0.02) << "top vertex " << i;
      ++top;
    }
    if (std::abs(p.z() - 0.01f) < 1e-4f && n.z() < -0.99f) {
      EXPECT_LT(v0, 0.1 * std::sqrt(M_PI)) << "bottom vertex " << i;
      ++bottom;
    }
  }
  EXPECT_EQ(top, 4);
  EXPECT_EQ(bottom, 4);

  r = cli("fit " + shq(bake) + " -o " + shq(model));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_LE(warning_lines(r.output), 1) << r.output;
  const zhskin::PoseModel m = zhskin::load_model(model);
  std::vector<float> sh;
  ASSERT_EQ(m.feature_count(), b.feature_spec.size());
  m.synthesize_sh(std::vector<double>(b.frame_features(0), b.frame_features(0) + m.feature_count()), sh);
  ASSERT_EQ(sh.size(), b.vertex_count() * 16);
  double worst = 0;
  for (std::size_t i = 0; i < b.vertex_count(); ++i)
    for (int k = 0; k < 16; ++k) worst = std::max(worst, double(std::abs(sh[i * 16 + k] - b.vis(0, i)[k])));
  // The constant model is the baked pose up to its storage's rounding: float16 2^-11 relative;
  // int8 (the shipped storage) half a step s/2 of each block row's zonal values, which the band
  // matrices Y_l(U) take back to SH: at most s/2 times their largest row sum of |entries|.
  double bound = 2e-3;
  if (m.storage == zhskin::CoefficientStorage::i8) {
    const zhskin::ShZonalAxes& B = zhskin::sh_zonal_axes();
    const double gain = std::max({1.0, B.band2.cwiseAbs().rowwise().sum().maxCoeff(),
                                  B.band3.cwiseAbs().rowwise().sum().maxCoeff()});
    const double s = *std::max_element(m.coefficient_scales.begin(), m.coefficient_scales.end());
    bound = 0.5 * s * gain * (1 + 1e-3) + 1e-6;
  }
  EXPECT_LT(worst, bound) << "the constant model is the baked pose (" << zhskin::coefficient_storage_name(m.storage)
                          << " storage)";

  const std::string json = dir + "/eval.json";
  r = cli("eval " + shq(model) + " --bake " + shq(bake) + " --rays 64 --frames 1 --modes none --json " + shq(json));
  ASSERT_EQ(r.status, 0) << r.output;
  std::ifstream jf(json);
  const nlohmann::json j = nlohmann::json::parse(jf);
  ASSERT_TRUE(j["methods"].contains("model")) << j.dump();
  EXPECT_LT(j["methods"]["model"]["visibility_error"]["mean"].get<double>(), 1e-2);

  r = cli("shade " + shq(model) + " --time 0 -o " + shq(dir + "/s.csv"));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_GT(fs::file_size(dir + "/s.csv"), 0u);

  r = cli("render " + shq(model) + " --software --width 96 --height 96 -o " + shq(dir + "/s.png"));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(fs::exists(dir + "/s.png"));

  if (run_command("command -v xvfb-run").status == 0) {
    r = run_command("xvfb-run -a -s '-screen 0 800x600x24' " + shq(cli_path()) + " view " + shq(model) +
                    " --width 640 --height 400 --frames 3 --screenshot " + shq(dir + "/view.png") + " 2>&1");
    ASSERT_EQ(r.status, 0) << r.output;
    EXPECT_TRUE(fs::exists(dir + "/view.png"));
  }

  r = cli("demo --character " + shq(obj) + " --out " + shq(dir + "/demo") +
          " --frames 4 --rays 64 --eval-rays 32 --eval-frames 1 --picture-rays 32 --animation-frames 2 --no-bench");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(fs::exists(dir + "/demo/eval.json")) << r.output;
}

}  // namespace
