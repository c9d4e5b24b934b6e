// BRDF convolution operators for 1D (circularly symmetric) kernels, METHOD.md §5
// step 4 and §9; docs/brdf.md has the derivation and numeric tables.
//
// In the lobe's local frame (the lobe axis is +z: the reflection vector for Phong,
// the normal for diffuse), the operator M maps an SH visibility vector v (16
// coefficients, bands l = 0..3: "order 4" in DirectXMath, "order 3" in
// google/spherical-harmonics) to the transfer vector t = M v, and the shade is
// t · L with L the SH lighting in the same frame:
//
//   M[i][j] = ∫_S2 ρ(s_z) y_i(s) y_j(s) ds,     ρ(z) a 1D kernel, z = cos θ to the axis.
//
// Normalised Phong (the paper's operator, clamped to the upper hemisphere):
//   ρ(z) = (α+1)/(2π) max(0, z)^α,  M_α[i][j] = (α+1)/(2π) ∫_{s_z>=0} s_z^α y_i y_j ds.
// M_1 is the clamped-cosine (diffuse) operator (it holds the 1/π).
//
// Structure (any 1D kernel): M[i][j] = 0 unless m_i = m_j; the value depends on
// |m| alone and is symmetric. So M is one symmetric block per |m| over bands
// l = |m|..3 (|m| = 0: 4x4, 1: 3x3, 2: 2x2, 3: 1x1), shared by +m and -m:
// 44 structural non-zeros of 256, 20 unique values.
#pragma once

#include <array>
#include <cstddef>
#include <functional>
#include <iosfwd>
#include <string>
#include <vector>

#include "zhskin/runtime/sh.hpp"

namespace zhskin {

// A sparse 16x16 operator with the 1D-kernel structure above. Holds the four
// symmetric |m| blocks (30 numbers) in double and float.
class BrdfOperator {
 public:
  static constexpr int kUniqueEntries = 20;       // upper triangles of the 4 blocks
  static constexpr int kStructuralNonzeros = 44;  // 16 + 2*9 + 2*4 + 2*1

  // Key of unique entry u (0..19): block |m| and bands l1 <= l2 in [m, 3].
  // Order: m = 0 (l1, l2) = (0,0) (0,1) (0,2) (0,3) (1,1) (1,2) (1,3) (2,2) (2,3) (3,3),
  //        m = 1 (1,1) (1,2) (1,3) (2,2) (2,3) (3,3), m = 2 (2,2) (2,3) (3,3), m = 3 (3,3).
  struct Key {
    int m, l1, l2;
  };
  static Key unique_key(int u);

  BrdfOperator() = default;  // the zero operator

  // Builds from the 20 unique values in unique_key order (no validation).
  static BrdfOperator from_unique(const std::array<double, kUniqueEntries>& u);
  std::array<double, kUniqueEntries> unique() const;

  // Block entry for |m| = m and bands l1, l2 in [m, 3] (either order).
  // Throws std::out_of_range for indices outside that range.
  double block(int m, int l1, int l2) const;
  // The full matrix element M[i][j], i, j in 0..15 (std::out_of_range otherwise).
  double operator()(int i, int j) const;
  // The dense 16x16 matrix (for tests and tools; the runtime never needs it).
  ShMatrix dense() const;
  // Number of entries of dense() with |value| > tol.
  int nonzeros(double tol = 0.0) const;

  // t = M v. Validating entry point: throws zhskin::Error when v has a NaN or
  // infinite coefficient (naming the coefficient).
  ShVector apply(const ShVector& v) const;

  // t = M v on 16 contiguous coefficients, 44 multiply-adds, no dense product.
  // Unchecked (NaN in, NaN out). in and out may be the same array.
  void apply(const double* in, double* out) const noexcept;
  void apply(const float* in, float* out) const noexcept;

  // Structure-of-arrays apply for n vectors: coefficient i of vector k is at
  // in[i*stride + k] (16 rows of n floats; stride = 0 means stride = n), written to
  // out with the same layout. Unchecked (the hot path: no NaN test). in and out
  // may be the same buffer (in place); partial overlap is not allowed.
  void apply_soa(const float* in, float* out, std::size_t n, std::size_t stride = 0) const noexcept;

 private:
  // Block storage, row-major, full symmetric blocks: |m| = 0 at [0, 16) (4x4 over
  // l = 0..3), |m| = 1 at [16, 25) (3x3 over l = 1..3), |m| = 2 at [25, 29), |m| = 3 at 29.
  static constexpr int kBlockValues = 30;
  std::array<double, kBlockValues> b_{};
  std::array<float, kBlockValues> bf_{};
};

// ---- normalised Phong, closed form ----------------------------------------

// M_α, the clamped normalised Phong operator (METHOD.md §5 step 4), in closed form
// for any real α >= 0 (α = 0: the uniform hemisphere kernel 1/(2π); α = 1:
// clamped cosine / π). Cost: 6 divisions and ~140 multiply-adds from tables built
// once. Throws zhskin::Error for α < 0 or non-finite α.
BrdfOperator phong_operator(double alpha);

// Zonal (m = 0) SH coefficients ρ_l = ∫ ρ(s_z) y_l0(s) ds, l = 0..3, of the
// clamped normalised Phong kernel ρ(z) = (α+1)/(2π) max(0, z)^α. Equals
// sqrt(4π) · M_α[l(l+1)][0]; ρ_0 = 1/sqrt(4π). Error as phong_operator.
std::array<double, 4> phong_zh(double alpha);

// The classic full-sphere operator of the derivations the paper improves on
// ([RH02], Ramamoorthi & Hanrahan): the kernel is replaced by its order-4 ZH
// projection ρ̃(z) = Σ_l ρ_l y_l0, which is non-zero on the lower hemisphere, and
// integrated over the whole sphere:  M_RH[i][j] = ∫_S2 ρ̃(s_z) y_i y_j ds.
// This is exactly RH's convolution t'_lm = sqrt(4π/(2l+1)) ρ_l (VL)_lm of the
// (order-4 projected) shadowed radiance, evaluated at the lobe axis:
// v · (M_RH L) = Σ_lm t'_lm y_lm(+z). See docs/brdf.md.
BrdfOperator phong_operator_rh(double alpha);
// The same from any ZH kernel coefficients ρ_l (l = 0..3). Throws Error when
// a coefficient is not finite.
BrdfOperator zh_operator_rh(const std::array<double, 4>& rho_l);

// ---- general 1D kernels -----------------------------------------------------

// Where a kernel ρ(z) lives, z = cos θ to the lobe axis.
enum class KernelDomain {
  kHemisphere,  // z in [0, 1]; ρ is taken as 0 for z < 0 (integrated over s_z >= 0)
  kSphere,      // z in [-1, 1]
};

using Kernel1D = std::function<double(double)>;

// M_ρ[i][j] = ∫ ρ(s_z) y_i y_j ds by Gauss-Legendre quadrature in z with `nodes`
// nodes per panel: one panel [0, 1] for kHemisphere, two panels [-1, 0] and [0, 1]
// for kSphere (so a kink at z = 0 is resolved). The φ integral is done exactly.
// Exact for polynomial ρ of degree <= 2*nodes - 7. ρ is used as given (no
// normalisation: see normalize_kernel). Throws Error when nodes is outside
// [4, 4096] or ρ is not finite at a node. Negative values are allowed here.
BrdfOperator kernel_operator(const Kernel1D& rho, KernelDomain domain, int nodes = 64);

// ZH coefficients ρ_l = ∫ ρ(s_z) y_l0 ds (l = 0..3), same quadrature and errors.
std::array<double, 4> kernel_zh(const Kernel1D& rho, KernelDomain domain, int nodes = 64);

// Classic full-sphere [RH02] form for a general kernel: zh_operator_rh(kernel_zh(...)).
BrdfOperator kernel_operator_rh(const Kernel1D& rho, KernelDomain domain, int nodes = 64);

// ∫ ρ(s_z) ds = 2π ∫ ρ(z) dz over the domain (same quadrature, same errors).
double kernel_integral(const Kernel1D& rho, KernelDomain domain, int nodes = 64);

// ρ / ∫ρ ds, so that the result integrates to 1 over its domain. Throws Error when
// the integral is not finite and positive.
Kernel1D normalize_kernel(Kernel1D rho, KernelDomain domain, int nodes = 64);

// ---- tabulated kernels -------------------------------------------------------

// A kernel given by n >= 2 samples uniform in z: values[k] = ρ(z_k) with
// z_k = z0 + k (1 - z0)/(n-1), z0 = 0 (kHemisphere) or -1 (kSphere); linearly
// interpolated between samples, 0 outside the domain.
struct KernelTable {
  KernelDomain domain = KernelDomain::kHemisphere;
  std::vector<double> values;

  double z_at(std::size_t k) const;
  double operator()(double z) const;  // the linear interpolant
};

// Throws Error (prefixed with `name`) when the table has fewer than 2 samples or a
// negative or non-finite value.
void validate_kernel_table(const KernelTable& table, const std::string& name = "kernel table");

// M_ρ of the linear interpolant, integrated exactly (4-node Gauss-Legendre on
// every segment: linear × degree-6 polynomial). Validates the table first.
BrdfOperator kernel_operator(const KernelTable& table);
// ∫ ρ ds of the interpolant, exact (trapezoid rule times 2π).
double kernel_integral(const KernelTable& table);
// The table scaled so that its interpolant integrates to 1 (Error when it is 0).
KernelTable normalize_kernel(const KernelTable& table);

// Kernel table text format (docs/brdf.md): '#' starts a comment; blank lines are
// ignored; an optional directive line `domain hemisphere` or `domain sphere`
// (default hemisphere) before the first sample; then one sample per line, either
// `value` or `z value` (all lines the same form; z must be the uniform grid
// position z_k to 1e-6). Errors name the file and line.
KernelTable parse_kernel_table(std::istream& in, const std::string& name);
KernelTable load_kernel_table(const std::string& path);
// Writes the `z value` form (17 significant digits), parseable by the above.
std::string format_kernel_table(const KernelTable& table);

// A Markdown table of the non-zero unique entries of M (|value| > tol): block |m|,
// bands l1 <= l2, the 16x16 positions (i, j) it fills (and their transposes), the
// value with `digits` significant digits.
std::string format_operator_table(const BrdfOperator& op, int digits = 9, double tol = 1e-15);

namespace detail {
// Tables shared by the closed form and the quadratures (built once, thread-safe).
// For unique entry u: q_u(z) = 2π K_l1 K_l2 P_l1^m(z) P_l2^m(z) (associated Legendre
// without Condon-Shortley phase, K the SH normalisation) is the φ-integral of
// y_i y_j on the circle of height z; a polynomial of degree <= 6.
struct BrdfPairTable {
  std::array<std::array<double, 7>, BrdfOperator::kUniqueEntries> q;  // monomial coefficients in z
};
const BrdfPairTable& brdf_pair_table();
// Gauss-Legendre nodes and weights on [-1, 1] (cached per n; thread-safe).
struct GaussLegendre {
  std::vector<double> x, w;
};
const GaussLegendre& gauss_legendre(int n);
}  // namespace detail

}  // namespace zhskin
