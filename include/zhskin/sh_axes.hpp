// The fixed axes of the zonal factorisation of SH lighting, shared by the CPU and GPU fast
// paths (step 5 of METHOD.md §5): band l of any SH function is a weighted sum of 2l+1
// zonal lobes about fixed unit axes u_k, L_l = Y_l(U) w with Y_l(U) (columns y_l(u_k))
// invertible, so rotating the lighting into a vertex frame costs 2l+1 band-l evaluations.
// Band 1 uses the coordinate axes (Y_1 is a scaled signed permutation, condition 1); bands
// 2 and 3 the best-conditioned of a fixed, seeded set of random candidates.
#pragma once

#include <Eigen/Core>
#include <array>

#include "zhskin/sh.hpp"

namespace zhskin {

struct ShZonalAxes {
  std::array<Vec3, 3> u1;
  std::array<Vec3, 5> u2;
  std::array<Vec3, 7> u3;
  Eigen::Matrix3d inv1;               // Y_1(U)^-1
  Eigen::Matrix<double, 5, 5> inv2;   // Y_2(U)^-1
  Eigen::Matrix<double, 7, 7> inv3;   // Y_3(U)^-1
  double cond2 = 0, cond3 = 0;        // condition numbers of Y_2(U), Y_3(U)
};

// Built once (thread-safe static), the same on every call and in every process.
const ShZonalAxes& sh_zonal_axes();

}  // namespace zhskin
