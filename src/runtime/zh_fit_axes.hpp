// The candidate axes of the ZH fit (zh_fit.cpp; METHOD.md §3, docs/zh.md): a fixed hemisphere
// grid of directions and the greedy choice of well-separated grid axes that capture the most
// of an SH vector's bands 1..3. Private to src/runtime.
#pragma once

#include <Eigen/Core>

#include "zhskin/runtime/zh.hpp"

namespace zhskin::zh_fit_detail {

using V15 = Eigen::Matrix<double, 15, 1>;  // bands 1..3 (SH index i at row i-1)

// Up to k grid axes maximising the 1-lobe reduced objective E(a) = Σ_l β_l(a)² of the
// vector r (the band-1..3 energy one lobe on a captures of r), none within ~20° of an axis
// in `avoid` or of each other (up to sign). Returns how many.
int grid_candidates(const V15& r, const Vec3* avoid, int n_avoid, int k, Vec3* out);

}  // namespace zhskin::zh_fit_detail
