// The visibility bake: ray-cast SH visibility per vertex and frame (METHOD.md §2).
#include "zhskin/bake.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "bake_checkpoint.hpp"
#include "zhskin/error.hpp"
#include "zhskin/holdout.hpp"
#include "zhskin/progress.hpp"
#include "zhskin/raycast.hpp"

namespace zhskin {
namespace {

constexpr double kPi = 3.14159265358979323846;

// The traced half of N spherical Fibonacci directions (z_k = 1 - (2k+1)/N > 0 for k < N/2),
// with their SH values: y[k*16 + i] = y_i(s_k).
struct DirectionTable {
  int traced = 0;
  std::vector<float> x, y, z;
  std::vector<float> sh;
};

DirectionTable direction_table(int rays) {
  DirectionTable t;
  const std::vector<Vec3> all = spherical_fibonacci(static_cast<std::size_t>(rays));
  for (const Vec3& s : all) {
    if (s.z() <= 0) continue;
    t.x.push_back(float(s.x()));
    t.y.push_back(float(s.y()));
    t.z.push_back(float(s.z()));
    double y[kShCoeffs];
    sh_eval_unit(s.x(), s.y(), s.z(), y);
    for (double v : y) t.sh.push_back(float(v));
  }
  t.traced = static_cast<int>(t.x.size());
  return t;
}

// splitmix64: the per-vertex twist angle, a pure function of (seed, vertex).
double twist_angle(std::uint64_t seed, std::uint64_t vertex) {
  std::uint64_t z = seed * 0x9E3779B97F4A7C15ull + vertex + 0x632BE59BD9B4E019ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  return 2.0 * kPi * double(z >> 11) * (1.0 / 9007199254740992.0);
}

// Coefficients of s -> f(R_z(φ) s)'s companion: y(R_z(φ) u) = D(R_z(φ)) y(u), per band and
// |m|: out_{l,m} = cos(mφ) a_{l,m} - sin(mφ) a_{l,-m}, out_{l,-m} = cos(mφ) a_{l,-m} + sin(mφ) a_{l,m}.
void rotate_about_z(double phi, const float* a, float scale, float* out) {
  out[0] = float(a[0] * scale);
  for (int l = 1; l < kShBands; ++l) {
    out[sh_index(l, 0)] = float(a[sh_index(l, 0)] * scale);
    for (int m = 1; m <= l; ++m) {
      const double c = std::cos(m * phi), s = std::sin(m * phi);
      const double p = a[sh_index(l, m)], q = a[sh_index(l, -m)];
      out[sh_index(l, m)] = float((c * p - s * q) * scale);
      out[sh_index(l, -m)] = float((c * q + s * p) * scale);
    }
  }
}

}  // namespace

std::vector<double> bake_frame_times(const Clip& clip, int frames) {
  if (!(clip.duration > 0) || frames <= 1) return {0.0};
  std::vector<double> t(static_cast<std::size_t>(frames));
  for (int k = 0; k < frames; ++k) t[k] = k * clip.duration / frames;
  return t;
}

BakeSettings resolve_bake_settings(const Character& c, BakeSettings s) {
  if (s.rays < 32 || s.rays % 2 != 0 || s.rays > (1 << 20))
    throw Error("bake: --rays must be an even number in [32, 1048576], got " + std::to_string(s.rays));
  if (s.augment_rays != 0 && (s.augment_rays < 32 || s.augment_rays % 2 != 0 || s.augment_rays > (1 << 20)))
    throw Error("bake: --augment-rays must be 0 (as --rays) or an even number in [32, 1048576], got " +
                std::to_string(s.augment_rays));
  if (s.frames < 1 || s.frames > 100000) throw Error("bake: --frames must be in [1, 100000], got " + std::to_string(s.frames));
  if (!(s.offset_fraction > 0 && s.offset_fraction < 0.1)) throw Error("bake: ray offset fraction must be in (0, 0.1)");
  if (s.animations.empty()) {
    for (const Clip& clip : c.clips) s.animations.push_back(clip.name);
  } else {
    for (const std::string& name : s.animations) (void)c.clip(name);  // throws, listing the clips
  }
  const HoldoutSpec holdout = HoldoutSpec::parse(s.holdout);
  if (holdout.rule == HoldoutSpec::Rule::animation &&
      std::find(s.animations.begin(), s.animations.end(), holdout.animation) == s.animations.end())
    throw Error("bake: hold-out '" + s.holdout + "' names an animation that is not baked");
  s.holdout = holdout.str();
  return s;
}

void bake_pose(const SkinnedMesh& mesh, const RayScene& scene, int rays, float offset, std::uint64_t seed,
               float* visibility, float* visibility_cos) {
  static thread_local int cached_rays = -1;
  static thread_local DirectionTable table;
  if (cached_rays != rays) {
    table = direction_table(rays);
    cached_rays = rays;
  }
  const DirectionTable& dirs = table;
  const float weight = float(4.0 * kPi / rays);

  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, mesh.count, 16), [&](const tbb::blocked_range<std::size_t>& r) {
    RayPacket16 packet;
    alignas(64) int valid[16];
    for (std::size_t v = r.begin(); v != r.end(); ++v) {
      const double phi = twist_angle(seed, v);
      const float c = float(std::cos(phi)), s = float(std::sin(phi));
      const Vec3f p = mesh.position(v), t = mesh.tangent(v), b = mesh.bitangent(v), n = mesh.normal(v);
      const Vec3f o = p + offset * n;
      alignas(64) float acc[kShCoeffs] = {}, acc_cos[kShCoeffs] = {};
      for (int k0 = 0; k0 < dirs.traced; k0 += 16) {
        const int count = std::min(16, dirs.traced - k0);
        for (int j = 0; j < 16; ++j) {
          valid[j] = j < count ? -1 : 0;
          const int k = k0 + std::min(j, count - 1);
          // twisted local direction R_z(φ) s_k, then to world with F = [t b n]
          const float lx = c * dirs.x[k] - s * dirs.y[k], ly = s * dirs.x[k] + c * dirs.y[k], lz = dirs.z[k];
          const Vec3f d = lx * t + ly * b + lz * n;
          packet.ox[j] = o.x(), packet.oy[j] = o.y(), packet.oz[j] = o.z();
          packet.dx[j] = d.x(), packet.dy[j] = d.y(), packet.dz[j] = d.z();
          packet.tnear[j] = 0.0f;
          packet.tfar[j] = std::numeric_limits<float>::infinity();
          packet.time[j] = 0, packet.mask[j] = 0xFFFFFFFFu, packet.id[j] = j, packet.flags[j] = 0;
        }
        scene.occluded16(valid, packet);
        for (int j = 0; j < count; ++j) {
          // Branch-free: an occluded ray (tfar = -inf) adds with weight 0.
          const int k = k0 + j;
          const float w = packet.tfar[j] < 0 ? 0.0f : 1.0f, wz = w * dirs.z[k];
          const float* y = &dirs.sh[std::size_t(k) * kShCoeffs];
#pragma omp simd
          for (int i = 0; i < kShCoeffs; ++i) {
            acc[i] += w * y[i];
            acc_cos[i] += wz * y[i];
          }
        }
      }
      if (visibility) rotate_about_z(phi, acc, weight, visibility + v * kShCoeffs);
      if (visibility_cos) rotate_about_z(phi, acc_cos, weight, visibility_cos + v * kShCoeffs);
    }
  });
}

Pose Bake::pose(std::size_t frame) const {
  if (frame < poses.size()) return poses[frame];
  if (!frames.at(frame).is_clip()) throw Error("bake: augmented frame " + std::to_string(frame) + " has no stored pose");
  const Clip& clip = character.clip(animation_of(frame));
  return sample_clip(character, clip, frames[frame].time);
}

void encode_bake_features(Bake& bake, FeatureEncoding encoding) {
  if (encoding == bake.feature_spec.encoding) return;
  bake.feature_spec.encoding = encoding;
  const std::size_t nf = bake.frame_count(), fw = bake.feature_spec.size();
  bake.features.assign(nf * fw, 0.0);
  for (std::size_t f = 0; f < nf; ++f)
    pose_features(bake.character, bake.feature_spec, bake.pose(f), &bake.features[f * fw]);
}

void plan_bake_poses(Bake& bake) {
  const BakeSettings& s = bake.settings;
  bake.frames.clear();
  bake.poses.clear();
  for (std::uint32_t a = 0; a < s.animations.size(); ++a) {
    const Clip& clip = bake.character.clip(s.animations[a]);
    const auto times = bake_frame_times(clip, s.frames);
    for (std::uint32_t k = 0; k < times.size(); ++k) {
      bake.frames.push_back({a, k, times[k]});
      bake.poses.push_back(sample_clip(bake.character, clip, times[k]));
    }
  }
  append_augmented_poses(bake);
}

BakeResult bake_visibility(const Character& c, const BakeSettings& requested, const BakeRun& run) {
  c.validate("bake: character");
  BakeResult result;
  Bake& bake = result.bake;
  bake.character = c;
  // A static mesh is a one-pose character: it gets a zero-length clip "rest" (no tracks:
  // every joint at its bind transform).
  if (bake.character.clips.empty()) {
    Clip rest;
    rest.name = "rest";
    bake.character.clips.push_back(rest);
  }
  bake.settings = resolve_bake_settings(bake.character, requested);
  const BakeSettings& s = bake.settings;

  bake.feature_spec.joints = moving_joints(bake.character, s.animations);
  bake.feature_spec.encoding = s.encoding;
  if (bake.feature_spec.joints.empty() && !s.augment.empty()) {  // nothing to recombine
    bake.settings.augment = BakeAugment{};
    result.warning = "no moving joints (a static character): synthetic poses skipped, its visibility is one pose's";
  }
  plan_bake_poses(bake);  // the clip frames, then the augmented poses
  const std::size_t nf = bake.frames.size(), nv = c.vertex_count(), fw = bake.feature_spec.size();
  bake.features.assign(nf * fw, 0.0);
  bake.visibility.assign(nf * nv * kShCoeffs, 0.0f);
  bake.visibility_cos.assign(cos_frames(bake) * nv * kShCoeffs, 0.0f);

  const float offset = float(s.offset_fraction * bounding_box(c.rest_positions).diagonal());
  std::vector<bool> done(nf, false);
  std::unique_ptr<BakeCheckpoint> checkpoint;
  if (!run.checkpoint.empty()) {
    const std::uint64_t fingerprint = bake_fingerprint(bake);
    checkpoint = std::make_unique<BakeCheckpoint>(run.checkpoint, fingerprint, nf, nv, fw);
    if (run.resume) result.resumed_frames = checkpoint->resume(bake, done);
    else checkpoint->start();
  }

  Progress progress("bake", nf, run.progress);
  progress.advance(result.resumed_frames);
  Skinner skinner(bake.character);
  SkinnedMesh mesh;
  RayScene scene;
  std::size_t finished = result.resumed_frames;
  for (std::size_t f = 0; f < nf; ++f) {
    if (done[f]) continue;
    if (run.frame_filter && !run.frame_filter(f)) continue;
    const Pose& pose = bake.poses[f];
    pose_features(bake.character, bake.feature_spec, pose, &bake.features[f * fw]);
    skinner.skin_pose(pose, mesh);
    scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, c.triangles);
    bake_pose(mesh, scene, s.rays_for(bake.frames[f]), offset, s.seed, &bake.visibility[f * nv * kShCoeffs],
              f < bake.cos_frame_count() ? &bake.visibility_cos[f * nv * kShCoeffs] : nullptr);
    if (checkpoint) checkpoint->append(bake, f);
    if (run.frame_baked) run.frame_baked(bake, f);
    done[f] = true;
    ++finished;
    progress.advance();
    if (run.on_frame && !run.on_frame(finished, nf)) {
      result.complete = finished == nf;
      return result;
    }
  }
  progress.finish();
  return result;
}

}  // namespace zhskin
