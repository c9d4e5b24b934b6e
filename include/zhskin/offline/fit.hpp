// Fit (offline): a bake's training frames -> the pose model (METHOD.md §3, §4): the linear
// model (the paper) or the pose code, and the SH-space refinement of the lobe models. The model
// it returns is runtime data (zhskin/runtime/model.hpp). Its parts: fit_settings.hpp (what to
// fit), lobe_fit.hpp (per-frame lobes), ridge.hpp (CV ridge, selection), measures.hpp (§7).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "zhskin/offline/bake.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/holdout.hpp"
#include "zhskin/offline/lobe_fit.hpp"
#include "zhskin/runtime/model.hpp"

namespace zhskin {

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

}  // namespace zhskin
