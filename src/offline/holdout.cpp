// The hold-out split (holdout.hpp): one parser for bake, fit and eval.
#include "zhskin/offline/holdout.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <map>

#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/error.hpp"

namespace zhskin {
namespace {

constexpr double kPi = 3.14159265358979323846;

[[noreturn]] void bad(const std::string& text, const std::string& problem) {
  throw Error("hold-out '" + text + "': " + problem);
}

std::uint32_t positive_int(const std::string& text, const std::string& s) {
  char* end = nullptr;
  const long v = std::strtol(s.c_str(), &end, 10);
  if (s.empty() || *end != '\0' || v < 1 || v > 1000000) bad(text, "expected a positive integer after ':'");
  return static_cast<std::uint32_t>(v);
}

}  // namespace

HoldoutSpec HoldoutSpec::parse(const std::string& text) {
  HoldoutSpec h;
  const auto colon = text.find(':');
  const std::string kind = text.substr(0, colon);
  const bool has_arg = colon != std::string::npos;
  const std::string arg = has_arg ? text.substr(colon + 1) : "";
  if (kind == "blocks" && has_arg) {
    h.rule = Rule::blocks, h.n = positive_int(text, arg);
  } else if (kind == "half" && !has_arg) {
    h.rule = Rule::half;
  } else if (kind == "every" && has_arg) {
    h.rule = Rule::every, h.n = positive_int(text, arg);
    if (h.n < 2) bad(text, "every:K needs K >= 2");
  } else if (kind == "animation" && has_arg && !arg.empty()) {
    h.rule = Rule::animation, h.animation = arg;
  } else if (kind == "perturb" && has_arg) {
    char* end = nullptr;
    h.rule = Rule::perturb, h.radians = std::strtod(arg.c_str(), &end);
    if (arg.empty() || *end != '\0' || !(h.radians > 0 && h.radians <= kPi))
      bad(text, "perturb:S needs an angle S in (0, pi] radians");
  } else if (text == "none") {
    h.rule = Rule::none;
  } else {
    throw Error("unknown hold-out '" + text + "' (expected blocks:N, half, animation:NAME, every:K, perturb:S or none)");
  }
  return h;
}

std::string HoldoutSpec::str() const {
  switch (rule) {
    case Rule::blocks: return "blocks:" + std::to_string(n);
    case Rule::half: return "half";
    case Rule::animation: return "animation:" + animation;
    case Rule::every: return "every:" + std::to_string(n);
    case Rule::perturb: {
      char b[40];
      std::snprintf(b, sizeof b, "perturb:%g", radians);
      return b;
    }
    case Rule::none: return "none";
  }
  return "?";
}

std::vector<bool> held_out_clip_frames(const Bake& bake, const HoldoutSpec& spec) {
  std::map<std::uint32_t, std::uint32_t> frames_per_animation;
  for (const BakeFrame& f : bake.frames)
    if (f.is_clip()) frames_per_animation[f.animation]++;
  std::uint32_t animation = UINT32_MAX;
  if (spec.rule == HoldoutSpec::Rule::animation) {
    const auto& names = bake.settings.animations;
    const auto it = std::find(names.begin(), names.end(), spec.animation);
    if (it == names.end()) {
      std::string list;
      for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
      bad(spec.str(), "the bake has no animation '" + spec.animation + "' (it has: " + list + ")");
    }
    animation = static_cast<std::uint32_t>(it - names.begin());
  }
  auto held = [&](const BakeFrame& f) {
    switch (spec.rule) {
      case HoldoutSpec::Rule::blocks: return (f.index / spec.n) % 2 == 1;
      case HoldoutSpec::Rule::perturb: return (f.index / 20) % 2 == 1;  // blocks:20's held-out frames
      case HoldoutSpec::Rule::half: return f.index >= frames_per_animation[f.animation] / 2;
      case HoldoutSpec::Rule::every: return f.index % spec.n == spec.n - 1;
      case HoldoutSpec::Rule::animation: return f.animation == animation;
      case HoldoutSpec::Rule::none: return false;
    }
    return false;
  };
  std::vector<bool> out(bake.frames.size(), false);
  for (std::size_t f = 0; f < bake.frames.size(); ++f)
    if (bake.frames[f].is_clip()) out[f] = held(bake.frames[f]);
  return out;
}

Holdout make_holdout(const Bake& bake, const HoldoutSpec& spec) {
  Holdout h;
  h.spec = spec;
  const std::string text = spec.str();
  const bool perturb = spec.rule == HoldoutSpec::Rule::perturb;
  const std::vector<bool> clip_held = held_out_clip_frames(bake, spec);
  auto source_held = [&](std::uint32_t s) { return s < bake.frames.size() && bake.frames[s].is_clip() && clip_held[s]; };
  for (std::uint32_t f = 0; f < bake.frames.size(); ++f) {
    const BakeFrame& fr = bake.frames[f];
    if (fr.kind == BakePoseKind::heldout_perturb) {
      if (perturb) h.heldout.push_back(f);
    } else if (fr.is_clip()) {
      if (!clip_held[f]) h.training.push_back(f), h.clip_training.push_back(f);
      else if (!perturb) h.heldout.push_back(f);
    } else if (fr.kind == BakePoseKind::shuffle || fr.kind == BakePoseKind::box) {
      if (bake.settings.holdout != text)
        bad(text, "the bake's " + std::string(bake_pose_kind_name(fr.kind)) +
                      " poses were drawn from the training frames of hold-out '" + bake.settings.holdout +
                      "': use that one, or bake again with --holdout " + text);
      h.training.push_back(f);
    } else if (!source_held(fr.source[0]) && !source_held(fr.source[1])) {
      h.training.push_back(f);
    }
  }
  if (h.training.size() < 2)
    bad(text, "leaves " + std::to_string(h.training.size()) + " training frames of " +
                  std::to_string(bake.frames.size()) + " (need at least 2)");
  if (!spec.none() && h.heldout.empty())
    bad(text, "holds out no frame of the " + std::to_string(bake.frames.size()) + " baked" +
                  (perturb ? " (perturb:S poses are made by with_holdout_poses: zhskin fit and eval do that)" : ""));
  return h;
}

Holdout make_holdout(const Bake& bake, const std::string& spec) { return make_holdout(bake, HoldoutSpec::parse(spec)); }

}  // namespace zhskin
