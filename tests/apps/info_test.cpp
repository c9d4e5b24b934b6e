// `zhskin info` on the X test models, a runtime character file and bad input.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <set>

#include "test_support.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/procedural.hpp"

using zhskin::test::cli_path;
using zhskin::test::run_command;

namespace {
std::string quoted(const std::string& s) { return "'" + s + "'"; }
}  // namespace

TEST(InfoCli, DefaultCharacter) {
  ASSERT_FALSE(cli_path().empty());
  const auto r = run_command(quoted(cli_path()) + " info " + quoted(zhskin::test::assimp_model("X/BCN_Epileptic.X")));
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("bones:       54"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("Epileptisch"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("15378 raw"), std::string::npos) << r.output;
}

TEST(InfoCli, DefaultCharacterBoxIsTheBindPose) {
  // Issue 24: the box is the bind pose's, standing along +y (diagonal 1.9438 from skinning
  // at the bind pose), not the mesh frames' (along z, diagonal 2.1355).
  const auto r = run_command(quoted(cli_path()) + " info --json " + quoted(zhskin::test::assimp_model("X/BCN_Epileptic.X")));
  ASSERT_EQ(r.status, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  double size[3], d2 = 0;
  for (int k = 0; k < 3; ++k) {
    size[k] = j["bbox_max"][k].get<double>() - j["bbox_min"][k].get<double>();
    d2 += size[k] * size[k];
  }
  EXPECT_NEAR(std::sqrt(d2), 1.9438, 1e-3);
  EXPECT_GT(size[1], 2 * size[0]);
  EXPECT_GT(size[1], 2 * size[2]);
  const auto t = run_command(quoted(cli_path()) + " info " + quoted(zhskin::test::assimp_model("X/BCN_Epileptic.X")));
  EXPECT_NE(t.output.find("(diagonal 1.94379)"), std::string::npos) << t.output;
}

TEST(InfoCli, TestwusonJson) {
  ASSERT_FALSE(cli_path().empty());
  const auto r = run_command(quoted(cli_path()) + " info --json " + quoted(zhskin::test::assimp_model("X/Testwuson.X")));
  ASSERT_EQ(r.status, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  EXPECT_GT(j["bones"].get<int>(), 0);
  std::set<std::string> names;
  for (const auto& a : j["animations"]) {
    names.insert(a["name"].get<std::string>());
    EXPECT_GE(a["duration_s"].get<double>(), 0.0);
    EXPECT_GT(a["keys"].get<int>(), 0);
  }
  EXPECT_EQ(names, (std::set<std::string>{"Wuson_Run", "Wuson_Walk", "Wuson_Bind"}));
  // The same in text form names the bones count and the clips.
  const auto t = run_command(quoted(cli_path()) + " info " + quoted(zhskin::test::assimp_model("X/Testwuson.X")));
  ASSERT_EQ(t.status, 0) << t.output;
  EXPECT_NE(t.output.find("bones:       " + std::to_string(j["bones"].get<int>())), std::string::npos) << t.output;
  for (const auto& n : names) EXPECT_NE(t.output.find("  " + n + ":"), std::string::npos) << t.output;
}

TEST(InfoCli, RuntimeCharacterFile) {
  ASSERT_FALSE(cli_path().empty());
  const std::string p = zhskin::test::temp_dir() + "/tube.zhchar";
  zhskin::save_character(p, zhskin::make_bending_tube({.segments = 6, .rings = 5}).character);
  const auto r = run_command(quoted(cli_path()) + " info --json " + quoted(p));
  ASSERT_EQ(r.status, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  EXPECT_EQ(j["format"], "zhskin character");
  EXPECT_EQ(j["joints"].get<int>(), 2);
  EXPECT_EQ(j["moving_joints"], nlohmann::json::array({"bend"}));
  EXPECT_EQ(j["animations"][0]["name"], "bend");
}

TEST(InfoCli, BadFileIsOneLineErrorAndStatus1) {
  ASSERT_FALSE(cli_path().empty());
  const std::string missing = zhskin::test::temp_dir() + "/nothing_here.x";
  const auto r = run_command(quoted(cli_path()) + " info " + quoted(missing));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find(missing), std::string::npos) << r.output;
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
}
