// Fit (offline): multi-lobe ZH fits over a bake, then the pose -> lobes linear model
// (METHOD.md §3, §4, §7). The model it returns is runtime data (zhskin/runtime/model.hpp).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "zhskin/offline/bake.hpp"
#include "zhskin/offline/holdout.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/offline/pose_code_fit.hpp"
#include "zhskin/runtime/zh.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/lobe_fit.hpp"
#include "zhskin/offline/ridge.hpp"
#include "zhskin/offline/measures.hpp"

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
  int basis = 64;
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

// Lobe parameters (zh.hpp flat encoding) of every frame and vertex: frames × vertices × d.
// Each vertex runs through each animation's frames in order, the first cold-fitted and the
// rest warm-started from the previous frame, so parameters move continuously.
struct LobeFits {
  int lobes = 0, d = 0;
  ZhAxisEncoding encoding = ZhAxisEncoding::kHemisphereXY;
  std::vector<float> params;    // frames × vertices × d
  std::vector<float> residual;  // frames × vertices: ||v - Σh||² of each fit
  double seconds = 0;
};
LobeFits fit_lobes(const Bake& bake, int lobes, ZhAxisEncoding encoding, double lobe_ridge, bool progress);

// Ridge regression with the ridge weight chosen by K-fold cross-validation over
// contiguous blocks of rows: columns of A are features (the last one the constant,
// never penalised), B's columns targets. Features and targets are centred on the
// training rows, so the penalty acts on the pose-dependent part only.
struct RidgeSolution {
  Eigen::MatrixXd X;            // A.cols() × B.cols()
  double lambda = 0;            // the chosen weight (absolute)
  double lambda_relative = 0;   // relative to trace(AᵀA)/cols (centred)
  std::vector<double> grid_relative, cv_error;  // the CV curve
};
RidgeSolution ridge_cv(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, int folds);
// The same with a fixed absolute λ.
Eigen::MatrixXd ridge_solve(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, double lambda);

// ---- per-vertex selection (fit_select.cpp) -------------------------------------------

// K-fold cross-validation of ridge regressions on one feature matrix A (rows: training
// frames; columns: features, the last the constant, never penalised), shared by every
// target block B: folds are contiguous row blocks; per fold the feature Gram matrices
// centred on the fold's training rows are computed once, and a target adds only its
// cross products. Ridge weights are relative to trace(AᵀA)/m of the centred A (m the
// non-constant columns), scaled to each fold's row count. Needs rows >= 2·folds for CV.
class RidgeCv {
 public:
  RidgeCv(const Eigen::MatrixXd& A, int folds);
  struct Target {  // per fold (the last entry: all rows)
    std::vector<Eigen::RowVectorXd> mean_b;
    std::vector<Eigen::MatrixXd> R, Rv;  // centred Aᵀ B on training / validation rows
    std::vector<double> bv;              // Σ ||b - mean_b||² on validation rows
  };
  Target target(const Eigen::MatrixXd& B) const;
  // Σ over folds of the validation squared error of the ridge on feature columns `cols`
  // (non-constant columns; the intercept is always fitted), per relative weight of grid().
  // An empty set predicts the training mean.
  std::vector<double> cv_errors(const Target& t, const std::vector<int>& cols) const;
  // The ridge on all rows: (cols.size() + 1) × B.cols(), the last row the intercept.
  Eigen::MatrixXd solve(const Target& t, const std::vector<int>& cols, double lambda_relative) const;
  const std::vector<double>& grid() const;
  bool can_cross_validate() const { return folds_ > 0; }

 private:
  int m_ = 0, folds_ = 0;  // folds_ = 0: too few rows, no CV
  double scale_ = 1;
  std::vector<std::vector<int>> train_rows_, val_rows_;  // per fold, then all rows (train only)
  std::vector<Eigen::RowVectorXd> mean_a_;
  std::vector<Eigen::MatrixXd> G_, Gv_;  // centred on the fold's training mean
  std::vector<double> row_share_;        // training rows of the fold / all rows
  const Eigen::MatrixXd* A_ = nullptr;
};

// Greedy forward selection of feature groups (a group: the columns of one joint): starting
// from the intercept alone, repeatedly add the group whose addition gives the lowest CV
// error (each candidate at its own best ridge weight), while that error is at least
// min_gain (relative) below the current one and fewer than max_groups are chosen.
struct GroupSelection {
  std::vector<int> groups;       // chosen group indices, in the order added
  std::vector<int> columns;      // their columns, ascending
  double lambda_relative = 0;    // the CV-best weight of the final set
  double cv_error = 0, cv_error_mean = 0;  // final set / intercept only
};
GroupSelection forward_select(const RidgeCv& cv, const RidgeCv::Target& t,
                              const std::vector<std::vector<int>>& groups, int max_groups, double min_gain);

struct FitReport {
  Holdout holdout;
  std::vector<std::uint32_t> trained;  // the frames the model was fitted on
  double lobe_seconds = 0, model_seconds = 0;
  double ridge_relative = 0;
  double mean_features_per_vertex = 0;
  LobeFits lobes;  // the per-frame lobe fits (lobe targets; for eval: the best lobes can do)
  // pose_code: the share of the training targets' variance the basis holds, the code's
  // training error (relative to the codes' mean square), seconds of the basis and the code.
  double basis_captured = 0, code_error = 0, basis_seconds = 0, code_seconds = 0;
  std::string warning;  // one line, or empty (e.g. a static character)
};

// Fits the model on the training frames: the per-frame lobe fits (lobe targets), then the
// linear model or the pose code model. A character without moving joints gets the constant
// model (its baked visibility, the hold-out skipped) and a warning in the report.
PoseModel fit_model(const Bake& bake, const FitSettings& settings, FitReport* report = nullptr);
// The pose code model (fit_pose_code.cpp): PCA basis of the training targets, g trained on
// the codes, the basis re-solved for g. Called by fit_model for ModelKind::pose_code.
PoseModel fit_pose_code_model(const Bake& bake, const FitSettings& settings, FitReport& report);

// ---- SH-space refinement (fit_refine.cpp) ------------------------------------------

// One vertex: A (training frames × its features, the constant last), V (frames × 16, the
// target SH), coefficients X (features × d). The objective is
//   Σ_f ||SH(zh_decode(Xᵀ a_f)) - v_f||² + λ ||X without its last row||²
// (METHOD.md §3-4: the lobes the runtime synthesises, judged in SH space).
double sh_objective(const Eigen::MatrixXd& A, const Eigen::MatrixXd& V, int lobes, ZhAxisEncoding encoding,
                    double lambda, const Eigen::MatrixXd& X);
// Levenberg-Marquardt on sh_objective from X (refined in place); the Jacobian of frame f
// is Jp_f ⊗ a_fᵀ, Jp_f (16 × d) by central differences. Returns the final objective
// (never above the starting one).
double refine_sh(const Eigen::MatrixXd& A, const Eigen::MatrixXd& V, int lobes, ZhAxisEncoding encoding,
                 double lambda, int iterations, Eigen::MatrixXd& X);
// Mean over the vertices and training frames of ||∂SH/∂param||² at the lobe fits: the
// factor that converts a parameter-space ridge weight into an SH-space one.
double sh_map_gain(const LobeFits& fits, std::size_t vertices, const std::vector<std::uint32_t>& frames);

// ---- measures (METHOD.md §7) ---------------------------------------------------------

// SH of every vertex of every listed frame from lobe parameters (frames × vertices × d).
// Returns listed-frames × vertices × 16.
std::vector<float> lobe_params_to_sh(const std::vector<float>& params, std::size_t vertices, int lobes,
                                     ZhAxisEncoding encoding, const std::vector<std::uint32_t>& frames);

// The model's SH prediction at the listed bake frames (listed × vertices × 16), from the
// frames' own pose features.
std::vector<float> model_sh(const PoseModel& model, const Bake& bake, const std::vector<std::uint32_t>& frames);

// Bake SH (unweighted or cosine-weighted) rearranged to the listed frames' order.
std::vector<float> select_frames(const std::vector<float>& per_frame, std::size_t vertices,
                                 const std::vector<std::uint32_t>& frames);

struct ErrorStats {
  double mean = 0, std = 0;
};
// Per frame Σ_p ||v̂ - v||² / Σ_p ||v||², mean and standard deviation over frames.
// predicted: frames.size() × vertices × 16 (in frames' order); reference: the bake layout.
ErrorStats visibility_error(const std::vector<float>& predicted, const std::vector<float>& reference,
                            std::size_t vertices, const std::vector<std::uint32_t>& frames);
// Share of pose-dependent variance left: Σ ||v̂ - ref||² / Σ ||mean_p - ref||², mean_p the
// per-vertex mean of ref over the training frames.
double variance_share(const std::vector<float>& predicted, const std::vector<float>& reference, std::size_t vertices,
                      const std::vector<std::uint32_t>& heldout, const std::vector<std::uint32_t>& training);

}  // namespace zhskin
