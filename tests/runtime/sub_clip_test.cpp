// Named sub-clips (zhskin/runtime/sub_clip.hpp, issue 20): the spec syntax, a sub-clip samples as its
// source clip does over its range (checked against sample_clip of the source, which is
// itself checked by hand in character_test), its keys, the errors, and the keyed ranges that
// `zhskin info` prints.
#include <gtest/gtest.h>

#include <cmath>

#include "test_support.hpp"
#include "two_motions.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/procedural.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/sub_clip.hpp"

using namespace zhskin;
using zhskin::test::expect_error;

namespace {

// The small tube with a hand-made clip "all" keyed at irregular times: joint 1's translation,
// rotation and scale, each on its own times; 30 ticks per second, 3 s.
Character timeline_character() {
  Character c = make_bending_tube({.segments = 6, .rings = 5, .with_plane = false}).character;
  Clip clip = test::two_motion_clip("all");  // 3 s, 30 ticks/s; its one track's keys replaced
  JointTrack& tr = clip.tracks.at(0);
  tr.rotations.clear();
  tr.translation_times = {0.0, 0.7, 1.9, 3.0};
  tr.translations = {Eigen::Vector3d(0, 0, 0.55), Eigen::Vector3d(0.1, 0, 0.6), Eigen::Vector3d(-0.2, 0.3, 0.5),
                     Eigen::Vector3d(0, 0, 0.55)};
  tr.rotation_times = {0.2, 1.0, 1.5, 2.6};
  for (double a : {0.0, 1.2, -0.4, 2.5})
    tr.rotations.push_back(Quat(Eigen::AngleAxisd(a, Eigen::Vector3d(1, 2, -1).normalized())));
  tr.rotations[2].coeffs() = -tr.rotations[2].coeffs();  // a sign flip: slerp takes the short way
  tr.scale_times = {1.1, 2.2};
  tr.scales = {Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(1.5, 0.5, 2)};
  c.clips.push_back(clip);
  c.validate();
  return c;
}

double rotation_distance(const Quat& a, const Quat& b) { return std::min((a.coeffs() - b.coeffs()).norm(), (a.coeffs() + b.coeffs()).norm()); }

}  // namespace

TEST(SubClip, ParsesTheSpec) {
  SubClipSpec s = parse_sub_clip("walk=Take 001:168-187t");
  EXPECT_EQ(s.name, "walk");
  EXPECT_EQ(s.source, "Take 001");
  EXPECT_DOUBLE_EQ(s.start, 168);
  EXPECT_DOUBLE_EQ(s.end, 187);
  EXPECT_TRUE(s.start_in_ticks && s.end_in_ticks);  // the suffix on END applies to both
  s = parse_sub_clip("run=Armature|Run:cut:0.5-1.25");  // ':' in the clip's name
  EXPECT_EQ(s.source, "Armature|Run:cut");
  EXPECT_DOUBLE_EQ(s.start, 0.5);
  EXPECT_DOUBLE_EQ(s.end, 1.25);
  EXPECT_FALSE(s.start_in_ticks || s.end_in_ticks);
  s = parse_sub_clip("x=y:10t - 1.5s");
  EXPECT_TRUE(s.start_in_ticks);
  EXPECT_FALSE(s.end_in_ticks);
  s = parse_sub_clip("x=y:1e-1-2e1");
  EXPECT_DOUBLE_EQ(s.start, 0.1);
  EXPECT_DOUBLE_EQ(s.end, 20);
  for (const char* bad : {"walk", "=all:0-1", "walk=all", "walk=:0-1", "walk=all:0", "walk=all:-1-2", "walk=all:1-2x",
                          "walk=all:a-b", "walk=all:1--2", "walk=all:nan-2"}) {
    const std::string e = expect_error([&] { parse_sub_clip(bad); });
    EXPECT_NE(e.find(std::string("--clip '") + bad + "'"), std::string::npos) << e;
    EXPECT_NE(e.find("expected NAME=CLIP:START-END"), std::string::npos) << e;
    EXPECT_EQ(e.find('\n'), std::string::npos) << e;
  }
}

TEST(SubClip, SamplesAsTheSourceOverItsRange) {
  Character c = timeline_character();
  // Ranges starting and ending between keys, on keys, at the clip's ends, in ticks.
  const char* specs[] = {"a=all:0.45-2.35", "b=all:1.0-1.5", "c=all:0-3", "d=all:21-57t", "e=all:2.7-3", "f=all:0-0.1"};
  for (const char* spec : specs) {
    SCOPED_TRACE(spec);
    const SubClipSpec s = parse_sub_clip(spec);
    const double start = s.start_in_ticks ? s.start / 30 : s.start, end = s.end_in_ticks ? s.end / 30 : s.end;
    const Clip sub = add_sub_clip(c, s);
    EXPECT_EQ(sub.name, s.name);
    EXPECT_NEAR(sub.duration, end - start, 1e-12);
    EXPECT_EQ(sub.ticks_per_second, 30);
    const Clip& src = c.clip("all");
    double worst = 0;
    for (int k = -2; k <= 202; ++k) {  // past both ends too: both clamp
      const double t = sub.duration * k / 200.0;
      const Pose a = sample_clip(c, sub, t), b = sample_clip(c, src, std::clamp(start + t, start, end));
      for (std::size_t j = 0; j < a.size(); ++j) {
        worst = std::max(worst, (a[j].translation - b[j].translation).norm());
        worst = std::max(worst, rotation_distance(a[j].rotation, b[j].rotation));
        worst = std::max(worst, (a[j].scale - b[j].scale).norm());
      }
    }
    EXPECT_LT(worst, 1e-12);
    // Keys: the ends, then the source's keys inside the range, shifted.
    const JointTrack& tr = sub.tracks.at(0);
    const JointTrack& st = src.tracks.at(0);
    std::vector<double> expect = {0.0};
    for (double t : st.rotation_times)
      if (t > start + 1e-9 && t < end - 1e-9) expect.push_back(t - start);
    expect.push_back(end - start);
    ASSERT_EQ(tr.rotation_times.size(), expect.size());
    for (std::size_t k = 0; k < expect.size(); ++k) EXPECT_NEAR(tr.rotation_times[k], expect[k], 1e-12);
  }
  // Sub-clips are clips: they validate, round-trip through the file and are found by name.
  EXPECT_NO_THROW(c.validate());
  BinaryWriter w;
  write_character(w, c);
  BinaryReader r(w.bytes(), "mem");
  const Character d = read_character(r);
  EXPECT_EQ(d.clips.size(), 8u);  // the tube's bend, all and the six
  EXPECT_EQ(d.clip("d").tracks[0].rotations.size(), c.clip("d").tracks[0].rotations.size());
}

TEST(SubClip, RefusesWhatIsNotARangeOfAClip) {
  Character c = timeline_character();
  struct Case {
    const char* spec;
    const char* problem;
  };
  for (const Case& k : {Case{"w=run:0-1", "no animation named 'run' (animations: 'bend', 'all')"},
                        Case{"all=all:0-1", "already has a clip named 'all'"},
                        Case{"w=all:1-1", "is not after its start"},
                        Case{"w=all:2-1", "is not after its start"},
                        Case{"w=all:2-3.5", "is not inside clip 'all' (0-3 s, 0-90 ticks)"},
                        Case{"w=all:80-91t", "is not inside clip 'all'"}}) {
    const std::string e = expect_error([&] { add_sub_clip(c, parse_sub_clip(k.spec)); });
    EXPECT_NE(e.find(std::string("--clip '") + k.spec + "': "), std::string::npos) << e;
    EXPECT_NE(e.find(k.problem), std::string::npos) << e;
  }
  c.clips.at(1).ticks_per_second = 0;  // "all"
  EXPECT_NE(expect_error([&] { add_sub_clip(c, parse_sub_clip("w=all:1-2t")); }).find("states no ticks per second"),
            std::string::npos);
  EXPECT_EQ(c.clips.size(), 2u);  // nothing was added
  add_sub_clips(c, {"w=all:1-2", "w2=w:0.25-0.75"});  // a sub-clip of a sub-clip
  EXPECT_NEAR(c.clip("w2").duration, 0.5, 1e-12);
  EXPECT_EQ(sub_clip_names({"w=all:1-2", "w2=w:0.25-0.75"}), (std::vector<std::string>{"w", "w2"}));
}

TEST(SubClip, KeyedRangesFindTheMotions) {
  // Two motions keyed every 0.1 s, 0-1 s and 2-3 s, nothing between: two ranges.
  const Character c = make_bending_tube({.segments = 6, .rings = 5, .with_plane = false}).character;
  const Clip clip = test::two_motion_clip();
  const ClipKeys k = clip_keys(clip);
  EXPECT_EQ(k.distinct_times, 22u);
  EXPECT_DOUBLE_EQ(k.first, 0);
  EXPECT_DOUBLE_EQ(k.last, 3);
  ASSERT_EQ(k.ranges.size(), 2u);
  EXPECT_NEAR(k.ranges[0].first, 0, 1e-12);
  EXPECT_NEAR(k.ranges[0].second, 1, 1e-12);
  EXPECT_NEAR(k.ranges[1].first, 2, 1e-12);
  EXPECT_NEAR(k.ranges[1].second, 3, 1e-12);
  // Keyed throughout (the tube's own clip): one range over the span.
  const ClipKeys one = clip_keys(c.clip("bend"));
  ASSERT_EQ(one.ranges.size(), 1u);
  EXPECT_DOUBLE_EQ(one.ranges[0].second, c.clip("bend").duration);
  // No keys: an empty span.
  Clip none;
  EXPECT_EQ(clip_keys(none).distinct_times, 0u);
  EXPECT_TRUE(clip_keys(none).ranges.empty());
}
