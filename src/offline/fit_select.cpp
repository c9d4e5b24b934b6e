// Per-vertex feature selection for the pose model (METHOD.md §4; issue 9 option 1):
// cross-validated ridge on column subsets, and greedy forward selection of joint groups.
//
// For fold k with training rows T and validation rows V, features centred on T's mean μ_a
// and targets on T's mean μ_b:
//   G = Σ_T (a-μ_a)(a-μ_a)ᵀ,  R = Σ_T (a-μ_a)(b-μ_b)ᵀ,  X(λ) = (G_S + λI)⁻¹ R_S,
//   validation error = Σ_V ||(a-μ_a)_Sᵀ X - (b-μ_b)||² = tr(XᵀGv_S X) - 2 tr(XᵀRv_S) + bv,
// with Gv, Rv, bv the same sums over V (still centred on T's means). G_S = Q diag(e) Qᵀ
// once per subset and fold gives X for every λ of the grid at O(|S|² d) each.
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>

#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/ridge.hpp"

namespace zhskin {

namespace {
const std::vector<double>& selection_grid() {
  static const std::vector<double> g = {1e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3, 1, 3, 10, 30, 100};
  return g;
}
}  // namespace

const std::vector<double>& RidgeCv::grid() const { return selection_grid(); }

RidgeCv::RidgeCv(const Eigen::MatrixXd& A, int folds) : A_(&A) {
  if (A.cols() < 1) throw Error("ridge: feature matrix without columns");
  const int n = int(A.rows());
  m_ = int(A.cols()) - 1;
  folds = std::max(2, folds);
  folds_ = n >= 2 * folds ? folds : 0;
  for (int k = 0; k <= folds_; ++k) {
    std::vector<int> train, val;
    for (int r = 0; r < n; ++r) (k < folds_ && r * folds_ / n == k ? val : train).push_back(r);
    Eigen::MatrixXd At(train.size(), m_), Av(val.size(), m_);
    for (std::size_t r = 0; r < train.size(); ++r) At.row(r) = A.row(train[r]).head(m_);
    for (std::size_t r = 0; r < val.size(); ++r) Av.row(r) = A.row(val[r]).head(m_);
    const Eigen::RowVectorXd mu = train.empty() ? Eigen::RowVectorXd::Zero(m_) : At.colwise().mean().eval();
    At.rowwise() -= mu;
    Av.rowwise() -= mu;
    G_.push_back(At.transpose() * At);
    Gv_.push_back(Av.transpose() * Av);
    mean_a_.push_back(mu);
    row_share_.push_back(double(train.size()) / std::max(1, n));
    train_rows_.push_back(std::move(train));
    val_rows_.push_back(std::move(val));
  }
  scale_ = m_ > 0 ? std::max(G_.back().trace() / m_, 1e-300) : 1.0;
}

RidgeCv::Target RidgeCv::target(const Eigen::MatrixXd& B) const {
  if (B.rows() != A_->rows()) throw Error("ridge: target rows differ from feature rows");
  Target t;
  for (int k = 0; k <= folds_; ++k) {
    const auto& tr = train_rows_[k];
    const auto& va = val_rows_[k];
    Eigen::MatrixXd Bt(tr.size(), B.cols()), At(tr.size(), m_);
    for (std::size_t r = 0; r < tr.size(); ++r) Bt.row(r) = B.row(tr[r]), At.row(r) = A_->row(tr[r]).head(m_);
    const Eigen::RowVectorXd mb = Bt.colwise().mean();
    Bt.rowwise() -= mb;
    At.rowwise() -= mean_a_[k];
    t.R.push_back(At.transpose() * Bt);
    Eigen::MatrixXd Bv(va.size(), B.cols()), Av(va.size(), m_);
    for (std::size_t r = 0; r < va.size(); ++r) Bv.row(r) = B.row(va[r]), Av.row(r) = A_->row(va[r]).head(m_);
    Bv.rowwise() -= mb;
    Av.rowwise() -= mean_a_[k];
    t.Rv.push_back(Av.transpose() * Bv);
    t.bv.push_back(Bv.squaredNorm());
    t.mean_b.push_back(mb);
  }
  return t;
}

std::vector<double> RidgeCv::cv_errors(const Target& t, const std::vector<int>& cols) const {
  const auto& grid = selection_grid();
  std::vector<double> err(grid.size(), 0.0);
  const int s = int(cols.size());
  for (int k = 0; k < folds_; ++k) {
    if (s == 0) {
      for (double& e : err) e += t.bv[k];
      continue;
    }
    Eigen::MatrixXd G(s, s), Gv(s, s), R(s, t.R[k].cols()), Rv(s, t.R[k].cols());
    for (int i = 0; i < s; ++i) {
      R.row(i) = t.R[k].row(cols[i]);
      Rv.row(i) = t.Rv[k].row(cols[i]);
      for (int j = 0; j < s; ++j) G(i, j) = G_[k](cols[i], cols[j]), Gv(i, j) = Gv_[k](cols[i], cols[j]);
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(G);
    const Eigen::MatrixXd Z = eig.eigenvectors().transpose() * R;
    const Eigen::MatrixXd QtGvQ = eig.eigenvectors().transpose() * Gv * eig.eigenvectors();
    const Eigen::MatrixXd QtRv = eig.eigenvectors().transpose() * Rv;
    for (std::size_t g = 0; g < grid.size(); ++g) {
      const double lambda = grid[g] * scale_ * row_share_[k];
      const Eigen::VectorXd inv = (eig.eigenvalues().array().max(0.0) + lambda).inverse();
      const Eigen::MatrixXd Y = inv.asDiagonal() * Z;  // X = Q Y
      err[g] += (Y.transpose() * QtGvQ * Y).trace() - 2.0 * (Y.transpose() * QtRv).trace() + t.bv[k];
    }
  }
  return err;
}

Eigen::MatrixXd RidgeCv::solve(const Target& t, const std::vector<int>& cols, double lambda_relative) const {
  const int k = folds_, s = int(cols.size());
  const int d = int(t.R[k].cols());
  Eigen::MatrixXd X(s + 1, d);
  if (s > 0) {
    Eigen::MatrixXd G(s, s), R(s, d);
    for (int i = 0; i < s; ++i) {
      R.row(i) = t.R[k].row(cols[i]);
      for (int j = 0; j < s; ++j) G(i, j) = G_[k](cols[i], cols[j]);
    }
    G.diagonal().array() += lambda_relative * scale_;
    X.topRows(s) = G.ldlt().solve(R);
    Eigen::RowVectorXd mu(s);
    for (int i = 0; i < s; ++i) mu(i) = mean_a_[k](cols[i]);
    X.row(s) = t.mean_b[k] - mu * X.topRows(s);
  } else {
    X.row(0) = t.mean_b[k];
  }
  return X;
}

GroupSelection forward_select(const RidgeCv& cv, const RidgeCv::Target& t,
                              const std::vector<std::vector<int>>& groups, int max_groups, double min_gain) {
  GroupSelection sel;
  const auto& grid = cv.grid();
  auto best_of = [](const std::vector<double>& e) { return std::min_element(e.begin(), e.end()) - e.begin(); };
  std::vector<double> current_err = cv.cv_errors(t, {});
  double current = current_err[0];
  sel.cv_error_mean = current;
  sel.lambda_relative = grid[grid.size() / 2];
  if (!cv.can_cross_validate()) {
    sel.cv_error = current;
    return sel;  // too few rows to choose anything: the intercept alone
  }
  std::vector<bool> used(groups.size(), false);
  while (int(sel.groups.size()) < max_groups) {
    int best_group = -1;
    double best_err = std::numeric_limits<double>::infinity();
    std::size_t best_lambda = 0;
    for (std::size_t g = 0; g < groups.size(); ++g) {
      if (used[g]) continue;
      std::vector<int> cols = sel.columns;
      cols.insert(cols.end(), groups[g].begin(), groups[g].end());
      std::sort(cols.begin(), cols.end());
      const std::vector<double> e = cv.cv_errors(t, cols);
      const std::size_t b = best_of(e);
      if (e[b] < best_err) best_err = e[b], best_group = int(g), best_lambda = b;
    }
    if (best_group < 0 || !(best_err < current * (1.0 - min_gain))) break;
    used[best_group] = true;
    sel.groups.push_back(best_group);
    sel.columns.insert(sel.columns.end(), groups[best_group].begin(), groups[best_group].end());
    std::sort(sel.columns.begin(), sel.columns.end());
    current = best_err;
    sel.lambda_relative = grid[best_lambda];
  }
  sel.cv_error = current;
  return sel;
}

}  // namespace zhskin
