// Principal components of a large target matrix by the randomised range finder (pca.hpp).
#include "zhskin/offline/pca.hpp"

#include <tbb/parallel_for.h>

#include <Eigen/QR>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

#include "zhskin/runtime/error.hpp"

namespace zhskin {
namespace {

constexpr std::size_t kRowBlock = 64;       // rows gathered per task of centred_times
constexpr std::size_t kColumnBlock = 1024;  // columns gathered per task of centred_transpose_times

std::size_t blocks(std::size_t n, std::size_t b) { return (n + b - 1) / b; }

// Rows [r0, r1) of T - 1 meanᵀ, columns [c0, c1), into a (r1-r0) × (c1-c0) matrix.
Eigen::MatrixXf gather(const TargetRows& T, const std::vector<float>& mean, std::size_t r0, std::size_t r1,
                       std::size_t c0, std::size_t c1) {
  Eigen::MatrixXf out(r1 - r0, c1 - c0);
  for (std::size_t r = r0; r < r1; ++r)
    for (std::size_t c = c0; c < c1; ++c) out(r - r0, c - c0) = T.rows[r][c] - mean[c];
  return out;
}

// Columns of A made orthonormal (thin Householder Q, in double).
Eigen::MatrixXf orthonormal(const Eigen::MatrixXf& A) {
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(A.cast<double>());
  return (qr.householderQ() * Eigen::MatrixXd::Identity(A.rows(), A.cols())).cast<float>();
}

// splitmix64 + Box-Muller: a Gaussian matrix that is the same on every platform and thread count.
Eigen::MatrixXf gaussian(std::size_t rows, std::size_t cols, std::uint64_t seed) {
  std::uint64_t state = seed * 0x9E3779B97F4A7C15ull + 0x243F6A8885A308D3ull;
  auto next = [&] {
    std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return double((z ^ (z >> 31)) >> 11) * (1.0 / 9007199254740992.0);
  };
  Eigen::MatrixXf g(rows, cols);
  for (std::size_t c = 0; c < cols; ++c)
    for (std::size_t r = 0; r < rows; ++r) {
      const double u = std::max(next(), 1e-300), v = next();
      g(r, c) = float(std::sqrt(-2.0 * std::log(u)) * std::cos(6.283185307179586 * v));
    }
  return g;
}

}  // namespace

Eigen::MatrixXf centred_times(const TargetRows& T, const std::vector<float>& mean, const Eigen::MatrixXf& B) {
  if (std::size_t(B.rows()) != T.width || mean.size() != T.width) fail("pca: matrix sizes disagree");
  Eigen::MatrixXf out(T.count(), B.cols());
  tbb::parallel_for(std::size_t(0), blocks(T.count(), kRowBlock), [&](std::size_t b) {
    const std::size_t r0 = b * kRowBlock, r1 = std::min(T.count(), r0 + kRowBlock);
    out.middleRows(r0, r1 - r0) = gather(T, mean, r0, r1, 0, T.width) * B;
  });
  return out;
}

Eigen::MatrixXf centred_transpose_times(const TargetRows& T, const std::vector<float>& mean, const Eigen::MatrixXf& A) {
  if (std::size_t(A.rows()) != T.count() || mean.size() != T.width) fail("pca: matrix sizes disagree");
  Eigen::MatrixXf out(T.width, A.cols());
  tbb::parallel_for(std::size_t(0), blocks(T.width, kColumnBlock), [&](std::size_t b) {
    const std::size_t c0 = b * kColumnBlock, c1 = std::min(T.width, c0 + kColumnBlock);
    out.middleRows(c0, c1 - c0) = gather(T, mean, 0, T.count(), c0, c1).transpose() * A;
  });
  return out;
}

double PcaBasis::captured() const { return total > 0 ? singular.squaredNorm() / total : 1.0; }

PcaBasis pca_basis(const TargetRows& T, int K, std::uint64_t seed, int power_iterations, int oversample) {
  const std::size_t n = T.count(), w = T.width;
  if (n < 2) fail("pca: needs at least 2 rows, got " + std::to_string(n));
  if (K < 1 || std::size_t(K) > std::min(n - 1, w))
    fail("pca: " + std::to_string(K) + " components of a " + std::to_string(n) + " x " + std::to_string(w) +
                 " matrix (at most " + std::to_string(std::min(n - 1, w)) + ")");
  PcaBasis out;
  // The mean row and the total variance, per column block (in double).
  out.mean.assign(w, 0.0f);
  std::vector<double> column_total(blocks(w, kColumnBlock), 0.0);
  tbb::parallel_for(std::size_t(0), column_total.size(), [&](std::size_t b) {
    const std::size_t c0 = b * kColumnBlock, c1 = std::min(w, c0 + kColumnBlock);
    for (std::size_t c = c0; c < c1; ++c) {
      double s = 0, s2 = 0;
      for (std::size_t r = 0; r < n; ++r) s += T.rows[r][c];
      const double m = s / double(n);
      for (std::size_t r = 0; r < n; ++r) s2 += (T.rows[r][c] - m) * (T.rows[r][c] - m);
      out.mean[c] = float(m);
      column_total[b] += s2;
    }
  });
  for (double t : column_total) out.total += t;

  // Range finder: Q spans (T Tᵀ)^q T Ω, l = K + oversample columns.
  const std::size_t l = std::min<std::size_t>(std::size_t(K + oversample), std::min(n, w));
  Eigen::MatrixXf Q = orthonormal(centred_times(T, out.mean, gaussian(w, l, seed)));
  for (int i = 0; i < power_iterations; ++i) {
    const Eigen::MatrixXf Z = orthonormal(centred_transpose_times(T, out.mean, Q));
    Q = orthonormal(centred_times(T, out.mean, Z));
  }
  // Bᵀ = (T - 1 meanᵀ)ᵀ Q (w × l): its left singular vectors are T's principal directions.
  const Eigen::MatrixXd Bt = centred_transpose_times(T, out.mean, Q).cast<double>();
  const Eigen::BDCSVD<Eigen::MatrixXd> svd(Bt, Eigen::ComputeThinU);
  out.basis = svd.matrixU().leftCols(K).cast<float>();
  out.singular = svd.singularValues().head(K);
  // A deterministic sign: each column's largest entry positive.
  for (int k = 0; k < K; ++k) {
    Eigen::Index at = 0;
    out.basis.col(k).cwiseAbs().maxCoeff(&at);
    if (out.basis(at, k) < 0) out.basis.col(k) *= -1.0f;
  }
  return out;
}

}  // namespace zhskin
