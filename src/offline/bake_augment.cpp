// Synthetic training poses (bake.hpp BakeAugment, docs/bake.md; METHOD.md §4) and the poses
// of the perturb:S hold-out.
#include <Eigen/Geometry>
#include <cmath>
#include <cstdlib>

#include "bake_kernel.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/holdout.hpp"
#include "zhskin/offline/progress.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin {
namespace {

constexpr double kPi = 3.14159265358979323846;

// splitmix64: a portable stream (the same poses on every platform).
std::uint64_t next(std::uint64_t& state) {
  std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}
double uniform(std::uint64_t& state) { return double(next(state) >> 11) * (1.0 / 9007199254740992.0); }
std::uint32_t pick(std::uint64_t& state, std::size_t n) { return std::uint32_t(uniform(state) * double(n)) % n; }
double normal(std::uint64_t& state) {  // Box-Muller
  const double u = std::max(uniform(state), 1e-300), v = uniform(state);
  return std::sqrt(-2.0 * std::log(u)) * std::cos(2.0 * kPi * v);
}

// Slerp of unit quaternions at any t (t outside [0, 1] extrapolates along the same arc).
Quat slerp(const Quat& a, const Quat& b, double t) { return a.slerp(t, b).normalized(); }

Pose blend(const Pose& a, const Pose& b, double t) {
  Pose out = a;
  for (std::size_t j = 0; j < a.size(); ++j) {
    out[j].translation = (1 - t) * a[j].translation + t * b[j].translation;
    out[j].scale = (1 - t) * a[j].scale + t * b[j].scale;
    out[j].rotation = slerp(a[j].rotation, b[j].rotation, t);
  }
  return out;
}

}  // namespace

Pose perturb_pose(const Bake& bake, const Pose& pose, double max_radians, std::uint64_t& rng) {
  Pose out = pose;
  for (int j : bake.feature_spec.joints) {
    Eigen::Vector3d axis(normal(rng), normal(rng), normal(rng));
    if (axis.norm() < 1e-12) axis = Eigen::Vector3d::UnitZ();
    const double angle = max_radians * uniform(rng);
    const Quat delta(Eigen::AngleAxisd(angle, axis.normalized()));
    out[j].rotation = (out[j].rotation * delta).normalized();
  }
  return out;
}

namespace {

// The training clip frames of the bake's hold-out: the only frames synthetic poses may use.
std::vector<std::uint32_t> training_clip_frames(const Bake& bake) {
  const std::vector<bool> held = held_out_clip_frames(bake, HoldoutSpec::parse(bake.settings.holdout));
  std::vector<std::uint32_t> out;
  for (std::uint32_t f = 0; f < bake.frames.size(); ++f)
    if (bake.frames[f].is_clip() && !held[f]) out.push_back(f);
  return out;
}

// Per moving joint, the per-component range of its axis-angle rotation relative to bind (the
// axis-angle pose features) over the given frames: lo, hi (3 per joint each).
void axis_angle_box(const Bake& bake, const std::vector<std::uint32_t>& frames, std::vector<double>& lo,
                    std::vector<double>& hi) {
  const PoseFeatureSpec spec{bake.feature_spec.joints, FeatureEncoding::axis_angle};
  lo.assign(spec.size() - 1, 1e300);
  hi.assign(spec.size() - 1, -1e300);
  for (std::uint32_t f : frames) {
    const std::vector<double> x = pose_features(bake.character, spec, bake.poses[f]);
    for (std::size_t k = 0; k + 1 < x.size(); ++k) lo[k] = std::min(lo[k], x[k]), hi[k] = std::max(hi[k], x[k]);
  }
}

// R_pose = R_bind · exp(aa) (the inverse of the axis-angle feature encoding).
Quat from_axis_angle(const Quat& bind, const Eigen::Vector3d& aa) {
  const double angle = aa.norm();
  const Quat rel = angle > 1e-300 ? Quat(Eigen::AngleAxisd(angle, aa / angle)) : Quat::Identity();
  return (bind * rel).normalized();
}

}  // namespace

void append_augmented_poses(Bake& bake) {
  const BakeAugment& aug = bake.settings.augment;
  if (aug.empty()) return;
  const std::vector<std::uint32_t> train = training_clip_frames(bake);
  if (train.size() < 2 && (aug.blend > 0 || aug.mix > 0))
    throw Error("bake: augment blend/mix needs at least two training clip frames (hold-out '" + bake.settings.holdout +
                "' leaves " + std::to_string(train.size()) + ")");
  if (train.empty())
    throw Error("bake: synthetic poses need training clip frames (hold-out '" + bake.settings.holdout + "' leaves none)");
  std::uint64_t rng = bake.settings.seed * 0xD1B54A32D192ED03ull + 0xA5A5A5A5ull;
  std::uint32_t index = 0;
  auto add = [&](BakePoseKind kind, std::uint32_t a, std::uint32_t b, Pose pose) {
    BakeFrame fr;
    fr.animation = bake.frames[a].animation;
    fr.index = index++;
    fr.time = 0;
    fr.kind = kind;
    fr.source[0] = a, fr.source[1] = b;
    bake.frames.push_back(fr);
    bake.poses.push_back(std::move(pose));
  };
  auto any = [&] { return train[pick(rng, train.size())]; };
  // Two distinct training frames; of different clips when `other_clip` and the bake has several.
  auto pair = [&](bool other_clip) {
    const std::uint32_t a = any();
    for (int tries = 0; tries < 1000; ++tries) {
      const std::uint32_t b = any();
      if (b == a) continue;
      if (other_clip && bake.settings.animations.size() > 1 && bake.frames[b].animation == bake.frames[a].animation)
        continue;
      return std::pair{a, b};
    }
    return std::pair{a, train[(std::find(train.begin(), train.end(), a) - train.begin() + 1) % train.size()]};
  };
  for (int i = 0; i < aug.blend; ++i) {
    const auto [a, b] = pair(true);
    const double t = uniform(rng);
    add(BakePoseKind::blend, a, b, blend(bake.poses[a], bake.poses[b], t));
  }
  for (int i = 0; i < aug.mix; ++i) {
    const auto [a, b] = pair(false);
    Pose p = blend(bake.poses[a], bake.poses[b], uniform(rng));
    for (int j : bake.feature_spec.joints) {
      const double t = -aug.mix_extend + (1 + 2 * aug.mix_extend) * uniform(rng);
      p[j].rotation = slerp(bake.poses[a][j].rotation, bake.poses[b][j].rotation, t);
    }
    add(BakePoseKind::mix, a, b, std::move(p));
  }
  for (int i = 0; i < aug.perturb; ++i) {
    const std::uint32_t a = any();
    add(BakePoseKind::perturb, a, a, perturb_pose(bake, bake.poses[a], aug.perturb_radians, rng));
  }
  for (int i = 0; i < aug.shuffle; ++i) {  // every moving joint from its own training frame
    const std::uint32_t a = any();
    Pose p = bake.poses[a];
    for (int j : bake.feature_spec.joints) p[j].rotation = bake.poses[any()][j].rotation;
    add(BakePoseKind::shuffle, a, a, std::move(p));
  }
  if (aug.box > 0) {  // every moving joint uniform in the training frames' axis-angle box
    std::vector<double> lo, hi;
    axis_angle_box(bake, train, lo, hi);
    for (int i = 0; i < aug.box; ++i) {
      const std::uint32_t a = any();
      Pose p = bake.poses[a];
      for (std::size_t k = 0; k < bake.feature_spec.joints.size(); ++k) {
        Eigen::Vector3d aa;
        for (int c = 0; c < 3; ++c) aa(c) = lo[3 * k + c] + (hi[3 * k + c] - lo[3 * k + c]) * uniform(rng);
        const int j = bake.feature_spec.joints[k];
        p[j].rotation = from_axis_angle(bake.character.joints[j].bind_local.rotation, aa);
      }
      add(BakePoseKind::box, a, a, std::move(p));
    }
  }
}

Bake with_holdout_poses(const Bake& source, const std::string& spec, bool progress) {
  const HoldoutSpec holdout = HoldoutSpec::parse(spec);
  if (holdout.rule != HoldoutSpec::Rule::perturb) return source;
  const double s = holdout.radians;
  Bake bake = source;
  if (bake.poses.size() != bake.frames.size()) {  // a hand-made bake: sample its clip frames
    bake.poses.clear();
    for (std::size_t f = 0; f < bake.frames.size(); ++f) bake.poses.push_back(source.pose(f));
  }
  std::vector<std::uint32_t> base;
  const std::vector<bool> held = held_out_clip_frames(source, holdout);  // blocks:20's held-out clip frames
  for (std::uint32_t f = 0; f < source.frames.size(); ++f)
    if (held[f]) base.push_back(f);
  std::uint64_t rng = bake.settings.seed * 0x9E3779B97F4A7C15ull + 0x5EEDull;
  const std::size_t first = bake.frames.size();
  for (std::uint32_t i = 0; i < base.size(); ++i) {
    BakeFrame fr;
    fr.animation = bake.frames[base[i]].animation;
    fr.index = i;
    fr.kind = BakePoseKind::heldout_perturb;
    fr.source[0] = fr.source[1] = base[i];
    bake.frames.push_back(fr);
    bake.poses.push_back(perturb_pose(bake, bake.poses[base[i]], s, rng));
  }
  const std::size_t nf = bake.frames.size(), nv = bake.vertex_count(), fw = bake.feature_spec.size();
  bake.features.resize(nf * fw);
  bake.visibility.resize(nf * nv * kShCoeffs);
  const bool with_cos = bake.cos_frame_count() == first;  // no synthetic poses before them
  if (with_cos) bake.visibility_cos.resize(nf * nv * kShCoeffs);
  Progress bar("hold-out poses", nf - first, progress);
  std::vector<std::size_t> todo;
  for (std::size_t f = first; f < nf; ++f) todo.push_back(f);
  bake_frames(bake, todo, [&](std::size_t) {  // settings.rays_for(a heldout_perturb pose): rays
    bar.advance();
    return true;
  });
  bar.finish();
  return bake;
}

Bake without_synthetic_poses(const Bake& bake) {
  Bake out;
  out.character = bake.character;
  out.settings = bake.settings;
  out.feature_spec = bake.feature_spec;
  const std::size_t nv = bake.vertex_count(), fw = bake.feature_spec.size(), row = nv * kShCoeffs;
  std::vector<std::uint32_t> renumbered(bake.frames.size(), UINT32_MAX);
  for (std::uint32_t f = 0; f < bake.frames.size(); ++f) {
    if (bake.frames[f].is_synthetic()) continue;
    renumbered[f] = std::uint32_t(out.frames.size());
    BakeFrame fr = bake.frames[f];
    for (std::uint32_t& s : fr.source)
      if (s != UINT32_MAX) s = renumbered[s];  // sources of kept frames are clip frames before them
    out.frames.push_back(fr);
    if (f < bake.poses.size()) out.poses.push_back(bake.poses[f]);
    out.features.insert(out.features.end(), bake.features.begin() + f * fw, bake.features.begin() + (f + 1) * fw);
    out.visibility.insert(out.visibility.end(), bake.visibility.begin() + f * row, bake.visibility.begin() + (f + 1) * row);
    if (f < bake.cos_frame_count())
      out.visibility_cos.insert(out.visibility_cos.end(), bake.visibility_cos.begin() + f * row,
                                bake.visibility_cos.begin() + (f + 1) * row);
  }
  out.settings.augment = BakeAugment{};
  return out;
}

}  // namespace zhskin
