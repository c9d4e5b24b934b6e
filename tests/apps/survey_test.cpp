// The fast subset of the character survey (docs/characters.md, "Survey"; issue 20, item 4):
// scripts/survey-characters on a few of Debian's assimp-testmodels with tiny demo settings.
// No silent failure: each file either completes `zhskin demo` or ends with one error line,
// and the outcomes the survey table records hold (a skinned file completes, a static one
// stops at the fit, a file assimp cannot parse says it is the importer's message).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "test_support.hpp"

namespace fs = std::filesystem;

namespace {

struct Row {
  std::string info, demo, seconds, reason;
};

std::map<std::string, Row> read_survey(const std::string& tsv) {
  std::map<std::string, Row> rows;
  std::ifstream in(tsv);
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, '\t')) f.push_back(cell);
    while (f.size() < 5) f.push_back("");
    rows[f[0]] = {f[1], f[2], f[3], f[4]};
  }
  return rows;
}

}  // namespace

TEST(Survey, FastSubsetOfTheTestModels) {
  if (!fs::exists(zhskin::test::blender_world("forest.exr"))) GTEST_SKIP() << "blender-data not installed";
  const std::string out = zhskin::test::temp_dir() + "/survey";
  const std::vector<std::string> files = {"X/anim_test.x", "glTF2/simple_skin/simple_skin.gltf", "SMD/triangle.smd",
                                          "MD5/SimpleCube.md5mesh", "Collada/library_animation_clips.dae",
                                          "MDL/MDL (HL1)/man01.mdl"};
  std::string cmd = "SURVEY_DEMO_ARGS='--frames 8 --rays 64 --holdout every:4 --augment shuffle:20,box:20 --augment-rays 32 "
                    "--eval-frames 1 --eval-rays 32 "
                    "--no-pictures --no-bench' SURVEY_TIMEOUT=120 " +
                    zhskin::test::source_dir() + "/scripts/survey-characters " + zhskin::test::cli_path() + " " + out;
  for (const auto& f : files) cmd += " '" + f + "'";
  const auto r = zhskin::test::run_command(cmd);
  ASSERT_EQ(r.status, 0) << r.output;
  const auto rows = read_survey(out + "/survey.tsv");
  ASSERT_EQ(rows.size(), files.size()) << r.output;
  for (const auto& [file, row] : rows) {
    SCOPED_TRACE(file);
    // Completes, or says why in one line: never a silent failure.
    EXPECT_TRUE(row.demo == "yes" ? row.reason.empty() : !row.reason.empty()) << row.demo << " / " << row.reason;
    EXPECT_EQ(row.reason.find('\n'), std::string::npos);
    EXPECT_EQ(row.reason.find("no error line"), std::string::npos) << row.reason;
  }
  EXPECT_EQ(rows.at("X/anim_test.x").demo, "yes") << rows.at("X/anim_test.x").reason;
  EXPECT_NE(rows.at("X/anim_test.x").info.find("462 vertices, 4 joints, 2 bones, 1 moving; clips `cylinder_test` 1 s"),
            std::string::npos)
      << rows.at("X/anim_test.x").info;
  EXPECT_EQ(rows.at("glTF2/simple_skin/simple_skin.gltf").demo, "yes") << rows.at("glTF2/simple_skin/simple_skin.gltf").reason;
  // Static characters (no moving joints) complete with the constant model.
  for (const char* f : {"SMD/triangle.smd", "MD5/SimpleCube.md5mesh"}) EXPECT_EQ(rows.at(f).demo, "yes") << f << ": " << rows.at(f).reason;
  EXPECT_EQ(rows.at("Collada/library_animation_clips.dae").reason.rfind(
                "fails at import: cannot import: the importer (assimp) says: Cannot parse string", 0),
            0u)
      << rows.at("Collada/library_animation_clips.dae").reason;
  EXPECT_NE(rows.at("MDL/MDL (HL1)/man01.mdl").reason.find("give the model's main .mdl"), std::string::npos)
      << rows.at("MDL/MDL (HL1)/man01.mdl").reason;
}
