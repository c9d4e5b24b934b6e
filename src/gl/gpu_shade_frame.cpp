// Per-frame constants of the GPU shading pass (gpu_shade_detail.hpp), computed in double on the
// CPU exactly as the CPU fast path does (shade_fast.cpp, make_consts): the M_α / M_ρ blocks
// (METHOD.md §5 step 4), the zonal factorisation of the lighting for step 5 and the §6 back term.
//
// Step 5 without D(Q): per band l the lighting is written as 2l+1 zonal pieces about fixed axes
// u_k, L_l,c = Σ_k w^c_lk y_l(u_k) with w = Y_l(U)⁻¹ L_l (exact), and D_l(Q) y_l(u_k) = y_l(Q u_k),
// so t_l · D_l(Q) L_l,c = Σ_k w^c_lk (t_l · y_l(Q u_k)). Band 1 uses the coordinate axes; bands 2
// and 3 the best-conditioned of a fixed, seeded set of random candidates (chosen once).
#include <Eigen/LU>
#include <Eigen/SVD>
#include <array>
#include <random>

#include "gpu_shade_detail.hpp"
#include "zhskin/sh_axes.hpp"
#include "zhskin/error.hpp"
#include "zhskin/runtime.hpp"

namespace zhskin::gl::detail {
namespace {


}  // namespace

int frame_constants(const FastShadeFrame& f, std::vector<float>& c) {
  if (f.brdf == nullptr) fail("", "shade: no BRDF");
  if (!f.lighting.allFinite()) fail("", "shade: lighting is not finite");
  if (!f.eye.allFinite()) fail("", "shade: eye is not finite");
  const Brdf& brdf = *f.brdf;
  const bool translucent = brdf.mode == BrdfMode::kTranslucency;
  c.assign(kConstCount, 0.0f);
  // Step 4: t = M v, one symmetric block per |m| over bands |m|..3 (brdf.hpp).
  for (int a = 0; a < 4; ++a)
    for (int b = 0; b < 4; ++b) c[kConstM0 + 4 * a + b] = float(brdf.op.block(0, a, b));
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) c[kConstM1 + 3 * a + b] = float(brdf.op.block(1, a + 1, b + 1));
  for (int a = 0; a < 2; ++a)
    for (int b = 0; b < 2; ++b) c[kConstM2 + 2 * a + b] = float(brdf.op.block(2, a + 2, b + 2));
  c[kConstM3] = float(brdf.op.block(3, 3, 3));

  const ShZonalAxes& B = sh_zonal_axes();
  for (int ch = 0; ch < 3; ++ch) {
    const ShVector L = f.lighting.col(ch);
    c[kConstL0 + ch] = float(L(0));
    const Eigen::Vector3d w1 = B.inv1 * L.segment<3>(1);
    const Eigen::Matrix<double, 5, 1> w2 = B.inv2 * L.segment<5>(4);
    const Eigen::Matrix<double, 7, 1> w3 = B.inv3 * L.segment<7>(9);
    for (int k = 0; k < 3; ++k) c[kConstW1 + 3 * ch + k] = float(w1(k));
    for (int k = 0; k < 5; ++k) c[kConstW2 + 5 * ch + k] = float(w2(k));
    for (int k = 0; k < 7; ++k) c[kConstW3 + 7 * ch + k] = float(w3(k));
    // §6: back = τ Σ_l b_l sqrt(4π/(2l+1)) Σ_m y_lm(-n) L_lm,c, with y_i(-n) = (-1)^l y_i(n).
    for (int i = 0; i < kShCoeffs; ++i) {
      const int l = sh_band(i);
      const double parity = (l % 2 == 0) ? 1.0 : -1.0;
      c[kConstBack + 16 * ch + i] =
          translucent ? float(brdf.tau * brdf.back(sh_index(l, 0)) * kZhBandFactor[l] * parity * L(i)) : 0.0f;
    }
  }
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 3; ++j) c[kConstU1 + 3 * k + j] = float(B.u1[k](j));
  for (int k = 0; k < 5; ++k)
    for (int j = 0; j < 3; ++j) c[kConstU2 + 3 * k + j] = float(B.u2[k](j));
  for (int k = 0; k < 7; ++k)
    for (int j = 0; j < 3; ++j) c[kConstU3 + 3 * k + j] = float(B.u3[k](j));
  for (int j = 0; j < 3; ++j) c[kConstEye + j] = float(f.eye(j));
  const ZhLobe h = unoccluded_hemisphere_lobe();  // shadows off: one lobe about +z
  for (int l = 0; l < 4; ++l) c[kConstHemi + l] = float(h.g(l));

  int flags = 0;
  if (brdf.view_dependent()) flags |= kFlagView;
  if (translucent) flags |= kFlagTranslucent;
  if (!f.shadows) flags |= kFlagHemisphere;
  return flags;
}

}  // namespace zhskin::gl::detail
