// Closed-form normalised Phong operator M_α (METHOD.md §5 step 4, §9) and the
// classic full-sphere [RH02] variant. Derivation in docs/brdf.md:
//
//   y_i y_j integrated over φ on the circle of height z is, for m_i = m_j = m,
//   q_u(z) = 2π K_l1 K_l2 P_l1^m(z) P_l2^m(z) (0 when m_i != m_j), a polynomial of
//   degree l1 + l2 <= 6 because the (1 - z²)^{m/2} factors pair up. Written in
//   powers of u = 1 - z, q_u = Σ_k d_uk (1 - z)^k, and
//     M_α[u] = (α+1)/(2π) Σ_k d_uk ∫_0^1 z^α (1-z)^k dz = (α+1)/(2π) Σ_k d_uk B(α+1, k+1)
//            = 1/(2π) Σ_k d_uk k! / ((α+2)(α+3)...(α+k+1)).
//   (The monomial form Σ_k c_k/(α+k+1) is the same number; the Beta form keeps
//   full relative accuracy at large α, where the monomial terms cancel.)
#include <cmath>
#include <mutex>
#include <numbers>

#include "zhskin/runtime/brdf.hpp"
#include "zhskin/runtime/error.hpp"

namespace zhskin {
namespace detail {
namespace {

constexpr int kDeg = 7;  // coefficients of polynomials of degree <= 6
using Poly = std::array<double, 10>;  // room for the degree-9 Gaunt products

double factorial(int n) {
  double f = 1;
  for (int k = 2; k <= n; ++k) f *= k;
  return f;
}

Poly poly_mul(const Poly& a, const Poly& b) {
  Poly c{};
  for (int i = 0; i < 10; ++i)
    for (int j = 0; i + j < 10; ++j) c[i + j] += a[i] * b[j];
  return c;
}

// Legendre polynomials P_0..P_3 by Bonnet's recurrence (l+1) P_{l+1} = (2l+1) z P_l - l P_{l-1}.
std::array<Poly, 4> legendre() {
  std::array<Poly, 4> p{};
  p[0][0] = 1;
  p[1][1] = 1;
  for (int l = 1; l < 3; ++l)
    for (int k = 0; k < 10; ++k)
      p[l + 1][k] = ((2 * l + 1) * (k > 0 ? p[l][k - 1] : 0.0) - l * p[l - 1][k]) / (l + 1);
  return p;
}

Poly derivative(const Poly& a, int times) {
  Poly d = a;
  for (int t = 0; t < times; ++t) {
    Poly e{};
    for (int k = 1; k < 10; ++k) e[k - 1] = k * d[k];
    d = e;
  }
  return d;
}

// SH normalisation K_lm = sqrt((2l+1)/(4π) (l-m)!/(l+m)!) (the real SH carry a
// further sqrt(2) for m != 0 that the φ integral 2∫cos² = 2∫sin² = 2π absorbs).
double sh_norm(int l, int m) {
  return std::sqrt((2 * l + 1) / (4 * std::numbers::pi) * factorial(l - m) / factorial(l + m));
}

struct PhongTables {
  BrdfPairTable pairs;
  // e[u][k] = d_uk k! / (2π): M_α[u] = Σ_k e[u][k] β_k(α), β_k = Π_{j=2}^{k+1} 1/(α+j).
  std::array<std::array<double, kDeg>, BrdfOperator::kUniqueEntries> e;
  // gaunt[l][u] = K_l0 ∫_{-1}^{1} P_l(z) q_u(z) dz, so M_RH[u] = Σ_l ρ_l gaunt[l][u].
  std::array<std::array<double, BrdfOperator::kUniqueEntries>, 4> gaunt;
};

PhongTables build_tables() {
  PhongTables t{};
  const auto P = legendre();
  for (int u = 0; u < BrdfOperator::kUniqueEntries; ++u) {
    const BrdfOperator::Key key = BrdfOperator::unique_key(u);
    const int m = key.m;
    // (1 - z²)^m
    Poly w{};
    w[0] = 1;
    Poly one_minus_z2{};
    one_minus_z2[0] = 1;
    one_minus_z2[2] = -1;
    for (int k = 0; k < m; ++k) w = poly_mul(w, one_minus_z2);
    // q_u = 2π K K (1-z²)^m (d^m P_l1)(d^m P_l2)
    Poly q = poly_mul(w, poly_mul(derivative(P[key.l1], m), derivative(P[key.l2], m)));
    const double scale = 2 * std::numbers::pi * sh_norm(key.l1, m) * sh_norm(key.l2, m);
    for (int k = 0; k < kDeg; ++k) t.pairs.q[u][k] = scale * q[k];
    // z^n = (1 - u)^n = Σ_k C(n,k) (-u)^k  ->  d_k = (-1)^k Σ_n c_n C(n,k)
    for (int k = 0; k < kDeg; ++k) {
      double dk = 0;
      for (int n = k; n < kDeg; ++n) {
        const double binomial = factorial(n) / (factorial(k) * factorial(n - k));  // exact integer
        dk += t.pairs.q[u][n] * binomial;  // exact cancellation where q has a (1-z)^k factor
      }
      if (k % 2) dk = -dk;
      t.e[u][k] = dk * factorial(k) / (2 * std::numbers::pi);
    }
    // Gaunt-type integrals for the [RH02] form: ∫_{-1}^{1} z^n dz = 2/(n+1) for even n.
    for (int l = 0; l < 4; ++l) {
      Poly qq{};
      for (int k = 0; k < kDeg; ++k) qq[k] = t.pairs.q[u][k];
      const Poly prod = poly_mul(P[l], qq);
      double integral = 0;
      for (int n = 0; n < 10; n += 2) integral += prod[n] * 2.0 / (n + 1);
      t.gaunt[l][u] = sh_norm(l, 0) * integral;
    }
  }
  return t;
}

const PhongTables& tables() {
  static const PhongTables t = build_tables();  // thread-safe static init
  return t;
}

}  // namespace

const BrdfPairTable& brdf_pair_table() { return tables().pairs; }

}  // namespace detail

namespace {

void check_alpha(double alpha) {
  if (!std::isfinite(alpha) || alpha < 0)
    fail("Phong exponent must be finite and >= 0 (got " + std::to_string(alpha) + ")");
}

// The 20 unique values of M_α (see the file comment).
std::array<double, BrdfOperator::kUniqueEntries> phong_unique(double alpha) {
  const auto& t = detail::tables();
  // β_k = Π_{j=2}^{k+1} 1/(α+j); the 6 reciprocals are independent (pipelined).
  double r[6];
  for (int j = 0; j < 6; ++j) r[j] = 1.0 / (alpha + (j + 2));
  double beta[7];
  beta[0] = 1.0;
  for (int k = 1; k < 7; ++k) beta[k] = beta[k - 1] * r[k - 1];
  std::array<double, BrdfOperator::kUniqueEntries> u;
  for (int i = 0; i < BrdfOperator::kUniqueEntries; ++i) {
    double s = 0;
    for (int k = 0; k < 7; ++k) s += t.e[i][k] * beta[k];
    u[i] = s;
  }
  return u;
}

}  // namespace

BrdfOperator phong_operator(double alpha) {
  check_alpha(alpha);
  return BrdfOperator::from_unique(phong_unique(alpha));
}

std::array<double, 4> phong_zh(double alpha) {
  check_alpha(alpha);
  const auto u = phong_unique(alpha);
  // Unique entries 0..3 are M[(l,0)][(0,0)] = ρ_l y_00 = ρ_l / sqrt(4π).
  const double s = std::sqrt(4 * std::numbers::pi);
  return {s * u[0], s * u[1], s * u[2], s * u[3]};
}

BrdfOperator zh_operator_rh(const std::array<double, 4>& rho_l) {
  for (int l = 0; l < 4; ++l)
    if (!std::isfinite(rho_l[l]))
      fail("ZH kernel coefficient " + std::to_string(l) + " is not finite");
  const auto& t = detail::tables();
  std::array<double, BrdfOperator::kUniqueEntries> u{};
  for (int i = 0; i < BrdfOperator::kUniqueEntries; ++i)
    for (int l = 0; l < 4; ++l) u[i] += rho_l[l] * t.gaunt[l][i];
  return BrdfOperator::from_unique(u);
}

BrdfOperator phong_operator_rh(double alpha) { return zh_operator_rh(phong_zh(alpha)); }

}  // namespace zhskin
