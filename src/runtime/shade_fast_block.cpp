// The per-frame constants of the fast CPU shading (shade_fast.hpp, shared with the GPU engine),
// the zonal tables and the conversion of SH rows to zonal weights; the per-ISA kernels that use them
// are kernels/shade_kernels.cpp.
#include <algorithm>
#include <cmath>

#include "shade_kernels.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/sh_axes.hpp"

namespace zhskin::fast {

const ZonalTables& zonal_tables() {
  static const ZonalTables t = [] {
    const ShZonalAxes& B = sh_zonal_axes();
    ZonalTables z;
    for (int j = 0; j < 3; ++j) {
      for (int k = 0; k < 3; ++k) z.u1[k][j] = float(B.u1[k](j));
      for (int k = 0; k < 5; ++k) z.u2[k][j] = float(B.u2[k](j));
      for (int k = 0; k < 7; ++k) z.u3[k][j] = float(B.u3[k](j));
    }
    for (int a = 0; a < 5; ++a)
      for (int b = 0; b < 5; ++b) z.band2[a][b] = float(B.band2(a, b)), z.inv2[a][b] = float(B.inv2(a, b));
    for (int a = 0; a < 7; ++a)
      for (int b = 0; b < 7; ++b) z.band3[a][b] = float(B.band3(a, b)), z.inv3[a][b] = float(B.inv3(a, b));
    return z;
  }();
  return t;
}

FrameConsts make_consts(const PoseModel& model, const FastShadeFrame& f, ShRows sh_rows) {
  if (f.brdf == nullptr) fail("shade: no BRDF");
  if (!f.lighting.allFinite()) fail("shade: lighting is not finite");
  if (!f.eye.allFinite()) fail("shade: eye is not finite");
  const Brdf& brdf = *f.brdf;
  FrameConsts c;
  c.view = brdf.view_dependent();
  c.translucent = brdf.mode == BrdfMode::kTranslucency;
  c.hemisphere = !f.shadows;
  c.sh_target = model.target == ModelTarget::sh;
  c.sh_rows = sh_rows;
  for (int i = 0; i < 3; ++i) c.eye[i] = float(f.eye(i));
  for (int a = 0; a < 4; ++a)
    for (int b = 0; b < 4; ++b) c.m0[a][b] = float(brdf.op.block(0, a, b));
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) c.m1[a][b] = float(brdf.op.block(1, a + 1, b + 1));
  for (int a = 0; a < 2; ++a)
    for (int b = 0; b < 2; ++b) c.m2[a][b] = float(brdf.op.block(2, a + 2, b + 2));
  c.m3 = float(brdf.op.block(3, 3, 3));
  for (int ch = 0; ch < 3; ++ch) {
    const ShVector L = f.lighting.col(ch);
    c.L0[ch] = float(L(0));
    const std::array<double, kZonalWeights> w = sh_zonal_weights(L);
    for (int k = 0; k < 3; ++k) c.w1[ch][k] = float(w[k]);
    for (int k = 0; k < 5; ++k) c.w2[ch][k] = float(w[3 + k]);
    for (int k = 0; k < 7; ++k) c.w3[ch][k] = float(w[8 + k]);
    for (int i = 0; i < kShCoeffs; ++i) {
      const int l = sh_band(i);
      const double parity = (l % 2 == 0) ? 1.0 : -1.0;  // y_i(-n) = (-1)^l y_i(n)
      c.back[ch][i] = c.translucent ? float(brdf.tau * brdf.back(sh_index(l, 0)) * kZhBandFactor[l] * parity * L(i))
                                    : 0.0f;
    }
  }
  const ZhLobe h = unoccluded_hemisphere_lobe();
  for (int l = 0; l < 4; ++l) c.hemisphere_g[l] = float(h.g(l));
  c.lobes = model.lobes;
  c.d = model.params_per_vertex;
  c.encoding = model.encoding;
  return c;
}

void sh_rows_to_zonal(const double* v, double* zonal) {
  const ShZonalAxes& B = sh_zonal_axes();
  for (int q = 0; q < 4; ++q) zonal[q] = v[q];  // bands 0 and 1 as they are
  Eigen::Map<Eigen::Matrix<double, 5, 1>>(zonal + 4) = B.inv2 * Eigen::Map<const Eigen::Matrix<double, 5, 1>>(v + 4);
  Eigen::Map<Eigen::Matrix<double, 7, 1>>(zonal + 9) = B.inv3 * Eigen::Map<const Eigen::Matrix<double, 7, 1>>(v + 9);
}

}  // namespace zhskin::fast
