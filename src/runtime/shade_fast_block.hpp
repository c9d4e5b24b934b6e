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
