// What `zhskin fit` fits (offline): the model kind, its targets, the pose code's training
// and the linear model's feature sets, with the shipped and the paper's defaults
// (docs/fit.md).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "zhskin/offline/pose_code_fit.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/zh.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin {

// How each vertex's feature set J_p is chosen (zhskin/runtime/model.hpp).
enum class JointSubsets {
  global,  // every feature (the paper)
  chain,   // joints that move the vertex (its weighted bones and their ancestors below the
           // skeleton root), their children, and the constant
  select,  // chosen per vertex from every moving joint by greedy forward selection under
           // K-fold cross-validation inside the training frames (fit_select.cpp)
};
JointSubsets parse_joint_subsets(const std::string& name);
const char* joint_subsets_name(JointSubsets s);

// Which model the fit makes (model.hpp).
enum class ModelKind {
  linear,     // the paper's: the targets are a linear function of the clamped pose features
  pose_code,  // mean + U·g(x): a PCA basis U of the targets and a nonlinear code g (pose_code.hpp)
};
ModelKind parse_model_kind(const std::string& name);  // linear, pose-code
const char* model_kind_name(ModelKind k);

struct FitSettings {
  ModelKind model = ModelKind::linear;
  ModelTarget target = ModelTarget::lobes;  // lobes (the paper) or the 16 SH coefficients
  // Train on the bake's synthetic poses too (those the hold-out keeps), or on its clip frames only.
  bool synthetic_poses = true;
  // pose_code: K basis columns, the code g and how it is trained, and whether the basis and
  // mean are re-solved by least squares for the trained g's codes (fit_pose_code.cpp).
  int basis = 60;  // measured against 56 and 64: docs/generalisation.md, "K = 60"
  PoseCode::Kind code = PoseCode::Kind::mlp;
  MlpSettings mlp;
  KernelSettings kernel;
  bool refine_basis = false;  // measured: no held-out gain (docs/generalisation.md)
  CoefficientStorage storage = CoefficientStorage::f32;  // of the model file's coefficients
  int lobes = 2;
  // band1 (w = g_1 a) measured best on held-out frames: no sign seam at the equator.
  ZhAxisEncoding encoding = ZhAxisEncoding::kBand1Vector;
  std::string holdout = "blocks:20";
  JointSubsets subsets = JointSubsets::global;  // docs/generalisation.md: select is smaller, global generalises better
  int cv_folds = 5;               // contiguous blocks of the training frames
  // Ridge on the lobes' g in each per-frame fit (ZhFitOptions::ridge): without it two
  // nearly parallel lobes can cancel with huge opposite coefficients, which no linear
  // model can follow (docs/fit.md has the measurements).
  double lobe_ridge = 1e-2;
  // select: at most this many joints per vertex, each added only while it lowers the CV
  // error by at least min_gain (relative).
  int max_joints = 4;
  double min_gain = 0.02;
  // The ridge weight by CV per vertex (true) or shared (false): for global and chain one
  // weight per group of vertices sharing a feature set (global: one for the character),
  // for select one weight for all vertices, minimising the CV error pooled over them.
  bool ridge_per_vertex = false;
  // Store the training poses' feature range in the model, so the runtime clamps features
  // into it (PoseModel::feature_lo/hi) instead of extrapolating.
  bool clamp_features = true;
  // Pose feature encoding of the model (FeatureEncoding); empty: the bake's own. Another
  // one is computed from the bake's poses (encode_bake_features).
  std::optional<FeatureEncoding> features;
  // SH-space refinement (fit_refine.cpp): after the ridge in parameter space, this many
  // Levenberg-Marquardt iterations per vertex on the SH error of the synthesised lobes
  // against the baked SH over the training frames; 0: off. Its ridge weight is
  // sh_refine_lambda_scale × the CV ridge weight × the mean squared gain of the SH map.
  int sh_refine_iterations = 0;
  double sh_refine_lambda_scale = 1e-3;
  bool progress = false;
};

// The fit zhskin ships (the CLI's and the demo's default; docs/generalisation.md measures it):
// the pose code model of the 16 SH coefficients, K = 64, geometric features, a 256-256 MLP trained
// for 6000 Adam steps of 512 rows,
// float16 coefficients. FitSettings{} itself is the paper's linear 2-lobe model.
FitSettings shipped_fit_settings();
// The paper's global linear 2-lobe model (axis-angle features) on the clip frames alone: the
// baseline eval (paper_linear), bench and render --compare set beside the shipped model.
FitSettings paper_fit_settings();

// The defaults of a model kind: pose_code: shipped_fit_settings(); linear: paper_fit_settings().
FitSettings fit_defaults(ModelKind kind);

// What a front end was given for a fit (zhskin fit's options, Python's fit() keywords, the
// demo's): every unset field keeps fit_defaults(model)'s value.
struct FitOptions {
  std::string model = "pose-code";                               // pose-code | linear
  std::optional<std::string> targets;                            // sh | lobes (default: sh for pose-code)
  std::optional<std::string> features;                           // a FeatureEncoding name
  std::optional<std::string> storage;                            // i8 | f16 | f32
  std::optional<std::string> holdout;                            // a HoldoutSpec; "" or unset: the bake's
  std::optional<std::string> code;                               // mlp | kernel
  std::optional<std::string> joints;                             // global | chain | select
  std::optional<std::string> encoding;                           // lobe axes: xy | xyz | band1
  std::optional<std::string> ridge;                              // vertex | group
  std::optional<int> basis, steps, batch, lobes, centres, max_joints, folds, refine_sh;
  std::optional<std::vector<int>> hidden;
  std::optional<bool> synthetic, refine_basis, clamp;
  std::optional<std::uint64_t> seed;                             // the basis's, the MLP's and the kernel's
  std::optional<double> learning_rate, min_gain, refine_lambda, lobe_ridge;
};
// fit_defaults(options.model) with the given fields, each checked (Error, bad argument, naming
// the option and its range).
FitSettings fit_settings_from(const FitOptions& options);

ZhAxisEncoding parse_lobe_encoding(const std::string& name);  // xy | xyz | band1

// A fingerprint of every field that decides a fit's model (all but `progress`): equal settings
// give equal fingerprints, and a change to any field changes it (tests/offline/fingerprint_test).
std::uint64_t fingerprint(const FitSettings& settings);

}  // namespace zhskin
