// The fixed axes of the zonal factorisation of SH lighting (sh_axes.hpp).
#include "zhskin/runtime/sh_axes.hpp"

#include <Eigen/LU>
#include <Eigen/SVD>
#include <random>

namespace zhskin {
namespace {

// Y_l(U): column k holds y_l(u_k) (the 2l+1 coefficients of band l).
template <int L>
Eigen::Matrix<double, 2 * L + 1, 2 * L + 1> band_matrix(const Vec3* u) {
  Eigen::Matrix<double, 2 * L + 1, 2 * L + 1> Y;
  for (int k = 0; k < 2 * L + 1; ++k) {
    double y[kShCoeffs];
    sh_eval_unit(u[k].x(), u[k].y(), u[k].z(), y);
    for (int m = 0; m < 2 * L + 1; ++m) Y(m, k) = y[L * L + m];
  }
  return Y;
}

// The best-conditioned Y_L(U) among 3000 seeded random axis sets; returns its condition.
template <int L, std::size_t N>
double best_axes(std::array<Vec3, N>& best) {
  std::mt19937 rng(1234 + L);
  std::normal_distribution<double> G(0, 1);
  double best_cond = 1e300;
  for (int trial = 0; trial < 3000; ++trial) {
    std::array<Vec3, N> u;
    for (auto& a : u) a = Vec3(G(rng), G(rng), G(rng)).normalized();
    const Eigen::MatrixXd Y = band_matrix<L>(u.data());
    const Eigen::VectorXd sv = Eigen::JacobiSVD<Eigen::MatrixXd>(Y).singularValues();
    const double cond = sv(0) / sv(Eigen::Index(N) - 1);
    if (cond < best_cond) {
      best_cond = cond;
      best = u;
    }
  }
  return best_cond;
}

}  // namespace

const ShZonalAxes& sh_zonal_axes() {
  static const ShZonalAxes axes = [] {
    ShZonalAxes b;
    b.u1 = {Vec3::UnitX(), Vec3::UnitY(), Vec3::UnitZ()};
    b.cond2 = best_axes<2>(b.u2);
    b.cond3 = best_axes<3>(b.u3);
    b.band1 = band_matrix<1>(b.u1.data());
    b.band2 = band_matrix<2>(b.u2.data());
    b.band3 = band_matrix<3>(b.u3.data());
    b.inv1 = b.band1.inverse();
    b.inv2 = b.band2.inverse();
    b.inv3 = b.band3.inverse();
    return b;
  }();
  return axes;
}

std::array<double, kZonalWeights> sh_zonal_weights(const ShVector& f) {
  const ShZonalAxes& B = sh_zonal_axes();
  std::array<double, kZonalWeights> w;
  Eigen::Map<Eigen::Vector3d>(w.data()) = B.inv1 * f.segment<3>(1);
  Eigen::Map<Eigen::Matrix<double, 5, 1>>(w.data() + 3) = B.inv2 * f.segment<5>(4);
  Eigen::Map<Eigen::Matrix<double, 7, 1>>(w.data() + 8) = B.inv3 * f.segment<7>(9);
  return w;
}

void sh_row_to_zonal(const double* v, double* z) {
  const std::array<double, kZonalWeights> w = sh_zonal_weights(Eigen::Map<const ShVector>(v));
  for (int q = 0; q < 4; ++q) z[q] = v[q];                  // bands 0 and 1 as they are
  for (int q = 4; q < kShCoeffs; ++q) z[q] = w[q - 1];      // bands 2, 3: their zonal weights
}

void zonal_row_to_sh(const double* z, double* v) {
  const ShZonalAxes& B = sh_zonal_axes();
  for (int q = 0; q < 4; ++q) v[q] = z[q];
  Eigen::Map<Eigen::Matrix<double, 5, 1>>(v + 4) = B.band2 * Eigen::Map<const Eigen::Matrix<double, 5, 1>>(z + 4);
  Eigen::Map<Eigen::Matrix<double, 7, 1>>(v + 9) = B.band3 * Eigen::Map<const Eigen::Matrix<double, 7, 1>>(z + 9);
}

}  // namespace zhskin
