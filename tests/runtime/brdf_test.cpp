// Tests of the BRDF convolution operators (METHOD.md §5 step 4, §9). Every check
// is against an answer computed here independently of src/runtime/brdf*.cpp:
// brute-force quadrature over the sphere with zhskin::sh_eval_unit (Gauss-Legendre
// nodes from the Golub-Welsch eigenvalue method, a different algorithm from the
// library's Newton iteration, times uniform φ), hand computation, or identities.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <random>
#include <sstream>

#include "test_support.hpp"
#include "zhskin/runtime/brdf.hpp"
#include "zhskin/runtime/error.hpp"

namespace {

using namespace zhskin;
constexpr double kPi = std::numbers::pi;

// ---- independent quadrature ---------------------------------------------------

struct Rule {
  std::vector<double> x, w;  // on [-1, 1]
};

// Gauss-Legendre by Golub-Welsch: nodes = eigenvalues of the Jacobi matrix,
// weights = 2 (first eigenvector component)².
const Rule& golub_welsch(int n) {
  static std::map<int, Rule> cache;
  auto it = cache.find(n);
  if (it != cache.end()) return it->second;
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(n, n);
  for (int k = 1; k < n; ++k) J(k, k - 1) = J(k - 1, k) = k / std::sqrt(4.0 * k * k - 1);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(J);
  Rule r;
  for (int k = 0; k < n; ++k) {
    r.x.push_back(es.eigenvalues()(k));
    r.w.push_back(2 * es.eigenvectors()(0, k) * es.eigenvectors()(0, k));
  }
  return cache[n] = r;
}

// Accumulates Q += weight y(s) y(s)ᵀ over the circle of height z (nphi uniform φ,
// exact for the trigonometric polynomials of degree <= 6 in y_i y_j).
void add_circle(ShMatrix& Q, double z, double weight, int nphi = 16) {
  const double r = std::sqrt(std::max(0.0, 1 - z * z));
  for (int k = 0; k < nphi; ++k) {
    const double phi = 2 * kPi * (k + 0.5) / nphi;
    double y[16];
    sh_eval_unit(r * std::cos(phi), r * std::sin(phi), z, y);
    const double w = weight * 2 * kPi / nphi;
    for (int i = 0; i < 16; ++i)
      for (int j = 0; j < 16; ++j) Q(i, j) += w * y[i] * y[j];
  }
}

// ∫_{z in [a, b]} rho(z) y_i y_j ds, plain Gauss-Legendre in z.
ShMatrix brute_interval(const std::function<double(double)>& rho, double a, double b, int nz = 400) {
  const Rule& g = golub_welsch(nz);
  ShMatrix Q = ShMatrix::Zero();
  for (int k = 0; k < nz; ++k) {
    const double z = a + (b - a) * 0.5 * (g.x[k] + 1);
    add_circle(Q, z, 0.5 * (b - a) * g.w[k] * rho(z));
  }
  return Q;
}

// (α+1)/(2π) ∫_{s_z>=0} s_z^α y_i y_j ds with z = t² (dz = 2t dt): the integrand
// 2 t^{2α+1} poly(t²) is smooth at t = 0 even for α = 0.5, and a polynomial for
// integer α (exact once 2*nt > 2α + 13).
ShMatrix brute_phong(double alpha, int nt = 400) {
  const Rule& g = golub_welsch(nt);
  ShMatrix Q = ShMatrix::Zero();
  for (int k = 0; k < nt; ++k) {
    const double t = 0.5 * (g.x[k] + 1);
    const double w = 0.5 * g.w[k] * 2 * t * (alpha + 1) / (2 * kPi) * std::pow(t, 2 * alpha);
    add_circle(Q, t * t, w);
  }
  return Q;
}

// SH projection f_i = ∫ f(s) y_i(s) ds for f depending on (x, y, z), by
// Gauss-Legendre in z on [-1, 0] and [0, 1] (so a kink at z = 0 is resolved) × φ.
ShVector brute_project(const std::function<double(double, double, double)>& f, int nz = 200,
                       int nphi = 32) {
  const Rule& g = golub_welsch(nz);
  ShVector p = ShVector::Zero();
  for (double lo : {-1.0, 0.0}) {
    for (int k = 0; k < nz; ++k) {
      const double z = lo + 0.5 * (g.x[k] + 1), r = std::sqrt(std::max(0.0, 1 - z * z));
      for (int q = 0; q < nphi; ++q) {
        const double phi = 2 * kPi * (q + 0.5) / nphi, x = r * std::cos(phi), y = r * std::sin(phi);
        double b[16];
        sh_eval_unit(x, y, z, b);
        const double w = 0.5 * g.w[k] * 2 * kPi / nphi * f(x, y, z);
        for (int i = 0; i < 16; ++i) p[i] += w * b[i];
      }
    }
  }
  return p;
}

double max_abs(const ShMatrix& m) { return m.cwiseAbs().maxCoeff(); }

ShVector random_sh(std::mt19937& rng) {
  std::normal_distribution<double> n;
  ShVector v;
  for (int i = 0; i < 16; ++i) v[i] = n(rng);
  return v;
}

const std::vector<double> kAlphas = {0.5, 1, 2, 7.3, 32, 128};

// ---- closed-form Phong against brute force -----------------------------------

TEST(BrdfPhong, ClosedFormMatchesHemisphereQuadrature) {
  double worst = 0;
  for (double alpha : {0.0, 0.5, 1.0, 2.0, 7.3, 32.0, 128.0}) {
    const ShMatrix Q = brute_phong(alpha);
    const ShMatrix M = phong_operator(alpha).dense();
    const double err = (M - Q).cwiseAbs().maxCoeff() / max_abs(Q);
    worst = std::max(worst, err);
    EXPECT_LE(err, 1e-6) << "alpha " << alpha;
    std::printf("alpha %-6g max|M - quadrature| / max|M| = %.3g\n", alpha, err);
  }
  std::printf("worst closed-form error (relative to max|M|): %.3g\n", worst);
}

// The Beta-function form keeps every entry's own relative accuracy at large α
// (where ∫ z^α (1-z²)^m ... ~ α^-(m+1) and monomial terms would cancel). Brute
// force in u = 1 - z over [0, 80/α], the rest of the hemisphere being < e^-80.
TEST(BrdfPhong, LargeExponentEntriesKeepRelativeAccuracy) {
  for (double alpha : {1e3, 1e5}) {
    const double U = 80 / alpha;
    const ShMatrix Q = brute_interval(
        [&](double z) { return (alpha + 1) / (2 * kPi) * std::exp(alpha * std::log1p(-(1 - z))); },
        1 - U, 1.0);
    const BrdfOperator M = phong_operator(alpha);
    for (int i = 0; i < 16; ++i)
      for (int j = 0; j < 16; ++j) {
        if (sh_order_m(i) != sh_order_m(j)) continue;
        EXPECT_NEAR(M(i, j) / Q(i, j), 1.0, 1e-9) << "alpha " << alpha << " (" << i << "," << j << ")";
      }
  }
}

// ---- invariants of METHOD.md §9 ------------------------------------------------

TEST(BrdfPhong, DcEntryIsOneOverFourPi) {
  for (double alpha : {0.0, 0.5, 1.0, 2.0, 7.3, 32.0, 128.0, 1e4, 1e8}) {
    EXPECT_NEAR(phong_operator(alpha)(0, 0), 1 / (4 * kPi), 1e-15) << alpha;
    EXPECT_NEAR(phong_zh(alpha)[0], 1 / std::sqrt(4 * kPi), 1e-15) << alpha;
  }
}

TEST(BrdfPhong, DiffuseOfUnitVisibilityIsClampedCosineProjection) {
  ShVector one = ShVector::Zero();
  one[0] = std::sqrt(4 * kPi);  // visibility ≡ 1
  const ShVector t = phong_operator(1).apply(one);
  const ShVector p = brute_project([](double, double, double z) { return std::max(0.0, z) / kPi; });
  EXPECT_LE((t - p).cwiseAbs().maxCoeff(), 1e-12);
  // By hand: (1/π) 2π K_l ∫_0^1 z P_l(z) dz: 1/(2√π), √3/(3√π), √5/(8√π), 0.
  const double s = std::sqrt(kPi);
  const double hand[4] = {1 / (2 * s), std::sqrt(3.0) / (3 * s), std::sqrt(5.0) / (8 * s), 0};
  for (int l = 0; l < 4; ++l) EXPECT_NEAR(t[sh_index(l, 0)], hand[l], 1e-15) << l;
  for (int i : {1, 3, 4, 5, 7, 8, 9, 10, 11, 13, 14, 15}) EXPECT_EQ(t[i], 0.0) << i;
}

// Structural non-zeros: 44; α = 1 zeroes (0,12) and (12,0); α = 0 (uniform
// hemisphere) also zeroes ∫_0^1 P_2 = 0, ∫_0^1 P_1 P_3 = 0 and ∫_0^1 P_1^1 P_3^1 = 0: 36.
int expected_nonzeros(double alpha) { return alpha == 0 ? 36 : alpha == 1 ? 42 : 44; }

TEST(BrdfPhong, SymmetricWithTheSparsityPatternOfTheQuadrature) {
  std::vector<double> alphas = kAlphas;
  alphas.push_back(0.0);
  for (double alpha : alphas) {
    const ShMatrix Q = brute_phong(alpha);
    const BrdfOperator op = phong_operator(alpha);
    const ShMatrix M = op.dense();
    const double scale = max_abs(Q);
    int quad_nonzeros = 0;
    for (int i = 0; i < 16; ++i)
      for (int j = 0; j < 16; ++j) {
        EXPECT_EQ(M(i, j), M(j, i));
        const bool q_nz = std::abs(Q(i, j)) > 1e-9 * scale;
        quad_nonzeros += q_nz;
        EXPECT_EQ(q_nz, std::abs(M(i, j)) > 1e-9 * scale) << "alpha " << alpha << " (" << i << "," << j << ")";
        if (sh_order_m(i) != sh_order_m(j)) {
          EXPECT_EQ(M(i, j), 0.0);
        }
      }
    EXPECT_EQ(quad_nonzeros, expected_nonzeros(alpha)) << alpha;
    EXPECT_EQ(op.nonzeros(1e-12), expected_nonzeros(alpha)) << alpha;
  }
  // α = 1: ∫_0^1 z P_0 P_3 dz = 0 exactly, so M_1[0][12] = M_1[12][0] vanish.
  EXPECT_NEAR(phong_operator(1)(0, 12), 0.0, 1e-16);
}

// Rotation about z by φ, built by hand: each (cos mφ, sin mφ) pair of band l turns by mφ.
ShMatrix twist(double phi) {
  ShMatrix D = ShMatrix::Zero();
  D(0, 0) = 1;
  for (int l = 1; l < 4; ++l) {
    D(sh_index(l, 0), sh_index(l, 0)) = 1;
    for (int m = 1; m <= l; ++m) {
      const int c = sh_index(l, m), s = sh_index(l, -m);
      D(c, c) = D(s, s) = std::cos(m * phi);
      D(s, c) = std::sin(m * phi);
      D(c, s) = -std::sin(m * phi);
    }
  }
  return D;
}

TEST(BrdfPhong, TwistInvariance) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  for (double phi : {0.3, 1.1, 2.5, -0.77}) {
    const ShMatrix D = twist(phi);
    // The hand-built D is a true SH rotation: y(Rᵀ s) = Dᵀ y(s), R = R_z(φ).
    for (int trial = 0; trial < 5; ++trial) {
      Vec3 s(u(rng), u(rng), u(rng));
      s.normalize();
      const Vec3 rs(std::cos(phi) * s.x() + std::sin(phi) * s.y(), -std::sin(phi) * s.x() + std::cos(phi) * s.y(),
                    s.z());  // Rᵀ s
      ShVector ys, yrs;
      sh_eval_unit(s.x(), s.y(), s.z(), ys.data());
      sh_eval_unit(rs.x(), rs.y(), rs.z(), yrs.data());
      ASSERT_LE((yrs - D.transpose() * ys).cwiseAbs().maxCoeff(), 1e-14);
    }
    for (double alpha : kAlphas) {
      const ShMatrix M = phong_operator(alpha).dense();
      EXPECT_LE((D * M * D.transpose() - M).cwiseAbs().maxCoeff(), 1e-14 * max_abs(M)) << alpha;
    }
  }
}

TEST(BrdfPhong, UnitVisibilityUnderUnitLightingShadesToOne) {
  ShVector one = ShVector::Zero();
  one[0] = std::sqrt(4 * kPi);
  for (double alpha : {0.0, 0.5, 1.0, 2.0, 7.3, 32.0, 128.0, 1000.0}) {
    EXPECT_NEAR(phong_operator(alpha).apply(one).dot(one), 1.0, 1e-14) << alpha;
    EXPECT_NEAR(phong_operator_rh(alpha).apply(one).dot(one), 1.0, 1e-14) << alpha;
  }
}

// ---- general kernels -----------------------------------------------------------

// Linear interpolation of a C² function errs by at most h²/8 max|ρ''|, and
// |ΔM[i][j]| <= max|Δρ| ∫ |y_i y_j| ds <= max|Δρ| (Cauchy-Schwarz).
TEST(BrdfKernel, TabulatedPhongMatchesClosedForm) {
  for (double alpha : {1.0, 8.0, 7.3}) {
    for (int n : {33, 2049}) {
      KernelTable table;
      table.domain = KernelDomain::kHemisphere;
      for (int k = 0; k < n; ++k)
        table.values.push_back((alpha + 1) / (2 * kPi) * std::pow(double(k) / (n - 1), alpha));
      const double h = 1.0 / (n - 1);
      const double rho2 = (alpha + 1) / (2 * kPi) * alpha * (alpha - 1);  // max|ρ''| on [0,1] (α >= 2)
      const double bound = alpha == 1 ? 1e-14 : h * h / 8 * rho2 + 1e-14;
      const ShMatrix err = kernel_operator(table).dense() - brute_phong(alpha);
      EXPECT_LE(err.cwiseAbs().maxCoeff(), bound) << "alpha " << alpha << " n " << n;
      if (n == 33 && alpha == 8.0) {  // the bound is not vacuous
        EXPECT_GE(err.cwiseAbs().maxCoeff(), 1e-3 * bound);
      }
    }
  }
}

TEST(BrdfKernel, ExponentialKernelMatchesQuadrature) {
  const double k = 16;
  const Kernel1D raw = [k](double z) { return std::exp(k * (z - 1)); };
  for (KernelDomain domain : {KernelDomain::kSphere, KernelDomain::kHemisphere}) {
    const double lo = domain == KernelDomain::kSphere ? -1.0 : 0.0;
    // ∫ ρ ds = 2π (1 - e^{k(lo-1)}) / k by hand.
    const double integral = 2 * kPi * (1 - std::exp(k * (lo - 1))) / k;
    EXPECT_NEAR(kernel_integral(raw, domain), integral, 1e-14);
    const Kernel1D rho = normalize_kernel(raw, domain);
    for (double z : {-0.5, 0.0, 0.3, 1.0})
      EXPECT_NEAR(rho(z), z < lo ? 0.0 : raw(z) / integral, 1e-13) << z;
    const ShMatrix Q = brute_interval([&](double z) { return raw(z) / integral; }, lo, 1.0);
    const ShMatrix M = kernel_operator(rho, domain).dense();
    EXPECT_LE((M - Q).cwiseAbs().maxCoeff(), 1e-12 * max_abs(Q));
    EXPECT_NEAR(M(0, 0), 1 / (4 * kPi), 1e-14);
  }
}

// Gauss-Legendre with n nodes is exact for polynomial kernels of degree <= 2n - 7.
TEST(BrdfKernel, PolynomialKernelIsIntegratedExactly) {
  for (int alpha : {0, 1, 2, 5, 20}) {
    const Kernel1D rho = [alpha](double z) { return (alpha + 1) / (2 * kPi) * std::pow(z, alpha); };
    const ShMatrix Q = brute_phong(alpha);
    EXPECT_LE((kernel_operator(rho, KernelDomain::kHemisphere, 16).dense() - Q).cwiseAbs().maxCoeff(),
              1e-12 * max_abs(Q))
        << alpha;
  }
}

TEST(BrdfKernel, ZonalCoefficientsMatchProjection) {
  for (double alpha : {1.0, 7.3, 32.0}) {
    const auto f = [alpha](double, double, double z) {
      return (alpha + 1) / (2 * kPi) * std::pow(std::max(0.0, z), alpha);
    };
    const ShVector p = brute_project(f, 400);
    const auto rho = phong_zh(alpha);
    const auto rho_q = kernel_zh([&](double z) { return f(0, 0, z); }, KernelDomain::kHemisphere, 256);
    for (int l = 0; l < 4; ++l) {
      EXPECT_NEAR(rho[l], p[sh_index(l, 0)], 1e-9) << alpha << " l " << l;
      EXPECT_NEAR(rho_q[l], p[sh_index(l, 0)], 1e-9) << alpha << " l " << l;
    }
  }
}

// ---- the classic full-sphere [RH02] form ----------------------------------------

TEST(BrdfRh, MatchesBandLimitedKernelOverTheWholeSphere) {
  for (double alpha : {1.0, 7.3, 32.0}) {
    const ShVector p = brute_project(
        [alpha](double, double, double z) { return (alpha + 1) / (2 * kPi) * std::pow(std::max(0.0, z), alpha); },
        400);
    // ρ̃(z) = Σ_l ρ_l y_l0(z) with y_l0 on the axis evaluated by sh_eval_unit at (r, 0, z).
    const auto band_limited = [&](double z) {
      double y[16];
      sh_eval_unit(std::sqrt(std::max(0.0, 1 - z * z)), 0.0, z, y);
      double s = 0;
      for (int l = 0; l < 4; ++l) s += p[sh_index(l, 0)] * y[sh_index(l, 0)];
      return s;
    };
    const ShMatrix Q = brute_interval(band_limited, -1, 1, 64);
    const ShMatrix M = phong_operator_rh(alpha).dense();
    EXPECT_LE((M - Q).cwiseAbs().maxCoeff(), 1e-9 * max_abs(Q)) << alpha;
    EXPECT_NEAR(M(0, 0), 1 / (4 * kPi), 1e-15);
    // It is a different operator from the clamped one (it bleeds from below).
    EXPECT_GE((M - phong_operator(alpha).dense()).cwiseAbs().maxCoeff(), 1e-3 * max_abs(M));
  }
}

// RH's convolution of the (order-4 projected) shadowed radiance V·L with the kernel's
// ZH coefficients, evaluated on the lobe axis +z, equals v · (M_RH L).
TEST(BrdfRh, EqualsClassicConvolutionOfShadowedRadiance) {
  std::mt19937 rng(3);
  for (double alpha : {1.0, 7.3}) {
    const ShVector rho = brute_project(
        [alpha](double, double, double z) { return (alpha + 1) / (2 * kPi) * std::pow(std::max(0.0, z), alpha); },
        400);
    for (int trial = 0; trial < 3; ++trial) {
      const ShVector v = random_sh(rng), L = random_sh(rng);
      const auto eval = [](const ShVector& c, double x, double y, double z) {
        double b[16];
        sh_eval_unit(x, y, z, b);
        return c.dot(Eigen::Map<const ShVector>(b));
      };
      const ShVector vl = brute_project(
          [&](double x, double y, double z) { return eval(v, x, y, z) * eval(L, x, y, z); }, 64);
      double axis[16];
      sh_eval_unit(0.0, 0.0, 1.0, axis);
      double shade = 0;
      for (int l = 0; l < 4; ++l) {
        const int i = sh_index(l, 0);
        shade += std::sqrt(4 * kPi / (2 * l + 1)) * rho[i] * vl[i] * axis[i];
      }
      const double ours = v.dot(phong_operator_rh(alpha).apply(L));
      EXPECT_NEAR(ours, shade, 1e-9 * (1 + std::abs(shade))) << alpha;
    }
  }
}

TEST(BrdfRh, GeneralKernelMatchesPhongRh) {
  const double alpha = 7.3;
  const Kernel1D rho = [alpha](double z) { return (alpha + 1) / (2 * kPi) * std::pow(z, alpha); };
  const ShMatrix a = kernel_operator_rh(rho, KernelDomain::kHemisphere, 512).dense();
  const ShMatrix b = brute_interval(
      [&](double z) {
        // band-limited kernel from a brute-force projection, as above
        static const ShVector p = brute_project(
            [alpha](double, double, double zz) {
              return (alpha + 1) / (2 * kPi) * std::pow(std::max(0.0, zz), alpha);
            },
            400);
        double y[16];
        sh_eval_unit(std::sqrt(std::max(0.0, 1 - z * z)), 0.0, z, y);
        double s = 0;
        for (int l = 0; l < 4; ++l) s += p[sh_index(l, 0)] * y[sh_index(l, 0)];
        return s;
      },
      -1, 1, 64);
  EXPECT_LE((a - b).cwiseAbs().maxCoeff(), 1e-8 * max_abs(b));
}

// ---- applies ---------------------------------------------------------------------

TEST(BrdfApply, SparseApplyEqualsDenseProduct) {
  std::mt19937 rng(11);
  for (double alpha : {1.0, 7.3, 128.0}) {
    const ShMatrix Q = brute_phong(alpha);  // independent dense matrix
    const BrdfOperator op = phong_operator(alpha);
    for (int trial = 0; trial < 5; ++trial) {
      const ShVector v = random_sh(rng);
      const ShVector t = op.apply(v);
      EXPECT_LE((t - Q * v).cwiseAbs().maxCoeff(), 1e-9 * max_abs(Q) * v.cwiseAbs().sum());
      EXPECT_LE((t - op.dense() * v).cwiseAbs().maxCoeff(), 1e-14 * v.cwiseAbs().sum());
      ShVector in_place = v;
      op.apply(in_place.data(), in_place.data());
      EXPECT_LE((in_place - t).cwiseAbs().maxCoeff(), 1e-15 * v.cwiseAbs().sum());
    }
  }
}

TEST(BrdfApply, FloatAndSoaMatchDouble) {
  std::mt19937 rng(5);
  const BrdfOperator op = phong_operator(7.3);
  // Single float vector.
  for (int trial = 0; trial < 5; ++trial) {
    const ShVector v = random_sh(rng);
    const ShVector t = op.apply(v);
    float in[16], out[16];
    for (int i = 0; i < 16; ++i) in[i] = static_cast<float>(v[i]);
    op.apply(in, out);
    for (int i = 0; i < 16; ++i) EXPECT_NEAR(out[i], t[i], 1e-6 * (1 + v.cwiseAbs().sum())) << i;
  }
  // SoA, with n not a multiple of the chunk width, with a padded stride, and in place.
  for (std::size_t n : {std::size_t(1), std::size_t(37), std::size_t(4096)}) {
    for (std::size_t pad : {std::size_t(0), std::size_t(5)}) {
      const std::size_t stride = n + pad;
      std::vector<ShVector> vs(n);
      std::vector<float> in(16 * stride, -7.0f), out(16 * stride, -9.0f);
      for (std::size_t k = 0; k < n; ++k) {
        vs[k] = random_sh(rng);
        for (int i = 0; i < 16; ++i) in[i * stride + k] = static_cast<float>(vs[k][i]);
      }
      std::vector<float> inplace = in;
      op.apply_soa(in.data(), out.data(), n, pad ? stride : 0);
      op.apply_soa(inplace.data(), inplace.data(), n, pad ? stride : 0);
      for (std::size_t k = 0; k < n; ++k) {
        const ShVector t = op.apply(vs[k]);
        for (int i = 0; i < 16; ++i) {
          ASSERT_NEAR(out[i * stride + k], t[i], 1e-6 * (1 + vs[k].cwiseAbs().sum())) << n << " " << k;
          ASSERT_EQ(inplace[i * stride + k], out[i * stride + k]);
        }
      }
      for (std::size_t k = n; k < stride; ++k)  // the padding is left alone
        for (int i = 0; i < 16; ++i) ASSERT_EQ(out[i * stride + k], -9.0f);
    }
  }
}

TEST(BrdfApply, ElementAccessAgreesWithBlocks) {
  const BrdfOperator op = phong_operator(2);
  std::array<double, BrdfOperator::kUniqueEntries> u{};
  for (int k = 0; k < BrdfOperator::kUniqueEntries; ++k) u[k] = k + 1;
  const BrdfOperator r = BrdfOperator::from_unique(u);
  EXPECT_EQ(r.unique(), u);
  EXPECT_EQ(r.nonzeros(), 44);
  // Positions by hand: (l=2,m=-1) x (l=3,m=-1) is (5, 11), block |m| = 1, (l1, l2) = (2, 3) = u[14].
  EXPECT_EQ(r(5, 11), 15.0);
  EXPECT_EQ(r(13, 7), 15.0);
  EXPECT_EQ(r(9, 9), 20.0);
  EXPECT_EQ(r(15, 15), 20.0);
  EXPECT_EQ(r(9, 15), 0.0);
  EXPECT_EQ(op.block(1, 3, 2), op(7, 13));
  EXPECT_THROW(op(16, 0), std::out_of_range);
  EXPECT_THROW(op.block(2, 1, 2), std::out_of_range);
}

// ---- bad input ---------------------------------------------------------------------

TEST(BrdfErrors, BadExponent) {
  for (double a : {-1.0, -1e-12, std::numeric_limits<double>::quiet_NaN(),
                   std::numeric_limits<double>::infinity()}) {
    EXPECT_THROW(phong_operator(a), Error) << a;
    EXPECT_THROW(phong_zh(a), Error) << a;
    EXPECT_THROW(phong_operator_rh(a), Error) << a;
  }
  EXPECT_NO_THROW(phong_operator(0));
}

TEST(BrdfErrors, NonFiniteVector) {
  const BrdfOperator op = phong_operator(1);
  ShVector v = ShVector::Ones();
  v[5] = std::numeric_limits<double>::quiet_NaN();
  try {
    op.apply(v);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("coefficient 5"), std::string::npos) << e.what();
  }
  v[5] = -std::numeric_limits<double>::infinity();
  EXPECT_THROW(op.apply(v), Error);
}

TEST(BrdfErrors, BadKernels) {
  const Kernel1D nan_kernel = [](double z) { return z > 0.5 ? std::nan("") : 1.0; };
  EXPECT_THROW(kernel_operator(nan_kernel, KernelDomain::kHemisphere), Error);
  EXPECT_THROW(kernel_integral(nan_kernel, KernelDomain::kHemisphere), Error);
  EXPECT_THROW(kernel_operator(Kernel1D{}, KernelDomain::kSphere), Error);
  const Kernel1D one = [](double) { return 1.0; };
  EXPECT_THROW(kernel_operator(one, KernelDomain::kSphere, 3), Error);
  EXPECT_THROW(kernel_operator(one, KernelDomain::kSphere, 5000), Error);
  EXPECT_THROW(normalize_kernel([](double) { return 0.0; }, KernelDomain::kSphere), Error);
  EXPECT_THROW(zh_operator_rh({1, 0, std::nan(""), 0}), Error);
  KernelTable t;
  EXPECT_THROW(kernel_operator(t), Error);  // empty
  t.values = {1.0};
  EXPECT_THROW(kernel_operator(t), Error);  // one sample
  t.values = {1.0, -0.5, 1.0};
  EXPECT_THROW(kernel_operator(t), Error);
  t.values = {1.0, std::numeric_limits<double>::infinity()};
  EXPECT_THROW(kernel_operator(t), Error);
  t.values = {0.0, 0.0};
  EXPECT_THROW(normalize_kernel(t), Error);
}

// ---- kernel table files ---------------------------------------------------------------

std::string write_temp(const std::string& name, const std::string& text) {
  const std::string path = zhskin::test::temp_dir() + "/" + name;
  std::ofstream(path) << text;
  return path;
}

void expect_load_error(const std::string& name, const std::string& text, const std::string& needle) {
  const std::string path = write_temp(name, text);
  try {
    load_kernel_table(path);
    ADD_FAILURE() << name << ": no error";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find(needle), std::string::npos) << name << ": " << msg;
  }
}

TEST(BrdfTableIo, ParsesBothFormsAndComments) {
  const auto one_col = load_kernel_table(write_temp("a.txt", "# a kernel\n\n0.0\n0.5  # mid\n1.0\n"));
  EXPECT_EQ(one_col.domain, KernelDomain::kHemisphere);
  EXPECT_EQ(one_col.values, (std::vector<double>{0.0, 0.5, 1.0}));
  EXPECT_DOUBLE_EQ(one_col(0.25), 0.25);  // linear interpolation on [0, 1]
  EXPECT_EQ(one_col(-0.1), 0.0);
  const auto sphere = load_kernel_table(write_temp("b.txt", "domain sphere\n1\n2\n3\n"));
  EXPECT_EQ(sphere.domain, KernelDomain::kSphere);
  EXPECT_DOUBLE_EQ(sphere(-0.5), 1.5);  // samples at z = -1, 0, 1
  const auto two_col = load_kernel_table(write_temp("c.txt", "-1 0\n0 1e-3\n1 2\n"));
  EXPECT_EQ(two_col.domain, KernelDomain::kSphere);  // inferred from the first z
  EXPECT_EQ(two_col.values, (std::vector<double>{0, 1e-3, 2}));
  // Round trip.
  KernelTable t;
  t.domain = KernelDomain::kHemisphere;
  for (int k = 0; k < 9; ++k) t.values.push_back(std::exp(0.37 * k));
  std::istringstream ss(format_kernel_table(t));
  const KernelTable back = parse_kernel_table(ss, "round trip");
  EXPECT_EQ(back.domain, t.domain);
  EXPECT_EQ(back.values, t.values);
}

// The example printed in docs/brdf.md parses, and holds ρ = 3/(2π) z² (α = 2).
TEST(BrdfTableIo, DocumentedExampleParses) {
  std::istringstream ss(
      "# normalised Phong, alpha = 2, 5 samples over the hemisphere\n"
      "domain hemisphere\n"
      "0    0\n"
      "0.25 0.0298415518\n"
      "0.5  0.1193662073\n"
      "0.75 0.2685739665\n"
      "1    0.4774648293\n");
  const KernelTable t = parse_kernel_table(ss, "docs example");
  ASSERT_EQ(t.values.size(), 5u);
  for (std::size_t k = 0; k < 5; ++k) EXPECT_NEAR(t.values[k], 3 / (2 * kPi) * t.z_at(k) * t.z_at(k), 1e-10);
}

TEST(BrdfTableIo, LoadedTableGivesTheSameOperator) {
  KernelTable t;
  for (int k = 0; k < 65; ++k) t.values.push_back(std::exp(16.0 * (k / 64.0 - 1)));
  const auto loaded = load_kernel_table(write_temp("exp.txt", format_kernel_table(t)));
  EXPECT_LE((kernel_operator(loaded).dense() - kernel_operator(t).dense()).cwiseAbs().maxCoeff(), 1e-15);
  // ∫ of the interpolant = 2π × trapezoid sum, by hand.
  double trap = 0;
  for (int k = 0; k < 64; ++k) trap += 0.5 / 64 * (t.values[k] + t.values[k + 1]);
  EXPECT_NEAR(kernel_integral(loaded), 2 * kPi * trap, 1e-14);
  EXPECT_NEAR(kernel_integral(normalize_kernel(loaded)), 1.0, 1e-14);
  EXPECT_NEAR(kernel_operator(normalize_kernel(loaded))(0, 0), 1 / (4 * kPi), 1e-15);
}

TEST(BrdfTableIo, BadFilesNameFileAndLine) {
  expect_load_error("empty.txt", "", "no samples");
  expect_load_error("comments.txt", "# nothing\n\n", "no samples");
  expect_load_error("one.txt", "# x\n0.5\n", "line 2: kernel table needs at least 2 samples");
  expect_load_error("neg.txt", "1\n0.5\n-0.25\n", "line 3: kernel value is negative");
  expect_load_error("nan.txt", "1\nnan\n", "line 2: value is not finite");
  expect_load_error("inf.txt", "1\ninf\n", "line 2: value is not finite");
  expect_load_error("overflow.txt", "1\n1e999\n", "line 2: value is not finite");
  expect_load_error("garbage.txt", "1\n0.5x\n", "line 2: not a number");
  expect_load_error("three.txt", "0 1 2\n", "line 1: expected 'value' or 'z value'");
  expect_load_error("mixed.txt", "0 1\n0.5\n", "line 2: every sample line");
  expect_load_error("late.txt", "1\ndomain sphere\n2\n", "line 2: domain must come before");
  expect_load_error("baddomain.txt", "domain torus\n1\n2\n", "line 1: expected 'domain hemisphere'");
  expect_load_error("twice.txt", "domain sphere\ndomain sphere\n1\n2\n", "line 2: domain given twice");
  expect_load_error("grid.txt", "0 1\n0.4 1\n1 1\n", "line 2: z = 0.4 is not on the uniform grid");
  expect_load_error("start.txt", "0.5 1\n1 1\n", "line 1: first z must be 0");
  expect_load_error("mismatch.txt", "domain hemisphere\n-1 1\n0 1\n1 1\n", "line 2: z = -1");
  const std::string missing = zhskin::test::temp_dir() + "/does_not_exist.txt";
  try {
    load_kernel_table(missing);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(missing), std::string::npos);
  }
}

// ---- docs --------------------------------------------------------------------------

TEST(BrdfDocs, OperatorTableListsTheNonZeroEntries) {
  const BrdfOperator op = phong_operator(1);
  const std::string s = format_operator_table(op, 9);
  int rows = 0;
  std::istringstream ss(s);
  for (std::string line; std::getline(ss, line);) rows += line.rfind("| ", 0) == 0 && line[2] >= '0' && line[2] <= '9';
  EXPECT_EQ(rows, 19);  // 20 unique entries, (|m|, l, l') = (0, 0, 3) is zero at α = 1
  EXPECT_NE(s.find("| 0 | 0 | 0 | (0, 0) | 0.0795774715 |"), std::string::npos) << s;  // 1/(4π)
  EXPECT_NE(s.find("(5, 11) (11, 5)"), std::string::npos) << s;
}

// Run with --gtest_also_run_disabled_tests to print the tables of docs/brdf.md.
TEST(BrdfDocs, DISABLED_PrintTables) {
  for (double alpha : {1.0, 32.0}) {
    std::printf("\nM_alpha, alpha = %g (%d non-zeros of 256):\n\n%s", alpha,
                phong_operator(alpha).nonzeros(1e-15), format_operator_table(phong_operator(alpha), 9).c_str());
  }
}

}  // namespace
