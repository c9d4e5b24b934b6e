// Zonal-harmonic (ZH) lobes: SH reconstruction, evaluation, least-squares fitting of
// c = 1..3 lobes to a 16-coefficient SH vector, canonicalisation and the flat parameter
// encodings a linear pose model predicts (METHOD.md §3, paper eq. 1). Notes: docs/zh.md.
//
// A lobe has a unit axis a (in the vertex frame) and zonal coefficients g_l, l = 0..3:
//   h(s) = Σ_l g_l sqrt((2l+1)/4π) P_l(a·s),
// whose SH coefficients (bands 0..3, the 16 of sh.hpp) are
//   h_i = sqrt(4π/(2l+1)) g_l y_i(a)                       (paper eq. 1).
// Every function here is pure and thread-safe; the fits allocate nothing on the heap.
#pragma once

#include <Eigen/Core>
#include <array>
#include <span>

#include "zhskin/runtime/sh.hpp"

namespace zhskin {

inline constexpr int kZhMaxLobes = 3;

// sqrt(4π/(2l+1)), l = 0..3: h_i = kZhBandFactor[l] g_l y_i(a).
inline constexpr std::array<double, 4> kZhBandFactor = {
    3.5449077018110318, 2.0466534158929770, 1.5853309190424043, 1.3398491713813576};

struct ZhLobe {
  Vec3 axis = Vec3::UnitZ();                   // unit axis in the vertex frame
  Eigen::Vector4d g = Eigen::Vector4d::Zero();  // g_0..g_3
};

// Up to kZhMaxLobes lobes of one vertex, without heap storage.
struct ZhLobes {
  int count = 0;
  std::array<ZhLobe, kZhMaxLobes> lobe{};

  std::span<const ZhLobe> span() const { return {lobe.data(), static_cast<std::size_t>(count)}; }
  std::span<ZhLobe> span() { return {lobe.data(), static_cast<std::size_t>(count)}; }
};

// Single-precision lobe for the runtime.
struct ZhLobeF {
  float axis[3];  // unit
  float g[4];
};

// ---- ZH -> SH and evaluation (double, validated) -------------------------------------
// Axes need not be unit (they are normalised); a zero or non-finite axis or a
// non-finite g throws Error. Any number of lobes is accepted (a sum of lobes).

// h_i = sqrt(4π/(2l+1)) g_l y_i(a).
ShVector zh_to_sh(const ZhLobe& lobe);
// Σ_x h(a_x, g^x).
ShVector zh_to_sh(std::span<const ZhLobe> lobes);
// h(s) = Σ_l g_l sqrt((2l+1)/4π) P_l(a·s); s is normalised (zero s throws Error).
double zh_eval(const ZhLobe& lobe, const Vec3& s);
double zh_eval(std::span<const ZhLobe> lobes, const Vec3& s);

// ---- ZH -> SH for the runtime (float, unchecked) --------------------------------------
// out[0..15] = Σ_x h(a_x, g^x) for `count` lobes with unit axes. No validation, no
// normalisation: the hot-path primitive (a handful of FMAs per coefficient).
void zh_to_sh(const ZhLobeF* lobes, int count, float* out);

// ---- fixed-axis coefficients --------------------------------------------------------
// The 1-lobe closed form for a fixed axis (METHOD.md §3): g_l = sqrt(4π/(2l+1)) Σ_m v_lm y_lm(a).
Eigen::Vector4d zh_project_axis(const ShVector& v, const Vec3& axis);

// ---- canonicalisation ---------------------------------------------------------------
// (a, g_l) and (-a, (-1)^l g_l) are the same lobe.
ZhLobe zh_flipped(const ZhLobe& lobe);
// True when a is in the canonical hemisphere: a_z > 0, or a_z == 0 and a_y > 0, or
// a_z == a_y == 0 and a_x >= 0.
bool zh_axis_is_canonical(const Vec3& a);
// The representative with a canonical axis (a_z >= 0, ties as above).
ZhLobe zh_canonical(const ZhLobe& lobe);
// Band-1..3 energy of a lobe, Σ_{l>=1} Σ_m h_lm² = g_1² + g_2² + g_3² (addition theorem).
double zh_band_energy(const ZhLobe& lobe);
// Puts the lobes in canonical form in place: every axis canonical, lobes sorted by
// descending band-1..3 energy (stable), and the total Σ_x g^x_0 moved into lobe 1
// (g^x_0 = 0 for x >= 2). The SH vector Σ h is unchanged.
void zh_canonicalize(std::span<ZhLobe> lobes);

// ---- fitting (METHOD.md §3) --------------------------------------------------------
// Minimises ||v - Σ_x h(a_x, g^x)||² + ridge·Σ_x Σ_{l>=1} (g^x_l)² over c axes and their
// g, with g^1_0 = v_0 and g^x_0 = 0 for x >= 2 (the band-0 degeneracy fixed in the fit;
// lobes x >= 2 have 3 free g's). Variable projection: for given axes the g are solved
// linearly (band by band, the Gram matrix of band l being P_l(a_x·a_y)); the reduced
// objective is minimised over the axes (2 parameters each, a tangent-plane exponential-map
// update) by Levenberg-Marquardt-damped Newton with its analytic gradient and Hessian.

enum class ZhSignRule {
  kCanonical,  // every returned axis has a_z >= 0 (zh_axis_is_canonical)
  kKeepWarm,   // warm fits only: each axis keeps the sign of its warm-start axis
               // (a·a_warm >= 0), continuous when an axis crosses the equator
};

// Default ridge μ: keeps c >= 2 fits away from near-coincident "dipole" lobes with large
// cancelling g (measured in docs/zh.md); shrinks g by about μ relative.
inline constexpr double kZhDefaultRidge = 1e-4;

struct ZhFitOptions {
  int max_iterations = 50;      // LM iterations per start
  int cold_starts = 2;          // cold fits: starts of each kind (see zh_fit), 1..8
  double ridge = kZhDefaultRidge;  // μ above, >= 0; dimensionless (the fit works on
                                   // v / ||v_{1..3}||), floored at 1e-14 internally
  double gradient_tolerance = 1e-11;  // stop when |∂F/∂θ|_∞ <= tol·||v_{1..3}||²
  double step_tolerance = 1e-10;      // stop when the axis step is below this (radians)
  double max_step = 0.35;             // largest rotation of one axis per iteration (radians)
  ZhSignRule sign = ZhSignRule::kCanonical;
};

struct ZhFit {
  ZhLobes lobes;
  double residual = 0;  // ||v - Σ h||² over all 16 coefficients (no ridge term)
  int iterations = 0;   // LM iterations over all starts and stages
  bool converged = false;
};

// Cold fit of exactly `count` (1..3) lobes. c = 1: starts at the band-1 direction of v and
// at the best `cold_starts` axes of a fixed 64-direction grid. c >= 2: greedy starts (the
// (c-1)-lobe cold fit plus the best `cold_starts` grid axes for its residual) and the best
// `cold_starts` combinations of c of the 6 best grid axes of v (screened by the objective).
// Each start is refined jointly, the best kept; the result is canonical (zh_canonicalize).
// Deterministic. Because of the greedy starts the residual never exceeds the (c-1)-lobe
// cold fit's by more than that fit's ridge term, ridge·Σ_x Σ_{l>=1} (g^x_l)².
// Throws Error for a non-finite v, count outside 1..3, or invalid options.
ZhFit zh_fit(const ShVector& v, int count, const ZhFitOptions& options = {});

// Warm-started fit: the axes of `warm` (count 1..3; g ignored) start the refinement, which
// stays in their basin; lobe order is kept (lobe x follows warm lobe x), and the sign of
// each axis follows options.sign. Throws Error for non-finite v, a bad count, or a zero or
// non-finite warm axis.
ZhFit zh_fit_warm(const ShVector& v, std::span<const ZhLobe> warm, const ZhFitOptions& options = {});

// The g for fixed axes (the linear part of the fit, same constraints and ridge); axes
// normalised, kept as given (no canonicalisation, no reordering).
ZhFit zh_fit_axes(const ShVector& v, std::span<const Vec3> axes, double ridge = kZhDefaultRidge);

// Reorders and re-signs `lobes` in place to follow `reference` (same count, 1..3), for
// continuity when a frame is refitted cold: the permutation minimising
// Σ_x ||h(lobes_x) - h(reference_x)||² over bands 1..3 (a lobe and its flip are the same
// function, so this is sign-free), then each axis signed by `sign` (kKeepWarm:
// a·a_ref >= 0; kCanonical: canonical), and Σ g_0 moved into lobe 1. Σ h is unchanged.
// Throws Error for mismatched or bad counts and invalid lobes.
void zh_match_order(std::span<ZhLobe> lobes, std::span<const ZhLobe> reference,
                    ZhSignRule sign = ZhSignRule::kKeepWarm);

// ---- flat parameter encodings ------------------------------------------------------
// What a linear pose model predicts per vertex. Layout, lobe after lobe, lobe 1 first;
// lobe 1 carries g_0, lobes x >= 2 do not (their g_0 is 0 by the band-0 rule):
//   kHemisphereXY (default, METHOD.md §3): [a_x a_y g0 g1 g2 g3] [a_x a_y g1 g2 g3]...
//       encode canonicalises each axis (a_z >= 0, flip with (-1)^l g_l); decode scales a
//       pair of norm > 1 to norm 1 and sets a_z = sqrt(1 - a_x² - a_y²).
//       d = 6c - (c-1) = 6, 11, 16.
//   kUnitXYZ: [a_x a_y a_z g0 g1 g2 g3] [a_x a_y a_z g1 g2 g3]... axes as given (no flip,
//       so a warm kKeepWarm sequence stays continuous); decode normalises (zero -> +z).
//       d = 7c - (c-1) = 7, 13, 19.
//   kBand1Vector: [w_x w_y w_z g0 g2 g3'] [w_x w_y w_z g2 g3']... with w = g_1 a and
//       g3' = sign(g_1) g_3: both invariant under (a, g) -> (-a, (-1)^l g), so no sign
//       choice and no equator seam; decode a = w/|w|, g_1 = |w| (w = 0 -> a = +z, g_1 = 0:
//       the axis of a lobe with g_1 = 0 is lost). d = 6c - (c-1).
// Encoding folds any g^x_0 of lobes x >= 2 into lobe 1 first (same SH vector).
enum class ZhAxisEncoding { kHemisphereXY, kUnitXYZ, kBand1Vector };

// d for `count` lobes (throws Error for count outside 1..3).
int zh_param_count(int count, ZhAxisEncoding encoding = ZhAxisEncoding::kHemisphereXY);
// Writes zh_param_count(lobes.size()) scalars to out (out.size() must match; Error otherwise).
void zh_encode(std::span<const ZhLobe> lobes, std::span<double> out,
               ZhAxisEncoding encoding = ZhAxisEncoding::kHemisphereXY);
// Decodes any finite parameter vector of length zh_param_count(count) into valid lobes
// (unit axes); Error for a non-finite value or a wrong length.
ZhLobes zh_decode(std::span<const double> params, int count,
                  ZhAxisEncoding encoding = ZhAxisEncoding::kHemisphereXY);
// Runtime decode (float, unchecked: params must hold zh_param_count(count) values).
void zh_decode(const float* params, int count, ZhAxisEncoding encoding, ZhLobeF* out);

}  // namespace zhskin
