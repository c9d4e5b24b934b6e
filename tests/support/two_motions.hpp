// A clip holding two motions of the procedural tube's joint 1, as game exports put every
// motion in one timeline (issue 20): a bend about +x from 0 to 90° over 0-1 s, nothing keyed
// over 1-2 s, a bend about +y from 0 to 90° over 2-3 s, keyed every 0.1 s; 3 s, 30 ticks per
// second. Header-only, for the sub-clip tests (runtime and CLI).
#pragma once

#include <string>

#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/procedural.hpp"

namespace zhskin::test {

inline Clip two_motion_clip(const std::string& name = "timeline") {
  Clip clip;
  clip.name = name;
  clip.duration = 3;
  clip.ticks_per_second = 30;
  JointTrack tr;
  tr.joint = 1;
  for (const auto& [start, axis] : {std::pair{0.0, Eigen::Vector3d::UnitX()}, std::pair{2.0, Eigen::Vector3d::UnitY()}})
    for (int k = 0; k <= 10; ++k) {
      tr.rotation_times.push_back(start + 0.1 * k);
      tr.rotations.push_back(Quat(Eigen::AngleAxisd(0.15708 * k, axis)));
    }
  clip.tracks.push_back(tr);
  return clip;
}

// The tube without its plane, with that clip as its only clip.
inline Character two_motion_tube() {
  Character c = make_bending_tube({.segments = 12, .rings = 9, .with_plane = false}).character;
  c.clips = {two_motion_clip()};
  c.validate();
  return c;
}

}  // namespace zhskin::test
