// zhskin demo end to end on a small procedural character: every stage runs, its outputs
// exist and are sane, and a second run reuses the bake.
#include <gtest/gtest.h>

#include <filesystem>

#include "test_support.hpp"
#include "zhskin/bake.hpp"
#include "zhskin/character.hpp"

using namespace zhskin;
namespace fs = std::filesystem;

TEST(Demo, RunsEndToEndAndReusesTheBake) {
  const std::string cli = zhskin::test::cli_path(), dir = zhskin::test::temp_dir();
  if (!fs::exists(zhskin::test::blender_world("forest.exr"))) GTEST_SKIP() << "blender-data not installed";
  TubeParams p;
  p.segments = 12;
  p.rings = 9;
  save_character(dir + "/tube.zhchar", make_bending_tube(p).character);
  const std::string cmd = cli + " demo --character " + dir + "/tube.zhchar --frames 12 --rays 256 --holdout every:3 --out " +
                          dir + "/demo";
  auto r = zhskin::test::run_command(cmd);
  ASSERT_EQ(r.status, 0) << r.output;
  for (const char* f : {"lighting_sh.png", "bake_ambient.png", "tube.zhbake", "tube.zhmodel", "eval.json"})
    EXPECT_GT(fs::file_size(dir + "/demo/" + std::string(f)), 100u) << f;
  EXPECT_NE(r.output.find("== summary"), std::string::npos);
  EXPECT_NE(r.output.find("held-out error"), std::string::npos);
  EXPECT_NE(r.output.find("unshadowed"), std::string::npos) << "the eval table is missing";
  const Bake b = load_bake(dir + "/demo/tube.zhbake");
  EXPECT_EQ(b.frame_count(), 12u);

  r = zhskin::test::run_command(cmd);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("reused"), std::string::npos) << r.output;
}
