// Per-frame constants of the GPU shading pass (gpu_shade_detail.hpp): the CPU fast path's own
// (fast::make_consts, shade_fast.hpp: the M_α / M_ρ blocks of METHOD.md §5 step 4, the zonal
// weights of the lighting for step 5, the §6 back term) packed into the shader's float buffer,
// with the fixed zonal axes and Y_l(U)⁻¹ of sh_axes.hpp; a lit frame's part from gpu_shade_lit.cpp.
//
// Step 5 without D(Q): per band l the lighting is written as 2l+1 zonal pieces about fixed axes
// u_k, L_l,c = Σ_k w^c_lk y_l(u_k) with w = Y_l(U)⁻¹ L_l (exact), and D_l(Q) y_l(u_k) = y_l(Q u_k),
// so t_l · D_l(Q) L_l,c = Σ_k w^c_lk (t_l · y_l(Q u_k)). The same axes rotate an SH-target model's
// visibility in step 3.
#include <algorithm>

#include "gpu_shade_detail.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/shade_reference.hpp"
#include "zhskin/runtime/sh_axes.hpp"

namespace zhskin::gl::detail {
namespace {

template <std::size_t N>
void put(std::vector<float>& c, int at, const float (&values)[N]) {
  std::copy_n(values, N, c.begin() + at);
}
template <std::size_t R, std::size_t N>
void put(std::vector<float>& c, int at, const float (&values)[R][N]) {
  for (std::size_t r = 0; r < R; ++r) std::copy_n(values[r], N, c.begin() + at + int(r * N));
}
template <std::size_t N>
void put_axes(std::vector<float>& c, int at, const std::array<Vec3, N>& u) {
  for (std::size_t k = 0; k < N; ++k)
    for (int j = 0; j < 3; ++j) c[at + 3 * k + j] = float(u[k](j));
}
template <class M>
void put_matrix(std::vector<float>& c, int at, const M& m) {  // row-major
  for (int a = 0; a < m.rows(); ++a)
    for (int b = 0; b < m.cols(); ++b) c[at + a * m.cols() + b] = float(m(a, b));
}

}  // namespace

int frame_constants(const PoseModel& model, const FastShadeFrame& frame, std::size_t characters,
                    std::vector<float>& c, LitTables& tables) {
  c.assign(kConstTotal, 0.0f);
  // The lit modes (FastLitFrame): steps 2-5 with the residual's SH, the lit terms after step 5
  // (gpu_shade_lit.cpp); sh: the plain path with the map's SH. As ShadeTables::run_blocks.
  FastShadeFrame f = frame;
  int lit_flags = 0;
  if (frame.lit != nullptr) {
    if (frame.lit->env == nullptr) fail("fast lit shading: no lit environment");
    if (frame.lit->mode == LightingMode::sh) {
      f.lighting = frame.lit->env->sh;
    } else {
      lit_flags = lit_constants(frame, model.vertex_count(), characters, c, tables);
      f.lighting = frame.lit->env->residual_sh;
    }
  }
  const fast::FrameConsts k = fast::make_consts(model, f);  // validates the frame
  put(c, kConstM0, k.m0);
  put(c, kConstM1, k.m1);
  put(c, kConstM2, k.m2);
  c[kConstM3] = k.m3;
  put(c, kConstL0, k.L0);
  put(c, kConstW1, k.w1);
  put(c, kConstW2, k.w2);
  put(c, kConstW3, k.w3);
  put(c, kConstBack, k.back);
  put(c, kConstEye, k.eye);
  const ShZonalAxes& B = sh_zonal_axes();
  put_axes(c, kConstU1, B.u1);
  put_axes(c, kConstU2, B.u2);
  put_axes(c, kConstU3, B.u3);
  put_matrix(c, kConstInv2, B.inv2);
  put_matrix(c, kConstInv3, B.inv3);
  const ZhLobe h = unoccluded_hemisphere_lobe();  // shadows off: one lobe about +z
  for (int l = 0; l < 4; ++l) c[kConstHemi + l] = float(h.g(l));
  const bool back = k.translucent && (lit_flags & kFlagHybrid) == 0;  // hybrid's back is τ P(-n)
  return (k.view ? kFlagView : 0) | (back ? kFlagTranslucent : 0) | (k.hemisphere ? kFlagHemisphere : 0) | lit_flags;
}

}  // namespace zhskin::gl::detail
