// The ZH fit's candidate axes (zh_fit_axes.hpp): a hemisphere grid and the greedy choice of
// separated grid axes by the 1-lobe reduced objective.
#include "zh_fit_axes.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include "zhskin/runtime/sh.hpp"

namespace zhskin::zh_fit_detail {
namespace {

constexpr int kGrid = 64;  // hemisphere directions (the 1-lobe objective is even in a)

struct AxisGrid {
  std::array<Vec3, kGrid> dir;
  Eigen::Matrix<double, 15, kGrid> T;  // k_l y_i(dir_n), i = 1..15
};

const AxisGrid& axis_grid() {
  static const AxisGrid grid = [] {
    AxisGrid gr;
    const double golden = 3.14159265358979323846 * (3.0 - std::sqrt(5.0));
    for (int n = 0; n < kGrid; ++n) {
      const double z = 1.0 - (n + 0.5) / kGrid;  // upper hemisphere, equal area
      const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
      gr.dir[n] = Vec3(r * std::cos(golden * n), r * std::sin(golden * n), z);
      double y[16];
      sh_eval_unit(gr.dir[n].x(), gr.dir[n].y(), gr.dir[n].z(), y);
      for (int i = 1; i < 16; ++i) gr.T(i - 1, n) = kZhBandFactor[sh_band(i)] * y[i];
    }
    return gr;
  }();
  return grid;
}

constexpr double kSeparationCos = 0.94;  // candidates at least ~20 degrees apart (up to sign)

}  // namespace

int grid_candidates(const V15& r, const Vec3* avoid, int n_avoid, int k, Vec3* out) {
  const AxisGrid& grid = axis_grid();
  const Eigen::Matrix<double, 1, kGrid> b1 = r.head<3>().transpose() * grid.T.topRows<3>();
  const Eigen::Matrix<double, 1, kGrid> b2 = r.segment<5>(3).transpose() * grid.T.middleRows<5>(3);
  const Eigen::Matrix<double, 1, kGrid> b3 = r.tail<7>().transpose() * grid.T.bottomRows<7>();
  const Eigen::Matrix<double, 1, kGrid> E = b1.cwiseAbs2() + b2.cwiseAbs2() + b3.cwiseAbs2();
  int found = 0;
  while (found < k) {
    int best = -1;
    for (int n = 0; n < kGrid; ++n) {
      if (best >= 0 && E[n] <= E[best]) continue;
      bool ok = true;
      for (int i = 0; i < n_avoid && ok; ++i) ok = std::abs(grid.dir[n].dot(avoid[i])) < kSeparationCos;
      for (int i = 0; i < found && ok; ++i) ok = std::abs(grid.dir[n].dot(out[i])) < kSeparationCos;
      if (ok) best = n;
    }
    if (best < 0) break;
    out[found++] = grid.dir[best];
  }
  return found;
}

}  // namespace zhskin::zh_fit_detail
