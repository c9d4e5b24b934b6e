// The visibility bake (METHOD.md §2): for sampled frames of a character's animations,
// ray-cast every vertex's SH visibility, unweighted (the paper's choice) and
// cosine-weighted (the predecessor's baseline), in the vertex frame F = [t b n].
//
//   v_i     = ∫ V_p(s) y_i(s) ds               (V_p = 0 for s·n <= 0)
//   v^cos_i = ∫ V_p(s) max(0, s·n) y_i(s) ds
//
// Directions: N spherical Fibonacci directions over the whole sphere in the vertex frame
// (weight 4π/N each); the N/2 with s·n > 0 are traced, the rest count as occluded. Each
// vertex turns the set about its normal by a fixed pseudo-random angle (a hash of the
// seed and the vertex index), the same in every frame: the Monte Carlo error decorrelates
// across vertices but not across frames, so it does not look like pose dependence to the
// fit. Rays start at p + ε n with ε = offset_fraction · (bind-pose bounding-box diagonal).
// Results do not depend on the thread count: every vertex is computed independently.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "zhskin/character.hpp"
#include "zhskin/sh.hpp"

namespace zhskin {

class RayScene;

struct BakeSettings {
  std::vector<std::string> animations;  // exact clip names; empty: every clip
  int frames = 120;                     // per animation: t_k = k·duration/frames, k < frames
  int rays = 1024;                      // directions over the whole sphere (half are traced)
  double offset_fraction = 1e-4;        // ray origin offset along n, × bounding-box diagonal
  std::uint64_t seed = 1;               // per-vertex twist of the direction set
  FeatureEncoding encoding = FeatureEncoding::axis_angle;
};

// One baked frame: which clip, which sample, at what time (seconds).
struct BakeFrame {
  std::uint32_t animation = 0;  // index into Bake::animations
  std::uint32_t index = 0;      // k in t_k = k·duration/frames
  double time = 0;
};

struct Bake {
  Character character;
  BakeSettings settings;            // settings.animations resolved to the clips baked
  std::vector<BakeFrame> frames;
  PoseFeatureSpec feature_spec;     // the moving joints of the baked clips
  std::vector<double> features;     // frames × feature_spec.size(), row-major
  std::vector<float> visibility;    // frames × vertices × 16, unweighted SH visibility
  std::vector<float> visibility_cos;  // frames × vertices × 16, cosine-weighted

  std::size_t frame_count() const { return frames.size(); }
  std::size_t vertex_count() const { return character.vertex_count(); }
  const float* vis(std::size_t frame, std::size_t vertex) const {
    return &visibility[(frame * vertex_count() + vertex) * kShCoeffs];
  }
  const float* vis_cos(std::size_t frame, std::size_t vertex) const {
    return &visibility_cos[(frame * vertex_count() + vertex) * kShCoeffs];
  }
  const double* frame_features(std::size_t frame) const { return &features[frame * feature_spec.size()]; }
  const std::string& animation_of(std::size_t frame) const { return settings.animations[frames[frame].animation]; }
  // The pose of a baked frame (sampled again from the character's clip).
  Pose pose(std::size_t frame) const;
};

// Sample times of one clip: t_k = k·duration/frames, k = 0..frames-1; one frame (t = 0)
// for a zero-duration clip.
std::vector<double> bake_frame_times(const Clip& clip, int frames);

// Validates settings against the character (clip names exist, rays >= 32 and even,
// frames >= 1, offset finite and positive) and resolves an empty animation list to all
// clips. Throws Error.
BakeSettings resolve_bake_settings(const Character& c, BakeSettings s);

// The per-frame kernel: SH visibility of every vertex of one skinned pose. `scene` must
// hold this pose. Writes vertices × 16 floats to each output (either may be null).
void bake_pose(const SkinnedMesh& mesh, const RayScene& scene, int rays, float offset, std::uint64_t seed,
               float* visibility, float* visibility_cos);

struct BakeRun {
  std::string checkpoint;   // append-only checkpoint of finished frames ("" = none)
  bool resume = false;      // continue from `checkpoint` (same settings required)
  bool progress = false;    // progress bar with ETA on stderr
  // Called after each finished frame with (frames done, total); for tests that stop
  // a bake part-way (return false to stop; the checkpoint keeps what was done).
  std::function<bool(std::size_t, std::size_t)> on_frame;
  // Bake only the frames f for which frame_filter(f) holds (unset: every frame); the others
  // stay zero. Distributed bakes (zhskin/bake_mpi.hpp) split the frame list this way, so
  // each process bakes its share of exactly the frames a single-process bake has.
  std::function<bool(std::size_t)> frame_filter;
  // Called with the bake in progress and the frame index after each baked frame (after
  // its checkpoint record), e.g. to send that frame's rows to another process.
  std::function<void(const Bake&, std::size_t)> frame_baked;
};

// Bakes every frame (all cores; limit them with a tbb::global_control). Throws Error on
// bad settings, and on resuming a checkpoint made with other settings or another
// character. Returns frames_done < total only when on_frame stopped it (`complete`).
struct BakeResult {
  Bake bake;
  bool complete = true;
  std::size_t resumed_frames = 0;  // frames taken from the checkpoint
};
BakeResult bake_visibility(const Character& c, const BakeSettings& settings, const BakeRun& run = {});

// The bake file (docs/formats.md): written atomically; read with full validation.
inline constexpr char kBakeMagic[9] = "ZHSKBAKE";
inline constexpr std::uint32_t kBakeVersion = 1;
void save_bake(const std::string& path, const Bake& bake);
Bake load_bake(const std::string& path);

}  // namespace zhskin
