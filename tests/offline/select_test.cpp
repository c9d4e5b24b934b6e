// Per-vertex selection (fit_select.cpp): the fold statistics against explicit per-fold ridge
// fits, and forward selection recovering the joints a synthetic linear target depends on.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <random>

#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/ridge.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;

namespace {

// Rows of `groups` groups of 3 random columns each, then the constant.
Eigen::MatrixXd random_features(int rows, int groups, std::mt19937& rng) {
  std::normal_distribution<double> g;
  Eigen::MatrixXd A(rows, groups * 3 + 1);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < groups * 3; ++c) A(r, c) = 0.4 * std::sin(0.05 * r * (c + 1)) + 0.3 * g(rng);
    A(r, groups * 3) = 1;
  }
  return A;
}

// Brute-force K-fold CV error of ridge (unpenalised intercept) on columns `cols`: an
// explicit centred solve per fold, then the squared error on the fold's own rows.
double brute_cv(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const std::vector<int>& cols, int folds,
                double lambda_relative) {
  const int n = int(A.rows()), m = int(A.cols()) - 1;
  // scale: trace of the centred Gram of all rows / m
  Eigen::MatrixXd Ac = A.leftCols(m);
  Ac.rowwise() -= Ac.colwise().mean();
  const double scale = (Ac.transpose() * Ac).trace() / m;
  double err = 0;
  for (int k = 0; k < folds; ++k) {
    std::vector<int> tr, va;
    for (int r = 0; r < n; ++r) (r * folds / n == k ? va : tr).push_back(r);
    Eigen::MatrixXd At(tr.size(), cols.size()), Bt(tr.size(), B.cols());
    for (std::size_t i = 0; i < tr.size(); ++i) {
      for (std::size_t c = 0; c < cols.size(); ++c) At(i, c) = A(tr[i], cols[c]);
      Bt.row(i) = B.row(tr[i]);
    }
    const Eigen::RowVectorXd ma = At.colwise().mean(), mb = Bt.colwise().mean();
    At.rowwise() -= ma;
    Bt.rowwise() -= mb;
    Eigen::MatrixXd H = At.transpose() * At;
    H.diagonal().array() += lambda_relative * scale * double(tr.size()) / n;
    const Eigen::MatrixXd X = H.ldlt().solve(At.transpose() * Bt);
    for (int r : va) {
      Eigen::RowVectorXd a(cols.size());
      for (std::size_t c = 0; c < cols.size(); ++c) a(c) = A(r, cols[c]);
      err += ((a - ma) * X + mb - B.row(r)).squaredNorm();
    }
  }
  return err;
}

}  // namespace

TEST(RidgeCv, MatchesExplicitPerFoldFits) {
  std::mt19937 rng(5);
  std::normal_distribution<double> g;
  const Eigen::MatrixXd A = random_features(60, 5, rng);
  const Eigen::MatrixXd B = Eigen::MatrixXd::NullaryExpr(60, 4, [&]() { return g(rng); }) + A.leftCols(4);
  const RidgeCv cv(A, 5);
  const RidgeCv::Target t = cv.target(B);
  for (const std::vector<int>& cols : {std::vector<int>{}, std::vector<int>{0, 1, 2}, std::vector<int>{3, 4, 5, 9, 10, 11}}) {
    const std::vector<double> e = cv.cv_errors(t, cols);
    for (std::size_t i = 0; i < cv.grid().size(); ++i)
      EXPECT_NEAR(e[i], brute_cv(A, B, cols, 5, cv.grid()[i]), 1e-8 * (1 + e[i])) << "set of " << cols.size() << ", λ " << i;
  }
  // The all-row solve against a direct ridge solve with the same absolute weight.
  const std::vector<int> cols = {0, 1, 2, 6, 7, 8};
  const Eigen::MatrixXd X = cv.solve(t, cols, 0.1);
  Eigen::MatrixXd Asub(60, cols.size() + 1);
  for (std::size_t c = 0; c < cols.size(); ++c) Asub.col(c) = A.col(cols[c]);
  Asub.col(cols.size()) = A.col(15);
  Eigen::MatrixXd Ac = A.leftCols(15);
  Ac.rowwise() -= Ac.colwise().mean();
  const double lambda = 0.1 * (Ac.transpose() * Ac).trace() / 15;
  EXPECT_LT((X - ridge_solve(Asub, B, lambda)).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(ForwardSelect, RecoversTheTrueJointsOfASyntheticLinearProblem) {
  std::mt19937 rng(11);
  std::normal_distribution<double> g;
  const int groups = 10, rows = 120, d = 6;
  const Eigen::MatrixXd A = random_features(rows, groups, rng);
  std::vector<std::vector<int>> cols_of(groups);
  for (int j = 0; j < groups; ++j) cols_of[j] = {3 * j, 3 * j + 1, 3 * j + 2};
  for (const std::vector<int>& truth : {std::vector<int>{2, 7}, std::vector<int>{0, 4, 9}, std::vector<int>{}}) {
    Eigen::MatrixXd B = Eigen::MatrixXd::Constant(rows, d, 0.7);
    for (int j : truth) {
      const Eigen::MatrixXd W = Eigen::MatrixXd::NullaryExpr(3, d, [&]() { return g(rng); });
      B += A.middleCols(3 * j, 3) * W;
    }
    B += 0.05 * Eigen::MatrixXd::NullaryExpr(rows, d, [&]() { return g(rng); });
    const RidgeCv cv(A, 5);
    const GroupSelection sel = forward_select(cv, cv.target(B), cols_of, 6, 0.02);
    std::vector<int> got = sel.groups;
    std::sort(got.begin(), got.end());
    EXPECT_EQ(got, truth);
    EXPECT_LE(sel.cv_error, sel.cv_error_mean);
  }
}

TEST(ForwardSelect, StopsAtMaxGroupsAndWithTooFewRows) {
  std::mt19937 rng(3);
  const Eigen::MatrixXd A = random_features(80, 6, rng);
  std::vector<std::vector<int>> cols_of(6);
  for (int j = 0; j < 6; ++j) cols_of[j] = {3 * j, 3 * j + 1, 3 * j + 2};
  const Eigen::MatrixXd B = A.leftCols(18) * Eigen::MatrixXd::Ones(18, 2);  // every group matters
  const RidgeCv cv(A, 5);
  EXPECT_EQ(forward_select(cv, cv.target(B), cols_of, 2, 0.0).groups.size(), 2u);
  const Eigen::MatrixXd A6 = A.topRows(6), B6 = B.topRows(6);
  const RidgeCv few(A6, 5);  // 6 rows < 2·5 folds: no CV, the intercept alone
  EXPECT_FALSE(few.can_cross_validate());
  EXPECT_TRUE(forward_select(few, few.target(B6), cols_of, 4, 0.0).groups.empty());
}

TEST(PoseModel, ClampsFeaturesIntoTheTrainingRangeAndKeepsItInTheFile) {
  TubeParams tp;
  tp.segments = 6;
  tp.rings = 3;
  PoseModel m;
  m.character = make_bending_tube(tp).character;
  m.feature_spec.joints = {1};
  m.lobes = 1;
  m.encoding = ZhAxisEncoding::kBand1Vector;
  m.params_per_vertex = zh_param_count(1, m.encoding);
  const std::size_t nv = m.vertex_count(), nf = m.feature_count(), d = m.params_per_vertex;
  std::mt19937 rng(2);
  std::normal_distribution<double> g;
  m.feature_offsets.resize(nv + 1);
  for (std::size_t p = 0; p <= nv; ++p) m.feature_offsets[p] = std::uint32_t(p * nf);
  for (std::size_t p = 0; p < nv; ++p)
    for (std::size_t j = 0; j < nf; ++j) m.feature_index.push_back(std::uint16_t(j));
  for (std::size_t i = 0; i < nv * nf * d; ++i) m.coefficients.push_back(float(g(rng)));
  m.feature_lo = {-0.2f, -0.1f, 0.0f, 1.0f};
  m.feature_hi = {0.3f, 0.1f, 0.5f, 1.0f};
  m.validate();
  // Brute force: Σ_j clamp(f_j) X_p[j] by hand.
  auto expect = [&](const std::vector<double>& f) {
    std::vector<float> want(nv * d, 0.0f);
    for (std::size_t p = 0; p < nv; ++p)
      for (std::size_t j = 0; j < nf; ++j)
        for (std::size_t k = 0; k < d; ++k)
          want[p * d + k] += std::clamp(float(f[j]), m.feature_lo[j], m.feature_hi[j]) * m.coefficients[(p * nf + j) * d + k];
    return want;
  };
  const std::vector<double> outside = {0.9, -0.7, 0.25, 1.0};  // two features far outside, one inside
  std::vector<float> got;
  m.synthesize(outside, got);
  const std::vector<float> want = expect(outside);
  for (std::size_t i = 0; i < got.size(); ++i) EXPECT_NEAR(got[i], want[i], 1e-5);
  const std::string path = ::testing::TempDir() + "/clamp.zhmodel";
  save_model(path, m);
  const PoseModel r = load_model(path);
  EXPECT_EQ(r.feature_lo, m.feature_lo);
  EXPECT_EQ(r.feature_hi, m.feature_hi);
  m.feature_hi[0] = -1.0f;  // an empty range is refused
  EXPECT_THROW(m.validate(), Error);
}
