// Named sub-clips from the command line (issue 20, item 3): a character whose one clip holds
// two motions (a bend forward 0-1 s, a bend sideways 2-3 s, nothing keyed between), as game
// exports put every motion in one timeline. `zhskin info` finds the two keyed ranges;
// `--clip NAME=CLIP:START-END` makes each a clip for info, bake (stored in the bake and the
// model), fit --holdout animation:NAME, eval, shade and demo.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>

#include "test_support.hpp"
#include "two_motions.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/model.hpp"

using namespace zhskin;
namespace fs = std::filesystem;

namespace {

std::string cli() { return test::cli_path(); }
std::string tmp(const std::string& name) { return test::temp_dir() + "/" + name; }

// The tube with clip "timeline" holding two motions (tests/support/two_motions.hpp).
const std::string& timeline_character() {
  static const std::string path = [] {
    const std::string p = tmp("timeline.zhchar");
    save_character(p, test::two_motion_tube());
    return p;
  }();
  return path;
}

const std::string kFwd = "--clip fwd=timeline:0-30t", kSide = "--clip side=timeline:2-3";

}  // namespace

TEST(SubClipCli, InfoFindsTheMotionsAndListsTheSubClips) {
  auto r = test::run_command(cli() + " info " + timeline_character());
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("    key times: 0-3 s (ticks 0-90), 22 distinct\n"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("keyed ranges (split at gaps over 4 x the median key spacing): 0-1 s (ticks 0-30); "
                          "2-3 s (ticks 60-90)\n"),
            std::string::npos)
      << r.output;
  r = test::run_command(cli() + " info " + timeline_character() + " " + kFwd + " " + kSide);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("animations:  3\n"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("  fwd: 1 s, 30 ticks/s, 1 tracks, 11 keys\n"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("  side: 1 s, 30 ticks/s, 1 tracks, 11 keys\n"), std::string::npos) << r.output;
  // JSON too.
  r = test::run_command(cli() + " info --json " + timeline_character() + " " + kSide);
  ASSERT_EQ(r.status, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  EXPECT_EQ(j["animations"][1]["name"], "side");
  EXPECT_EQ(j["animations"][0]["keyed_ranges_s"].size(), 2u);
  // A bad spec: one line, exit 1.
  r = test::run_command(cli() + " info " + timeline_character() + " --clip walk=timeline:2-4");
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  EXPECT_NE(r.output.find("--clip 'walk=timeline:2-4': the range 2-4 s is not inside clip 'timeline' (0-3 s, 0-90 ticks)"),
            std::string::npos)
      << r.output;
}

TEST(SubClipCli, BakeStoresThemFitHoldsOneOutEvalAndShadeUseIt) {
  const std::string bake = tmp("sub.zhbake"), model = tmp("sub.zhmodel"), eval = tmp("sub_eval.json");
  auto r = test::run_command(cli() + " bake " + timeline_character() + " " + kFwd + " " + kSide +
                             " --frames 8 --rays 64 --augment none --threads 1 -o " + bake);
  ASSERT_EQ(r.status, 0) << r.output;
  const Bake b = load_bake(bake);
  // Without --animation the sub-clips alone are baked (their source holds both motions).
  EXPECT_EQ(b.settings.animations, (std::vector<std::string>{"fwd", "side"}));
  EXPECT_EQ(b.frame_count(), 16u);
  EXPECT_NO_THROW(b.character.clip("side"));
  EXPECT_NEAR(b.character.clip("side").duration, 1.0, 1e-12);
  // A baked frame of `side` is the pose of the source clip 2 s later.
  for (const BakeFrame& f : b.frames)
    if (b.settings.animations.at(f.animation) == "side" && f.time > 0) {
      const Pose a = sample_clip(b.character, b.character.clip("side"), f.time);
      const Pose s = sample_clip(b.character, b.character.clip("timeline"), 2 + f.time);
      EXPECT_LT(std::min((a[1].rotation.coeffs() - s[1].rotation.coeffs()).norm(),
                         (a[1].rotation.coeffs() + s[1].rotation.coeffs()).norm()),
                1e-12);
    }
  r = test::run_command(cli() + " fit " + bake + " --holdout animation:side --threads 1 -o " + model);
  ASSERT_EQ(r.status, 0) << r.output;
  const PoseModel m = load_model(model);
  EXPECT_NO_THROW(m.character.clip("fwd"));  // stored in the model
  r = test::run_command(cli() + " eval " + model + " --bake " + bake + " --rays 64 --frames 2 --threads 1 --json " + eval);
  ASSERT_EQ(r.status, 0) << r.output;
  std::ifstream in(eval);
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["holdout"], "animation:side");
  ASSERT_EQ(j["heldout_frames"].size(), 8u);
  for (const auto& f : j["heldout_frames"]) EXPECT_EQ(b.settings.animations.at(b.frames.at(f.get<std::size_t>()).animation), "side");
  r = test::run_command(cli() + " shade " + model + " --animation side --time 0.5 -o " + tmp("sub.csv"));
  EXPECT_EQ(r.status, 0) << r.output;
  // --clip names a plain bake's clips; --batch jobs name theirs in the job file.
  r = test::run_command(cli() + " bake --batch " + tmp("nojobs.json") + " " + kFwd);
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find("--clip works on a plain bake, not with --mpi or --batch"), std::string::npos) << r.output;
}

TEST(SubClipCli, DemoEvaluatesAHeldOutSubClip) {
  const std::string out = tmp("subdemo");
  const std::string cmd = cli() + " demo --character " + timeline_character() + " " + kFwd + " " + kSide +
                          " --holdout animation:side --frames 8 --rays 64 --augment shuffle:20,box:20 --augment-rays 32 --eval-rays 64 --eval-frames 2 --no-pictures "
                          "--no-bench --out " + out;
  auto r = test::run_command(cmd);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("  side: 1 s"), std::string::npos) << "the info stage lists the sub-clips:\n" << r.output;
  std::ifstream in(out + "/eval.json");
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["holdout"], "animation:side");
  const Bake b = load_bake(out + "/timeline.zhbake");
  ASSERT_FALSE(j["heldout_frames"].empty());
  for (const auto& f : j["heldout_frames"]) EXPECT_EQ(b.settings.animations.at(b.frames.at(f.get<std::size_t>()).animation), "side");
  for (const auto& f : j["shading_frames"]) EXPECT_EQ(b.settings.animations.at(b.frames.at(f.get<std::size_t>()).animation), "side");
  // Another range is another bake: the stage key holds the specs.
  r = test::run_command(cli() + " demo --character " + timeline_character() + " " + kFwd +
                        " --clip side=timeline:2.5-3 --holdout animation:side --frames 8 --rays 64 --augment shuffle:20,box:20 --augment-rays 32 --eval-rays 64 "
                        "--eval-frames 2 --no-pictures --no-bench --out " + out);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(r.output.find("reused " + out + "/timeline.zhbake"), std::string::npos) << r.output;
  EXPECT_NEAR(load_bake(out + "/timeline.zhbake").character.clip("side").duration, 0.5, 1e-12);
}
