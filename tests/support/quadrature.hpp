// Independent quadrature for tests: Gauss-Legendre nodes in z times uniform φ. With n_z
// nodes and n_φ > 2·degree angles it integrates spherical polynomials of degree < 2 n_z
// exactly, so products of band-0..3 SH (degree 6) come out to rounding.
#pragma once

#include <cmath>
#include <functional>
#include <vector>

#include <Eigen/Core>

namespace zhskin::test {

struct GaussLegendre {
  std::vector<double> x, w;
};

// Nodes and weights on [a, b] by Newton iteration on P_n.
inline GaussLegendre gauss_legendre(int n, double a = -1.0, double b = 1.0) {
  GaussLegendre g;
  g.x.resize(n);
  g.w.resize(n);
  const double pi = 3.14159265358979323846;
  for (int i = 0; i < n; ++i) {
    double x = std::cos(pi * (i + 0.75) / (n + 0.5));
    double dp = 0;
    for (int it = 0; it < 100; ++it) {
      double p0 = 1, p1 = x;
      for (int k = 2; k <= n; ++k) {
        const double p2 = ((2 * k - 1) * x * p1 - (k - 1) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      const double pn = n == 1 ? x : p1, pn1 = n == 1 ? 1 : p0;
      dp = n * (x * pn - pn1) / (x * x - 1);
      const double dx = pn / dp;
      x -= dx;
      if (std::abs(dx) < 1e-16) break;
    }
    g.x[i] = 0.5 * (b - a) * x + 0.5 * (b + a);
    g.w[i] = (b - a) / ((1 - x * x) * dp * dp);
  }
  return g;
}

// ∫_{S²} f(s) ds with n_z Gauss-Legendre nodes in z ∈ [z0, z1] and n_phi uniform angles.
inline double integrate_sphere(const std::function<double(const Eigen::Vector3d&)>& f, int n_z = 32,
                               int n_phi = 64, double z0 = -1.0, double z1 = 1.0) {
  const auto g = gauss_legendre(n_z, z0, z1);
  const double pi = 3.14159265358979323846;
  double sum = 0;
  for (int i = 0; i < n_z; ++i) {
    const double z = g.x[i], r = std::sqrt(std::max(0.0, 1 - z * z));
    double ring = 0;
    for (int k = 0; k < n_phi; ++k) {
      const double phi = 2 * pi * (k + 0.5) / n_phi;
      ring += f(Eigen::Vector3d(r * std::cos(phi), r * std::sin(phi), z));
    }
    sum += g.w[i] * ring * (2 * pi / n_phi);
  }
  return sum;
}

}  // namespace zhskin::test
