// SH core against independent answers: Gauss-Legendre quadrature, std::sph_legendre,
// the band-1 block of METHOD.md §9 and re-projection of rotated functions.
#include "zhskin/runtime/sh.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "quadrature.hpp"
#include "zhskin/runtime/error.hpp"

using namespace zhskin;
using zhskin::test::integrate_sphere;

namespace {

constexpr double kPi = 3.14159265358979323846;

Mat3 random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> n;
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized().toRotationMatrix();
}

Vec3 random_direction(std::mt19937& rng) {
  std::normal_distribution<double> n;
  return Vec3(n(rng), n(rng), n(rng)).normalized();
}

ShVector random_sh(std::mt19937& rng) {
  std::normal_distribution<double> n;
  ShVector f;
  for (int i = 0; i < kShCoeffs; ++i) f(i) = n(rng);
  return f;
}

// Real SH with Condon-Shortley phase from the C++17 special functions:
// std::sph_legendre(l, m, θ) = (-1)^m N_lm P_l^m(cos θ), so y_lm = √2 Y_l^|m| cos(mφ) (m > 0),
// √2 Y_l^|m| sin(|m|φ) (m < 0), Y_l^0 (m = 0).
double reference_sh(int l, int m, const Vec3& s) {
  const double theta = std::acos(std::clamp(s.z(), -1.0, 1.0)), phi = std::atan2(s.y(), s.x());
  const int am = std::abs(m);
  const double Y = std::sph_legendre(l, am, theta);
  if (m == 0) return Y;
  return std::sqrt(2.0) * Y * (m > 0 ? std::cos(am * phi) : std::sin(am * phi));
}

}  // namespace

TEST(Sh, IndexHelpers) {
  for (int l = 0; l < kShBands; ++l)
    for (int m = -l; m <= l; ++m) {
      const int i = sh_index(l, m);
      EXPECT_EQ(sh_band(i), l);
      EXPECT_EQ(sh_order_m(i), m);
    }
}

TEST(Sh, MatchesLegendreDefinition) {
  std::mt19937 rng(1);
  for (int t = 0; t < 200; ++t) {
    const Vec3 s = random_direction(rng);
    const ShVector y = sh_eval(s);
    for (int l = 0; l < kShBands; ++l)
      for (int m = -l; m <= l; ++m) EXPECT_NEAR(y(sh_index(l, m)), reference_sh(l, m, s), 1e-12) << l << " " << m;
  }
}

TEST(Sh, BandZeroAndOneExactlyAsMethod) {
  std::mt19937 rng(2);
  for (int t = 0; t < 50; ++t) {
    const Vec3 s = random_direction(rng);
    const ShVector y = sh_eval(s);
    EXPECT_NEAR(y(0), 0.2820948, 1e-7);
    EXPECT_NEAR(y(1), -0.4886025 * s.y(), 1e-7);
    EXPECT_NEAR(y(2), 0.4886025 * s.z(), 1e-7);
    EXPECT_NEAR(y(3), -0.4886025 * s.x(), 1e-7);
  }
}

TEST(Sh, OrthonormalByQuadrature) {
  double worst = 0;
  for (int i = 0; i < kShCoeffs; ++i)
    for (int j = 0; j < kShCoeffs; ++j) {
      const double g = integrate_sphere([&](const Vec3& s) {
        double y[kShCoeffs];
        sh_eval_unit(s.x(), s.y(), s.z(), y);
        return y[i] * y[j];
      });
      worst = std::max(worst, std::abs(g - (i == j ? 1.0 : 0.0)));
    }
  EXPECT_LT(worst, 1e-12);
}

TEST(Sh, BatchEqualsSingle) {
  std::mt19937 rng(3);
  const std::size_t n = 37;
  std::vector<float> x(n), y(n), z(n), out(16 * n);
  for (std::size_t k = 0; k < n; ++k) {
    const Vec3 d = random_direction(rng);
    x[k] = float(d.x()), y[k] = float(d.y()), z[k] = float(d.z());
  }
  sh_eval_batch(x.data(), y.data(), z.data(), n, out.data());
  for (std::size_t k = 0; k < n; ++k) {
    const ShVector ref = sh_eval(Vec3(x[k], y[k], z[k]));
    for (int i = 0; i < kShCoeffs; ++i) EXPECT_NEAR(out[i * n + k], ref(i), 2e-6);
  }
}

TEST(Sh, BadDirectionsThrow) {
  EXPECT_THROW(sh_eval(Vec3::Zero()), Error);
  EXPECT_THROW(sh_eval(Vec3(std::nan(""), 0, 1)), Error);
  EXPECT_THROW(sh_eval(Vec3(INFINITY, 0, 1)), Error);
  EXPECT_NO_THROW(sh_eval(Vec3(0, 0, 5)));  // normalised inside
}

TEST(ShRotation, MatchesReprojectionOfRotatedFunction) {
  // D(R) f must equal the projection of g(s) = f(Rᵀ s), integrated independently.
  std::mt19937 rng(4);
  double worst = 0;
  for (int t = 0; t < 20; ++t) {
    const Mat3 R = random_rotation(rng);
    const ShVector f = random_sh(rng);
    const ShVector Df = sh_rotation(R).apply(f);
    for (int i = 0; i < kShCoeffs; ++i) {
      const double gi = integrate_sphere([&](const Vec3& s) {
        double y[kShCoeffs];
        sh_eval_unit(s.x(), s.y(), s.z(), y);
        return f.dot(sh_eval(R.transpose() * s)) * y[i];
      });
      worst = std::max(worst, std::abs(gi - Df(i)));
    }
  }
  std::printf("worst |D(R) f - proj(f(R^T s))| = %.3g\n", worst);
  EXPECT_LT(worst, 1e-10);
}

TEST(ShRotation, TransposedRotationIsDetected) {
  // Guard that the test above can fail: D(Rᵀ) f is not the projection of f(Rᵀ s).
  std::mt19937 rng(5);
  const Mat3 R = random_rotation(rng);
  const ShVector f = random_sh(rng);
  const ShVector wrong = sh_rotation(R.transpose()).apply(f);
  const ShVector right = sh_rotation(R).apply(f);
  EXPECT_GT((wrong - right).norm(), 1e-2);
}

TEST(ShRotation, ComposesAndIsOrthogonal) {
  std::mt19937 rng(6);
  for (int t = 0; t < 20; ++t) {
    const Mat3 R1 = random_rotation(rng), R2 = random_rotation(rng);
    const ShMatrix D12 = sh_rotation(R1 * R2).dense();
    const ShMatrix D1D2 = sh_rotation(R1).dense() * sh_rotation(R2).dense();
    EXPECT_LT((D12 - D1D2).cwiseAbs().maxCoeff(), 1e-12);
    const ShMatrix D = sh_rotation(R1).dense();
    EXPECT_LT((D.transpose() * D - ShMatrix::Identity()).cwiseAbs().maxCoeff(), 1e-12);
  }
  EXPECT_LT((sh_rotation(Mat3::Identity()).dense() - ShMatrix::Identity()).cwiseAbs().maxCoeff(), 1e-13);
}

TEST(ShRotation, BandOneBlockAsMethod) {
  // METHOD.md §9: [[R11, -R12, R10], [-R21, R22, -R20], [R01, -R02, R00]].
  std::mt19937 rng(7);
  for (int t = 0; t < 10; ++t) {
    const Mat3 R = random_rotation(rng);
    Eigen::Matrix3d expected;
    expected << R(1, 1), -R(1, 2), R(1, 0), -R(2, 1), R(2, 2), -R(2, 0), R(0, 1), -R(0, 2), R(0, 0);
    EXPECT_LT((sh_rotation(R).band1 - expected).cwiseAbs().maxCoeff(), 1e-13);
  }
}

TEST(ShRotation, FloatRotateMatchesDouble) {
  std::mt19937 rng(8);
  for (int t = 0; t < 20; ++t) {
    const Mat3 R = random_rotation(rng);
    const ShVector f = random_sh(rng);
    const ShVector ref = sh_rotation(R).apply(f);
    const Eigen::Matrix<float, 16, 1> ff = f.cast<float>();
    Eigen::Matrix<float, 16, 1> out;
    sh_rotate(R.cast<float>(), ff.data(), out.data());
    EXPECT_LT((out.cast<double>() - ref).cwiseAbs().maxCoeff(), 1e-5 * (1 + ref.cwiseAbs().maxCoeff()));
  }
}

TEST(ShRotation, RejectsNonRotations) {
  EXPECT_THROW(sh_rotation(Mat3::Identity() * 2), Error);
  EXPECT_THROW(sh_rotation(-Mat3::Identity()), Error);  // reflection, det -1
  Mat3 nan = Mat3::Identity();
  nan(0, 0) = std::nan("");
  EXPECT_THROW(sh_rotation(nan), Error);
}

TEST(Sh, FibonacciDirectionsAndProjection) {
  const auto d = spherical_fibonacci(1000);
  ASSERT_EQ(d.size(), 1000u);
  Vec3 mean = Vec3::Zero();
  for (const auto& s : d) {
    EXPECT_NEAR(s.norm(), 1.0, 1e-12);
    mean += s / 1000.0;
  }
  EXPECT_LT(mean.norm(), 2e-3);
  // Projection of a known band-limited function recovers its coefficients.
  std::mt19937 rng(9);
  const ShVector f = random_sh(rng);
  const ShVector p = sh_project([&](const Vec3& s) { return f.dot(sh_eval(s)); }, 1 << 16);
  EXPECT_LT((p - f).cwiseAbs().maxCoeff(), 2e-3);
  // A constant c projects to c sqrt(4π) e_0.
  const ShVector c = sh_project([](const Vec3&) { return 2.0; }, 4096);
  EXPECT_NEAR(c(0), 2.0 * std::sqrt(4 * kPi), 1e-9);
  EXPECT_THROW(sh_project([](const Vec3&) { return 1.0; }, 0), Error);
}

TEST(Sh, FramesAndAlignment) {
  std::mt19937 rng(10);
  for (int t = 0; t < 200; ++t) {
    const Vec3 n = random_direction(rng);
    const Mat3 F = frame_from_z(n);
    EXPECT_LT((F.transpose() * F - Mat3::Identity()).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_NEAR(F.determinant(), 1.0, 1e-12);
    EXPECT_LT((F.col(2) - n).norm(), 1e-15);
    EXPECT_LT((F.col(1) - n.cross(F.col(0))).norm(), 1e-12);  // b = n × t
    const Mat3 R = rotation_to_z(n);
    EXPECT_LT((R * n - Vec3::UnitZ()).norm(), 1e-12);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
  }
  EXPECT_LT((rotation_to_z(-Vec3::UnitZ()) * -Vec3::UnitZ() - Vec3::UnitZ()).norm(), 1e-12);
  // Near -z the result must stay a proper rotation (sh_rotation checks to 1e-6).
  for (double eps : {1e-3, 1e-5, 1e-7, 1e-9}) {
    const Vec3 a = Vec3(eps, 0.3 * eps, -1).normalized();
    const Mat3 R = rotation_to_z(a);
    EXPECT_LT((R.transpose() * R - Mat3::Identity()).cwiseAbs().maxCoeff(), 1e-12) << eps;
    EXPECT_LT((R * a - Vec3::UnitZ()).norm(), 1e-12) << eps;
    EXPECT_NO_THROW(sh_rotation(R));
  }
}
