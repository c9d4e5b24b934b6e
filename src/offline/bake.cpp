// The visibility bake: ray-cast SH visibility per vertex and frame (METHOD.md §2).
#include "zhskin/offline/bake.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <tbb/task_group.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "bake_checkpoint.hpp"
#include "bake_kernel.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/holdout.hpp"
#include "zhskin/offline/progress.hpp"
#include "zhskin/offline/raycast.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/threads.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin {
namespace {

using bake_kernel::DirectionTable;
using bake_kernel::ShSums;
using bake_kernel::VertexTwist;

constexpr double kPi = 3.14159265358979323846;
constexpr int kStreamRays = 512;  // rays per rtcOccluded1M call (a stack array)

DirectionTable make_direction_table(int rays) {
  DirectionTable t;
  t.rays = rays;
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
void rotate_about_z(const VertexTwist& twist, const float* a, float scale, float* out) {
  out[0] = float(a[0] * scale);
  for (int l = 1; l < kShBands; ++l) {
    out[sh_index(l, 0)] = float(a[sh_index(l, 0)] * scale);
    for (int m = 1; m <= l; ++m) {
      const double c = twist.cos_m[m], s = twist.sin_m[m];
      const double p = a[sh_index(l, m)], q = a[sh_index(l, -m)];
      out[sh_index(l, m)] = float((c * p - s * q) * scale);
      out[sh_index(l, -m)] = float((c * q + s * p) * scale);
    }
  }
}

}  // namespace

namespace bake_kernel {

std::shared_ptr<const DirectionTable> direction_table(int rays) {
  static thread_local std::shared_ptr<const DirectionTable> recent[2];  // [0] the last asked for
  if (!recent[0] || recent[0]->rays != rays) {
    std::swap(recent[0], recent[1]);
    if (!recent[0] || recent[0]->rays != rays)
      recent[0] = std::make_shared<const DirectionTable>(make_direction_table(rays));
  }
  return recent[0];
}

VertexTwist vertex_twist(std::uint64_t seed, std::size_t vertex) {
  VertexTwist t;
  t.phi = twist_angle(seed, vertex);
  for (int m = 1; m < kShBands; ++m) {
    t.cos_m[m] = std::cos(m * t.phi);
    t.sin_m[m] = std::sin(m * t.phi);
  }
  return t;
}

VertexRays vertex_rays(const SkinnedMesh& mesh, std::size_t v, float offset, const VertexTwist& twist) {
  VertexRays r;
  r.t = mesh.tangent(v), r.b = mesh.bitangent(v), r.n = mesh.normal(v);
  r.origin = mesh.position(v) + offset * r.n;
  r.c = float(twist.cos_m[1]), r.s = float(twist.sin_m[1]);
  return r;
}

void trace_vertex_stream(const RayScene& scene, const VertexRays& vr, const DirectionTable& dirs, ShSums& sums) {
  OcclusionRay stream[kStreamRays];
  for (int k0 = 0; k0 < dirs.traced; k0 += kStreamRays) {
    const int count = std::min(kStreamRays, dirs.traced - k0);
    for (int j = 0; j < count; ++j) {
      const Vec3f d = vr.direction(dirs, k0 + j);
      stream[j] = {vr.origin.x(), vr.origin.y(), vr.origin.z(), 0.0f, d.x(), d.y(), d.z(), 0.0f,
                   std::numeric_limits<float>::infinity(), 0xFFFFFFFFu, std::uint32_t(j), 0u};
    }
    scene.occluded(stream, std::size_t(count));
    for (int j = 0; j < count; ++j)
      if (!(stream[j].tfar < 0)) sums.add_visible(dirs, k0 + j);  // occluded: tfar = -inf
  }
}

void store_sums(const ShSums& sums, const VertexTwist& twist, int rays, float* visibility, float* visibility_cos) {
  const float weight = float(4.0 * kPi / rays);  // METHOD.md §2: 4π/N per direction
  if (visibility) rotate_about_z(twist, sums.vis, weight, visibility);
  if (visibility_cos) rotate_about_z(twist, sums.vis_cos, weight, visibility_cos);
}

}  // namespace bake_kernel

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

RaySceneOptions bake_scene_options() { return {BvhQuality::medium, /*robust=*/false}; }

void bake_pose(const SkinnedMesh& mesh, const RayScene& scene, int rays, float offset, std::uint64_t seed,
               float* visibility, float* visibility_cos) {
  bake_kernel::bake_vertices(mesh, rays, offset, seed, visibility, visibility_cos,
                             [&](const bake_kernel::VertexRays& vr, const DirectionTable& dirs, ShSums& sums) {
                               bake_kernel::trace_vertex_stream(scene, vr, dirs, sums);
                             });
}

namespace {

// One frame in flight: its skinned mesh, its own ray scene, and a one-thread arena that
// builds the scene's BVH: a tree built on one thread cannot depend on the thread count
// (and the other threads bake other frames meanwhile).
struct FrameSlot {
  SkinnedMesh mesh;
  RayScene scene{bake_scene_options()};
  tbb::task_arena build_arena{1};
};

void bake_frame(Bake& bake, const Skinner& skinner, float offset, std::size_t f, FrameSlot& slot) {
  const std::size_t nv = bake.vertex_count(), fw = bake.feature_spec.size();
  const Pose& pose = bake.poses[f];
  pose_features(bake.character, bake.feature_spec, pose, &bake.features[f * fw]);
  skinner.skin_pose(pose, slot.mesh);
  slot.build_arena.execute([&] {
    slot.scene.build(slot.mesh.px.data(), slot.mesh.py.data(), slot.mesh.pz.data(), slot.mesh.count,
                     bake.character.triangles);
  });
  bake_pose(slot.mesh, slot.scene, bake.settings.rays_for(bake.frames[f]), offset, bake.settings.seed,
            &bake.visibility[f * nv * kShCoeffs],
            f < bake.cos_frame_count() ? &bake.visibility_cos[f * nv * kShCoeffs] : nullptr);
}

}  // namespace

void bake_frames(Bake& bake, const std::vector<std::size_t>& todo, const std::function<bool(std::size_t)>& finished) {
  if (todo.empty()) return;
  const float offset = float(bake.settings.offset_fraction * bounding_box(bake.character.rest_positions).diagonal());
  const Skinner skinner(bake.character);
  // Waves of `width` frames, one per thread, each frame's vertices spread over the threads
  // too (work stealing balances the wave's end); two sets of slots, so one wave bakes while
  // the calling thread reports the one before.
  const std::size_t width = threads_available();  // zhskin/runtime/threads.hpp: as limited by --threads
  const std::size_t waves = (todo.size() + width - 1) / width;
  std::vector<FrameSlot> slots(2 * width);
  auto bake_wave = [&](std::size_t w) {
    const std::size_t first = w * width, count = std::min(width, todo.size() - first);
    tbb::parallel_for(std::size_t(0), count, [&](std::size_t j) {
      bake_frame(bake, skinner, offset, todo[first + j], slots[(w % 2) * width + j]);
    });
  };
  bake_wave(0);
  for (std::size_t w = 0; w < waves; ++w) {
    tbb::task_group next;
    if (w + 1 < waves) next.run([&, w] { bake_wave(w + 1); });
    bool go_on = true;
    for (std::size_t i = w * width; go_on && i < std::min(todo.size(), (w + 1) * width); ++i) go_on = finished(todo[i]);
    next.wait();
    if (!go_on) return;
  }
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
  std::vector<std::size_t> todo;
  for (std::size_t f = 0; f < nf; ++f)
    if (!done[f] && (!run.frame_filter || run.frame_filter(f))) todo.push_back(f);
  std::size_t finished = result.resumed_frames;
  bake_frames(bake, todo, [&](std::size_t f) {
    if (checkpoint) checkpoint->append(bake, f);
    if (run.frame_baked) run.frame_baked(bake, f);
    ++finished;
    progress.advance();
    if (run.on_frame && !run.on_frame(finished, nf)) {
      result.complete = finished == nf;
      return false;
    }
    return true;
  });
  if (!result.complete) return result;
  progress.finish();
  return result;
}

}  // namespace zhskin
