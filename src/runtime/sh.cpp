// Spherical harmonics, 16 coefficients (bands 0..3): evaluation, rotation, quadrature.
// METHOD.md §1 and §9.
#include "zhskin/runtime/sh.hpp"

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <cstdint>
#include <string>

#include "zhskin/runtime/error.hpp"

namespace zhskin {
namespace {

constexpr double kPi = 3.14159265358979323846;

bool finite3(const Vec3& d) { return std::isfinite(d.x()) && std::isfinite(d.y()) && std::isfinite(d.z()); }

// ---- the rotation's direction set ------------------------------------------
// For band l and any direction u, y_l(R u) = D_l(R) y_l(u) (g(s) = f(Rᵀs) has coefficients
// D f, and f·y(Rᵀ s) = (D f)·y(s) for every f). Stack K = 7 fixed directions u_k as
// columns: Y_l(R U) = D_l Y_l(U). Y_l(U) is (2l+1) x 7 with full row rank, so
// D_l = Y_l(R U) · pinv(Y_l(U)). This is exact (the identity holds for every u) and is
// the zonal factorisation of rotation: a rotated band-l function is a weighted sum of
// 7 band-l zonal lobes about the rotated axes R u_k.
constexpr int kAxes = 7;

struct RotationBasis {
  std::array<Vec3, kAxes> u;
  Eigen::Matrix<double, kAxes, 3> pinv1;
  Eigen::Matrix<double, kAxes, 5> pinv2;
  Eigen::Matrix<double, kAxes, 7> pinv3;
  Eigen::Matrix<float, kAxes, 3> pinv1f;
  Eigen::Matrix<float, kAxes, 5> pinv2f;
  Eigen::Matrix<float, kAxes, 7> pinv3f;
  double worst_condition = 0;
};

template <int L>
Eigen::Matrix<double, 2 * L + 1, kAxes> band_matrix(const std::array<Vec3, kAxes>& u) {
  Eigen::Matrix<double, 2 * L + 1, kAxes> Y;
  double y[kShCoeffs];
  for (int k = 0; k < kAxes; ++k) {
    sh_eval_unit(u[k].x(), u[k].y(), u[k].z(), y);
    for (int m = 0; m < 2 * L + 1; ++m) Y(m, k) = y[L * L + m];
  }
  return Y;
}

template <int L>
double band_condition(const std::array<Vec3, kAxes>& u) {
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(band_matrix<L>(u));
  const auto& s = svd.singularValues();
  return s(0) / s(s.size() - 1);
}

// Picks the 7 directions once, by a deterministic random search for the set with the best
// worst-band condition number (about 3 for the chosen set; tested).
const RotationBasis& rotation_basis() {
  static const RotationBasis basis = [] {
    RotationBasis b;
    std::uint64_t state = 0x9E3779B97F4A7C15ull;
    auto next = [&state] {
      state ^= state << 13;
      state ^= state >> 7;
      state ^= state << 17;
      return static_cast<double>(state >> 11) * (1.0 / 9007199254740992.0);
    };
    double best = 1e300;
    for (int trial = 0; trial < 4000; ++trial) {
      std::array<Vec3, kAxes> u;
      for (auto& d : u) {
        const double z = 2 * next() - 1, phi = 2 * kPi * next(), r = std::sqrt(std::max(0.0, 1 - z * z));
        d = Vec3(r * std::cos(phi), r * std::sin(phi), z);
      }
      const double c = std::max({band_condition<1>(u), band_condition<2>(u), band_condition<3>(u)});
      if (c < best) {
        best = c;
        b.u = u;
      }
    }
    b.worst_condition = best;
    b.pinv1 = band_matrix<1>(b.u).completeOrthogonalDecomposition().pseudoInverse();
    b.pinv2 = band_matrix<2>(b.u).completeOrthogonalDecomposition().pseudoInverse();
    b.pinv3 = band_matrix<3>(b.u).completeOrthogonalDecomposition().pseudoInverse();
    b.pinv1f = b.pinv1.cast<float>();
    b.pinv2f = b.pinv2.cast<float>();
    b.pinv3f = b.pinv3.cast<float>();
    return b;
  }();
  return basis;
}

void check_rotation(const Mat3& R) {
  if (!R.allFinite()) throw Error("SH rotation: matrix is not finite");
  const double orth = (R.transpose() * R - Mat3::Identity()).cwiseAbs().maxCoeff();
  if (orth > 1e-6 || R.determinant() < 0)
    throw Error("SH rotation: matrix is not a proper rotation (|RᵀR - I| = " + std::to_string(orth) +
                ", det = " + std::to_string(R.determinant()) + ")");
}

}  // namespace

ShVector sh_eval(const Vec3& d) {
  if (!finite3(d)) throw Error("SH evaluation: direction is not finite");
  const double n = d.norm();
  if (!(n > 1e-12)) throw Error("SH evaluation: direction has zero length");
  ShVector y;
  sh_eval_unit(d.x() / n, d.y() / n, d.z() / n, y.data());
  return y;
}

void sh_eval_batch(const float* __restrict x, const float* __restrict y, const float* __restrict z, std::size_t n,
                   float* __restrict out) {
  // The polynomials of sh_eval_unit written row by row, so that each of the 16 output rows
  // is a contiguous, vectorised stream.
  float* __restrict o = out;
  const std::size_t N = n;
#pragma omp simd
  for (std::size_t k = 0; k < n; ++k) {
    const float X = x[k], Y = y[k], Z = z[k];
    const float x2 = X * X, y2 = Y * Y, z2 = Z * Z;
    o[0 * N + k] = 0.28209479177387814f;
    o[1 * N + k] = -0.48860251190291992f * Y;
    o[2 * N + k] = 0.48860251190291992f * Z;
    o[3 * N + k] = -0.48860251190291992f * X;
    o[4 * N + k] = 1.0925484305920792f * X * Y;
    o[5 * N + k] = -1.0925484305920792f * Y * Z;
    o[6 * N + k] = 0.31539156525252005f * (3.0f * z2 - 1.0f);
    o[7 * N + k] = -1.0925484305920792f * X * Z;
    o[8 * N + k] = 0.54627421529603959f * (x2 - y2);
    o[9 * N + k] = -0.59004358992664352f * Y * (3.0f * x2 - y2);
    o[10 * N + k] = 2.8906114426405538f * X * Y * Z;
    o[11 * N + k] = -0.45704579946446572f * Y * (5.0f * z2 - 1.0f);
    o[12 * N + k] = 0.3731763325901154f * Z * (5.0f * z2 - 3.0f);
    o[13 * N + k] = -0.45704579946446572f * X * (5.0f * z2 - 1.0f);
    o[14 * N + k] = 1.4453057213202769f * Z * (x2 - y2);
    o[15 * N + k] = -0.59004358992664352f * X * (x2 - 3.0f * y2);
  }
}

ShVector ShRotation::apply(const ShVector& f) const {
  ShVector g;
  g(0) = f(0);
  g.segment<3>(1) = band1 * f.segment<3>(1);
  g.segment<5>(4) = band2 * f.segment<5>(4);
  g.segment<7>(9) = band3 * f.segment<7>(9);
  return g;
}

ShMatrix ShRotation::dense() const {
  ShMatrix D = ShMatrix::Zero();
  D(0, 0) = 1;
  D.block<3, 3>(1, 1) = band1;
  D.block<5, 5>(4, 4) = band2;
  D.block<7, 7>(9, 9) = band3;
  return D;
}

ShRotation sh_rotation(const Mat3& R) {
  check_rotation(R);
  const RotationBasis& b = rotation_basis();
  std::array<Vec3, kAxes> ru;
  for (int k = 0; k < kAxes; ++k) ru[k] = R * b.u[k];
  ShRotation D;
  D.band1 = band_matrix<1>(ru) * b.pinv1;  // D_l = Y_l(RU) pinv(Y_l(U))
  D.band2 = band_matrix<2>(ru) * b.pinv2;
  D.band3 = band_matrix<3>(ru) * b.pinv3;
  return D;
}

void sh_rotate(const Eigen::Matrix3f& R, const float* in, float* out) {
  // out_l = Σ_k y_l(R u_k) c_{l,k} with c_l = pinv(Y_l(U)) in_l: seven rotated zonal lobes.
  const RotationBasis& b = rotation_basis();
  Eigen::Map<const Eigen::Matrix<float, 3, 1>> f1(in + 1);
  Eigen::Map<const Eigen::Matrix<float, 5, 1>> f2(in + 4);
  Eigen::Map<const Eigen::Matrix<float, 7, 1>> f3(in + 9);
  const Eigen::Matrix<float, kAxes, 1> c1 = b.pinv1f * f1, c2 = b.pinv2f * f2, c3 = b.pinv3f * f3;
  float acc[kShCoeffs] = {};
  acc[0] = in[0];
  for (int k = 0; k < kAxes; ++k) {
    const Eigen::Vector3f d = R * b.u[k].cast<float>();
    float y[kShCoeffs];
    sh_eval_unit(d.x(), d.y(), d.z(), y);
    for (int i = 1; i < 4; ++i) acc[i] += y[i] * c1(k);
    for (int i = 4; i < 9; ++i) acc[i] += y[i] * c2(k);
    for (int i = 9; i < 16; ++i) acc[i] += y[i] * c3(k);
  }
  for (int i = 0; i < kShCoeffs; ++i) out[i] = acc[i];
}

std::vector<Vec3> spherical_fibonacci(std::size_t n) {
  // z_k = 1 - (2k+1)/n, φ_k = k · golden angle; equal-area points, weight 4π/n each.
  std::vector<Vec3> d(n);
  const double golden_angle = kPi * (3.0 - std::sqrt(5.0));
  for (std::size_t k = 0; k < n; ++k) {
    const double z = 1.0 - (2.0 * static_cast<double>(k) + 1.0) / static_cast<double>(n);
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    const double phi = golden_angle * static_cast<double>(k);
    d[k] = Vec3(r * std::cos(phi), r * std::sin(phi), z);
  }
  return d;
}

ShVector sh_project(const std::function<double(const Vec3&)>& f, std::size_t n) {
  if (n == 0) throw Error("SH projection: no directions");
  ShVector acc = ShVector::Zero();
  double y[kShCoeffs];
  for (const Vec3& s : spherical_fibonacci(n)) {
    sh_eval_unit(s.x(), s.y(), s.z(), y);
    const double v = f(s);
    for (int i = 0; i < kShCoeffs; ++i) acc(i) += v * y[i];
  }
  return acc * (4.0 * kPi / static_cast<double>(n));
}

double sh_reconstruct(const ShVector& f, const Vec3& s) { return f.dot(sh_eval(s)); }

Mat3 frame_from_z(const Vec3& n) {
  // Duff et al. 2017, "Building an Orthonormal Basis, Revisited".
  const double sign = std::copysign(1.0, n.z());
  const double a = -1.0 / (sign + n.z());
  const double b = n.x() * n.y() * a;
  Mat3 F;
  F.col(0) = Vec3(1.0 + sign * n.x() * n.x() * a, sign * b, -sign * n.x());
  F.col(1) = Vec3(b, sign + n.y() * n.y() * a, -n.y());
  F.col(2) = n;
  return F;
}

namespace {
// Rodrigues' rotation about a × e_z taking unit a to e_z; accurate for a_z >= 0
// (its 1/(1 + a_z) factor loses orthogonality as a nears -e_z).
Mat3 rodrigues_to_z(const Vec3& a) {
  const double c = a.z();
  const Vec3 v = a.cross(Vec3::UnitZ());
  Mat3 K;
  K << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return Mat3::Identity() + K + K * K / (1.0 + c);
}
}  // namespace

Mat3 rotation_to_z(const Vec3& a) {
  if (a.z() >= 0) return rodrigues_to_z(a);  // the minimal rotation
  // Lower hemisphere: first a half turn about x (a -> (a_x, -a_y, -a_z), now a_z > 0).
  Mat3 half_turn = Mat3::Identity();
  half_turn(1, 1) = half_turn(2, 2) = -1;
  return rodrigues_to_z(half_turn * a) * half_turn;
}

}  // namespace zhskin
