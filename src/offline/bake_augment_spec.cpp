// The augmentation spec (bake.hpp BakeAugment): parsing and printing, and the per-frame
// settings the bake file reader needs, apart from the pose generation in bake_augment.cpp
// so the reader needs no ray casting.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/error.hpp"

namespace zhskin {
namespace {

constexpr double kPi = 3.14159265358979323846;

double parse_number(const std::string& spec, const std::string& s, double lo, double hi) {
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || *end != '\0' || !(v >= lo && v <= hi))
    throw Error("augment '" + spec + "': '" + s + "' is not a number in [" + std::to_string(lo) + ", " +
                std::to_string(hi) + "]");
  return v;
}

std::string number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

}  // namespace

const char* bake_pose_kind_name(BakePoseKind k) {
  switch (k) {
    case BakePoseKind::clip: return "clip";
    case BakePoseKind::blend: return "blend";
    case BakePoseKind::mix: return "mix";
    case BakePoseKind::perturb: return "perturb";
    case BakePoseKind::heldout_perturb: return "heldout_perturb";
    case BakePoseKind::shuffle: return "shuffle";
    case BakePoseKind::box: return "box";
  }
  return "?";
}

BakeSettings shipped_bake_settings() {
  BakeSettings s;
  s.augment = parse_bake_augment(kDefaultBakeAugment);
  s.augment_rays = kDefaultAugmentRays;
  s.holdout = "blocks:20";
  return s;
}

int BakeSettings::rays_for(const BakeFrame& f) const {
  return f.is_synthetic() && augment_rays > 0 ? augment_rays : rays;
}

std::size_t cos_frames(const Bake& bake) {
  std::size_t n = 0;
  while (n < bake.frames.size() && !bake.frames[n].is_synthetic()) ++n;
  return n;
}

std::string BakeAugment::spec() const {
  std::string s;
  auto add = [&](const std::string& part) { s += (s.empty() ? "" : ",") + part; };
  if (blend > 0) add("blend:" + std::to_string(blend));
  if (mix > 0) add("mix:" + std::to_string(mix) + ":" + number(mix_extend));
  if (perturb > 0) add("perturb:" + std::to_string(perturb) + ":" + number(perturb_radians));
  if (shuffle > 0) add("shuffle:" + std::to_string(shuffle));
  if (box > 0) add("box:" + std::to_string(box));
  return s.empty() ? "none" : s;
}

BakeAugment parse_bake_augment(const std::string& spec) {
  BakeAugment a;
  if (spec == "none" || spec.empty()) return a;
  std::size_t start = 0;
  while (start <= spec.size()) {
    const std::size_t comma = std::min(spec.find(',', start), spec.size());
    const std::string part = spec.substr(start, comma - start);
    std::vector<std::string> f;
    for (std::size_t p = 0; p <= part.size();) {
      const std::size_t c = std::min(part.find(':', p), part.size());
      f.push_back(part.substr(p, c - p));
      p = c + 1;
    }
    const bool takes_third = f[0] == "mix" || f[0] == "perturb";
    const bool known = takes_third || f[0] == "blend" || f[0] == "shuffle" || f[0] == "box";
    if (!known || !(f.size() == 2 || (f.size() == 3 && takes_third)))
      throw Error("augment '" + spec + "': '" + part +
                  "' is not shuffle:N, box:N, perturb:N[:S], blend:N or mix:N[:E] (or 'none' alone)");
    const int n = int(parse_number(spec, f[1], 0, 100000));
    if (f[0] == "blend") a.blend += n;
    if (f[0] == "shuffle") a.shuffle += n;
    if (f[0] == "box") a.box += n;
    if (f[0] == "mix") {
      a.mix += n;
      if (f.size() == 3) a.mix_extend = parse_number(spec, f[2], 0, 2);
    }
    if (f[0] == "perturb") {
      a.perturb += n;
      if (f.size() == 3) a.perturb_radians = parse_number(spec, f[2], 0, kPi);
    }
    start = comma + 1;
  }
  return a;
}

}  // namespace zhskin
