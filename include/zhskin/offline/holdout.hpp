// Which frames of a bake train a model and which are held out (offline; METHOD.md §4, §7).
// One parsed spec serves the bake (synthetic poses are drawn from its training clip frames
// only), the fit and the evaluation.
//
// Specs, per animation with k a clip frame's index:
//   blocks:N        clip frames with floor(k/N) odd are held out (the default, blocks:20)
//   half            the second half (k >= frames/2) is held out
//   animation:NAME  every frame of NAME is held out; the other animations train
//   every:K         clip frames with k % K == K-1 are held out
//   perturb:S       blocks:20's held-out clip frames, each perturbed by up to S radians per
//                   moving joint and ray-traced (with_holdout_poses, bake.hpp): those
//                   heldout_perturb poses are held out, the clip frames they come from are
//                   dropped, blocks:20's training frames train
//   none            nothing is held out
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace zhskin {

struct Bake;
struct BakeFrame;

struct HoldoutSpec {
  enum class Rule { blocks, half, animation, every, perturb, none };
  Rule rule = Rule::blocks;
  std::uint32_t n = 20;   // blocks:N, every:K
  std::string animation;  // animation:NAME
  double radians = 0;     // perturb:S

  // Throws Error("hold-out 'TEXT': ...") for an unknown or malformed spec.
  static HoldoutSpec parse(const std::string& text);
  std::string str() const;  // canonical text: parse(str()) gives the same spec
  bool none() const { return rule == Rule::none; }
  bool operator==(const HoldoutSpec& o) const { return str() == o.str(); }
};
inline constexpr const char* kDefaultHoldout = "blocks:20";

// The split of the clip frames: held[f] for every bake frame (false for non-clip frames;
// perturb:S splits as blocks:20). Throws Error for an animation the bake does not have.
std::vector<bool> held_out_clip_frames(const Bake& bake, const HoldoutSpec& spec);

// Bake frame indices, ascending.
struct Holdout {
  HoldoutSpec spec;
  std::vector<std::uint32_t> training, heldout;
  std::vector<std::uint32_t> clip_training;  // the training frames that are clip frames
};

// Clip frames by the spec's rule. A synthetic pose trains when none of its source frames is
// held out, and is dropped otherwise; shuffle and box poses depend on every training frame of
// the spec the bake drew them under (BakeSettings::holdout), so a bake holding them refuses
// any other spec. heldout_perturb poses are the held-out set of perturb:S and dropped by every
// other spec. Throws Error for a split that leaves fewer than 2 training frames, holds out
// nothing (any spec but none), or disagrees with the bake's synthetic poses.
Holdout make_holdout(const Bake& bake, const HoldoutSpec& spec);
Holdout make_holdout(const Bake& bake, const std::string& spec);

}  // namespace zhskin
