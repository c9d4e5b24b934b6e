// Training-pose augmentation (bake.hpp BakeAugment, docs/bake.md) and the poses of the
// perturb:S hold-out (issue 9, options 3 and 5).
#include <Eigen/Geometry>
#include <cmath>
#include <cstdlib>

#include "zhskin/bake.hpp"
#include "zhskin/error.hpp"
#include "zhskin/fit.hpp"
#include "zhskin/progress.hpp"
#include "zhskin/raycast.hpp"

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

void append_augmented_poses(Bake& bake) {
  const BakeAugment& aug = bake.settings.augment;
  if (aug.empty()) return;
  std::vector<std::uint32_t> clip_frames;
  for (std::uint32_t f = 0; f < bake.frames.size(); ++f)
    if (bake.frames[f].is_clip()) clip_frames.push_back(f);
  if (clip_frames.size() < 2 && (aug.blend > 0 || aug.mix > 0))
    throw Error("bake: augment blend/mix needs at least two clip frames (the bake has " +
                std::to_string(clip_frames.size()) + ")");
  if (clip_frames.empty()) throw Error("bake: augment needs clip frames");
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
  // Two distinct clip frames; of different clips when `other_clip` and the bake has several.
  auto pair = [&](bool other_clip) {
    const std::uint32_t a = clip_frames[pick(rng, clip_frames.size())];
    for (int tries = 0; tries < 1000; ++tries) {
      const std::uint32_t b = clip_frames[pick(rng, clip_frames.size())];
      if (b == a) continue;
      if (other_clip && bake.settings.animations.size() > 1 && bake.frames[b].animation == bake.frames[a].animation)
        continue;
      return std::pair{a, b};
    }
    return std::pair{a, clip_frames[(std::find(clip_frames.begin(), clip_frames.end(), a) - clip_frames.begin() + 1) %
                                    clip_frames.size()]};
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
    const std::uint32_t a = clip_frames[pick(rng, clip_frames.size())];
    add(BakePoseKind::perturb, a, a, perturb_pose(bake, bake.poses[a], aug.perturb_radians, rng));
  }
}

Bake with_holdout_poses(const Bake& source, const std::string& spec, bool progress) {
  const double s = perturb_holdout_radians(spec);
  if (!(s > 0)) return source;
  Bake bake = source;
  if (bake.poses.size() != bake.frames.size()) {  // a hand-made bake: sample its clip frames
    bake.poses.clear();
    for (std::size_t f = 0; f < bake.frames.size(); ++f) bake.poses.push_back(source.pose(f));
  }
  std::vector<std::uint32_t> base;
  for (std::uint32_t f : make_holdout(source, "blocks:20").heldout)
    if (source.frames[f].is_clip()) base.push_back(f);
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
  bake.visibility_cos.resize(nf * nv * kShCoeffs);
  const float offset = float(bake.settings.offset_fraction * bounding_box(bake.character.rest_positions).diagonal());
  Skinner skinner(bake.character);
  SkinnedMesh mesh;
  RayScene scene;
  Progress bar("hold-out poses", nf - first, progress);
  for (std::size_t f = first; f < nf; ++f) {
    pose_features(bake.character, bake.feature_spec, bake.poses[f], &bake.features[f * fw]);
    skinner.skin_pose(bake.poses[f], mesh);
    scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, bake.character.triangles);
    bake_pose(mesh, scene, bake.settings.rays, offset, bake.settings.seed, &bake.visibility[f * nv * kShCoeffs],
              &bake.visibility_cos[f * nv * kShCoeffs]);
    bar.advance();
  }
  bar.finish();
  return bake;
}

}  // namespace zhskin
