// The kernel-ridge pose code (pose_code_fit.hpp): Gaussian kernel ridge regression on M
// centres (the subset-of-regressors form), width and ridge weight by K-fold CV.
//   α = argmin Σ_f ||K(z_f, ·) α - c_f||² + λ tr(αᵀ K_mm α)  =>  (K_nmᵀ K_nm + λ K_mm) α = K_nmᵀ C
#include <tbb/parallel_for.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "pose_code_support.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/pose_code_fit.hpp"
#include "zhskin/offline/progress.hpp"

namespace zhskin {
namespace {

// K(a_i, b_j) = exp(-||a_i - b_j||² γ), γ = 1/(2w²), rows of A against rows of B.
Eigen::MatrixXd gaussian_kernel(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, double gamma) {
  const Eigen::VectorXd a2 = A.rowwise().squaredNorm(), b2 = B.rowwise().squaredNorm();
  Eigen::MatrixXd K = -2.0 * A * B.transpose();
  K.colwise() += a2;
  K.rowwise() += b2.transpose();
  return (-gamma * K.cwiseMax(0.0)).array().exp().matrix();
}

// The median distance between distinct centres (at most ~2000 pairs, deterministic).
double median_distance(const Eigen::MatrixXd& centres) {
  std::vector<double> d;
  const Eigen::Index m = centres.rows();
  const Eigen::Index step = std::max<Eigen::Index>(1, m * (m - 1) / 2 / 2000);
  Eigen::Index k = 0;
  for (Eigen::Index i = 0; i < m; ++i)
    for (Eigen::Index j = i + 1; j < m; ++j, ++k)
      if (k % step == 0) d.push_back((centres.row(i) - centres.row(j)).norm());
  if (d.empty()) return 1.0;
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  return std::max(d[d.size() / 2], 1e-6);
}

Eigen::MatrixXd solve_alpha(const Eigen::MatrixXd& G, const Eigen::MatrixXd& Kmm, const Eigen::MatrixXd& R, double lambda) {
  const Eigen::MatrixXd H = G + lambda * Kmm + 1e-10 * G.trace() / double(G.rows()) * Eigen::MatrixXd::Identity(G.rows(), G.cols());
  return H.ldlt().solve(R);
}

}  // namespace

PoseCode train_kernel(const Eigen::MatrixXf& X, const Eigen::MatrixXf& C, const KernelSettings& s, bool progress,
                      double* cv_error) {
  if (X.rows() != C.rows() || X.rows() < 2 * std::max(2, s.folds) || C.cols() < 1)
    fail("pose code: kernel ridge needs at least " + std::to_string(2 * std::max(2, s.folds)) + " training rows");
  PoseCode code;
  code.kind = PoseCode::Kind::kernel;
  code.inputs = int(X.cols());
  code.outputs = int(C.cols());
  set_input_standardisation(code, X);
  const Eigen::MatrixXd Z = standardised(code, X).cast<double>();
  const float scale = rms(C);
  code.out_scale.assign(code.outputs, scale);
  const Eigen::MatrixXd Y = (C / scale).cast<double>();
  const Eigen::Index n = Z.rows();

  // Centres: a seeded subset of the training rows, in row order; folds: a seeded partition.
  SplitMix rng(s.seed);
  std::vector<int> rows(n);
  std::iota(rows.begin(), rows.end(), 0);
  rng.shuffle(rows);
  const Eigen::Index m = std::min<Eigen::Index>(std::max(1, s.centres), n);
  std::vector<int> chosen(rows.begin(), rows.begin() + m);
  std::sort(chosen.begin(), chosen.end());
  Eigen::MatrixXd centres(m, Z.cols());
  for (Eigen::Index i = 0; i < m; ++i) centres.row(i) = Z.row(chosen[i]);
  std::vector<int> fold(n);
  for (Eigen::Index i = 0; i < n; ++i) fold[rows[i]] = int(i * s.folds / n);

  const double w0 = median_distance(centres);
  double best = std::numeric_limits<double>::infinity(), best_gamma = 0, best_lambda = 0;
  Progress bar("train pose code (kernel ridge CV)", s.width_factors.size(), progress);
  for (double factor : s.width_factors) {
    const double gamma = 1.0 / (2.0 * (factor * w0) * (factor * w0));
    const Eigen::MatrixXd Knm = gaussian_kernel(Z, centres, gamma), Kmm = gaussian_kernel(centres, centres, gamma);
    const double unit = Kmm.trace() / double(m);
    std::vector<double> err(s.ridge.size(), 0.0);
    for (int k = 0; k < s.folds; ++k) {
      std::vector<Eigen::Index> train, val;
      for (Eigen::Index i = 0; i < n; ++i) (fold[i] == k ? val : train).push_back(i);
      const Eigen::MatrixXd Kt = Knm(train, Eigen::all), Kv = Knm(val, Eigen::all);
      const Eigen::MatrixXd G = Kt.transpose() * Kt, R = Kt.transpose() * Y(train, Eigen::all);
      std::vector<double> fold_err(s.ridge.size());
      tbb::parallel_for(std::size_t(0), s.ridge.size(), [&](std::size_t g) {
        fold_err[g] = (Kv * solve_alpha(G, Kmm, R, s.ridge[g] * unit) - Y(val, Eigen::all)).squaredNorm();
      });
      for (std::size_t g = 0; g < err.size(); ++g) err[g] += fold_err[g];
    }
    for (std::size_t g = 0; g < err.size(); ++g)
      if (err[g] < best) best = err[g], best_gamma = gamma, best_lambda = s.ridge[g] * unit;
    bar.advance();
  }
  bar.finish();
  const Eigen::MatrixXd Knm = gaussian_kernel(Z, centres, best_gamma), Kmm = gaussian_kernel(centres, centres, best_gamma);
  const Eigen::MatrixXd alpha = solve_alpha(Knm.transpose() * Knm, Kmm, Knm.transpose() * Y, best_lambda);
  code.centres.resize(std::size_t(m) * code.inputs);
  code.alpha.resize(std::size_t(m) * code.outputs);
  for (Eigen::Index i = 0; i < m; ++i) {
    for (int j = 0; j < code.inputs; ++j) code.centres[std::size_t(i) * code.inputs + j] = float(centres(i, j));
    for (int o = 0; o < code.outputs; ++o) code.alpha[std::size_t(i) * code.outputs + o] = float(alpha(i, o));
  }
  code.inv_two_width2 = float(best_gamma);
  code.validate("pose code (trained)");
  if (cv_error) *cv_error = best / std::max(1e-30, Y.squaredNorm());
  return code;
}

}  // namespace zhskin
