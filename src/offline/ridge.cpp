// Ridge regression (ridge.hpp, METHOD.md §4): the fixed-weight solve and the global
// cross-validated one, which runs on RidgeCv (fit_select.cpp) like the per-vertex selection.
#include "zhskin/offline/ridge.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <numeric>

#include "zhskin/runtime/error.hpp"

namespace zhskin {

Eigen::MatrixXd ridge_solve(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, double lambda) {
  if (A.rows() != B.rows() || A.cols() < 1) fail("ridge: inconsistent matrices");
  // Centred on all rows (the last column, the constant, unpenalised): X = (G + λI)⁻¹ R, the
  // intercept mean_b - mean_a X.
  const int m = int(A.cols()) - 1;
  const Eigen::RowVectorXd mean_a = A.leftCols(m).colwise().mean(), mean_b = B.colwise().mean();
  const Eigen::MatrixXd Ac = A.leftCols(m).rowwise() - mean_a, Bc = B.rowwise() - mean_b;
  Eigen::MatrixXd X(m + 1, B.cols());
  if (m > 0) {
    Eigen::MatrixXd G = Ac.transpose() * Ac;
    G.diagonal().array() += lambda;
    X.topRows(m) = G.ldlt().solve(Ac.transpose() * Bc);
    X.row(m) = mean_b - mean_a * X.topRows(m);
  } else {
    X.row(0) = mean_b;
  }
  return X;
}

RidgeSolution ridge_cv(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, int folds) {
  if (A.rows() != B.rows() || A.cols() < 1) fail("ridge: inconsistent matrices");
  const int n = int(A.rows()), m = int(A.cols()) - 1;
  const RidgeCv cv(A, std::clamp(folds, 2, std::max(2, n)), RidgeCv::global_grid());
  const RidgeCv::Target t = cv.target(B);
  std::vector<int> cols(m);
  std::iota(cols.begin(), cols.end(), 0);
  RidgeSolution sol;
  sol.grid_relative = cv.grid();
  sol.cv_error = cv.can_cross_validate() && m > 0 ? cv.cv_errors(t, cols)
                                                 : std::vector<double>(sol.grid_relative.size(), 0.0);
  const std::size_t best = std::min_element(sol.cv_error.begin(), sol.cv_error.end()) - sol.cv_error.begin();
  sol.lambda_relative = sol.grid_relative[best];
  sol.X = cv.solve(t, cols, sol.lambda_relative);
  sol.lambda = m > 0 ? sol.lambda_relative * cv.weight_scale() : 0.0;
  return sol;
}

}  // namespace zhskin
