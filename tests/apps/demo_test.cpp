// zhskin demo end to end on a small procedural character: every stage runs, its outputs
// exist and are sane (errors finite and below the unshadowed baseline's, pictures not blank),
// the report loads in headless Chromium with no missing image, and a second run reuses every
// stage and says so.
#include <gtest/gtest.h>

#include <algorithm>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>

#define STB_IMAGE_IMPLEMENTATION
#include <stb/stb_image.h>

#include "test_support.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;
namespace fs = std::filesystem;

namespace {

nlohmann::json read_json(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

// Loads `html` in headless Chromium and returns its DOM after the load event.
std::string chromium_dom(const std::string& html) {
  const auto r = test::run_command(
      "timeout 120 chromium --headless --no-sandbox --disable-gpu --disable-dev-shm-usage --dump-dom file://" +
      fs::absolute(html).string() + " 2>/dev/null");
  return r.status == 0 ? r.output : "";
}

bool have_chromium() { return test::run_command("command -v chromium >/dev/null").status == 0; }

}  // namespace

TEST(Demo, RunsEndToEndWritesAReportAndReusesEveryStage) {
  const std::string cli = test::cli_path(), dir = test::temp_dir();
  if (!fs::exists(test::blender_world("forest.exr"))) GTEST_SKIP() << "blender-data not installed";
  TubeParams p;
  p.segments = 12;
  p.rings = 9;
  save_character(dir + "/tube.zhchar", make_bending_tube(p).character);
  const std::string out = dir + "/demo";
  const std::string cmd = cli + " demo --character " + dir + "/tube.zhchar --frames 12 --rays 256 --holdout every:3 --augment shuffle:40,box:40 --augment-rays 64 " +
                          "--eval-rays 128 --eval-frames 2 --bench-seconds 0.05 --picture-rays 64 --animation-frames 3 --out " + out;
  auto r = test::run_command(cmd);
  ASSERT_EQ(r.status, 0) << r.output;
  for (const char* f : {"lighting_sh.png", "bake_ambient.png", "tube.zhbake", "tube.zhmodel", "eval.json", "bench.json",
                        "report.html"})
    EXPECT_GT(fs::file_size(out + "/" + std::string(f)), 100u) << f;
  EXPECT_NE(r.output.find("== summary"), std::string::npos);
  EXPECT_NE(r.output.find("held-out error"), std::string::npos);
  EXPECT_NE(r.output.find("paper: > 170 Hz"), std::string::npos) << "the bench line is missing";
  const Bake baked = load_bake(out + "/tube.zhbake");
  EXPECT_EQ(baked.frame_count(), 12u + 80u);  // the clip frames and the synthetic poses
  EXPECT_EQ(baked.settings.holdout, "every:3");
  EXPECT_GT(fs::file_size(out + "/tube.paper_linear.zhmodel"), 100u);
  EXPECT_TRUE(load_model(out + "/tube.zhmodel").is_pose_code());

  // Comparison pictures: two shown frames (eval traced 2) x three Phong exponents, plus
  // translucency, plus the hybrid mode against the full-map truth at the middle frame; each is
  // three panels wide and not one flat colour.
  std::vector<std::string> pictures;
  for (const auto& e : fs::directory_iterator(out + "/compare"))
    if (e.path().extension() == ".png") pictures.push_back(e.path().string());
  EXPECT_EQ(pictures.size(), 8u);
  EXPECT_EQ(std::count_if(pictures.begin(), pictures.end(),
                          [](const std::string& p) { return p.find("/hybrid_phong32_frame") != std::string::npos; }),
            1);
  for (const auto& png : pictures) {
    int w = 0, h = 0, n = 0;
    unsigned char* px = stbi_load(png.c_str(), &w, &h, &n, 3);
    ASSERT_NE(px, nullptr) << png;
    EXPECT_GT(w, 2 * h) << png;
    int lo = 255, hi = 0;
    for (int i = 0; i < w * h * 3; ++i) lo = std::min<int>(lo, px[i]), hi = std::max<int>(hi, px[i]);
    stbi_image_free(px);
    EXPECT_GT(hi - lo, 100) << png << " is nearly one colour";
  }
  EXPECT_TRUE(fs::exists(out + "/animation/frame_0002.png"));

  // Errors finite, and the model beats the unshadowed baseline against ray-traced truth.
  const nlohmann::json e = read_json(out + "/eval.json");
  const auto& m = e["methods"];
  for (const char* kernel : {"phong_1", "phong_32", "translucency"}) {
    const double ours = m["model"]["shading_error"]["sh"][kernel]["mean"].get<double>();
    const double flat = m["unshadowed"]["shading_error"]["sh"][kernel]["mean"].get<double>();
    EXPECT_TRUE(std::isfinite(ours)) << kernel;
    EXPECT_LT(ours, flat) << kernel;
  }
  const nlohmann::json b = read_json(out + "/bench.json");
  ASSERT_FALSE(b["cases"].empty());
  for (const auto& c : b["cases"]) EXPECT_GT(c["fps"].get<double>(), 0.0);

  // The report is self-contained: every image is inlined, and all of them decode.
  std::ifstream in(out + "/report.html");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string html = ss.str();
  EXPECT_EQ(html.find("src=\"file:"), std::string::npos);
  EXPECT_EQ(html.find("missing picture"), std::string::npos);
  EXPECT_NE(html.find("paper (2008)"), std::string::npos);
  if (have_chromium()) {
    const std::string dom = chromium_dom(out + "/report.html");
    std::smatch images, broken;
    ASSERT_TRUE(std::regex_search(dom, images, std::regex("data-images=\"([0-9]+)\""))) << "the page did not load";
    ASSERT_TRUE(std::regex_search(dom, broken, std::regex("data-broken-images=\"([0-9]+)\"")));
    EXPECT_GE(std::stoi(images[1]), 10);
    EXPECT_EQ(std::stoi(broken[1]), 0);
  } else {
    ADD_FAILURE() << "chromium is not installed (scripts/install-deps brings it)";
  }

  r = test::run_command(cmd);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("reused stages:   lighting, bake, ambient picture, fit, fit paper_linear, eval, animation, bench, 8 comparison pictures"),
            std::string::npos)
      << r.output;
}

TEST(Demo, RefusesAMissingCharacterWithOneLine) {
  const std::string dir = test::temp_dir();
  const auto r = test::run_command(test::cli_path() + " demo --character " + dir + "/nope.fbx --out " + dir + "/d");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.output.find("nope.fbx: does not exist"), std::string::npos) << r.output;
}
