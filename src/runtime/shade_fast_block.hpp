// Internals of the fast CPU shading (runtime_fast.hpp, docs/runtime.md): the per-frame constants
// and METHOD.md §5 steps 2-5 and §6 for one structure-of-arrays block of kShadeLanes vertices,
// one function per step (shade_fast_block.cpp). shade_fast.cpp runs step 1 into a ParamBlock and
// calls shade_block.
#pragma once

#include <Eigen/Core>
#include <cstddef>

#include "zhskin/character.hpp"
#include "zhskin/model.hpp"
#include "zhskin/runtime_fast.hpp"

namespace zhskin::fast {

inline constexpr int W = kShadeLanes;
inline constexpr int kMaxParams = 3 * 7;  // d <= 21 (kUnitXYZ with 3 lobes: 19; SH: 16)

// What the step-1 rows of an SH-target model hold, per vertex (16 values either way):
//   visibility: the SH coefficients v (band 0..3), as the model stores them;
//   zonal:      v_0, v_1..v_3, then the zonal weights w_2 = Y_2(U)⁻¹ v_2 and w_3 = Y_3(U)⁻¹ v_3 of the
//               fixed axes (sh_axes.hpp): what the rotation of step 3 consumes.
// Both are linear in v, so a model's coefficient rows can be converted once (sh_rows_to_zonal).
enum class ShRows { visibility, zonal };

// Per-frame constants (float), built once per frame from the BRDF, lighting and eye.
struct FrameConsts {
  bool view = false, translucent = false, hemisphere = false;
  bool sh_target = false;  // the model predicts SH visibility (else ZH lobes)
  ShRows sh_rows = ShRows::visibility;
  float eye[3];
  // M blocks (brdf.hpp): |m| = 0 over l = 0..3, 1 over 1..3, 2 over 2..3, 3.
  float m0[4][4], m1[3][3], m2[2][2], m3;
  float L0[3];      // band 0 of the lighting: rotation invariant
  float w1[3][3];   // lighting zonal weights w^c_lk: [channel][axis]
  float w2[3][5];
  float w3[3][7];
  float back[3][16];  // translucency: τ b_l sqrt(4π/(2l+1)) (-1)^l L_i,c, dotted with y(n)
  int lobes = 2, d = 11;
  ZhAxisEncoding encoding = ZhAxisEncoding::kHemisphereXY;
};

// Validates the frame (Error for a null BRDF, non-finite lighting or eye) and builds its constants.
FrameConsts make_consts(const PoseModel& model, const FastShadeFrame& frame, ShRows sh_rows);

// Step 1's result for a block, transposed: P[q][lane].
struct ParamBlock {
  alignas(64) float p[kMaxParams][W];
};

// Steps 2-5 and §6 for vertices [base, base + count) of m (lanes past count are computed on the
// last vertex and not written); P holds the lanes' parameters (ignored when c.hemisphere).
void shade_block(const FrameConsts& c, const SkinnedMesh& m, std::size_t base, int count, const ParamBlock& P,
                 Eigen::Vector3f* out);

// The 16 step-1 values of one SH vertex in ShRows::zonal form, from its SH coefficients (double:
// the engine converts a model's coefficient rows once, before rounding them to float).
void sh_rows_to_zonal(const double* v, double* zonal);

}  // namespace zhskin::fast
