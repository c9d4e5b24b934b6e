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

#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/sh.hpp"

namespace zhskin {

class RayScene;
struct RaySceneOptions;
struct BakeFrame;

// Synthetic training poses (bake_augment.cpp, docs/bake.md; METHOD.md §4): poses added after
// the clip frames, made from the training clip frames of the bake's hold-out
// (BakeSettings::holdout) only, so that nothing derived from a held-out frame enters a fit.
//   shuffle:N     N poses: every moving joint takes its local rotation from an independently
//                 drawn training frame (the rest of the pose from one more drawn frame)
//   box:N         N poses: every moving joint's axis-angle rotation (relative to bind, as the
//                 axis-angle pose features) uniform in the training frames' per-component range
//   perturb:N[:S] N poses, each a training frame with every moving joint's rotation composed
//                 with a random rotation (uniform axis, angle ~ U[0, S]; default 0.2 rad)
//   blend:N       N poses, each the whole-pose interpolation (slerp of rotations, lerp of
//                 translations and scales) at t ~ U[0, 1] between two training frames (of
//                 different clips when the bake has more than one)
//   mix:N[:E]     N poses between two training frames A, B: translations and non-moving joints
//                 at one t ~ U[0, 1], every moving joint's rotation at its own
//                 t_j ~ U[-E, 1+E] (default E = 0.25)
// A spec is "none" or a comma-separated list of these; "none" (the library default) bakes
// the clip frames alone. perturb, blend and mix poses name their source frames (a hold-out
// can drop those whose sources it holds out); shuffle and box poses depend on every training
// frame, so only the bake's own hold-out may use them (holdout.hpp).
struct BakeAugment {
  int blend = 0, mix = 0, perturb = 0, shuffle = 0, box = 0;
  double mix_extend = 0.25, perturb_radians = 0.2;
  bool empty() const { return blend + mix + perturb + shuffle + box == 0; }
  int count() const { return blend + mix + perturb + shuffle + box; }
  std::string spec() const;  // canonical form, "none" when empty
};
BakeAugment parse_bake_augment(const std::string& spec);  // throws Error
// What `zhskin bake` and `zhskin demo` use unless told otherwise (docs/generalisation.md
// measures it): 6000 synthetic poses at 256 rays, drawn from blocks:20's training frames.
inline constexpr const char* kDefaultBakeAugment = "shuffle:2000,perturb:2000:0.3,box:2000";
inline constexpr int kDefaultAugmentRays = 256;

struct BakeSettings {
  std::vector<std::string> animations;  // exact clip names; empty: every clip
  int frames = 120;                     // per animation: t_k = k·duration/frames, k < frames
  int rays = 1024;                      // directions over the whole sphere (half are traced)
  int augment_rays = 0;                 // the same for the synthetic poses; 0: rays
  double offset_fraction = 1e-4;        // ray origin offset along n, × bounding-box diagonal
  std::uint64_t seed = 1;               // per-vertex twist of the direction set
  FeatureEncoding encoding = FeatureEncoding::axis_angle;
  BakeAugment augment;                  // extra training poses (none by default)
  // The hold-out whose training clip frames the synthetic poses are drawn from (canonical
  // HoldoutSpec text); "none": every clip frame. zhskin fit uses it by default.
  std::string holdout = "none";
  int rays_for(const BakeFrame& f) const;  // rays, or augment_rays for a synthetic pose
};
// A fingerprint of every field of the settings (the bake's bytes follow from them and the
// character): a change to any field changes it (tests/offline/fingerprint_test.cpp).
std::uint64_t fingerprint(const BakeSettings& settings);

// Where a baked pose comes from. heldout_perturb poses are made in memory for the
// perturb:S hold-out (never written by zhskin bake).
enum class BakePoseKind : std::uint32_t {
  clip = 0, blend = 1, mix = 2, perturb = 3, heldout_perturb = 4, shuffle = 5, box = 6
};
const char* bake_pose_kind_name(BakePoseKind k);

// One baked frame: which clip, which sample, at what time (seconds). Augmented poses keep
// the animation of their first source, index = their number among the augmented poses,
// time 0, and name their source clip frames (a clip frame: itself, twice).
struct BakeFrame {
  std::uint32_t animation = 0;  // index into Bake::animations
  std::uint32_t index = 0;      // k in t_k = k·duration/frames
  double time = 0;
  BakePoseKind kind = BakePoseKind::clip;
  std::uint32_t source[2] = {UINT32_MAX, UINT32_MAX};  // bake frame indices; UINT32_MAX: itself
  bool is_clip() const { return kind == BakePoseKind::clip; }
  bool is_synthetic() const { return kind != BakePoseKind::clip && kind != BakePoseKind::heldout_perturb; }
};

struct Bake {
  Character character;
  BakeSettings settings;            // settings.animations resolved to the clips baked
  std::vector<BakeFrame> frames;
  std::vector<Pose> poses;          // one per frame (the local transforms baked); may be
                                    // empty in hand-made bakes: then clip frames are sampled
  PoseFeatureSpec feature_spec;     // the moving joints of the baked clips
  std::vector<double> features;     // frames × feature_spec.size(), row-major
  std::vector<float> visibility;    // frames × vertices × 16, unweighted SH visibility
  // Cosine-weighted visibility of the leading cos_frame_count() frames (the clip frames, and
  // the hold-out poses of a bake without synthetic poses): the predecessor's baseline, which
  // only the evaluation's clip frames need. cos_frames × vertices × 16.
  std::vector<float> visibility_cos;

  std::size_t frame_count() const { return frames.size(); }
  std::size_t vertex_count() const { return character.vertex_count(); }
  const float* vis(std::size_t frame, std::size_t vertex) const {
    return &visibility[(frame * vertex_count() + vertex) * kShCoeffs];
  }
  const float* vis_cos(std::size_t frame, std::size_t vertex) const {
    return &visibility_cos[(frame * vertex_count() + vertex) * kShCoeffs];
  }
  std::size_t cos_frame_count() const {
    return vertex_count() ? visibility_cos.size() / (vertex_count() * kShCoeffs) : 0;
  }
  const double* frame_features(std::size_t frame) const { return &features[frame * feature_spec.size()]; }
  const std::string& animation_of(std::size_t frame) const { return settings.animations[frames[frame].animation]; }
  // The pose of a baked frame (stored; sampled from its clip when poses is empty).
  Pose pose(std::size_t frame) const;
};

// Recomputes the bake's features in another encoding (same joints) from its poses, so one
// bake serves models of any FeatureEncoding (zhskin fit --features). No-op for the same one.
void encode_bake_features(Bake& bake, FeatureEncoding encoding);

// Sample times of one clip: t_k = k·duration/frames, k = 0..frames-1; one frame (t = 0)
// for a zero-duration clip.
std::vector<double> bake_frame_times(const Clip& clip, int frames);

// The clip frames of the settings' animations, then the augmented poses
// (append_augmented_poses): fills bake.frames and bake.poses.
void plan_bake_poses(Bake& bake);
// How many leading frames get cosine-weighted visibility: those before the first synthetic pose.
std::size_t cos_frames(const Bake& bake);
// Appends settings.augment's poses to bake.frames / bake.poses (bake_augment.cpp);
// deterministic in settings.seed. The clip frames must be in place.
void append_augmented_poses(Bake& bake);
// The moving joints' rotations of a pose composed with random rotations of angle <= S
// (uniform axis, angle ~ U[0, S]); rng state advanced. Used by perturb augmentation and
// the perturb:S hold-out.
Pose perturb_pose(const Bake& bake, const Pose& pose, double max_radians, std::uint64_t& rng);

// For the perturb:S hold-out (fit.hpp): a copy of the bake with one heldout_perturb pose
// per held-out clip frame of blocks:20 (that frame perturbed by up to S radians, seeded by
// the bake's seed), ray-traced with the bake's own settings. Other specs: the bake as is.
Bake with_holdout_poses(const Bake& bake, const std::string& holdout_spec, bool progress = false);

// The bake without its synthetic poses (the clip frames and any heldout_perturb poses, in
// order, sources renumbered): what the paper's models and the evaluation's baselines train on.
Bake without_synthetic_poses(const Bake& bake);

// The bake settings zhskin ships (the CLI's defaults): BakeSettings{} (the library's plain
// clip-frame bake) plus kDefaultBakeAugment at kDefaultAugmentRays under hold-out blocks:20.
BakeSettings shipped_bake_settings();

// Validates settings against the character (clip names exist, rays >= 32 and even,
// frames >= 1, offset finite and positive) and resolves an empty animation list to all
// clips. Throws Error.
BakeSettings resolve_bake_settings(const Character& c, BakeSettings s);

// The scenes the bake builds, one per frame: a medium-quality BVH and Embree's fast
// (Moeller-Trumbore) triangle test, not the robust (watertight) one: 1.4-1.5x the rays per
// second, and a few rays in 10^8 come out otherwise, either way (docs/bake.md).
RaySceneOptions bake_scene_options();
// What determines a bake's numbers besides its settings, character and poses: 1 robust
// triangle test (the bakes of zhskin before issue 25), 2 bake_scene_options(). In the
// checkpoint fingerprint, so a bake never resumes across kernels.
inline constexpr std::uint32_t kBakeKernelVersion = 2;

// The per-frame kernel: SH visibility of every vertex of one skinned pose. `scene` must
// hold this pose (built with bake_scene_options() to give a bake's bytes). Writes
// vertices × 16 floats to each output (either may be null).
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
  // stay zero. Distributed bakes (zhskin/mpi/bake_mpi.hpp) split the frame list this way, so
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
  std::string warning;             // one line, or empty
};
BakeResult bake_visibility(const Character& c, const BakeSettings& settings, const BakeRun& run = {});

// The bake file (docs/formats.md): written atomically; read with full validation.
inline constexpr char kBakeMagic[9] = "ZHSKBAKE";
// Version 2 stores every baked pose, its kind and sources, and the augmentation spec;
// version 1 files (clip frames only) are still read, their poses sampled from the clips.
// Version 3 adds the synthetic kinds shuffle and box, the synthetic poses' ray count and
// the hold-out they were drawn under, and keeps cosine-weighted visibility for the frames
// before the first synthetic pose only.
inline constexpr std::uint32_t kBakeVersion = 3;
void save_bake(const std::string& path, const Bake& bake);
Bake load_bake(const std::string& path);

}  // namespace zhskin
