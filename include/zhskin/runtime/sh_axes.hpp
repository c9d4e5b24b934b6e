// The fixed axes of the zonal factorisation of SH functions, shared by the CPU and GPU fast
// paths: band l of any SH function is a weighted sum of 2l+1 zonal lobes about fixed unit
// axes u_k, f_l = Y_l(U) w_l with Y_l(U) (columns y_l(u_k)) invertible (w_l = Y_l(U)⁻¹ f_l,
// exact), and D_l(R) y_l(u_k) = y_l(R u_k), so rotating band l costs 2l+1 band-l evaluations
// at rotated axes. Used for the lighting (step 5 of METHOD.md §5) and for the visibility of
// SH-target models (step 3, METHOD.md §4 last bullet).
// Band 1 uses the coordinate axes (Y_1 is a scaled signed permutation, condition 1); bands
// 2 and 3 the best-conditioned of a fixed, seeded set of random candidates.
#pragma once

#include <Eigen/Core>
#include <array>

#include "zhskin/runtime/sh.hpp"

namespace zhskin {

struct ShZonalAxes {
  std::array<Vec3, 3> u1;
  std::array<Vec3, 5> u2;
  std::array<Vec3, 7> u3;
  Eigen::Matrix3d band1;              // Y_1(U): column k = y_1(u_k)
  Eigen::Matrix<double, 5, 5> band2;  // Y_2(U)
  Eigen::Matrix<double, 7, 7> band3;  // Y_3(U)
  Eigen::Matrix3d inv1;               // Y_1(U)^-1
  Eigen::Matrix<double, 5, 5> inv2;   // Y_2(U)^-1
  Eigen::Matrix<double, 7, 7> inv3;   // Y_3(U)^-1
  double cond2 = 0, cond3 = 0;        // condition numbers of Y_2(U), Y_3(U)
};

// Built once (thread-safe static), the same on every call and in every process.
const ShZonalAxes& sh_zonal_axes();

// The zonal weights of bands 1..3 of f: w_l = Y_l(U)⁻¹ f_l, 3 + 5 + 7 values in band order
// (band 0 is its own weight: it is rotation invariant).
inline constexpr int kZonalWeights = 15;
std::array<double, kZonalWeights> sh_zonal_weights(const ShVector& f);

}  // namespace zhskin
