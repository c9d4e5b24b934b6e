// Real spherical harmonics with 16 coefficients (bands l = 0..3), METHOD.md §1.
//
// Conventions (fixed for all of zhskin):
//   * 16 coefficients, bands l = 0..3 ("order 4" in DirectXMath, "order 3" in
//     google/spherical-harmonics). Index i = l*(l+1) + m, m = -l..l.
//   * Real, orthonormal, with the Condon-Shortley phase (as D3DX XMSHEvalDirection):
//       y0 = 0.2820948, y1 = -0.4886025*y, y2 = 0.4886025*z, y3 = -0.4886025*x.
//   * Projection f_i = ∫ f(s) y_i(s) ds; reconstruction f(s) ≈ Σ_i f_i y_i(s).
//   * Rotation D(R) maps the coefficients of f to those of g(s) = f(Rᵀ s).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstddef>
#include <functional>
#include <vector>

namespace zhskin {

inline constexpr int kShBands = 4;    // bands l = 0..3
inline constexpr int kShCoeffs = 16;  // (kShBands)^2 coefficients

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using ShVector = Eigen::Matrix<double, kShCoeffs, 1>;  // 16 coefficients, bands 0..3
using ShMatrix = Eigen::Matrix<double, kShCoeffs, kShCoeffs>;

constexpr int sh_index(int l, int m) { return l * (l + 1) + m; }
constexpr int sh_band(int i) { return i < 1 ? 0 : i < 4 ? 1 : i < 9 ? 2 : 3; }
constexpr int sh_order_m(int i) { return i - sh_band(i) * (sh_band(i) + 1); }

// Evaluates the 16 basis functions (bands 0..3) at a unit direction (x, y, z).
// No normalisation or validation: the hot-path primitive. Polynomial form of the
// real SH with Condon-Shortley phase.
template <class T>
inline void sh_eval_unit(T x, T y, T z, T* out) {
  const T x2 = x * x, y2 = y * y, z2 = z * z;
  out[0] = T(0.28209479177387814);
  out[1] = T(-0.48860251190291992) * y;
  out[2] = T(0.48860251190291992) * z;
  out[3] = T(-0.48860251190291992) * x;
  out[4] = T(1.0925484305920792) * x * y;
  out[5] = T(-1.0925484305920792) * y * z;
  out[6] = T(0.31539156525252005) * (T(3) * z2 - T(1));
  out[7] = T(-1.0925484305920792) * x * z;
  out[8] = T(0.54627421529603959) * (x2 - y2);
  out[9] = T(-0.59004358992664352) * y * (T(3) * x2 - y2);
  out[10] = T(2.8906114426405538) * x * y * z;
  out[11] = T(-0.45704579946446572) * y * (T(5) * z2 - T(1));
  out[12] = T(0.3731763325901154) * z * (T(5) * z2 - T(3));
  out[13] = T(-0.45704579946446572) * x * (T(5) * z2 - T(1));
  out[14] = T(1.4453057213202769) * z * (x2 - y2);
  out[15] = T(-0.59004358992664352) * x * (x2 - T(3) * y2);
}

// Evaluates the 16 basis functions at direction d (normalised here).
// Throws zhskin::Error for a zero-length or non-finite direction.
ShVector sh_eval(const Vec3& d);

// Batched evaluation in structure-of-arrays layout: for n unit directions given as
// separate x, y, z arrays, writes out[i*n + k] = y_i(d_k) (16 rows of n floats).
void sh_eval_batch(const float* x, const float* y, const float* z, std::size_t n, float* out);

// ---- rotation --------------------------------------------------------------

// The SH rotation D(R) for bands 0..3: block diagonal (1, 3, 5, 7), orthogonal,
// D(R1 R2) = D(R1) D(R2); maps coefficients of f to those of g(s) = f(Rᵀ s).
struct ShRotation {
  Eigen::Matrix<double, 3, 3> band1;
  Eigen::Matrix<double, 5, 5> band2;
  Eigen::Matrix<double, 7, 7> band3;

  ShVector apply(const ShVector& f) const;
  ShMatrix dense() const;
};

// Builds D(R) exactly. R must be a proper rotation (orthonormal, det +1, to 1e-6);
// throws zhskin::Error otherwise.
//
// Method: for each band l, y_l(R u) = D_l y_l(u) for every u, so with 2l+1 fixed,
// well-conditioned directions u_k, D_l = Y_l(R U) · Y_l(U)^-1, the inverse tabulated
// once. Exact up to rounding (the identity holds for any u), and it needs only 16
// band-limited SH evaluations and three small matrix products.
ShRotation sh_rotation(const Mat3& R);

// Single-precision variant for the runtime: rotates one 16-vector by R without
// materialising the matrices (evaluates the rotated directions directly).
void sh_rotate(const Eigen::Matrix3f& R, const float* in, float* out);

// ---- directions, quadrature and projection --------------------------------

// n spherical Fibonacci directions over the whole sphere; each carries weight 4π/n.
std::vector<Vec3> spherical_fibonacci(std::size_t n);

// Projects f onto the 16 basis functions, f_i = ∫ f(s) y_i(s) ds, by spherical
// Fibonacci quadrature with n directions.
ShVector sh_project(const std::function<double(const Vec3&)>& f, std::size_t n = 1 << 16);

// Reconstruction f(s) ≈ Σ_i f_i y_i(s).
double sh_reconstruct(const ShVector& f, const Vec3& s);

// Orthonormal frame whose third column is n (Frisvad / Duff et al. 2017 basis).
// Columns: t, b, n with b = n × t. Continuous except at n = (0, 0, -1)-adjacent branch.
Mat3 frame_from_z(const Vec3& n);

// A rotation taking unit vector a to +z (R a = e_z): the minimal one for a_z >= 0; for
// a_z < 0 a half turn about x first, so that it stays exactly orthogonal near -z.
Mat3 rotation_to_z(const Vec3& a);

}  // namespace zhskin
