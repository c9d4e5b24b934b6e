// zhskin bake --augment and the perturb:S hold-out through the CLI: the augmented poses land
// in the bake file, fit accepts perturb:S (it ray-traces those poses), bad specs give
// one-line errors.
#include <gtest/gtest.h>

#include <algorithm>

#include "test_support.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;

namespace {

std::string tube_file() {
  TubeParams p;
  p.segments = 12;
  p.rings = 9;
  const std::string f = test::temp_dir() + "/aug_tube.zhchar";
  save_character(f, make_bending_tube(p).character);
  return f;
}

int lines(const std::string& s) { return int(std::count(s.begin(), s.end(), '\n')); }

}  // namespace

TEST(AugmentCli, BakeStoresAugmentedPosesAndFitTakesPerturbHoldout) {
  const std::string cli = test::cli_path();
  if (cli.empty()) GTEST_SKIP() << "zhskin CLI not built";
  const std::string dir = test::temp_dir(), tube = tube_file();
  const std::string bake = dir + "/aug.zhbake", model = dir + "/aug.zhmodel";
  auto r = test::run_command(cli + " bake " + tube + " --frames 40 --rays 64 --threads 2 --augment mix:10,perturb:6:0.1 -o " + bake);
  ASSERT_EQ(r.status, 0) << r.output;
  const Bake b = load_bake(bake);
  EXPECT_EQ(b.frame_count(), 56u);
  EXPECT_EQ(b.settings.augment.spec(), "mix:10:0.25,perturb:6:0.1");
  r = test::run_command(cli + " fit " + bake + " --holdout perturb:0.3 --threads 2 -o " + model);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("hold-out perturb:0.3"), std::string::npos) << r.output;
  r = test::run_command(cli + " fit " + bake + " --joints select --holdout half --threads 2 -o " + model);
  ASSERT_EQ(r.status, 0) << r.output;
}

TEST(AugmentCli, BadSpecsAreOneLineErrors) {
  const std::string cli = test::cli_path();
  if (cli.empty()) GTEST_SKIP() << "zhskin CLI not built";
  const std::string dir = test::temp_dir(), tube = tube_file();
  auto r = test::run_command(cli + " bake " + tube + " --frames 4 --rays 64 --augment wobble:3 -o " + dir + "/x.zhbake");
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("wobble:3"), std::string::npos) << r.output;
  EXPECT_EQ(lines(r.output), 1) << r.output;
  r = test::run_command(cli + " bake " + tube + " --frames 8 --rays 64 --augment none -o " + dir + "/p.zhbake");
  ASSERT_EQ(r.status, 0) << r.output;
  r = test::run_command(cli + " fit " + dir + "/p.zhbake --holdout perturb:9 -o " + dir + "/p.zhmodel");
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("perturb:S"), std::string::npos) << r.output;
  EXPECT_EQ(lines(r.output), 1) << r.output;
}
