// Training the pose code g (offline; METHOD.md §4, pose_code.hpp): fitted to the training
// frames' codes c_f = Uᵀ(t_f - mean), from their clamped pose features x_f.
//   mlp:    tanh hidden layers, a linear output layer, mean squared error in code space (the
//           basis is orthonormal, so this is the squared error of the targets themselves),
//           Adam on minibatches with a cosine learning-rate decay;
//   kernel: Gaussian kernel ridge on M centres (subset of regressors), its width and ridge
//           weight by K-fold cross-validation on the training frames.
// Both are seeded and deterministic: every minibatch gradient is a sum over a fixed number
// of fixed row chunks, in order, so the bytes do not depend on the thread count.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "zhskin/runtime/pose_code.hpp"

namespace zhskin {

struct MlpSettings {
  std::vector<int> hidden = {256, 256};
  int steps = 3000;
  int batch = 256;
  double learning_rate = 2e-3;   // Adam's step at the start; cosine decay to final_rate_ratio of it
  double final_rate_ratio = 0.02;
  double weight_decay = 1e-5;    // decoupled (AdamW), on the weights only
  std::uint64_t seed = 1;
};

struct KernelSettings {
  int centres = 1500;                                      // M (at most the training rows)
  std::vector<double> width_factors = {0.5, 1.0, 2.0};     // × the median centre distance
  std::vector<double> ridge = {1e-4, 1e-3, 1e-2, 1e-1};     // × trace(K_mm)/M
  int folds = 5;
  std::uint64_t seed = 1;
};

// The standardisation of a pose code's inputs: shift = the mean of each column of X (rows:
// training frames, columns: pose features without the constant), scale = 1 / max(std, floor),
// floor = floor_ratio × the largest column std (near-constant features are not blown up).
void set_input_standardisation(PoseCode& code, const Eigen::MatrixXf& X, double floor_ratio = 0.01);

// g for codes C (rows × K) of features X (rows × inputs): a PoseCode with its standardisation,
// out_scale = the RMS of C. `loss` (optional) gets the final training loss (relative to the
// codes' mean square).
PoseCode train_mlp(const Eigen::MatrixXf& X, const Eigen::MatrixXf& C, const MlpSettings& settings, bool progress,
                   double* loss = nullptr);
PoseCode train_kernel(const Eigen::MatrixXf& X, const Eigen::MatrixXf& C, const KernelSettings& settings,
                      bool progress, double* cv_error = nullptr);

// g(x) for every row of X (rows × inputs) -> rows × K, by PoseCode::evaluate.
Eigen::MatrixXf evaluate_codes(const PoseCode& code, const Eigen::MatrixXf& X);

// The MLP's objective, exposed for the finite-difference test: weights W_i (out × in) and biases
// b_i of tanh hidden layers and a linear last layer; loss = (1/rows) Σ_rows ||net(Z) - Y||²; grad
// (if given) receives its gradient in the same shapes.
template <class S>
struct MlpNet {
  std::vector<Eigen::Matrix<S, -1, -1>> W;
  std::vector<Eigen::Matrix<S, -1, 1>> b;
};
template <class S>
S mlp_loss(const MlpNet<S>& net, const Eigen::Matrix<S, -1, -1>& Z, const Eigen::Matrix<S, -1, -1>& Y, MlpNet<S>* grad);

}  // namespace zhskin
