// Training the pose code (pose_code_fit.hpp, pca.hpp, fit_pose_code.cpp): the MLP gradient
// against central finite differences, the randomised PCA against a dense SVD, the trainers on
// functions with a known answer, bit-identical results for any thread count, and the pose code
// model end to end on the bending tube (held-out frames better than the paper's linear model).
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <Eigen/SVD>
#include <cmath>
#include <random>

#include "test_support.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/offline/fit.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/measures.hpp"
#include "zhskin/offline/pca.hpp"
#include "zhskin/offline/pose_code_fit.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;

namespace {

MlpNet<double> random_net(const std::vector<int>& widths, std::mt19937& rng) {
  std::normal_distribution<double> g(0.0, 0.7);
  MlpNet<double> net;
  for (std::size_t l = 0; l + 1 < widths.size(); ++l) {
    net.W.push_back(Eigen::MatrixXd::NullaryExpr(widths[l + 1], widths[l], [&] { return g(rng); }));
    net.b.push_back(Eigen::VectorXd::NullaryExpr(widths[l + 1], [&] { return g(rng); }));
  }
  return net;
}

// Rows x_f in [-1, 1]^J and a smooth nonlinear target c(x) of K values.
void smooth_problem(int n, int J, int K, std::uint32_t seed, Eigen::MatrixXf& X, Eigen::MatrixXf& C) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1, 1);
  X = Eigen::MatrixXf::NullaryExpr(n, J, [&] { return u(rng); });
  C.resize(n, K);
  for (int r = 0; r < n; ++r)
    for (int k = 0; k < K; ++k)
      C(r, k) = std::sin(1.5f * X(r, k % J) + 0.5f * k) * std::cos(X(r, (k + 1) % J)) / float(1 + k);
}

double relative_error(const Eigen::MatrixXf& a, const Eigen::MatrixXf& b) {
  return std::sqrt(double((a - b).squaredNorm()) / double(b.squaredNorm()));
}

}  // namespace

TEST(MlpLoss, GradientMatchesCentralDifferences) {
  std::mt19937 rng(3);
  const MlpNet<double> net = random_net({5, 7, 6, 3}, rng);
  std::normal_distribution<double> g;
  const Eigen::MatrixXd Z = Eigen::MatrixXd::NullaryExpr(11, 5, [&] { return g(rng); });
  const Eigen::MatrixXd Y = Eigen::MatrixXd::NullaryExpr(11, 3, [&] { return g(rng); });
  MlpNet<double> grad;
  mlp_loss(net, Z, Y, &grad);
  const double h = 1e-6;
  double worst = 0;
  for (std::size_t l = 0; l < net.W.size(); ++l) {
    for (Eigen::Index i = 0; i < net.W[l].size(); ++i) {
      MlpNet<double> a = net, b = net;
      a.W[l].data()[i] += h, b.W[l].data()[i] -= h;
      const double fd = (mlp_loss<double>(a, Z, Y, nullptr) - mlp_loss<double>(b, Z, Y, nullptr)) / (2 * h);
      worst = std::max(worst, std::abs(fd - grad.W[l].data()[i]) / std::max(1.0, std::abs(fd)));
    }
    for (Eigen::Index i = 0; i < net.b[l].size(); ++i) {
      MlpNet<double> a = net, b = net;
      a.b[l](i) += h, b.b[l](i) -= h;
      const double fd = (mlp_loss<double>(a, Z, Y, nullptr) - mlp_loss<double>(b, Z, Y, nullptr)) / (2 * h);
      worst = std::max(worst, std::abs(fd - grad.b[l](i)) / std::max(1.0, std::abs(fd)));
    }
  }
  EXPECT_LT(worst, 1e-7);
}

TEST(Pca, RandomisedBasisSpansTheDenseSvdsLeadingSubspace) {
  // A 300 × 500 matrix: rank-8 structure with a decaying spectrum, plus small noise.
  std::mt19937 rng(5);
  std::normal_distribution<float> g;
  const int n = 300, w = 500, K = 6;
  Eigen::MatrixXf A = Eigen::MatrixXf::NullaryExpr(n, 8, [&] { return g(rng); }), B = Eigen::MatrixXf::NullaryExpr(8, w, [&] { return g(rng); });
  for (int k = 0; k < 8; ++k) A.col(k) *= std::pow(0.6f, float(k));
  Eigen::Matrix<float, -1, -1, Eigen::RowMajor> T = A * B + 0.01f * Eigen::MatrixXf::NullaryExpr(n, w, [&] { return g(rng); });
  T.rowwise() += Eigen::RowVectorXf::LinSpaced(w, -1, 1);  // a mean to remove
  TargetRows rows;
  rows.width = w;
  for (int r = 0; r < n; ++r) rows.rows.push_back(T.row(r).data());
  const PcaBasis pca = pca_basis(rows, K, 1);
  // Dense reference: the SVD of the centred matrix.
  Eigen::MatrixXd Tc = T.cast<double>();
  const Eigen::RowVectorXd mean = Tc.colwise().mean();
  Tc.rowwise() -= mean;
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(Tc, Eigen::ComputeThinV);
  for (int j = 0; j < w; ++j) EXPECT_NEAR(pca.mean[j], mean(j), 1e-5);
  const Eigen::MatrixXd V = svd.matrixV().leftCols(K), U = pca.basis.cast<double>();
  EXPECT_LT((U.transpose() * U - Eigen::MatrixXd::Identity(K, K)).cwiseAbs().maxCoeff(), 1e-5);
  // Principal angles: the projector difference is small.
  EXPECT_LT((U * U.transpose() - V * V.transpose()).norm(), 1e-3);
  for (int k = 0; k < K; ++k) EXPECT_NEAR(pca.singular(k), svd.singularValues()(k), 1e-4 * svd.singularValues()(0));
  EXPECT_NEAR(pca.total, Tc.squaredNorm(), 1e-4 * Tc.squaredNorm());
  // centred_times is (T - 1 meanᵀ) B exactly as a dense product.
  const Eigen::MatrixXf P = Eigen::MatrixXf::NullaryExpr(w, 3, [&] { return g(rng); });
  EXPECT_LT((centred_times(rows, pca.mean, P).cast<double>() - Tc * P.cast<double>()).norm(), 1e-3 * (Tc * P.cast<double>()).norm());
}

TEST(PoseCodeTraining, MlpAndKernelLearnASmoothFunctionTheSameForAnyThreadCount) {
  Eigen::MatrixXf X, C, Xt, Ct;
  smooth_problem(1200, 4, 5, 7, X, C);
  smooth_problem(300, 4, 5, 8, Xt, Ct);  // unseen rows of the same function
  MlpSettings ms;
  ms.hidden = {32, 32};
  ms.steps = 3000;
  ms.batch = 128;
  KernelSettings ks;
  ks.centres = 300;
  PoseCode mlp1, mlp2, ker1, ker2;
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    mlp1 = train_mlp(X, C, ms, false);
    ker1 = train_kernel(X, C, ks, false);
  }
  {
    tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
    mlp2 = train_mlp(X, C, ms, false);
    ker2 = train_kernel(X, C, ks, false);
  }
  for (std::size_t l = 0; l < mlp1.layers.size(); ++l) EXPECT_EQ(mlp1.layers[l].weights, mlp2.layers[l].weights);
  EXPECT_EQ(ker1.alpha, ker2.alpha);
  const double e_mlp = relative_error(evaluate_codes(mlp1, Xt), Ct), e_ker = relative_error(evaluate_codes(ker1, Xt), Ct);
  std::printf("unseen rows: relative error MLP %.4f, kernel ridge %.4f\n", e_mlp, e_ker);
  EXPECT_LT(e_mlp, 0.08);
  EXPECT_LT(e_ker, 0.08);
  // A linear fit of the same data is far worse: the function is nonlinear.
  Eigen::MatrixXf A(X.rows(), X.cols() + 1);
  A << X, Eigen::VectorXf::Ones(X.rows());
  const Eigen::MatrixXf Wl = A.colPivHouseholderQr().solve(C);
  Eigen::MatrixXf At(Xt.rows(), Xt.cols() + 1);
  At << Xt, Eigen::VectorXf::Ones(Xt.rows());
  EXPECT_GT(relative_error(At * Wl, Ct), 3 * std::max(e_mlp, e_ker));
}

TEST(PoseCodeModel, BendingTubeBeatsTheLinearModelOnHeldOutFramesAndRoundTrips) {
  TubeParams tp;
  tp.segments = 12;
  tp.rings = 9;
  tp.bend_degrees = 120;
  const Tube tube = make_bending_tube(tp);
  BakeSettings bs;
  bs.frames = 40;
  bs.rays = 256;
  bs.augment = parse_bake_augment("box:160");
  bs.augment_rays = 128;
  bs.holdout = "every:4";
  Bake bake;
  {
    tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
    bake = bake_visibility(tube.character, bs).bake;
  }
  FitSettings fs;
  fs.holdout = "every:4";
  fs.model = ModelKind::pose_code;
  fs.target = ModelTarget::sh;
  fs.basis = 8;
  fs.mlp.hidden = {32, 32};
  fs.mlp.steps = 1500;
  fs.mlp.batch = 64;
  FitReport rep;
  PoseModel code1, code2;
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    code1 = fit_model(bake, fs, &rep);
  }
  {
    tbb::global_control two(tbb::global_control::max_allowed_parallelism, 2);
    code2 = fit_model(bake, fs);
  }
  EXPECT_EQ(code1.coefficients, code2.coefficients);  // the same bytes whatever the thread count
  EXPECT_EQ(code1.code.layers.back().weights, code2.code.layers.back().weights);
  ASSERT_EQ(code1.input_count(), 9u);
  EXPECT_EQ(rep.trained.size(), 30u + 160u);
  EXPECT_GT(rep.basis_captured, 0.95);

  FitSettings ls = fs;
  ls.model = ModelKind::linear;  // the same SH targets and training poses, linear in the features
  const PoseModel linear = fit_model(bake, ls);
  const auto& held = rep.holdout.heldout;
  const double share_code = variance_share(model_sh(code1, bake, held), bake.visibility, bake.vertex_count(), held,
                                           rep.holdout.clip_training);
  const double share_linear = variance_share(model_sh(linear, bake, held), bake.visibility, bake.vertex_count(), held,
                                             rep.holdout.clip_training);
  std::printf("held-out variance share: pose code %.4f, linear %.4f\n", share_code, share_linear);
  EXPECT_LT(share_code, 0.6 * share_linear);

  const std::string path = test::temp_dir() + "/code.zhmodel";
  save_model(path, code1);
  const PoseModel back = load_model(path);
  EXPECT_TRUE(back.is_pose_code());
  EXPECT_EQ(back.target, ModelTarget::sh);
  const std::vector<double> xg = pose_features(code1.character, code1.feature_spec, bake.pose(held[3]));
  std::vector<float> a, b;
  code1.synthesize_sh(xg, a);
  back.synthesize_sh(xg, b);
  EXPECT_EQ(a, b);
}
