// General 1D-kernel operators M_ρ (METHOD.md §5 step 4: "for any other 1D kernel
// ρ(s_z) replace (α+1)/(2π) s_z^α by ρ: the same structure, computed by
// quadrature"):  M_ρ[u] = ∫ ρ(z) q_u(z) dz, q_u the φ-integrated y_i y_j
// (detail::brdf_pair_table), by Gauss-Legendre in z.
#include <cmath>
#include <map>
#include <memory>
#include <mutex>
#include <numbers>

#include "zhskin/runtime/brdf.hpp"
#include "zhskin/runtime/error.hpp"

namespace zhskin {
namespace detail {

namespace {
GaussLegendre compute_gauss_legendre(int n) {
  // Newton iteration on P_n from Tricomi's initial guesses; weights 2/((1-x²) P_n'(x)²).
  GaussLegendre g;
  g.x.resize(n);
  g.w.resize(n);
  for (int i = 0; i < (n + 1) / 2; ++i) {
    double x = std::cos(std::numbers::pi * (i + 0.75) / (n + 0.5));
    double dp = 0;
    for (int it = 0; it < 20; ++it) {
      double p0 = 1, p1 = x;
      for (int k = 2; k <= n; ++k) {
        const double p2 = ((2 * k - 1) * x * p1 - (k - 1) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      dp = n * (x * p1 - p0) / (x * x - 1);
      const double dx = p1 / dp;
      x -= dx;
      if (std::abs(dx) < 1e-15) break;  // quadratic convergence: the next step is below rounding
    }
    // one more evaluation at the converged x for the weight
    double p0 = 1, p1 = x;
    for (int k = 2; k <= n; ++k) {
      const double p2 = ((2 * k - 1) * x * p1 - (k - 1) * p0) / k;
      p0 = p1;
      p1 = p2;
    }
    dp = n * (x * p1 - p0) / (x * x - 1);
    const double w = 2 / ((1 - x * x) * dp * dp);
    g.x[i] = -x;
    g.x[n - 1 - i] = x;
    g.w[i] = g.w[n - 1 - i] = w;
  }
  if (n % 2) g.x[n / 2] = 0;
  return g;
}
}  // namespace

const GaussLegendre& gauss_legendre(int n) {
  static std::mutex mu;
  static std::map<int, std::unique_ptr<GaussLegendre>> cache;
  std::lock_guard<std::mutex> lock(mu);
  auto& slot = cache[n];
  if (!slot) slot = std::make_unique<GaussLegendre>(compute_gauss_legendre(n));
  return *slot;
}

}  // namespace detail

namespace {

constexpr int kMinNodes = 4, kMaxNodes = 4096;

void check_nodes(int nodes) {
  if (nodes < kMinNodes || nodes > kMaxNodes)
    fail("kernel quadrature: nodes must be in [" + std::to_string(kMinNodes) + ", " +
                 std::to_string(kMaxNodes) + "] (got " + std::to_string(nodes) + ")");
}

// Adds w ρ q_u(z) for every unique entry u.
inline void accumulate(std::array<double, BrdfOperator::kUniqueEntries>& acc, double z, double wr) {
  const auto& q = detail::brdf_pair_table().q;
  for (int u = 0; u < BrdfOperator::kUniqueEntries; ++u) {
    double p = q[u][6];
    for (int k = 5; k >= 0; --k) p = p * z + q[u][k];
    acc[u] += wr * p;
  }
}

// Calls f(z, weight) for the quadrature nodes of the domain: nodes per panel,
// panels [0, 1] and (for the sphere) [-1, 0].
template <class F>
void for_each_node(KernelDomain domain, int nodes, F&& f) {
  const auto& g = detail::gauss_legendre(nodes);
  const int panels = domain == KernelDomain::kSphere ? 2 : 1;
  for (int p = 0; p < panels; ++p) {
    const double lo = p == 0 ? 0.0 : -1.0;
    for (int k = 0; k < nodes; ++k) f(lo + 0.5 * (g.x[k] + 1), 0.5 * g.w[k]);
  }
}

double eval_checked(const Kernel1D& rho, double z) {
  const double r = rho(z);
  if (!std::isfinite(r))
    fail("kernel value at z = " + std::to_string(z) + " is not finite");
  return r;
}

}  // namespace

BrdfOperator kernel_operator(const Kernel1D& rho, KernelDomain domain, int nodes) {
  check_nodes(nodes);
  if (!rho) fail("kernel_operator: empty kernel function");
  std::array<double, BrdfOperator::kUniqueEntries> acc{};
  for_each_node(domain, nodes, [&](double z, double w) { accumulate(acc, z, w * eval_checked(rho, z)); });
  return BrdfOperator::from_unique(acc);
}

std::array<double, 4> kernel_zh(const Kernel1D& rho, KernelDomain domain, int nodes) {
  // Unique entries 0..3 are ∫ ρ y_l0 y_00 ds = ρ_l / sqrt(4π).
  const auto u = kernel_operator(rho, domain, nodes).unique();
  const double s = std::sqrt(4 * std::numbers::pi);
  return {s * u[0], s * u[1], s * u[2], s * u[3]};
}

BrdfOperator kernel_operator_rh(const Kernel1D& rho, KernelDomain domain, int nodes) {
  return zh_operator_rh(kernel_zh(rho, domain, nodes));
}

double kernel_integral(const Kernel1D& rho, KernelDomain domain, int nodes) {
  check_nodes(nodes);
  if (!rho) fail("kernel_integral: empty kernel function");
  double s = 0;
  for_each_node(domain, nodes, [&](double z, double w) { s += w * eval_checked(rho, z); });
  return 2 * std::numbers::pi * s;
}

Kernel1D normalize_kernel(Kernel1D rho, KernelDomain domain, int nodes) {
  const double total = kernel_integral(rho, domain, nodes);
  if (!std::isfinite(total) || !(total > 0))
    fail("cannot normalise a kernel whose integral is " + std::to_string(total));
  const double inv = 1 / total;
  if (domain == KernelDomain::kHemisphere)
    return [rho = std::move(rho), inv](double z) { return z < 0 ? 0.0 : inv * rho(z); };
  return [rho = std::move(rho), inv](double z) { return inv * rho(z); };
}

// ---- tables -------------------------------------------------------------------

double KernelTable::z_at(std::size_t k) const {
  const double z0 = domain == KernelDomain::kSphere ? -1.0 : 0.0;
  if (values.size() < 2) return z0;
  return z0 + (1 - z0) * static_cast<double>(k) / static_cast<double>(values.size() - 1);
}

double KernelTable::operator()(double z) const {
  const double z0 = domain == KernelDomain::kSphere ? -1.0 : 0.0;
  const std::size_t n = values.size();
  if (n < 2 || !(z >= z0) || !(z <= 1)) return 0.0;
  const double t = (z - z0) / (1 - z0) * static_cast<double>(n - 1);
  std::size_t k = static_cast<std::size_t>(t);
  if (k > n - 2) k = n - 2;
  const double f = t - static_cast<double>(k);
  return values[k] + (values[k + 1] - values[k]) * f;
}

void validate_kernel_table(const KernelTable& table, const std::string& name) {
  if (table.values.empty()) fail(name, "kernel table is empty");
  if (table.values.size() < 2) fail(name, "kernel table needs at least 2 samples");
  for (std::size_t k = 0; k < table.values.size(); ++k) {
    const double v = table.values[k];
    if (!std::isfinite(v))
      fail(name, "kernel sample " + std::to_string(k) + " is not finite");
    if (v < 0)
      fail(name, "kernel sample " + std::to_string(k) + " is negative (" + std::to_string(v) + ")");
  }
}

BrdfOperator kernel_operator(const KernelTable& table) {
  validate_kernel_table(table);
  // The interpolant is linear on each segment and q_u has degree <= 6: a 4-node
  // Gauss-Legendre rule per segment (exact to degree 7) integrates it exactly.
  const auto& g = detail::gauss_legendre(4);
  std::array<double, BrdfOperator::kUniqueEntries> acc{};
  const std::size_t n = table.values.size();
  for (std::size_t k = 0; k + 1 < n; ++k) {
    const double a = table.z_at(k), b = table.z_at(k + 1), h = b - a;
    const double va = table.values[k], vb = table.values[k + 1];
    for (int q = 0; q < 4; ++q) {
      const double t = 0.5 * (g.x[q] + 1);
      accumulate(acc, a + h * t, 0.5 * h * g.w[q] * (va + (vb - va) * t));
    }
  }
  return BrdfOperator::from_unique(acc);
}

double kernel_integral(const KernelTable& table) {
  validate_kernel_table(table);
  const std::size_t n = table.values.size();
  const double h = table.z_at(1) - table.z_at(0);
  double s = 0;
  for (std::size_t k = 0; k + 1 < n; ++k) s += 0.5 * h * (table.values[k] + table.values[k + 1]);
  return 2 * std::numbers::pi * s;
}

KernelTable normalize_kernel(const KernelTable& table) {
  const double total = kernel_integral(table);
  if (!(total > 0)) fail("kernel table", "cannot normalise a kernel whose integral is 0");
  KernelTable out = table;
  for (double& v : out.values) v /= total;
  return out;
}

}  // namespace zhskin
