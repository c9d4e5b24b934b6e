// The pose code model (fit.hpp, METHOD.md §4): target ≈ mean + U·g(x).
//   1. targets t_f of the training frames: the baked SH of every vertex (V·16 values), or the
//      per-frame lobe fits' parameters (V·d);
//   2. mean and PCA basis U (K columns) of the t_f (pca.hpp);
//   3. codes c_f = Uᵀ(t_f - mean); g trained on (x_f, c_f), x_f the clamped pose features;
//   4. U and the mean re-solved by least squares for ĉ_f = g(x_f) (refine_basis);
//   5. the model: per vertex p its K rows of U and its mean, over the inputs u = [g(x); 1].
#include <tbb/parallel_for.h>

#include <Eigen/Cholesky>
#include <chrono>
#include <limits>

#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/fit.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/lobe_fit.hpp"
#include "zhskin/offline/pca.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin {
namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Pose features of the listed frames in `spec`, without the constant: frames × (spec.size()-1).
Eigen::MatrixXf feature_matrix(const Bake& bake, const PoseFeatureSpec& spec, const std::vector<std::uint32_t>& frames) {
  const Eigen::Index J = Eigen::Index(spec.size()) - 1;
  Eigen::MatrixXf X(Eigen::Index(frames.size()), J);
  tbb::parallel_for(std::size_t(0), frames.size(), [&](std::size_t r) {
    const std::vector<double> x = pose_features(bake.character, spec, bake.pose(frames[r]));
    for (Eigen::Index j = 0; j < J; ++j) X(Eigen::Index(r), j) = float(x[j]);
  });
  return X;
}

// [U'; mean'] = argmin Σ_f ||t_f - U ĉ_f - mean||² + λ ||U||² (λ tiny, for conditioning),
// solved through the normal equations of [Ĉ 1]: (K+1) × width.
Eigen::MatrixXf refit_basis(const TargetRows& T, const PcaBasis& pca, const Eigen::MatrixXf& Chat) {
  const Eigen::Index n = Chat.rows(), K = Chat.cols();
  Eigen::MatrixXd A(n, K + 1);
  A.leftCols(K) = Chat.cast<double>();
  A.col(K).setOnes();
  Eigen::MatrixXd M = A.transpose() * A;
  const double lambda = 1e-6 * M.topLeftCorner(K, K).trace() / double(K);
  M.topLeftCorner(K, K) += lambda * Eigen::MatrixXd::Identity(K, K);
  // Aᵀ T: Ĉᵀ T = (Ĉᵀ (T - 1 meanᵀ)) + (Ĉᵀ 1) meanᵀ, 1ᵀ T = n meanᵀ.
  const Eigen::Map<const Eigen::VectorXf> mean(pca.mean.data(), Eigen::Index(pca.mean.size()));
  Eigen::MatrixXd R(K + 1, Eigen::Index(T.width));
  R.topRows(K) = centred_transpose_times(T, pca.mean, Chat).transpose().cast<double>() +
                 Chat.cast<double>().colwise().sum().transpose() * mean.cast<double>().transpose();
  R.row(K) = double(n) * mean.cast<double>().transpose();
  return M.ldlt().solve(R).cast<float>();
}

}  // namespace

PoseModel fit_pose_code_model(const Bake& bake, const FitSettings& s, FitReport& rep) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::size_t nv = bake.vertex_count();
  if (bake.feature_spec.joints.empty()) fail("fit: a pose code needs moving joints (this character has none)");
  const std::vector<std::uint32_t>& train = rep.trained;

  PoseModel model;
  model.character = bake.character;
  model.feature_spec = {bake.feature_spec.joints, s.features.value_or(FeatureEncoding::geometric)};
  model.target = s.target;
  if (s.target == ModelTarget::sh) {
    model.lobes = 0;
    model.params_per_vertex = kShCoeffs;
  } else {
    model.lobes = s.lobes;
    model.encoding = s.encoding;
    model.params_per_vertex = zh_param_count(s.lobes, s.encoding);
  }
  const int d = model.params_per_vertex;

  // 1. The targets, row by row where they already are.
  if (s.target == ModelTarget::lobes) {
    rep.lobes = fit_lobes(bake, s.lobes, s.encoding, s.lobe_ridge, s.progress);
    rep.lobe_seconds = rep.lobes.seconds;
  }
  TargetRows T;
  T.width = nv * std::size_t(d);
  for (std::uint32_t f : train)
    T.rows.push_back(s.target == ModelTarget::sh ? bake.vis(f, 0) : &rep.lobes.params[std::size_t(f) * T.width]);

  // 2-3. Basis, codes, g.
  const auto tb = std::chrono::steady_clock::now();
  const int K = std::min<int>(s.basis, int(std::min(train.size() - 1, T.width)));
  if (K < 1) fail("fit: a pose code needs at least 2 training frames");
  const PcaBasis pca = pca_basis(T, K, s.mlp.seed);
  rep.basis_captured = pca.captured();
  const Eigen::MatrixXf C = centred_times(T, pca.mean, pca.basis);
  rep.basis_seconds = seconds_since(tb);
  const auto tc = std::chrono::steady_clock::now();
  const Eigen::MatrixXf X = feature_matrix(bake, model.feature_spec, train);
  model.code = s.code == PoseCode::Kind::mlp ? train_mlp(X, C, s.mlp, s.progress, &rep.code_error)
                                              : train_kernel(X, C, s.kernel, s.progress, &rep.code_error);
  rep.code_seconds = seconds_since(tc);

  // 4. U and the mean for the codes g gives (or the PCA's own).
  Eigen::MatrixXf rows(K + 1, Eigen::Index(T.width));  // row k < K: basis column k; row K: the mean
  if (s.refine_basis) {
    rows = refit_basis(T, pca, evaluate_codes(model.code, X));
  } else {
    rows.topRows(K) = pca.basis.transpose();
    rows.row(K) = Eigen::Map<const Eigen::RowVectorXf>(pca.mean.data(), Eigen::Index(T.width));
  }

  // 5. Every vertex uses every input: rows K+1, d floats each.
  const std::size_t per = std::size_t(K) + 1;
  model.feature_offsets.resize(nv + 1);
  for (std::size_t p = 0; p <= nv; ++p) model.feature_offsets[p] = std::uint32_t(p * per);
  model.feature_index.resize(nv * per);
  model.coefficients.resize(nv * per * d);
  for (std::size_t p = 0; p < nv; ++p)
    for (std::size_t k = 0; k < per; ++k) {
      model.feature_index[p * per + k] = std::uint16_t(k);
      for (int q = 0; q < d; ++q) model.coefficients[(p * per + k) * d + q] = rows(Eigen::Index(k), Eigen::Index(p * d + q));
    }
  if (s.clamp_features) {  // the training poses' feature range (the constant: [1, 1])
    const Eigen::Index J = X.cols();
    model.feature_lo.assign(J + 1, 1.0f);
    model.feature_hi.assign(J + 1, 1.0f);
    for (Eigen::Index j = 0; j < J; ++j) model.feature_lo[j] = X.col(j).minCoeff(), model.feature_hi[j] = X.col(j).maxCoeff();
  }
  model.joint_subsets = "global";
  rep.mean_features_per_vertex = double(per);
  rep.model_seconds = seconds_since(t0) - rep.lobe_seconds;
  return model;
}

}  // namespace zhskin
