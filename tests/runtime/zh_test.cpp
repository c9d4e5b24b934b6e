// Tests of ZH lobes (METHOD.md §3): ZH -> SH, evaluation, fitting, canonicalisation and
// encodings, each against an independent answer: a real SH basis built here from
// std::sph_legendre, Legendre polynomials by recurrence, exact Gauss-Legendre quadrature,
// dense least squares by QR, and brute-force searches over axes.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <random>
#include <thread>
#include <vector>

#include "quadrature.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/sh.hpp"
#include "zhskin/runtime/zh.hpp"

namespace zhskin {
namespace {

constexpr double kPi = 3.14159265358979323846;

// ---- independent references ----------------------------------------------------------

// Legendre P_l(t) by the three-term recurrence.
double ref_legendre(int l, double t) {
  double p0 = 1, p1 = t;
  if (l == 0) return p0;
  for (int k = 2; k <= l; ++k) {
    const double p2 = ((2 * k - 1) * t * p1 - (k - 1) * p0) / k;
    p0 = p1;
    p1 = p2;
  }
  return p1;
}

// Real SH with the Condon-Shortley phase (std::sph_legendre includes it), METHOD.md §1:
// y_l0 = Y_l^0, y_lm = sqrt2 Y_l^m cos(mφ) (m > 0), y_lm = sqrt2 Y_l^|m| sin(|m|φ) (m < 0).
double ref_y(int l, int m, const Vec3& s) {
  const Vec3 d = s.normalized();
  const double theta = std::acos(std::clamp(d.z(), -1.0, 1.0));
  const double phi = std::atan2(d.y(), d.x());
  const unsigned ul = static_cast<unsigned>(l), am = static_cast<unsigned>(std::abs(m));
  if (m == 0) return std::sph_legendre(ul, 0, theta);
  if (m > 0) return std::sqrt(2.0) * std::sph_legendre(ul, am, theta) * std::cos(m * phi);
  return std::sqrt(2.0) * std::sph_legendre(ul, am, theta) * std::sin(-m * phi);
}

ShVector ref_basis(const Vec3& s) {
  ShVector y;
  for (int l = 0; l < 4; ++l)
    for (int m = -l; m <= l; ++m) y[l * (l + 1) + m] = ref_y(l, m, s);
  return y;
}

// The lobe function of METHOD.md §3 written out: h(s) = Σ_l g_l sqrt((2l+1)/4π) P_l(a·s).
double ref_lobe(const Vec3& axis, const Eigen::Vector4d& g, const Vec3& s) {
  const double t = axis.normalized().dot(s.normalized());
  double h = 0;
  for (int l = 0; l < 4; ++l) h += g[l] * std::sqrt((2 * l + 1) / (4 * kPi)) * ref_legendre(l, t);
  return h;
}

// Gauss-Legendre (z) x uniform (φ) quadrature: exact for the degree <= 6 products here.
struct Quadrature {
  std::vector<Vec3> s;
  std::vector<double> w;
  std::vector<ShVector> y;
};

const Quadrature& quadrature() {
  static const Quadrature q = [] {
    Quadrature out;
    const auto gl = test::gauss_legendre(12);
    const int n_phi = 24;
    for (std::size_t i = 0; i < gl.x.size(); ++i) {
      const double z = gl.x[i], r = std::sqrt(std::max(0.0, 1 - z * z));
      for (int k = 0; k < n_phi; ++k) {
        const double phi = 2 * kPi * (k + 0.5) / n_phi;
        out.s.emplace_back(r * std::cos(phi), r * std::sin(phi), z);
        out.w.push_back(gl.w[i] * 2 * kPi / n_phi);
        out.y.push_back(ref_basis(out.s.back()));
      }
    }
    return out;
  }();
  return q;
}

template <class F>
ShVector project(const F& f) {
  const Quadrature& q = quadrature();
  ShVector v = ShVector::Zero();
  for (std::size_t k = 0; k < q.s.size(); ++k) v += q.w[k] * f(q.s[k]) * q.y[k];
  return v;
}

// SH of a random visibility-like function: the upper hemisphere (s_z > 0) minus 1..3
// random caps, projected by spherical Fibonacci quadrature (own loop, n directions).
ShVector visibility_like(std::mt19937& rng, int n = 20000) {
  std::uniform_real_distribution<double> U(0, 1);
  std::normal_distribution<double> N;
  const int caps = 1 + static_cast<int>(rng() % 3);
  std::array<Vec3, 3> ca;
  std::array<double, 3> cc;
  for (int k = 0; k < caps; ++k) {
    ca[k] = Vec3(N(rng), N(rng), 0.5 * std::abs(N(rng))).normalized();
    cc[k] = std::cos(0.2 + 1.0 * U(rng));
  }
  ShVector v = ShVector::Zero();
  const double golden = kPi * (3 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1 - 2 * (i + 0.5) / n;
    if (z <= 0) break;
    const double r = std::sqrt(1 - z * z);
    const Vec3 s(r * std::cos(golden * i), r * std::sin(golden * i), z);
    bool visible = true;
    for (int k = 0; k < caps; ++k) visible = visible && s.dot(ca[k]) <= cc[k];
    if (!visible) continue;
    double y[16];
    sh_eval_unit(s.x(), s.y(), s.z(), y);
    for (int q = 0; q < 16; ++q) v[q] += y[q] * 4 * kPi / n;
  }
  return v;
}

ShVector random_vector(std::mt19937& rng) {
  std::normal_distribution<double> N;
  ShVector v;
  for (int i = 0; i < 16; ++i) v[i] = N(rng);
  return v;
}

Vec3 random_axis(std::mt19937& rng) {
  std::normal_distribution<double> N;
  return Vec3(N(rng), N(rng), N(rng)).normalized();
}

ZhLobe random_lobe(std::mt19937& rng) {
  std::normal_distribution<double> N;
  ZhLobe lobe;
  lobe.axis = random_axis(rng);
  lobe.g = Eigen::Vector4d(N(rng), N(rng), N(rng), N(rng));
  return lobe;
}

// Ground truths for recovery: c lobes at least 30 degrees apart (up to sign), g_0 only
// in lobe 1 (the band-0 rule).
std::vector<ZhLobe> random_truth(std::mt19937& rng, int c) {
  std::vector<ZhLobe> lobes;
  while (static_cast<int>(lobes.size()) < c) {
    ZhLobe lobe = random_lobe(rng);
    bool ok = true;
    for (const ZhLobe& o : lobes) ok = ok && std::abs(o.axis.dot(lobe.axis)) < 0.87;
    if (!ok) continue;
    if (!lobes.empty()) lobe.g[0] = 0;
    lobes.push_back(lobe);
  }
  return lobes;
}

double ridge_term(const ZhFit& fit, double mu) {
  double s = 0;
  for (const ZhLobe& lobe : fit.lobes.span()) s += mu * zh_band_energy(lobe);
  return s;
}

Mat3 random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> N;
  Eigen::Quaterniond q(N(rng), N(rng), N(rng), N(rng));
  return q.normalized().toRotationMatrix();
}

// Unit-g lobe columns projected by quadrature: Φ[:, l] = SH of the lobe (axis, e_l).
Eigen::Matrix<double, 16, 4> lobe_columns(const Vec3& axis) {
  Eigen::Matrix<double, 16, 4> Phi;
  for (int l = 0; l < 4; ++l) {
    const Eigen::Vector4d e = Eigen::Vector4d::Unit(l);
    Phi.col(l) = project([&](const Vec3& s) { return ref_lobe(axis, e, s); });
  }
  return Phi;
}

// ---- ZH -> SH and evaluation --------------------------------------------------------

TEST(ZhToSh, MatchesQuadratureProjectionOfTheLobeFunction) {
  std::mt19937 rng(1);
  double worst = 0;
  for (int t = 0; t < 20; ++t) {
    const ZhLobe lobe = random_lobe(rng);
    const ShVector ref = project([&](const Vec3& s) { return ref_lobe(lobe.axis, lobe.g, s); });
    worst = std::max(worst, (zh_to_sh(lobe) - ref).norm() / ref.norm());
  }
  EXPECT_LT(worst, 1e-12);

  // A sum of three lobes, with a non-unit axis (normalised by zh_to_sh).
  std::vector<ZhLobe> lobes = {random_lobe(rng), random_lobe(rng), random_lobe(rng)};
  lobes[1].axis *= 3.7;
  const ShVector ref = project([&](const Vec3& s) {
    double h = 0;
    for (const ZhLobe& l : lobes) h += ref_lobe(l.axis, l.g, s);
    return h;
  });
  EXPECT_LT((zh_to_sh(lobes) - ref).norm(), 1e-12 * ref.norm());
}

TEST(ZhToSh, PaperEquationOneCoefficientByCoefficient) {
  // h_i = sqrt(4π/(2l+1)) g_l y_i(a), with y from std::sph_legendre.
  std::mt19937 rng(2);
  const ZhLobe lobe = random_lobe(rng);
  const ShVector h = zh_to_sh(lobe);
  for (int l = 0; l < 4; ++l)
    for (int m = -l; m <= l; ++m)
      EXPECT_NEAR(h[l * (l + 1) + m], std::sqrt(4 * kPi / (2 * l + 1)) * lobe.g[l] * ref_y(l, m, lobe.axis), 1e-13);
}

TEST(ZhEval, EqualsReconstructionFromTheShVector) {
  std::mt19937 rng(3);
  const std::vector<ZhLobe> lobes = {random_lobe(rng), random_lobe(rng)};
  const ShVector h = zh_to_sh(lobes);
  for (int t = 0; t < 50; ++t) {
    const Vec3 s = random_axis(rng);
    const double recon = h.dot(ref_basis(s));  // band-limited: reconstruction is exact
    EXPECT_NEAR(zh_eval(lobes, s), recon, 1e-12);
    EXPECT_NEAR(zh_eval(lobes[0], 2.5 * s), ref_lobe(lobes[0].axis, lobes[0].g, s), 1e-12);
  }
}

TEST(ZhToSh, BandEnergiesAreRotationInvariantAndEqualGSquared) {
  std::mt19937 rng(4);
  for (int t = 0; t < 10; ++t) {
    const ZhLobe lobe = random_lobe(rng);
    const Mat3 R = random_rotation(rng);
    ZhLobe rotated = lobe;
    rotated.axis = R * lobe.axis;
    const ShVector h = zh_to_sh(lobe), hr = zh_to_sh(rotated);
    for (int l = 0; l < 4; ++l) {
      const double e = h.segment(l * l, 2 * l + 1).squaredNorm();
      EXPECT_NEAR(e, hr.segment(l * l, 2 * l + 1).squaredNorm(), 1e-12);
      EXPECT_NEAR(e, lobe.g[l] * lobe.g[l], 1e-12);  // addition theorem
    }
    EXPECT_NEAR(zh_band_energy(lobe), h.tail<15>().squaredNorm(), 1e-12);
    // The rotated lobe is the rotated function h(Rᵀ s): its SH is D(R) h (sh.hpp).
    EXPECT_LT((sh_rotation(R).apply(h) - hr).norm(), 1e-10 * h.norm());
  }
}

TEST(ZhToSh, FloatRuntimeVersionMatchesDouble) {
  std::mt19937 rng(5);
  for (int c = 1; c <= 3; ++c) {
    std::vector<ZhLobe> lobes;
    std::vector<ZhLobeF> lf;
    for (int x = 0; x < c; ++x) {
      lobes.push_back(random_lobe(rng));
      ZhLobeF f;
      for (int j = 0; j < 3; ++j) f.axis[j] = static_cast<float>(lobes.back().axis[j]);
      for (int l = 0; l < 4; ++l) f.g[l] = static_cast<float>(lobes.back().g[l]);
      lf.push_back(f);
    }
    const ShVector ref = project([&](const Vec3& s) {
      double h = 0;
      for (const ZhLobe& l : lobes) h += ref_lobe(l.axis, l.g, s);
      return h;
    });
    float out[16];
    zh_to_sh(lf.data(), c, out);
    for (int i = 0; i < 16; ++i) EXPECT_NEAR(out[i], ref[i], 1e-5 * (1 + ref.norm()));
  }
}

// ---- fixed-axis coefficients --------------------------------------------------------

TEST(ZhProjectAxis, OneLobeClosedFormIsTheLeastSquaresOptimum) {
  std::mt19937 rng(6);
  for (int t = 0; t < 10; ++t) {
    const ShVector v = random_vector(rng);
    const Vec3 a = random_axis(rng);
    // Closed form with the independent basis.
    Eigen::Vector4d closed = Eigen::Vector4d::Zero();
    const ShVector y = ref_basis(a);
    for (int i = 0; i < 16; ++i) closed[sh_band(i)] += v[i] * y[i];
    for (int l = 0; l < 4; ++l) closed[l] *= std::sqrt(4 * kPi / (2 * l + 1));
    // Dense least squares over quadrature-projected unit lobes.
    const Eigen::Matrix<double, 16, 4> Phi = lobe_columns(a);
    const Eigen::Vector4d ls = Phi.colPivHouseholderQr().solve(v);
    EXPECT_LT((zh_project_axis(v, a) - closed).norm(), 1e-12 * closed.norm());
    EXPECT_LT((ls - closed).norm(), 1e-10 * closed.norm());
    const Vec3 axes[1] = {a};
    const ZhFit fit = zh_fit_axes(v, axes, 0.0);
    EXPECT_LT((fit.lobes.lobe[0].g - closed).norm(), 1e-10 * closed.norm());
    EXPECT_NEAR(fit.residual, (v - Phi * ls).squaredNorm(), 1e-10 * v.squaredNorm());
  }
}

TEST(ZhFitAxes, TwoAxesMatchDenseRidgeLeastSquares) {
  // min ||v - Φ g||² + μ Σ_{x, l>=1} (g^x_l)² with g = [g^1_0..3, g^2_1..3] (band-0 rule).
  std::mt19937 rng(7);
  for (double mu : {0.0, 1e-4, 1e-2}) {
    const ShVector v = random_vector(rng);
    const Vec3 a1 = random_axis(rng), a2 = random_axis(rng);
    Eigen::Matrix<double, 16, 7> Phi;
    Phi.leftCols<4>() = lobe_columns(a1);
    Phi.rightCols<3>() = lobe_columns(a2).rightCols<3>();
    Eigen::Matrix<double, 22, 7> A = Eigen::Matrix<double, 22, 7>::Zero();
    A.topRows<16>() = Phi;
    Eigen::Matrix<double, 22, 1> b = Eigen::Matrix<double, 22, 1>::Zero();
    b.head<16>() = v;
    for (int j = 1; j < 7; ++j) A(16 + j - 1, j) = std::sqrt(mu);  // g^1_0 not penalised
    const Eigen::Matrix<double, 7, 1> g = A.colPivHouseholderQr().solve(b);
    const Vec3 axes[2] = {a1, a2};
    const ZhFit fit = zh_fit_axes(v, axes, mu);
    Eigen::Matrix<double, 7, 1> got;
    got << fit.lobes.lobe[0].g, fit.lobes.lobe[1].g.tail<3>();
    EXPECT_EQ(fit.lobes.lobe[1].g[0], 0.0);
    EXPECT_LT((got - g).norm(), 1e-9 * g.norm()) << "mu " << mu;
    EXPECT_NEAR(fit.residual, (v - Phi * g).squaredNorm(), 1e-9 * v.squaredNorm());
  }
}

// ---- fitting ----------------------------------------------------------------------

TEST(ZhFit, RecoversRandomOneAndTwoLobeGroundTruths) {
  std::mt19937 rng(8);
  ZhFitOptions opt;
  opt.ridge = 0;  // exact recovery
  for (int c = 1; c <= 2; ++c) {
    double worst = 0;
    for (int t = 0; t < 60; ++t) {
      const std::vector<ZhLobe> truth = random_truth(rng, c);
      const ShVector v = zh_to_sh(truth);
      const ZhFit fit = zh_fit(v, c, opt);
      ASSERT_EQ(fit.lobes.count, c);
      const double err = (zh_to_sh(fit.lobes.span()) - v).norm() / v.norm();
      worst = std::max(worst, err);
      EXPECT_LT(fit.residual, 1e-16 * v.squaredNorm() + 1e-30);
      for (const ZhLobe& lobe : fit.lobes.span()) EXPECT_NEAR(lobe.axis.norm(), 1.0, 1e-14);
    }
    EXPECT_LT(worst, 1e-8) << c << " lobes";
  }
}

TEST(ZhFit, MoreLobesAreNeverWorse) {
  std::mt19937 rng(9);
  for (double mu : {0.0, kZhDefaultRidge}) {
    ZhFitOptions opt;
    opt.ridge = mu;
    for (int t = 0; t < 30; ++t) {
      const ShVector v = t % 2 ? random_vector(rng) : visibility_like(rng);
      const ZhFit f1 = zh_fit(v, 1, opt), f2 = zh_fit(v, 2, opt), f3 = zh_fit(v, 3, opt);
      const double eps = 1e-12 * v.squaredNorm();
      EXPECT_LE(f2.residual, f1.residual + ridge_term(f1, mu) + eps);
      EXPECT_LE(f3.residual, f2.residual + ridge_term(f2, mu) + eps);
      // The reported residual is ||v - Σ h||².
      EXPECT_NEAR(f2.residual, (v - zh_to_sh(f2.lobes.span())).squaredNorm(), 1e-12 * v.squaredNorm());
    }
  }
}

TEST(ZhFit, OneLobeFitIsTheGlobalOptimumOfADenseAxisSearch) {
  // Brute force: residual of the closed-form g on 20000 hemisphere directions (the
  // objective is even in a), r(a) = ||v_{1..3}||² - Σ_{l>=1} g_l(a)².
  std::mt19937 rng(10);
  const int n = 20000;
  std::vector<ShVector> Y(n);
  const double golden = kPi * (3 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1 - (i + 0.5) / n, r = std::sqrt(1 - z * z);
    Y[i] = ref_basis(Vec3(r * std::cos(golden * i), r * std::sin(golden * i), z));
  }
  ZhFitOptions opt;
  opt.ridge = 0;
  for (int t = 0; t < 30; ++t) {
    const ShVector v = t % 3 == 0 ? random_vector(rng) : visibility_like(rng);
    double best = 1e300;
    for (int i = 0; i < n; ++i) {
      double r = v.tail<15>().squaredNorm();
      for (int l = 1; l < 4; ++l) {
        const double g = std::sqrt(4 * kPi / (2 * l + 1)) * v.segment(l * l, 2 * l + 1).dot(Y[i].segment(l * l, 2 * l + 1));
        r -= g * g;
      }
      best = std::min(best, r);
    }
    const ZhFit fit = zh_fit(v, 1, opt);
    EXPECT_LE(fit.residual, best + 1e-12 * v.squaredNorm()) << "case " << t;
    EXPECT_GE(fit.residual, best - 1e-2 * v.squaredNorm()) << "case " << t;  // sanity
    // At the optimum the g are the closed form for the fitted axis.
    EXPECT_LT((fit.lobes.lobe[0].g - zh_project_axis(v, fit.lobes.lobe[0].axis)).norm(), 1e-10 * v.norm());
  }
}

TEST(ZhFit, TwoLobeFitBeatsABruteForceSearchOverAxisPairs) {
  // Brute force over all pairs of 600 hemisphere directions with the closed-form 2-lobe
  // penalised objective per band, F = ||v_{1..3}||² - Σ_l bᵀ(G + μI)^-1 b,
  // G = [[1, P_l(a1·a2)], [P_l(a1·a2), 1]], b_x = sqrt(4π/(2l+1)) v_l·Y_l(a_x).
  std::mt19937 rng(11);
  const int n = 600;
  std::vector<Vec3> dirs(n);
  const double golden = kPi * (3 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1 - (i + 0.5) / n, r = std::sqrt(1 - z * z);
    dirs[i] = Vec3(r * std::cos(golden * i), r * std::sin(golden * i), z);
  }
  const double mu = kZhDefaultRidge;
  for (int t = 0; t < 12; ++t) {
    const ShVector v = t % 4 == 3 ? random_vector(rng) : visibility_like(rng);
    std::vector<std::array<double, 3>> beta(n);
    for (int i = 0; i < n; ++i) {
      const ShVector y = ref_basis(dirs[i]);
      for (int l = 1; l < 4; ++l)
        beta[i][l - 1] = std::sqrt(4 * kPi / (2 * l + 1)) * v.segment(l * l, 2 * l + 1).dot(y.segment(l * l, 2 * l + 1));
    }
    double best = 1e300;
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j) {
        const double c = dirs[i].dot(dirs[j]);
        double F = v.tail<15>().squaredNorm();
        for (int l = 1; l < 4; ++l) {
          const double p = ref_legendre(l, c), d = 1 + mu, b1 = beta[i][l - 1], b2 = beta[j][l - 1];
          F -= (d * b1 * b1 - 2 * p * b1 * b2 + d * b2 * b2) / (d * d - p * p);
        }
        best = std::min(best, F);
      }
    const ZhFit fit = zh_fit(v, 2);
    const double F_fit = fit.residual + ridge_term(fit, mu);
    EXPECT_LE(F_fit, best + 1e-12 * v.squaredNorm()) << "case " << t;
  }
}

TEST(ZhFit, VisibilityLikeVectorsAreFittedWithSmallResiduals) {
  std::mt19937 rng(12);
  double worst1 = 0, worst2 = 0, mean1 = 0, mean2 = 0;
  const int T = 40;
  for (int t = 0; t < T; ++t) {
    const ShVector v = visibility_like(rng);
    const double e1 = zh_fit(v, 1).residual / v.squaredNorm();
    const double e2 = zh_fit(v, 2).residual / v.squaredNorm();
    worst1 = std::max(worst1, e1);
    worst2 = std::max(worst2, e2);
    mean1 += e1 / T;
    mean2 += e2 / T;
  }
  // Relative to ||v||² (METHOD.md §7's measure). Measured on these 40: 1 lobe mean 0.107,
  // worst 0.31; 2 lobes mean 0.0094, worst 0.060.
  std::printf("visibility-like: 1 lobe mean %.4f worst %.4f; 2 lobes mean %.5f worst %.4f\n", mean1, worst1,
              mean2, worst2);
  EXPECT_LT(mean1, 0.15);
  EXPECT_LT(worst1, 0.4);
  EXPECT_LT(mean2, 0.015);
  EXPECT_LT(worst2, 0.1);
  EXPECT_LT(mean2, 0.2 * mean1);
}

TEST(ZhFit, ResultIsCanonical) {
  std::mt19937 rng(13);
  for (int t = 0; t < 20; ++t) {
    const ShVector v = t % 2 ? random_vector(rng) : visibility_like(rng);
    for (int c = 1; c <= 3; ++c) {
      const ZhFit fit = zh_fit(v, c);
      EXPECT_EQ(fit.lobes.lobe[0].g[0], v[0]);  // band 0 exact, all in lobe 1
      for (int x = 0; x < c; ++x) {
        EXPECT_TRUE(zh_axis_is_canonical(fit.lobes.lobe[x].axis));
        if (x > 0) {
          EXPECT_EQ(fit.lobes.lobe[x].g[0], 0.0);
          EXPECT_GE(zh_band_energy(fit.lobes.lobe[x - 1]), zh_band_energy(fit.lobes.lobe[x]));
        }
      }
    }
  }
}

TEST(ZhFit, ZeroHigherBandsGiveZeroLobes) {
  ShVector v = ShVector::Zero();
  v[0] = 1.5;
  for (int c = 1; c <= 3; ++c) {
    const ZhFit fit = zh_fit(v, c);
    EXPECT_EQ(fit.residual, 0.0);
    EXPECT_EQ(fit.lobes.lobe[0].g[0], 1.5);
    for (const ZhLobe& lobe : fit.lobes.span()) {
      EXPECT_EQ(zh_band_energy(lobe), 0.0);
      EXPECT_NEAR(lobe.axis.norm(), 1.0, 1e-14);
    }
  }
}

TEST(ZhFit, IsThreadSafeAndDeterministic) {
  std::mt19937 rng(14);
  std::vector<ShVector> vs;
  for (int t = 0; t < 32; ++t) vs.push_back(visibility_like(rng, 4000));
  std::vector<ZhFit> serial;
  for (const ShVector& v : vs) serial.push_back(zh_fit(v, 2));
  std::vector<ZhFit> parallel(vs.size());
  std::vector<std::thread> threads;
  for (int k = 0; k < 4; ++k)
    threads.emplace_back([&, k] {
      for (std::size_t t = k; t < vs.size(); t += 4) parallel[t] = zh_fit(vs[t], 2);
    });
  for (auto& th : threads) th.join();
  for (std::size_t t = 0; t < vs.size(); ++t) {
    EXPECT_EQ(parallel[t].residual, serial[t].residual);
    for (int x = 0; x < 2; ++x) {
      EXPECT_EQ(parallel[t].lobes.lobe[x].axis, serial[t].lobes.lobe[x].axis);
      EXPECT_EQ(parallel[t].lobes.lobe[x].g, serial[t].lobes.lobe[x].g);
    }
  }
}

// ---- warm starts ------------------------------------------------------------------

// Rotation by angle θ about unit axis u.
Mat3 axis_angle(const Vec3& u, double theta) { return Eigen::AngleAxisd(theta, u.normalized()).toRotationMatrix(); }

struct PathTruth {
  std::vector<std::vector<ZhLobe>> lobes;  // per step
  double step;                             // largest axis change per step
};

// Two lobes whose axes rotate slowly (0.01 rad per step) for 200 steps; lobe 2 crosses the
// equator (a_z changes sign) and its g drift slowly.
PathTruth rotating_two_lobes() {
  PathTruth p;
  p.step = 0.01;
  const Vec3 a1(0.3, -0.2, 0.93), a2 = Vec3(0.8, 0.3, 0.9).normalized();
  const Vec3 u1(0.2, 1.0, 0.1), u2(0.35, -1.0, 0.05);
  for (int t = 0; t < 200; ++t) {
    ZhLobe l1, l2;
    l1.axis = axis_angle(u1, 0.01 * t) * a1.normalized();
    l1.g = Eigen::Vector4d(1.2, 1.1, 0.4, -0.2);
    l2.axis = axis_angle(u2, 0.01 * t) * a2;
    l2.g = Eigen::Vector4d(0.0, 0.6 + 0.001 * t, -0.5, 0.3 - 0.0005 * t);
    p.lobes.push_back({l1, l2});
  }
  return p;
}

TEST(ZhFitWarm, TracksASmoothPathContinuouslyKeepingSigns) {
  const PathTruth path = rotating_two_lobes();
  ZhFitOptions opt;
  opt.ridge = 0;
  opt.sign = ZhSignRule::kKeepWarm;
  ZhFit prev = zh_fit(zh_to_sh(path.lobes[0]), 2, opt);
  bool crossed = false;
  double worst_err = 0, worst_da = 0, worst_dg = 0;
  for (std::size_t t = 1; t < path.lobes.size(); ++t) {
    const ShVector v = zh_to_sh(path.lobes[t]);
    const ZhFit fit = zh_fit_warm(v, prev.lobes.span(), opt);
    worst_err = std::max(worst_err, (zh_to_sh(fit.lobes.span()) - v).norm() / v.norm());
    for (int x = 0; x < 2; ++x) {
      const ZhLobe &a = fit.lobes.lobe[x], &b = prev.lobes.lobe[x];
      worst_da = std::max(worst_da, (a.axis - b.axis).norm());
      worst_dg = std::max(worst_dg, (a.g - b.g).norm());
      if (a.axis.z() * b.axis.z() < 0) crossed = true;
    }
    prev = fit;
  }
  EXPECT_LT(worst_err, 1e-8);
  EXPECT_LT(worst_da, 2 * path.step);  // the truth moves 0.01 rad per step
  EXPECT_LT(worst_dg, 1e-2);           // the truth's g move 0.0011 per step
  EXPECT_TRUE(crossed) << "the path should take an axis across the equator";
}

TEST(ZhFitWarm, CanonicalSignsFlipOnlyAtTheEquatorAndOtherwiseMoveSmoothly) {
  const PathTruth path = rotating_two_lobes();
  ZhFitOptions opt;
  opt.ridge = 0;
  opt.sign = ZhSignRule::kCanonical;
  ZhFit prev = zh_fit(zh_to_sh(path.lobes[0]), 2, opt);
  int flips = 0;
  for (std::size_t t = 1; t < path.lobes.size(); ++t) {
    const ShVector v = zh_to_sh(path.lobes[t]);
    const ZhFit fit = zh_fit_warm(v, prev.lobes.span(), opt);
    EXPECT_LT((zh_to_sh(fit.lobes.span()) - v).norm(), 1e-8 * v.norm());
    for (int x = 0; x < 2; ++x) {
      const ZhLobe& a = fit.lobes.lobe[x];
      ZhLobe b = prev.lobes.lobe[x];
      EXPECT_TRUE(zh_axis_is_canonical(a.axis));
      if ((a.axis - b.axis).norm() > 0.5) {  // a canonical flip: the same lobe as -b
        ++flips;
        EXPECT_LT(std::abs(a.axis.z()), 2 * path.step);
        b = zh_flipped(b);
      }
      EXPECT_LT((a.axis - b.axis).norm(), 2 * path.step);
      EXPECT_LT((a.g - b.g).norm(), 1e-2);
    }
    prev = fit;
  }
  EXPECT_GE(flips, 1);
}

TEST(ZhFitWarm, KeepsLobeOrderAndStaysInTheWarmBasin) {
  std::mt19937 rng(15);
  ZhFitOptions opt;
  opt.ridge = 0;
  for (int t = 0; t < 10; ++t) {
    std::vector<ZhLobe> truth = random_truth(rng, 2);
    const ShVector v = zh_to_sh(truth);
    // Warm start near the truth in reversed order, axes perturbed by ~0.05 rad.
    std::vector<ZhLobe> warm = {truth[1], truth[0]};
    for (ZhLobe& w : warm) w.axis = axis_angle(random_axis(rng), 0.05) * w.axis;
    const ZhFit fit = zh_fit_warm(v, warm, opt);
    EXPECT_LT((zh_to_sh(fit.lobes.span()) - v).norm(), 1e-8 * v.norm());
    EXPECT_GT(std::abs(fit.lobes.lobe[0].axis.dot(truth[1].axis)), 1 - 1e-9);
    EXPECT_GT(std::abs(fit.lobes.lobe[1].axis.dot(truth[0].axis)), 1 - 1e-9);
    EXPECT_EQ(fit.lobes.lobe[1].g[0], 0.0);
  }
}

// ---- canonicalisation and encodings -------------------------------------------------

TEST(ZhCanonical, FlipIsTheSameLobeAndCanonicalizeKeepsTheShVector) {
  std::mt19937 rng(16);
  for (int t = 0; t < 20; ++t) {
    const ZhLobe lobe = random_lobe(rng);
    const ZhLobe f = zh_flipped(lobe);
    for (int k = 0; k < 5; ++k) {
      const Vec3 s = random_axis(rng);
      EXPECT_NEAR(ref_lobe(f.axis, f.g, s), ref_lobe(lobe.axis, lobe.g, s), 1e-13);
    }
    std::vector<ZhLobe> lobes = {random_lobe(rng), random_lobe(rng), random_lobe(rng)};
    const ShVector before = zh_to_sh(lobes);
    zh_canonicalize(lobes);
    EXPECT_LT((zh_to_sh(lobes) - before).norm(), 1e-13 * before.norm());
    for (int x = 0; x < 3; ++x) {
      EXPECT_GE(lobes[x].axis.z(), 0.0);
      if (x > 0) {
        EXPECT_EQ(lobes[x].g[0], 0.0);
        EXPECT_GE(zh_band_energy(lobes[x - 1]), zh_band_energy(lobes[x]));
      }
    }
  }
  EXPECT_TRUE(zh_axis_is_canonical(Vec3(0, 1, 0)));
  EXPECT_FALSE(zh_axis_is_canonical(Vec3(0, -1, 0)));
  EXPECT_TRUE(zh_axis_is_canonical(Vec3(1, 0, 0)));
  EXPECT_FALSE(zh_axis_is_canonical(Vec3(-1, 0, 0)));
}

TEST(ZhCanonical, MatchOrderUndoesAPermutationAndFlips) {
  std::mt19937 rng(19);
  for (int t = 0; t < 20; ++t) {
    const std::vector<ZhLobe> ref = random_truth(rng, 3);
    // A shuffled, partly flipped copy with the band-0 coefficient moved to another lobe.
    std::vector<ZhLobe> lobes = {zh_flipped(ref[2]), ref[0], zh_flipped(ref[1])};
    std::swap(lobes[0].g[0], lobes[1].g[0]);
    const ShVector before = zh_to_sh(lobes);
    zh_match_order(lobes, ref);
    EXPECT_LT((zh_to_sh(lobes) - before).norm(), 1e-13 * before.norm());
    for (int x = 0; x < 3; ++x) {
      EXPECT_LT((lobes[x].axis - ref[x].axis).norm(), 1e-14) << t << " " << x;
      EXPECT_LT((lobes[x].g - ref[x].g).norm(), 1e-14) << t << " " << x;
    }
    zh_match_order(lobes, ref, ZhSignRule::kCanonical);
    for (int x = 0; x < 3; ++x) {
      EXPECT_TRUE(zh_axis_is_canonical(lobes[x].axis));
      EXPECT_GT(std::abs(lobes[x].axis.dot(ref[x].axis)), 1 - 1e-14);
    }
  }
  std::vector<ZhLobe> one = {random_lobe(rng)};
  EXPECT_THROW(zh_match_order(one, std::vector<ZhLobe>(2, one[0])), Error);
}

TEST(ZhEncoding, ParameterCountsAndRoundTrips) {
  EXPECT_EQ(zh_param_count(1), 6);
  EXPECT_EQ(zh_param_count(2), 11);
  EXPECT_EQ(zh_param_count(3), 16);
  EXPECT_EQ(zh_param_count(2, ZhAxisEncoding::kUnitXYZ), 13);
  EXPECT_EQ(zh_param_count(3, ZhAxisEncoding::kBand1Vector), 16);
  std::mt19937 rng(17);
  for (ZhAxisEncoding enc : {ZhAxisEncoding::kHemisphereXY, ZhAxisEncoding::kUnitXYZ, ZhAxisEncoding::kBand1Vector}) {
    for (int c = 1; c <= 3; ++c) {
      std::vector<ZhLobe> lobes;
      for (int x = 0; x < c; ++x) lobes.push_back(random_lobe(rng));  // g^x_0 != 0: folded
      std::vector<double> p(zh_param_count(c, enc));
      zh_encode(lobes, p, enc);
      const ZhLobes back = zh_decode(p, c, enc);
      ASSERT_EQ(back.count, c);
      EXPECT_LT((zh_to_sh(back.span()) - zh_to_sh(lobes)).norm(), 1e-12 * zh_to_sh(lobes).norm());
      for (int x = 0; x < c; ++x) {
        EXPECT_NEAR(back.lobe[x].axis.norm(), 1.0, 1e-14);
        if (x > 0) {
          EXPECT_EQ(back.lobe[x].g[0], 0.0);
        }
        if (enc == ZhAxisEncoding::kHemisphereXY) {
          EXPECT_GE(back.lobe[x].axis.z(), 0.0);
        }
        if (enc == ZhAxisEncoding::kUnitXYZ) {
          EXPECT_LT((back.lobe[x].axis - lobes[x].axis).norm(), 1e-15);
        }
      }
      // The float runtime decoder agrees.
      std::vector<float> pf(p.begin(), p.end());
      ZhLobeF lf[3];
      zh_decode(pf.data(), c, enc, lf);
      for (int x = 0; x < c; ++x) {
        for (int j = 0; j < 3; ++j) EXPECT_NEAR(lf[x].axis[j], back.lobe[x].axis[j], 1e-5);
        for (int l = 0; l < 4; ++l) EXPECT_NEAR(lf[x].g[l], back.lobe[x].g[l], 1e-5 * (1 + std::abs(back.lobe[x].g[l])));
      }
    }
  }
  // Hemisphere layout by hand: [a_x a_y g0 g1 g2 g3] [a_x a_y g1 g2 g3].
  std::vector<ZhLobe> two = {ZhLobe{Vec3(0, 0, -1), Eigen::Vector4d(1, 2, 3, 4)},
                             ZhLobe{Vec3(0.6, 0, 0.8), Eigen::Vector4d(0.5, 6, 7, 8)}};
  std::vector<double> p(11);
  zh_encode(two, p);
  const std::vector<double> expect = {0, 0, 1.5, -2, 3, -4, 0.6, 0, 6, 7, 8};
  for (int k = 0; k < 11; ++k) EXPECT_NEAR(p[k], expect[k], 1e-15) << k;
}

TEST(ZhEncoding, DecodingAnyFinitePairGivesAUnitAxis) {
  std::mt19937 rng(18);
  std::normal_distribution<double> N(0, 2);
  for (int t = 0; t < 200; ++t) {
    std::vector<double> p = {N(rng), N(rng), N(rng), N(rng), N(rng), N(rng)};
    const ZhLobes l = zh_decode(p, 1);
    EXPECT_NEAR(l.lobe[0].axis.norm(), 1.0, 1e-14);
    EXPECT_GE(l.lobe[0].axis.z(), 0.0);
    const double r = std::hypot(p[0], p[1]);
    if (r > 1) {
      EXPECT_NEAR(l.lobe[0].axis.x(), p[0] / r, 1e-14);  // scaled to norm 1
      EXPECT_NEAR(l.lobe[0].axis.z(), 0.0, 0.0);
    } else {
      EXPECT_NEAR(l.lobe[0].axis.x(), p[0], 1e-14);
      EXPECT_NEAR(l.lobe[0].axis.z(), std::sqrt(1 - r * r), 1e-14);
    }
  }
  const std::vector<double> zeros(7, 0.0);
  EXPECT_NEAR(zh_decode(zeros, 1, ZhAxisEncoding::kUnitXYZ).lobe[0].axis.z(), 1.0, 0.0);
  const std::vector<double> zeros6(6, 0.0);
  EXPECT_NEAR(zh_decode(zeros6, 1, ZhAxisEncoding::kBand1Vector).lobe[0].axis.z(), 1.0, 0.0);
}

// ---- bad input ----------------------------------------------------------------------

TEST(ZhErrors, BadInputThrowsZhskinError) {
  ShVector v = ShVector::Ones();
  ShVector bad = v;
  bad[5] = std::nan("");
  ShVector inf = v;
  inf[0] = INFINITY;
  const ZhLobe zero_axis{Vec3::Zero(), Eigen::Vector4d::Ones()};
  const ZhLobe nan_axis{Vec3(std::nan(""), 0, 1), Eigen::Vector4d::Ones()};
  const ZhLobe ok{Vec3::UnitZ(), Eigen::Vector4d::Ones()};
  EXPECT_THROW(zh_fit(bad, 1), Error);
  EXPECT_THROW(zh_fit(inf, 2), Error);
  EXPECT_THROW(zh_fit(v, 0), Error);
  EXPECT_THROW(zh_fit(v, 4), Error);
  ZhFitOptions neg;
  neg.ridge = -1;
  EXPECT_THROW(zh_fit(v, 1, neg), Error);
  const std::vector<ZhLobe> warm_bad = {ok, zero_axis};
  EXPECT_THROW(zh_fit_warm(v, warm_bad), Error);
  EXPECT_THROW(zh_fit_warm(v, std::vector<ZhLobe>{}), Error);
  EXPECT_THROW(zh_fit_warm(v, std::vector<ZhLobe>(4, ok)), Error);
  EXPECT_THROW(zh_fit_warm(bad, std::vector<ZhLobe>{ok}), Error);
  const Vec3 zero_axes[1] = {Vec3::Zero()};
  EXPECT_THROW(zh_fit_axes(v, zero_axes), Error);
  EXPECT_THROW(zh_to_sh(zero_axis), Error);
  EXPECT_THROW(zh_to_sh(nan_axis), Error);
  EXPECT_THROW(zh_to_sh(ZhLobe{Vec3::UnitZ(), Eigen::Vector4d(1, std::nan(""), 0, 0)}), Error);
  EXPECT_THROW(zh_eval(zero_axis, Vec3::UnitZ()), Error);
  EXPECT_THROW(zh_eval(ok, Vec3::Zero()), Error);
  EXPECT_THROW(zh_project_axis(bad, Vec3::UnitZ()), Error);
  EXPECT_THROW(zh_project_axis(v, Vec3::Zero()), Error);
  std::vector<double> p(6);
  EXPECT_THROW(zh_encode(std::vector<ZhLobe>{zero_axis}, p), Error);
  EXPECT_THROW(zh_encode(std::vector<ZhLobe>{ok, ok}, p), Error);  // wrong length
  p[2] = std::nan("");
  EXPECT_THROW(zh_decode(p, 1), Error);
  EXPECT_THROW(zh_decode(std::vector<double>(5), 1), Error);
  EXPECT_THROW(zh_param_count(0), Error);
  try {
    zh_fit(bad, 1);
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("non-finite"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace zhskin
