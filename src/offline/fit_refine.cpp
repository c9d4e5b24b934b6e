// SH-space refinement of the linear pose model (fit.hpp, docs/generalisation.md): the
// ridge fits lobe *parameters*, but the runtime is judged on the SH of the lobes those
// parameters decode to (METHOD.md §7). Per vertex, Levenberg-Marquardt on that SH error,
// started from the ridge solution.
#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>

#include "zhskin/offline/fit.hpp"
#include "zhskin/offline/lobe_fit.hpp"

namespace zhskin {

namespace {

constexpr int kMaxD = kZhMaxLobes * 8;

// SH (16) of the lobes decoded from d parameters: the runtime's decode (float).
void params_to_sh(const double* params, int d, int lobes, ZhAxisEncoding encoding, double* out) {
  float pf[kMaxD];
  for (int q = 0; q < d; ++q) pf[q] = float(params[q]);
  ZhLobeF l[kZhMaxLobes];
  zh_decode(pf, lobes, encoding, l);
  float sh[kShCoeffs];
  zh_to_sh(l, lobes, sh);
  for (int i = 0; i < kShCoeffs; ++i) out[i] = sh[i];
}

// Jp (16 × d) = ∂SH/∂params at y, central differences.
void sh_jacobian(const Eigen::VectorXd& y, int lobes, ZhAxisEncoding encoding, Eigen::MatrixXd& Jp) {
  const int d = int(y.size());
  Jp.resize(kShCoeffs, d);
  double yp[kMaxD], sp[kShCoeffs], sm[kShCoeffs];
  for (int q = 0; q < d; ++q) {
    const double h = 1e-4 * std::max(1.0, std::abs(y(q)));
    std::copy(y.data(), y.data() + d, yp);
    yp[q] = y(q) + h;
    params_to_sh(yp, d, lobes, encoding, sp);
    yp[q] = y(q) - h;
    params_to_sh(yp, d, lobes, encoding, sm);
    for (int i = 0; i < kShCoeffs; ++i) Jp(i, q) = (sp[i] - sm[i]) / (2 * h);
  }
}

}  // namespace

double sh_objective(const Eigen::MatrixXd& A, const Eigen::MatrixXd& V, int lobes, ZhAxisEncoding encoding,
                    double lambda, const Eigen::MatrixXd& X) {
  const Eigen::Index m = A.cols();
  double c = lambda * X.topRows(m - 1).squaredNorm();
  double s[kShCoeffs];
  for (Eigen::Index r = 0; r < A.rows(); ++r) {
    const Eigen::VectorXd y = X.transpose() * A.row(r).transpose();  // params = Xᵀ a_f (METHOD.md §4)
    params_to_sh(y.data(), int(y.size()), lobes, encoding, s);
    for (int i = 0; i < kShCoeffs; ++i) c += (s[i] - V(r, i)) * (s[i] - V(r, i));
  }
  return c;
}

double refine_sh(const Eigen::MatrixXd& A, const Eigen::MatrixXd& V, int lobes, ZhAxisEncoding encoding,
                 double lambda, int iterations, Eigen::MatrixXd& X) {
  const Eigen::Index m = A.cols(), d = X.cols(), n = m * d;
  double mu = 1e-3, c = sh_objective(A, V, lobes, encoding, lambda, X);
  Eigen::MatrixXd H(n, n), Jp, K;
  Eigen::VectorXd g(n);
  for (int it = 0; it < iterations; ++it) {
    // Gauss-Newton normal equations: vec(X) column-major (index q·m + j), J_f = Jp_f ⊗ a_fᵀ,
    // so H = Σ_f (Jp_fᵀ Jp_f) ⊗ (a_f a_fᵀ) and g = Σ_f (Jp_fᵀ r_f) ⊗ a_f.
    H.setZero();
    g.setZero();
    for (Eigen::Index r = 0; r < A.rows(); ++r) {
      const Eigen::VectorXd a = A.row(r).transpose();
      const Eigen::VectorXd y = X.transpose() * a;
      double s[kShCoeffs];
      params_to_sh(y.data(), int(d), lobes, encoding, s);
      Eigen::VectorXd res(kShCoeffs);
      for (int i = 0; i < kShCoeffs; ++i) res(i) = s[i] - V(r, i);
      sh_jacobian(y, lobes, encoding, Jp);
      K = Jp.transpose() * Jp;
      const Eigen::VectorXd k = Jp.transpose() * res;
      const Eigen::MatrixXd aa = a * a.transpose();
      for (Eigen::Index q = 0; q < d; ++q) {
        g.segment(q * m, m) += k(q) * a;
        for (Eigen::Index q2 = q; q2 < d; ++q2) H.block(q * m, q2 * m, m, m) += K(q, q2) * aa;
      }
    }
    for (Eigen::Index q = 0; q < d; ++q)  // the upper blocks, mirrored
      for (Eigen::Index q2 = q + 1; q2 < d; ++q2) H.block(q2 * m, q * m, m, m) = H.block(q * m, q2 * m, m, m).transpose();
    for (Eigen::Index q = 0; q < d; ++q)  // ridge on every row but the constant's
      for (Eigen::Index j = 0; j + 1 < m; ++j) {
        H(q * m + j, q * m + j) += lambda;
        g(q * m + j) += lambda * X(j, q);
      }
    bool accepted = false;
    for (int tries = 0; tries < 6 && !accepted; ++tries) {
      Eigen::MatrixXd Hd = H;
      for (Eigen::Index i = 0; i < n; ++i) Hd(i, i) += mu * std::max(H(i, i), 1e-12);
      const Eigen::VectorXd step = Hd.ldlt().solve(-g);
      Eigen::MatrixXd Xn = X;
      for (Eigen::Index q = 0; q < d; ++q) Xn.col(q) += step.segment(q * m, m);
      const double cn = sh_objective(A, V, lobes, encoding, lambda, Xn);
      if (std::isfinite(cn) && cn < c) {
        X = Xn;
        c = cn;
        mu = std::max(1e-7, mu / 3);
        accepted = true;
      } else {
        mu *= 10;
      }
    }
    if (!accepted) break;  // at a minimum to the damping's resolution
  }
  return c;
}

double sh_map_gain(const LobeFits& fits, std::size_t vertices, const std::vector<std::uint32_t>& frames) {
  const int d = fits.d;
  const std::size_t step = std::max<std::size_t>(1, vertices / 256);  // a sample of vertices is plenty
  double sum = 0;
  std::size_t count = 0;
  Eigen::MatrixXd Jp;
  for (std::size_t p = 0; p < vertices; p += step)
    for (std::uint32_t f : frames) {
      const float* y0 = &fits.params[(std::size_t(f) * vertices + p) * d];
      Eigen::VectorXd y(d);
      for (int q = 0; q < d; ++q) y(q) = y0[q];
      sh_jacobian(y, fits.lobes, fits.encoding, Jp);
      sum += Jp.squaredNorm() / d;
      ++count;
    }
  return count ? sum / double(count) : 1.0;
}

}  // namespace zhskin
