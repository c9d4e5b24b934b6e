// Least-squares fitting of c = 1..3 ZH lobes to an SH vector (METHOD.md §3; docs/zh.md).
//
// Objective, with v_l the coefficients of band l = 1..3 (band 0 is fitted exactly by
// g^1_0 = v_0, g^x_0 = 0 for x >= 2):
//   F(a, g) = Σ_l ||v_l - Φ_l(a) g_l||² + μ ||g_l||²,   Φ_l = [k_l Y_l(a_1) .. k_l Y_l(a_c)],
// k_l = sqrt(4π/(2l+1)). For fixed axes the bands decouple and g is linear (variable
// projection): with b_l[x] = β_l(a_x), β_l(a) = k_l Σ_m v_lm y_lm(a) (the 1-lobe
// coefficient of band l on axis a), and G_l[x][y] = P_l(a_x·a_y) + μ δ_xy (addition
// theorem: Φ_lᵀΦ_l = [P_l(a_x·a_y)]),
//   g_l = G_l^-1 b_l,     F(a) = ||v||² - Σ_l b_lᵀ G_l^-1 b_l.
// F(a) is minimised over the axes by Levenberg-Marquardt-damped Newton with its analytic
// gradient and Hessian: β_l is a homogeneous polynomial of degree l whose coefficients are
// formed once per fit (p1, M2, T3 below). Each axis moves by the exponential map in its
// tangent plane (2 parameters, a second-order retraction), re-based at every iterate.
#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/zh.hpp"

namespace zhskin {
namespace {

using V15 = Eigen::Matrix<double, 15, 1>;  // bands 1..3 (SH index i at row i-1)

constexpr double kMuFloor = 1e-14;  // keeps the Gram matrices invertible when ridge = 0

// ---- β_l(a) = k_l Σ_m v_lm y_lm(a) as homogeneous polynomials ------------------
// The SH polynomials of sh.hpp made homogeneous with x²+y²+z² = 1 (same values on the
// sphere, so the same derivatives along it):
//   β_1(a) = p1·a;  β_2(a) = ½ aᵀM2 a (∇β_2 = M2 a);  β_3(a) = ⅓ a·∇β_3 with
//   ∇²β_3(a) = Σ_k a_k T3[k], ∇β_3(a) = ½ ∇²β_3(a) a.
struct BandPolys {
  Vec3 p1;
  Mat3 M2;
  std::array<Mat3, 3> T3;
};

BandPolys band_polys(const V15& w) {
  constexpr double k1 = kZhBandFactor[1], k2 = kZhBandFactor[2], k3 = kZhBandFactor[3];
  constexpr double c1 = 0.48860251190291992;
  constexpr double c2a = 1.0925484305920792, c2b = 0.31539156525252005, c2c = 0.54627421529603959;
  constexpr double c3a = 0.59004358992664352, c3b = 2.8906114426405538, c3c = 0.45704579946446572,
                   c3d = 0.3731763325901154, c3e = 1.4453057213202769;
  auto v = [&](int i) { return w[i - 1]; };  // SH index i
  BandPolys P;
  // y1 = -c1 y, y2 = c1 z, y3 = -c1 x
  P.p1 = k1 * c1 * Vec3(-v(3), -v(1), v(2));
  // y4 = c2a xy, y5 = -c2a yz, y6 = c2b (2z² - x² - y²), y7 = -c2a xz, y8 = c2c (x² - y²);
  // β_2 = aᵀQa, M2 = 2Q.
  Mat3 Q;
  Q(0, 0) = -c2b * v(6) + c2c * v(8);
  Q(1, 1) = -c2b * v(6) - c2c * v(8);
  Q(2, 2) = 2 * c2b * v(6);
  Q(0, 1) = Q(1, 0) = 0.5 * c2a * v(4);
  Q(1, 2) = Q(2, 1) = -0.5 * c2a * v(5);
  Q(0, 2) = Q(2, 0) = -0.5 * c2a * v(7);
  P.M2 = 2 * k2 * Q;
  // Band 3 monomial coefficients:
  //   y9  = -c3a y(3x² - y²)          y10 = c3b xyz
  //   y11 = -c3c y(4z² - x² - y²)      y12 = c3d z(2z² - 3x² - 3y²)
  //   y13 = -c3c x(4z² - x² - y²)      y14 = c3e z(x² - y²)      y15 = -c3a x(x² - 3y²)
  const double xxx = c3c * v(13) - c3a * v(15), yyy = c3a * v(9) + c3c * v(11), zzz = 2 * c3d * v(12);
  const double xxy = -3 * c3a * v(9) + c3c * v(11), xxz = -3 * c3d * v(12) + c3e * v(14);
  const double xyy = c3c * v(13) + 3 * c3a * v(15), yyz = -3 * c3d * v(12) - c3e * v(14);
  const double xzz = -4 * c3c * v(13), yzz = -4 * c3c * v(11), xyz = c3b * v(10);
  // Symmetric tensor S (β_3 = S_ijk a_i a_j a_k): a monomial's coefficient spread over its
  // distinct index permutations; T3[k](i, j) = 6 S_ijk.
  double S[3][3][3];
  auto set = [&](int i, int j, int k, double val) {
    const int idx[6][3] = {{i, j, k}, {i, k, j}, {j, i, k}, {j, k, i}, {k, i, j}, {k, j, i}};
    for (const auto& p : idx) S[p[0]][p[1]][p[2]] = val;
  };
  set(0, 0, 0, xxx);
  set(1, 1, 1, yyy);
  set(2, 2, 2, zzz);
  set(0, 0, 1, xxy / 3);
  set(0, 0, 2, xxz / 3);
  set(0, 1, 1, xyy / 3);
  set(1, 1, 2, yyz / 3);
  set(0, 2, 2, xzz / 3);
  set(1, 2, 2, yzz / 3);
  set(0, 1, 2, xyz / 6);
  for (int k = 0; k < 3; ++k)
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) P.T3[k](i, j) = 6 * k3 * S[i][j][k];
  return P;
}

// P_l(c), P_l'(c), P_l''(c) for l = 1, 2, 3 (row l-1).
inline void legendre_d(double c, double (&P)[3], double (&dP)[3], double (&ddP)[3]) {
  P[0] = c;
  dP[0] = 1;
  ddP[0] = 0;
  P[1] = 0.5 * (3 * c * c - 1);
  dP[1] = 3 * c;
  ddP[1] = 3;
  P[2] = 0.5 * c * (5 * c * c - 3);
  dP[2] = 0.5 * (15 * c * c - 3);
  ddP[2] = 15 * c;
}

// Orthonormal tangent pair of unit a (Duff et al. 2017); any pair works because the
// update is re-based at every iterate.
inline void tangent_basis(const Vec3& a, Vec3& t1, Vec3& t2) {
  const double s = std::copysign(1.0, a.z());
  const double p = -1.0 / (s + a.z());
  const double q = a.x() * a.y() * p;
  t1 = Vec3(1.0 + s * a.x() * a.x() * p, s * q, -s * a.x());
  t2 = Vec3(q, s + a.y() * a.y() * p, -a.y());
}

inline Vec3 exp_map(const Vec3& a, const Vec3& t1, const Vec3& t2, double d1, double d2) {
  const Vec3 u = d1 * t1 + d2 * t2;
  const double th = u.norm();
  if (th == 0.0) return a;
  return (std::cos(th) * a + (std::sin(th) / th) * u).normalized();
}

// ---- the reduced objective at one set of axes -------------------------------------

template <int C>
struct Point {
  std::array<Vec3, C> a, t1, t2;
  std::array<std::array<Vec3, C>, 3> db;      // ∇β_l(a_x) (ambient), band l at [l-1]
  std::array<Mat3, C> H3;                     // ∇²β_3(a_x)
  Eigen::Matrix<double, C, 3> b, u;           // b(x, l-1) = β_l(a_x); u = g (normalised)
  std::array<Eigen::Matrix<double, C, C>, 3> Ginv;
  Eigen::Matrix<double, C, C> c;              // a_x·a_y
  double F = 0;                               // ||v||² - Σ_l b_lᵀ G_l^-1 b_l
};

template <int C>
void evaluate(const BandPolys& P, double vv, double mu, Point<C>& p) {
  for (int x = 0; x < C; ++x) {
    const Vec3& a = p.a[x];
    tangent_basis(a, p.t1[x], p.t2[x]);
    p.H3[x] = a.x() * P.T3[0] + a.y() * P.T3[1] + a.z() * P.T3[2];
    p.db[0][x] = P.p1;
    p.db[1][x] = P.M2 * a;
    p.db[2][x] = 0.5 * (p.H3[x] * a);
    p.b(x, 0) = P.p1.dot(a);
    p.b(x, 1) = 0.5 * a.dot(p.db[1][x]);
    p.b(x, 2) = a.dot(p.db[2][x]) / 3.0;
  }
  for (int x = 0; x < C; ++x)
    for (int y = 0; y < C; ++y) p.c(x, y) = x == y ? 1.0 : p.a[x].dot(p.a[y]);
  double F = vv;
  for (int l = 0; l < 3; ++l) {
    Eigen::Matrix<double, C, C> G;
    for (int x = 0; x < C; ++x) {
      G(x, x) = 1.0 + mu;
      for (int y = x + 1; y < C; ++y) {
        double Pl[3], dPl[3], ddPl[3];
        legendre_d(p.c(x, y), Pl, dPl, ddPl);
        G(x, y) = G(y, x) = Pl[l];
      }
    }
    p.Ginv[l] = G.inverse();  // closed form for C <= 3
    p.u.col(l) = p.Ginv[l] * p.b.col(l);
    F -= p.b.col(l).dot(p.u.col(l));
  }
  p.F = F;
}

// Gradient and Hessian of F in the tangent coordinates θ = (δ_{x,1}, δ_{x,2})_x at p.
// With u = G^-1 b, for ξ = (x, t) (t = t_{x,k}):
//   w_ξ[x] = ∇β(a_x)·t - Σ_{y≠x} P'(c_xy)(t·a_y) u_y,  w_ξ[y] = -P'(c_xy)(t·a_y) u_x,
//   ∂F/∂ξ = -2 u_x w_ξ[x],
//   ∂²F/∂ξ∂η = -2 w_ηᵀ G^-1 w_ξ - 2 uᵀ ∂²b/∂ξ∂η + uᵀ ∂²G/∂ξ∂η u,
// per band and summed; the second derivatives of a(δ) are -a δ_kk' (exponential map).
template <int C>
void derivatives(const BandPolys& P, const Point<C>& p, Eigen::Matrix<double, 2 * C, 1>& grad,
                 Eigen::Matrix<double, 2 * C, 2 * C>& H) {
  grad.setZero();
  H.setZero();
  // Per lobe x and band l: ∇β·t_k, a·∇β, and the tangent block of ∇²β (t_kᵀ ∇²β t_k').
  double dbt[3][C][2], adb[3][C], hbt[3][C][3];
  for (int x = 0; x < C; ++x) {
    const Vec3& t1 = p.t1[x];
    const Vec3& t2 = p.t2[x];
    for (int l = 0; l < 3; ++l) {
      dbt[l][x][0] = p.db[l][x].dot(t1);
      dbt[l][x][1] = p.db[l][x].dot(t2);
      adb[l][x] = p.a[x].dot(p.db[l][x]);
    }
    hbt[0][x][0] = hbt[0][x][1] = hbt[0][x][2] = 0.0;  // β_1 is linear
    const Vec3 m1 = P.M2 * t1, m2 = P.M2 * t2;
    hbt[1][x][0] = t1.dot(m1);
    hbt[1][x][1] = t1.dot(m2);
    hbt[1][x][2] = t2.dot(m2);
    const Vec3 n1 = p.H3[x] * t1, n2 = p.H3[x] * t2;
    hbt[2][x][0] = t1.dot(n1);
    hbt[2][x][1] = t1.dot(n2);
    hbt[2][x][2] = t2.dot(n2);
  }
  // Pairs x != y: t_{x,k}·a_y, t_{x,k}·t_{y,k'} and P_l', P_l'' at c_xy.
  double ta[C][2][C], tt[C][C][2][2], dP[3][C][C], ddP[3][C][C];
  for (int x = 0; x < C; ++x)
    for (int y = 0; y < C; ++y) {
      if (y == x) continue;
      ta[x][0][y] = p.t1[x].dot(p.a[y]);
      ta[x][1][y] = p.t2[x].dot(p.a[y]);
      if (y > x) {
        tt[x][y][0][0] = p.t1[x].dot(p.t1[y]);
        tt[x][y][0][1] = p.t1[x].dot(p.t2[y]);
        tt[x][y][1][0] = p.t2[x].dot(p.t1[y]);
        tt[x][y][1][1] = p.t2[x].dot(p.t2[y]);
        double Pl[3], d1[3], d2[3];
        legendre_d(p.c(x, y), Pl, d1, d2);
        for (int l = 0; l < 3; ++l) {
          dP[l][x][y] = dP[l][y][x] = d1[l];
          ddP[l][x][y] = ddP[l][y][x] = d2[l];
        }
      }
    }
  for (int l = 0; l < 3; ++l) {
    const auto u = p.u.col(l);
    Eigen::Matrix<double, C, 2 * C> W = Eigen::Matrix<double, C, 2 * C>::Zero();
    for (int x = 0; x < C; ++x)
      for (int k = 0; k < 2; ++k) {
        const int j = 2 * x + k;
        double wx = dbt[l][x][k];
        for (int y = 0; y < C; ++y) {
          if (y == x) continue;
          const double s = dP[l][x][y] * ta[x][k][y];
          wx -= s * u[y];
          W(y, j) = -s * u[x];
        }
        W(x, j) = wx;
        grad[j] -= 2.0 * u[x] * wx;
      }
    H.noalias() -= 2.0 * (W.transpose() * p.Ginv[l] * W);
    for (int x = 0; x < C; ++x) {
      // same lobe: -2 u_x (t_kᵀ∇²β t_k' - (a·∇β) δ_kk') + Σ_y 2 u_x u_y ∂²P_l(c_xy)
      for (int k = 0; k < 2; ++k)
        for (int k2 = k; k2 < 2; ++k2) {
          double h = -2.0 * u[x] * (hbt[l][x][k + k2] - (k == k2 ? adb[l][x] : 0.0));
          for (int y = 0; y < C; ++y) {
            if (y == x) continue;
            const double g2 =
                ddP[l][x][y] * ta[x][k][y] * ta[x][k2][y] - (k == k2 ? dP[l][x][y] * p.c(x, y) : 0.0);
            h += 2.0 * u[x] * u[y] * g2;
          }
          H(2 * x + k, 2 * x + k2) += h;
          if (k2 != k) H(2 * x + k2, 2 * x + k) += h;
        }
      // two lobes: 2 u_x u_y (P'' (t_xk·a_y)(t_yk'·a_x) + P' t_xk·t_yk')
      for (int y = x + 1; y < C; ++y)
        for (int k = 0; k < 2; ++k)
          for (int k2 = 0; k2 < 2; ++k2) {
            const double g2 = ddP[l][x][y] * ta[x][k][y] * ta[y][k2][x] + dP[l][x][y] * tt[x][y][k][k2];
            const double h = 2.0 * u[x] * u[y] * g2;
            H(2 * x + k, 2 * y + k2) += h;
            H(2 * y + k2, 2 * x + k) += h;
          }
    }
  }
}

struct LmResult {
  int iterations = 0;
  bool converged = false;
};

// Levenberg-Marquardt-damped Newton over the axes of *p (evaluated on entry). *q is
// scratch; on return *p holds the best point (the pointers may be swapped).
template <int C>
LmResult refine(const BandPolys& P, double vv, double mu, const ZhFitOptions& opt, Point<C>*& p,
                Point<C>*& q) {
  using H_t = Eigen::Matrix<double, 2 * C, 2 * C>;
  using G_t = Eigen::Matrix<double, 2 * C, 1>;
  constexpr double kNoise = 1e-15;  // rounding level of F (||v||² = 1)
  LmResult res;
  H_t H;
  G_t grad;
  derivatives(P, *p, grad, H);
  if (grad.template lpNorm<Eigen::Infinity>() <= opt.gradient_tolerance) {
    res.converged = true;
    return res;
  }
  const double hscale = std::max(1e-12, H.diagonal().cwiseAbs().maxCoeff());
  double lambda = 1e-6 * hscale;
  double nu = 2.0;
  while (res.iterations < opt.max_iterations) {
    ++res.iterations;
    H_t A = H;
    A.diagonal().array() += lambda;
    const Eigen::LLT<H_t> llt(A);
    G_t delta = llt.solve(-grad);
    if (llt.info() != Eigen::Success || !delta.allFinite()) {  // indefinite: damp more
      lambda = std::max(lambda * nu, 1e-6 * hscale);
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
    for (int x = 0; x < C; ++x) q->a[x] = exp_map(p->a[x], p->t1[x], p->t2[x], delta[2 * x], delta[2 * x + 1]);
    evaluate(P, vv, mu, *q);
    const double predicted = -(delta.dot(grad) + 0.5 * delta.dot(H * delta));
    const double actual = p->F - q->F;
    if (predicted > 0 && actual > -kNoise) {
      const double rho = actual / predicted;
      std::swap(p, q);
      derivatives(P, *p, grad, H);
      const double s = 2.0 * rho - 1.0;
      lambda *= std::clamp(1.0 - s * s * s, 1.0 / 3.0, 2.0);
      nu = 2.0;
      if (grad.template lpNorm<Eigen::Infinity>() <= opt.gradient_tolerance) {
        res.converged = true;
        break;
      }
    } else {
      lambda = std::max(lambda * nu, 1e-9 * hscale);
      nu *= 2.0;
    }
  }
  return res;
}

// ---- candidate axes ---------------------------------------------------------------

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
      gr.dir[n] = Vec3(r * std::cos(golden * n), r * std::sin(golden * n), z);
      double y[16];
      sh_eval_unit(gr.dir[n].x(), gr.dir[n].y(), gr.dir[n].z(), y);
      for (int i = 1; i < 16; ++i) gr.T(i - 1, n) = kZhBandFactor[sh_band(i)] * y[i];
    }
    return gr;
  }();
  return grid;
}

constexpr double kSeparationCos = 0.94;  // candidates at least ~20 degrees apart (up to sign)

// Up to k grid axes maximising the 1-lobe reduced objective E(a) = Σ_l β_l(a)² of the
// vector r (the band-1..3 energy one lobe on a captures of r), none within ~20° of an axis
// in `avoid` or of each other (up to sign). Returns how many.
int grid_candidates(const V15& r, const Vec3* avoid, int n_avoid, int k, Vec3* out) {
  const AxisGrid& grid = axis_grid();
  const Eigen::Matrix<double, 1, kGrid> b1 = r.head<3>().transpose() * grid.T.topRows<3>();
  const Eigen::Matrix<double, 1, kGrid> b2 = r.segment<5>(3).transpose() * grid.T.middleRows<5>(3);
  const Eigen::Matrix<double, 1, kGrid> b3 = r.tail<7>().transpose() * grid.T.bottomRows<7>();
  const Eigen::Matrix<double, 1, kGrid> E = b1.cwiseAbs2() + b2.cwiseAbs2() + b3.cwiseAbs2();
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

// ---- fits -------------------------------------------------------------------------

struct Problem {
  V15 v;          // bands 1..3 of v / scale (unit norm, or zero)
  double vv;      // ||v||² of the normalised bands 1..3 (1 or 0)
  double scale;   // ||v_{1..3}||
  double v0;
  double mu;
  BandPolys P;
};

Problem make_problem(const ShVector& v, const ZhFitOptions& opt, const char* what) {
  if (!v.allFinite()) fail(std::string(what) + ": SH vector has a non-finite coefficient");
  if (!(opt.ridge >= 0) || !std::isfinite(opt.ridge))
    fail(std::string(what) + ": ridge must be finite and >= 0");
  if (opt.max_iterations < 0 || opt.cold_starts < 1 || !(opt.max_step > 0) ||
      !(opt.gradient_tolerance >= 0) || !(opt.step_tolerance >= 0))
    fail(std::string(what) + ": invalid fit options");
  Problem pr;
  pr.v0 = v[0];
  pr.scale = v.tail<15>().norm();
  pr.v = pr.scale > 0 ? V15(v.tail<15>() / pr.scale) : V15::Zero();
  pr.vv = pr.v.squaredNorm();
  pr.mu = std::max(opt.ridge, kMuFloor);
  pr.P = band_polys(pr.v);
  return pr;
}

// Normalised residual r = v - Σ_x Φ(a_x) u_x over bands 1..3.
template <int C>
V15 residual_vector(const Problem& pr, const Point<C>& p) {
  V15 r = pr.v;
  for (int x = 0; x < C; ++x) {
    double y[16];
    sh_eval_unit(p.a[x].x(), p.a[x].y(), p.a[x].z(), y);
    for (int i = 1; i < 16; ++i) {
      const int l = sh_band(i);
      r[i - 1] -= kZhBandFactor[l] * p.u(x, l - 1) * y[i];
    }
  }
  return r;
}

template <int C>
ZhFit make_output(const Problem& pr, const Point<C>& p, int iterations, bool converged) {
  ZhFit fit;
  fit.lobes.count = C;
  for (int x = 0; x < C; ++x) {
    ZhLobe& lobe = fit.lobes.lobe[x];
    lobe.axis = p.a[x];
    lobe.g = Eigen::Vector4d(x == 0 ? pr.v0 : 0.0, pr.scale * p.u(x, 0), pr.scale * p.u(x, 1),
                             pr.scale * p.u(x, 2));
  }
  fit.residual = pr.scale * pr.scale * residual_vector(pr, p).squaredNorm();
  fit.iterations = iterations;
  fit.converged = converged;
  return fit;
}

template <int C>
struct Stage {
  Point<C> buf[2];
  Point<C>* p = &buf[0];
  Point<C>* q = &buf[1];
  int iterations = 0;
  bool converged = false;
};

// Refines each of n starts (C axes each); the best point ends in *st.p.
template <int C>
void best_of_starts(const Problem& pr, const ZhFitOptions& opt, const std::array<Vec3, C>* starts, int n,
                    Stage<C>& st) {
  Point<C> best;
  bool have = false;
  for (int s = 0; s < n; ++s) {
    st.p->a = starts[s];
    evaluate(pr.P, pr.vv, pr.mu, *st.p);
    const LmResult lm = refine(pr.P, pr.vv, pr.mu, opt, st.p, st.q);
    st.iterations += lm.iterations;
    if (!have || st.p->F < best.F) {
      best = *st.p;
      st.converged = lm.converged;
      have = true;
    }
  }
  *st.p = best;
}

// Combinations of C axes out of the m 1-lobe peaks of v, screened by the reduced
// objective at the combination itself; the best k go to `starts` (returns how many).
template <int C>
int screened_combinations(const Problem& pr, const Vec3* peaks, int m, int k, std::array<Vec3, C>* starts) {
  constexpr int kMax = 8;
  std::array<Vec3, C> best[kMax];
  double bestF[kMax];
  int have = 0;
  k = std::min(k, kMax);
  Point<C> p;
  int idx[C];
  for (int i = 0; i < C; ++i) idx[i] = i;
  if (m < C) return 0;
  while (true) {
    for (int i = 0; i < C; ++i) p.a[i] = peaks[idx[i]];
    evaluate(pr.P, pr.vv, pr.mu, p);
    // insert into the sorted list of the best k
    int pos = have;
    while (pos > 0 && bestF[pos - 1] > p.F) --pos;
    if (pos < k) {
      for (int j = std::min(have, k - 1); j > pos; --j) {
        best[j] = best[j - 1];
        bestF[j] = bestF[j - 1];
      }
      best[pos] = p.a;
      bestF[pos] = p.F;
      have = std::min(have + 1, k);
    }
    // next combination in lexicographic order
    int i = C - 1;
    while (i >= 0 && idx[i] == m - C + i) --i;
    if (i < 0) break;
    ++idx[i];
    for (int j = i + 1; j < C; ++j) idx[j] = idx[j - 1] + 1;
  }
  for (int j = 0; j < have; ++j) starts[j] = best[j];
  return have;
}

// Cold fit of C lobes. C = 1: the band-1 direction and the best grid candidates. C >= 2:
// greedy starts (the (C-1)-lobe cold fit plus the best grid candidates for its residual;
// these make the result never worse than the (C-1)-lobe fit) and combinations of the
// 1-lobe grid peaks of v screened by the objective (for optima whose lobes are far from
// the (C-1)-lobe fit's). Every start is refined jointly; the best wins.
template <int C>
void cold_fit(const Problem& pr, const ZhFitOptions& opt, Stage<C>& st) {
  constexpr int kMaxStarts = 8;
  // Peaks combined: 10 (45 pairs) for C = 2, 8 (56 triples) for C = 3 (docs/zh.md).
  constexpr int kPeaks = C == 2 ? 10 : 8;
  const int k = std::min(opt.cold_starts, kMaxStarts);
  std::array<std::array<Vec3, C>, 2 * kMaxStarts + 1> starts;
  int n = 0;
  Vec3 cand[kMaxStarts];
  if constexpr (C == 1) {
    // Band-1 direction of v: y1 = -c y, y2 = c z, y3 = -c x.
    const Vec3 b(-pr.v[2], -pr.v[0], pr.v[1]);
    Vec3 avoid[1];
    int n_avoid = 0;
    if (b.norm() > 1e-12) {
      starts[n++][0] = avoid[n_avoid++] = b.normalized();
    }
    const int m = grid_candidates(pr.v, avoid, n_avoid, k, cand);
    for (int i = 0; i < m; ++i) starts[n++][0] = cand[i];
  } else {
    Stage<C - 1> prev;
    cold_fit<C - 1>(pr, opt, prev);
    st.iterations += prev.iterations;
    const int m = grid_candidates(residual_vector(pr, *prev.p), prev.p->a.data(), C - 1, k, cand);
    for (int i = 0; i < m; ++i) {
      for (int x = 0; x < C - 1; ++x) starts[n][x] = prev.p->a[x];
      starts[n++][C - 1] = cand[i];
    }
    Vec3 peaks[kPeaks];
    const int np = grid_candidates(pr.v, nullptr, 0, kPeaks, peaks);
    n += screened_combinations<C>(pr, peaks, np, k, starts.data() + n);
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
  Point<C> p;
  for (int x = 0; x < C; ++x) p.a[x] = axes[x].normalized();
  evaluate(pr.P, pr.vv, pr.mu, p);
  return make_output<C>(pr, p, 0, true);
}

void check_lobe_count(int count, const char* what) {
  if (count < 1 || count > kZhMaxLobes)
    fail(std::string(what) + ": lobe count " + std::to_string(count) + " is outside 1.." +
                 std::to_string(kZhMaxLobes));
}

void check_axis(const Vec3& a, const char* what) {
  const double n = a.norm();
  if (!std::isfinite(n) || n == 0.0) fail(std::string(what) + ": lobe axis is zero or not finite");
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
  for (const ZhLobe& lobe : warm) check_axis(lobe.axis, "zh_fit_warm");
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
  for (const Vec3& a : axes) check_axis(a, "zh_fit_axes");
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
