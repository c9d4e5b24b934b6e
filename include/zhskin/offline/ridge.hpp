// Ridge regression with cross-validated weights (offline, METHOD.md §4): the global solve of
// the linear model, and the per-vertex forward selection of feature groups.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace zhskin {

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

// ---- per-vertex feature selection by CV (fit_select.cpp) ----

// K-fold cross-validation of ridge regressions on one feature matrix A (rows: training
// frames; columns: features, the last the constant, never penalised), shared by every
// target block B: folds are contiguous row blocks; per fold the feature Gram matrices
// centred on the fold's training rows are computed once, and a target adds only its
// cross products. Ridge weights are relative to trace(AᵀA)/m of the centred A (m the
// non-constant columns), scaled to each fold's row count. Needs rows >= 2·folds for CV.
// The one cross-validated ridge of zhskin: ridge_cv (all columns) and the per-vertex selection
// (column subsets) both run on it. grid: the relative weights tried (λ = g · tr(G)/m · the
// fold's share of the rows).
class RidgeCv {
 public:
  RidgeCv(const Eigen::MatrixXd& A, int folds, std::vector<double> grid = selection_grid());
  static std::vector<double> selection_grid();  // 1e-4 .. 100, 12 values
  static std::vector<double> global_grid();     // 1e-6 .. 30, 14 values (ridge_cv)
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
  double weight_scale() const { return scale_; }  // tr(G)/m on all rows: λ = relative weight × this

 private:
  int m_ = 0, folds_ = 0;  // folds_ = 0: too few rows, no CV
  double scale_ = 1;
  std::vector<double> grid_;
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

}  // namespace zhskin
