// Least-squares fitting of c = 1..3 ZH lobes to an SH vector (METHOD.md §3; docs/zh.md).
//
// Objective, with v_{1..3} the 15 coefficients of bands 1..3 (band 0 is fitted exactly by
// g^1_0 = v_0, g^x_0 = 0 for x >= 2):
//   F(a, g) = Σ_{l=1..3} ||v_l - Φ_l(a) g_l||² + μ ||g_l||²,
//   Φ_l(a) = [k_l Y_l(a_1) ... k_l Y_l(a_c)]   (n_l x c, n_l = 2l+1, k_l = sqrt(4π/(2l+1))),
// so that Φ_lᵀΦ_l = [P_l(a_x·a_y)] (addition theorem) and the bands decouple for fixed axes.
// Variable projection: g_l(a) = (Φ_lᵀΦ_l + μI)^-1 Φ_lᵀ v_l; the reduced residual
// r̃(a) = [v - Φg; -sqrt(μ) g] is minimised over the axes by Levenberg-Marquardt with the
// Golub-Pereyra Jacobian. Each axis moves by an exponential map in its tangent plane
// (2 parameters), the tangent basis rebuilt at every iterate.
#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Cholesky>

#include "zhskin/error.hpp"
#include "zhskin/zh.hpp"

namespace zhskin {
namespace {

using V15 = Eigen::Matrix<double, 15, 1>;

constexpr double kMuFloor = 1e-14;  // keeps the Gram matrices SPD when ridge = 0

// Rows of bands 1..3 inside the 15-vector of bands 1..3.
template <int L>
struct Band {
  static constexpr int offset = L * L - 1;  // 0, 3, 8
  static constexpr int size = 2 * L + 1;    // 3, 5, 7
};

// Orthonormal tangent pair of unit a (Duff et al. 2017); any pair works because the
// update is re-parametrised at every iterate.
inline void tangent_basis(const Vec3& a, Vec3& t1, Vec3& t2) {
  const double s = std::copysign(1.0, a.z());
  const double p = -1.0 / (s + a.z());
  const double q = a.x() * a.y() * p;
  t1 = Vec3(1.0 + s * a.x() * a.x() * p, s * q, -s * a.x());
  t2 = Vec3(q, s + a.y() * a.y() * p, -a.y());
}

// k_l y_i(a), i = 1..15 (row i-1), and its derivatives along t1 and t2. The polynomial
// form of sh.hpp; its gradient dotted with a tangent vector is the derivative on the
// sphere whatever the polynomial's extension off the sphere.
inline void zh_basis(const Vec3& a, const Vec3& t1, const Vec3& t2, double* y, double* d1, double* d2) {
  constexpr double k1 = 2.0466534158929770, k2 = 1.5853309190424043, k3 = 1.3398491713813576;
  constexpr double c1 = 0.48860251190291992 * k1;
  constexpr double c2a = 1.0925484305920792 * k2, c2b = 0.31539156525252005 * k2,
                   c2c = 0.54627421529603959 * k2;
  constexpr double c3a = 0.59004358992664352 * k3, c3b = 2.8906114426405538 * k3,
                   c3c = 0.45704579946446572 * k3, c3d = 0.3731763325901154 * k3,
                   c3e = 1.4453057213202769 * k3;
  const double x = a.x(), yy = a.y(), z = a.z();
  const double x2 = x * x, y2 = yy * yy, z2 = z * z;
  double gx[15], gy[15], gz[15];
  // band 1
  y[0] = -c1 * yy;  gx[0] = 0;         gy[0] = -c1;       gz[0] = 0;
  y[1] = c1 * z;    gx[1] = 0;         gy[1] = 0;         gz[1] = c1;
  y[2] = -c1 * x;   gx[2] = -c1;       gy[2] = 0;         gz[2] = 0;
  // band 2
  y[3] = c2a * x * yy;               gx[3] = c2a * yy;       gy[3] = c2a * x;        gz[3] = 0;
  y[4] = -c2a * yy * z;              gx[4] = 0;              gy[4] = -c2a * z;       gz[4] = -c2a * yy;
  y[5] = c2b * (3 * z2 - 1);         gx[5] = 0;              gy[5] = 0;              gz[5] = 6 * c2b * z;
  y[6] = -c2a * x * z;               gx[6] = -c2a * z;       gy[6] = 0;              gz[6] = -c2a * x;
  y[7] = c2c * (x2 - y2);            gx[7] = 2 * c2c * x;    gy[7] = -2 * c2c * yy;  gz[7] = 0;
  // band 3
  y[8] = -c3a * yy * (3 * x2 - y2);  gx[8] = -6 * c3a * x * yy;  gy[8] = -3 * c3a * (x2 - y2);  gz[8] = 0;
  y[9] = c3b * x * yy * z;           gx[9] = c3b * yy * z;       gy[9] = c3b * x * z;           gz[9] = c3b * x * yy;
  y[10] = -c3c * yy * (5 * z2 - 1);  gx[10] = 0;  gy[10] = -c3c * (5 * z2 - 1);  gz[10] = -10 * c3c * yy * z;
  y[11] = c3d * z * (5 * z2 - 3);    gx[11] = 0;  gy[11] = 0;                    gz[11] = c3d * (15 * z2 - 3);
  y[12] = -c3c * x * (5 * z2 - 1);   gx[12] = -c3c * (5 * z2 - 1);  gy[12] = 0;  gz[12] = -10 * c3c * x * z;
  y[13] = c3e * z * (x2 - y2);       gx[13] = 2 * c3e * x * z;  gy[13] = -2 * c3e * yy * z;  gz[13] = c3e * (x2 - y2);
  y[14] = -c3a * x * (x2 - 3 * y2);  gx[14] = -3 * c3a * (x2 - y2);  gy[14] = 6 * c3a * x * yy;  gz[14] = 0;
  for (int i = 0; i < 15; ++i) {
    d1[i] = gx[i] * t1.x() + gy[i] * t1.y() + gz[i] * t1.z();
    d2[i] = gx[i] * t2.x() + gy[i] * t2.y() + gz[i] * t2.z();
  }
}

// Everything the LM iteration needs at one set of axes.
template <int C>
struct VpPoint {
  std::array<Vec3, C> a, t1, t2;
  Eigen::Matrix<double, 15, C> Y;       // Φ, band rows stacked
  Eigen::Matrix<double, 15, 2 * C> D;   // ∂Φ column x along t1 (col 2x) and t2 (col 2x+1)
  std::array<Eigen::Matrix<double, C, C>, 3> Ginv;  // (Φ_lᵀΦ_l + μI)^-1
  Eigen::Matrix<double, C, 3> g;        // g(x, l-1) = g^x_l
  V15 r;                                // v - Φg
  double F = 0;                         // ||r||² + μ||g||²
};

template <int C, int L>
inline void vp_band(const V15& v, double mu, VpPoint<C>& p) {
  constexpr int o = Band<L>::offset, n = Band<L>::size;
  const auto Yl = p.Y.template middleRows<n>(o);
  Eigen::Matrix<double, C, C> G = Yl.transpose() * Yl;
  G.diagonal().array() += mu;
  const Eigen::LLT<Eigen::Matrix<double, C, C>> llt(G);
  p.Ginv[L - 1] = llt.solve(Eigen::Matrix<double, C, C>::Identity());
  const Eigen::Matrix<double, C, 1> gl = p.Ginv[L - 1] * (Yl.transpose() * v.template segment<n>(o));
  p.g.col(L - 1) = gl;
  p.r.template segment<n>(o) = v.template segment<n>(o) - Yl * gl;
}

template <int C>
void vp_evaluate(const V15& v, double mu, VpPoint<C>& p) {
  for (int x = 0; x < C; ++x) {
    tangent_basis(p.a[x], p.t1[x], p.t2[x]);
    zh_basis(p.a[x], p.t1[x], p.t2[x], p.Y.col(x).data(), p.D.col(2 * x).data(), p.D.col(2 * x + 1).data());
  }
  vp_band<C, 1>(v, mu, p);
  vp_band<C, 2>(v, mu, p);
  vp_band<C, 3>(v, mu, p);
  p.F = p.r.squaredNorm() + mu * p.g.squaredNorm();
}

template <int C>
using Jacobian = Eigen::Matrix<double, 15 + 3 * C, 2 * C>;
template <int C>
using AugVec = Eigen::Matrix<double, 15 + 3 * C, 1>;

// Golub-Pereyra Jacobian of r̃ = [v - Φg; -sqrt(μ) g] for one band: for the parameter
// j of lobe x (d = ∂Φ_l[:, x]/∂θ_j, w = G^-1 Φ_lᵀ d, z = G^-1 e_x, s = d·r_l)
//   ∂r_l/∂θ_j      = -(g_x (d - Φ_l w) + s Φ_l z)
//   ∂r̃_aug,l/∂θ_j  = sqrt(μ) (g_x w - s z).
template <int C, int L>
inline void vp_jacobian_band(const VpPoint<C>& p, double smu, Jacobian<C>& J, AugVec<C>& rt) {
  constexpr int o = Band<L>::offset, n = Band<L>::size;
  const auto Yl = p.Y.template middleRows<n>(o);
  const auto rl = p.r.template segment<n>(o);
  const auto& Gi = p.Ginv[L - 1];
  const int ao = 15 + C * (L - 1);
  rt.template segment<C>(ao) = -smu * p.g.col(L - 1);
  for (int j = 0; j < 2 * C; ++j) {
    const int x = j / 2;
    const auto d = p.D.col(j).template segment<n>(o);
    const Eigen::Matrix<double, C, 1> w = Gi * (Yl.transpose() * d);
    const double s = d.dot(rl);
    const double gx = p.g(x, L - 1);
    const Eigen::Matrix<double, C, 1> m = gx * w - s * Gi.col(x);
    J.col(j).template segment<n>(o) = Yl * m - gx * d;
    J.col(j).template segment<C>(ao) = smu * m;
  }
}

template <int C>
void vp_jacobian(const VpPoint<C>& p, double smu, Jacobian<C>& J, AugVec<C>& rt) {
  rt.template head<15>() = p.r;
  vp_jacobian_band<C, 1>(p, smu, J, rt);
  vp_jacobian_band<C, 2>(p, smu, J, rt);
  vp_jacobian_band<C, 3>(p, smu, J, rt);
}

inline Vec3 exp_map(const Vec3& a, const Vec3& t1, const Vec3& t2, double d1, double d2) {
  const Vec3 u = d1 * t1 + d2 * t2;
  const double th = u.norm();
  if (th == 0.0) return a;
  return (std::cos(th) * a + (std::sin(th) / th) * u).normalized();
}

struct LmResult {
  int iterations = 0;
  bool converged = false;
};

// Gradient of F = ||r̃||² in the tangent coordinates of *p: ∇F = 2 Jᵀ r̃; and the
// Gauss-Newton Hessian 2 JᵀJ.
template <int C>
void vp_gradient(const VpPoint<C>& p, double smu, Eigen::Matrix<double, 2 * C, 1>& grad,
                 Eigen::Matrix<double, 2 * C, 2 * C>* gn_hessian) {
  Jacobian<C> J;
  AugVec<C> rt;
  vp_jacobian(p, smu, J, rt);
  grad = 2.0 * (J.transpose() * rt);
  if (gn_hessian) *gn_hessian = 2.0 * (J.transpose() * J);
}

// Riemannian Hessian of F at *p by forward differences of the analytic gradient along
// each tangent coordinate: H_jk = t_j · (grad_amb(exp_p(h e_k)) - grad_amb(p)) / h, with
// grad_amb the gradient as an ambient vector per axis (the exponential map is a
// second-order retraction, so this is the Hessian of F in the coordinates used).
template <int C>
void vp_fd_hessian(const V15& v, double mu, const VpPoint<C>& p, const Eigen::Matrix<double, 2 * C, 1>& grad,
                   VpPoint<C>& scratch, Eigen::Matrix<double, 2 * C, 2 * C>& H) {
  constexpr double h = 1e-5;
  const double smu = std::sqrt(mu);
  std::array<Vec3, C> g0;
  for (int x = 0; x < C; ++x) g0[x] = grad[2 * x] * p.t1[x] + grad[2 * x + 1] * p.t2[x];
  for (int k = 0; k < 2 * C; ++k) {
    const int y = k / 2;
    scratch.a = p.a;
    scratch.a[y] = exp_map(p.a[y], p.t1[y], p.t2[y], k % 2 == 0 ? h : 0.0, k % 2 == 1 ? h : 0.0);
    vp_evaluate(v, mu, scratch);
    Eigen::Matrix<double, 2 * C, 1> gk;
    vp_gradient(scratch, smu, gk, nullptr);
    for (int x = 0; x < C; ++x) {
      const Vec3 dg = (gk[2 * x] * scratch.t1[x] + gk[2 * x + 1] * scratch.t2[x] - g0[x]) / h;
      H(2 * x, k) = p.t1[x].dot(dg);
      H(2 * x + 1, k) = p.t2[x].dot(dg);
    }
  }
  H = (0.5 * (H + H.transpose())).eval();
}

// Levenberg-Marquardt (damped Newton or Gauss-Newton model) over the axes of *p, which
// must be evaluated on entry. Uses *q as scratch; on return *p holds the best point (the
// pointers may be swapped).
template <int C>
LmResult vp_refine(const V15& v, double mu, const ZhFitOptions& opt, VpPoint<C>*& p, VpPoint<C>*& q) {
  using H_t = Eigen::Matrix<double, 2 * C, 2 * C>;
  using G_t = Eigen::Matrix<double, 2 * C, 1>;
  LmResult res;
  const double smu = std::sqrt(mu);
  const bool newton = opt.method == ZhFitMethod::kNewton;
  const double gtol = 2.0 * opt.gradient_tolerance;  // |Jᵀr̃|_∞ <= tol  <=>  |∇F|_∞ <= 2 tol
  H_t H;
  G_t grad;
  auto linearise = [&] {
    vp_gradient(*p, smu, grad, newton ? nullptr : &H);
    if (newton && grad.template lpNorm<Eigen::Infinity>() > gtol) vp_fd_hessian(v, mu, *p, grad, *q, H);
  };
  linearise();
  if (grad.template lpNorm<Eigen::Infinity>() <= gtol) {
    res.converged = true;
    return res;
  }
  double lambda = 1e-3 * H.diagonal().cwiseAbs().maxCoeff();
  double nu = 2.0;
  while (res.iterations < opt.max_iterations) {
    ++res.iterations;
    H_t A = H;
    A.diagonal().array() += lambda;
    const Eigen::LLT<H_t> llt(A);
    G_t delta = llt.solve(-grad);
    if (llt.info() != Eigen::Success || !delta.allFinite() || !(lambda > 0)) {  // indefinite: damp more
      lambda = std::max(lambda * nu, 1e-12 * std::max(1.0, H.diagonal().cwiseAbs().maxCoeff()));
      nu *= 2.0;
      continue;
    }
    double biggest = 0;
    for (int x = 0; x < C; ++x) biggest = std::max(biggest, delta.template segment<2>(2 * x).norm());
    if (biggest > opt.max_step) delta *= opt.max_step / biggest;
    if (delta.norm() <= opt.step_tolerance) {
      res.converged = true;
      break;
    }
    for (int x = 0; x < C; ++x)
      q->a[x] = exp_map(p->a[x], p->t1[x], p->t2[x], delta[2 * x], delta[2 * x + 1]);
    vp_evaluate(v, mu, *q);
    const double predicted = -(delta.dot(grad) + 0.5 * delta.dot(H * delta));
    const double actual = p->F - q->F;
#ifdef ZH_TRACE
    std::printf("    it %d F %.6e |g| %.3e lambda %.3e |d| %.3e act %.3e pred %.3e\n", res.iterations, p->F,
                grad.template lpNorm<Eigen::Infinity>(), lambda, delta.norm(), actual, predicted);
#endif
    if (actual > 0 && predicted > 0) {
      const double rho = actual / predicted;
      const double f_old = p->F;
      std::swap(p, q);
      linearise();
      const double t = 2.0 * rho - 1.0;
      lambda *= std::max(1.0 / 3.0, 1.0 - t * t * t);
      nu = 2.0;
      if (grad.template lpNorm<Eigen::Infinity>() <= gtol || actual <= 1e-15 * f_old) {
        res.converged = true;
        break;
      }
    } else {
      lambda *= nu;
      nu *= 2.0;
    }
  }
  return res;
}

// ---- candidate axes ---------------------------------------------------------

constexpr int kGrid = 64;  // hemisphere directions (the 1-lobe objective is even in a)

struct AxisGrid {
  std::array<Vec3, kGrid> dir;
  Eigen::Matrix<double, 15, kGrid> T;  // k_l y_i(dir_n), i = 1..15
};

const AxisGrid& axis_grid() {
  static const AxisGrid grid = [] {
    AxisGrid gr;
    const double golden = 3.14159265358979323846 * (3.0 - std::sqrt(5.0));
    for (int n = 0; n < kGrid; ++n) {
      const double z = 1.0 - (n + 0.5) / kGrid;  // upper hemisphere, equal area
      const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
      const double phi = golden * n;
      gr.dir[n] = Vec3(r * std::cos(phi), r * std::sin(phi), z);
      Vec3 t1, t2;
      tangent_basis(gr.dir[n], t1, t2);
      double d1[15], d2[15];
      zh_basis(gr.dir[n], t1, t2, gr.T.col(n).data(), d1, d2);
    }
    return gr;
  }();
  return grid;
}

// Up to k grid axes maximising the 1-lobe reduced objective E(a) = Σ_l (k_l Y_l(a)·r_l)²
// (the band-1..3 energy a single lobe on a captures of r), each at least kSeparation away
// from every axis in `avoid` and from each other (up to sign). Returns how many.
constexpr double kSeparationCos = 0.94;  // about 20 degrees

int grid_candidates(const V15& r, const Vec3* avoid, int n_avoid, int k, Vec3* out) {
  const AxisGrid& grid = axis_grid();
  Eigen::Matrix<double, 1, kGrid> b1 = r.head<3>().transpose() * grid.T.topRows<3>();
  Eigen::Matrix<double, 1, kGrid> b2 = r.segment<5>(3).transpose() * grid.T.middleRows<5>(3);
  Eigen::Matrix<double, 1, kGrid> b3 = r.tail<7>().transpose() * grid.T.bottomRows<7>();
  Eigen::Matrix<double, 1, kGrid> E = b1.cwiseAbs2() + b2.cwiseAbs2() + b3.cwiseAbs2();
  int found = 0;
  while (found < k) {
    int best = -1;
    for (int n = 0; n < kGrid; ++n) {
      if (best >= 0 && E[n] <= E[best]) continue;
      bool ok = true;
      for (int i = 0; i < n_avoid && ok; ++i) ok = std::abs(grid.dir[n].dot(avoid[i])) < kSeparationCos;
      for (int i = 0; i < found && ok; ++i) ok = std::abs(grid.dir[n].dot(out[i])) < kSeparationCos;
      if (ok) best = n;
    }
    if (best < 0) break;
    out[found++] = grid.dir[best];
  }
  return found;
}

// ---- fits -------------------------------------------------------------------

struct Problem {
  V15 v;            // bands 1..3 of v / scale
  double scale;     // ||v_{1..3}|| (0: nothing to fit)
  double v0;
  double mu;
};

Problem make_problem(const ShVector& v, const ZhFitOptions& opt, const char* what) {
  if (!v.allFinite()) fail("", std::string(what) + ": SH vector has a non-finite coefficient");
  if (!(opt.ridge >= 0) || !std::isfinite(opt.ridge))
    fail("", std::string(what) + ": ridge must be finite and >= 0");
  if (opt.max_iterations < 0 || opt.cold_starts < 1 || !(opt.max_step > 0))
    fail("", std::string(what) + ": invalid fit options");
  Problem pr;
  pr.v0 = v[0];
  pr.scale = v.tail<15>().norm();
  pr.v = pr.scale > 0 ? V15(v.tail<15>() / pr.scale) : V15::Zero();
  pr.mu = std::max(opt.ridge, kMuFloor);
  return pr;
}

// Axes + state of a fit at c lobes (internal, before the output is built).
template <int C>
struct Stage {
  VpPoint<C> buf[2];
  VpPoint<C>* p = &buf[0];
  VpPoint<C>* q = &buf[1];
  int iterations = 0;
  bool converged = false;
};

template <int C>
ZhFit make_output(const Problem& pr, const VpPoint<C>& p, int iterations, bool converged) {
  ZhFit fit;
  fit.lobes.count = C;
  for (int x = 0; x < C; ++x) {
    ZhLobe& lobe = fit.lobes.lobe[x];
    lobe.axis = p.a[x];
    lobe.g = Eigen::Vector4d(x == 0 ? pr.v0 : 0.0, pr.scale * p.g(x, 0), pr.scale * p.g(x, 1),
                             pr.scale * p.g(x, 2));
  }
  fit.residual = pr.scale * pr.scale * p.r.squaredNorm();
  fit.iterations = iterations;
  fit.converged = converged;
  return fit;
}

// Best refined point over several starts. `starts` holds n sets of C axes.
template <int C>
void best_of_starts(const Problem& pr, const ZhFitOptions& opt, const std::array<Vec3, C>* starts, int n,
                    Stage<C>& st) {
  VpPoint<C> best;
  bool have = false;
  for (int s = 0; s < n; ++s) {
    st.p->a = starts[s];
    vp_evaluate(pr.v, pr.mu, *st.p);
    const LmResult lm = vp_refine(pr.v, pr.mu, opt, st.p, st.q);
    st.iterations += lm.iterations;
    if (!have || st.p->F < best.F) {
      best = *st.p;
      st.converged = lm.converged;
      have = true;
    }
  }
  *st.p = best;
}

// Cold fit with C lobes: greedy from the (C-1)-lobe cold fit, then joint refinement.
template <int C>
void cold_fit(const Problem& pr, const ZhFitOptions& opt, Stage<C>& st) {
  constexpr int kMaxStarts = 8;
  const int k = std::min(opt.cold_starts, kMaxStarts);
  std::array<std::array<Vec3, C>, kMaxStarts + 1> starts;
  int n = 0;
  if constexpr (C == 1) {
    // Band-1 direction of v: y1 = -c y, y2 = c z, y3 = -c x.
    const Vec3 b(-pr.v[2], -pr.v[0], pr.v[1]);
    Vec3 avoid[1];
    int n_avoid = 0;
    if (b.norm() > 1e-12) {
      starts[n++][0] = b.normalized();
      avoid[n_avoid++] = b.normalized();
    }
    Vec3 cand[kMaxStarts];
    const int m = grid_candidates(pr.v, avoid, n_avoid, k, cand);
    for (int i = 0; i < m; ++i) starts[n++][0] = cand[i];
  } else {
    Stage<C - 1> prev;
    cold_fit<C - 1>(pr, opt, prev);
    st.iterations += prev.iterations;
    Vec3 cand[kMaxStarts];
    const int m = grid_candidates(prev.p->r, prev.p->a.data(), C - 1, k, cand);
    for (int i = 0; i < m; ++i) {
      for (int x = 0; x < C - 1; ++x) starts[n][x] = prev.p->a[x];
      starts[n++][C - 1] = cand[i];
    }
  }
  best_of_starts<C>(pr, opt, starts.data(), n, st);
}

template <int C>
ZhFit fit_cold(const Problem& pr, const ZhFitOptions& opt) {
  Stage<C> st;
  cold_fit<C>(pr, opt, st);
  ZhFit fit = make_output<C>(pr, *st.p, st.iterations, st.converged);
  zh_canonicalize(fit.lobes.span());
  return fit;
}

template <int C>
ZhFit fit_warm(const Problem& pr, const ZhFitOptions& opt, std::span<const ZhLobe> warm) {
  Stage<C> st;
  std::array<Vec3, C> start;
  for (int x = 0; x < C; ++x) start[x] = warm[x].axis.normalized();
  best_of_starts<C>(pr, opt, &start, 1, st);
  ZhFit fit = make_output<C>(pr, *st.p, st.iterations, st.converged);
  for (int x = 0; x < C; ++x) {
    ZhLobe& lobe = fit.lobes.lobe[x];
    const bool flip = opt.sign == ZhSignRule::kKeepWarm ? lobe.axis.dot(start[x]) < 0
                                                         : !zh_axis_is_canonical(lobe.axis);
    if (flip) lobe = zh_flipped(lobe);
  }
  return fit;
}

template <int C>
ZhFit fit_axes(const Problem& pr, std::span<const Vec3> axes) {
  VpPoint<C> p;
  for (int x = 0; x < C; ++x) p.a[x] = axes[x].normalized();
  vp_evaluate(pr.v, pr.mu, p);
  return make_output<C>(pr, p, 0, true);
}

void check_lobe_count(int count, const char* what) {
  if (count < 1 || count > kZhMaxLobes)
    fail("", std::string(what) + ": lobe count " + std::to_string(count) + " is outside 1.." +
                 std::to_string(kZhMaxLobes));
}

void check_warm_axis(const Vec3& a, const char* what) {
  const double n = a.norm();
  if (!std::isfinite(n) || n == 0.0) fail("", std::string(what) + ": lobe axis is zero or not finite");
}

}  // namespace

ZhFit zh_fit(const ShVector& v, int count, const ZhFitOptions& options) {
  check_lobe_count(count, "zh_fit");
  const Problem pr = make_problem(v, options, "zh_fit");
  switch (count) {
    case 1: return fit_cold<1>(pr, options);
    case 2: return fit_cold<2>(pr, options);
    default: return fit_cold<3>(pr, options);
  }
}

ZhFit zh_fit_warm(const ShVector& v, std::span<const ZhLobe> warm, const ZhFitOptions& options) {
  const int count = static_cast<int>(warm.size());
  check_lobe_count(count, "zh_fit_warm");
  for (const ZhLobe& lobe : warm) check_warm_axis(lobe.axis, "zh_fit_warm");
  const Problem pr = make_problem(v, options, "zh_fit_warm");
  switch (count) {
    case 1: return fit_warm<1>(pr, options, warm);
    case 2: return fit_warm<2>(pr, options, warm);
    default: return fit_warm<3>(pr, options, warm);
  }
}

ZhFit zh_fit_axes(const ShVector& v, std::span<const Vec3> axes, double ridge) {
  const int count = static_cast<int>(axes.size());
  check_lobe_count(count, "zh_fit_axes");
  for (const Vec3& a : axes) check_warm_axis(a, "zh_fit_axes");
  ZhFitOptions opt;
  opt.ridge = ridge;
  const Problem pr = make_problem(v, opt, "zh_fit_axes");
  switch (count) {
    case 1: return fit_axes<1>(pr, axes);
    case 2: return fit_axes<2>(pr, axes);
    default: return fit_axes<3>(pr, axes);
  }
}

}  // namespace zhskin
