// Principal components of a large target matrix (offline): the basis U of the pose code
// model's "target ≈ mean + U·g(x)" (METHOD.md §4). The matrix is never copied: its rows stay
// where they are (the bake's visibility rows, the lobe fits), and every product with it is
// computed in fixed blocks, so the results do not depend on the thread count.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace zhskin {

// Row r of a rows × width matrix T is rows[r][0 .. width).
struct TargetRows {
  std::vector<const float*> rows;
  std::size_t width = 0;
  std::size_t count() const { return rows.size(); }
};

// (T - 1 meanᵀ) B for a width × k matrix B: rows × k.
Eigen::MatrixXf centred_times(const TargetRows& T, const std::vector<float>& mean, const Eigen::MatrixXf& B);
// (T - 1 meanᵀ)ᵀ A for a rows × k matrix A: width × k.
Eigen::MatrixXf centred_transpose_times(const TargetRows& T, const std::vector<float>& mean, const Eigen::MatrixXf& A);

struct PcaBasis {
  std::vector<float> mean;  // width: the mean row
  Eigen::MatrixXf basis;    // width × K, orthonormal columns, by decreasing singular value
  Eigen::VectorXd singular;  // K singular values of T - 1 meanᵀ
  double total = 0;          // ||T - 1 meanᵀ||² (Frobenius)
  double captured() const;   // the share of `total` the K columns hold
};

// The K leading principal directions of T by the randomised range finder with power
// iterations (Halko, Martinsson and Tropp 2011): Ω Gaussian (seeded), Y = (T Tᵀ)^q T Ω
// orthonormalised after every product, then the SVD of Qᵀ T. K <= min(rows, width).
// Throws Error for K out of range or fewer than 2 rows.
PcaBasis pca_basis(const TargetRows& T, int K, std::uint64_t seed, int power_iterations = 2, int oversample = 16);

}  // namespace zhskin
