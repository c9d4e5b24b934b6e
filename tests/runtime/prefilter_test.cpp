// The prefiltered environment (zhskin/runtime/prefilter.hpp) against direct quadrature over every texel
// of the full-resolution map, closed forms (a constant map, a disc about the lookup direction),
// the area-exact rebinning, the Phong chain's interpolation in α, and bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "env_maps.hpp"
#include "test_support.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/prefilter.hpp"

using namespace zhskin;

namespace {

constexpr double kPi = 3.14159265358979323846;

double texel_omega(const EnvironmentMap& m, int y) { return equirect_texel_solid_angle(y, m.width, m.height); }

// Σ ρ(s·r) L Ω over every texel of the map (the map read as piecewise constant, ρ at centres).
Eigen::Vector3d direct(const EnvironmentMap& m, const Kernel1D& rho, const Vec3& r) {
  Eigen::Vector3d acc = Eigen::Vector3d::Zero();
  for (int y = 0; y < m.height; ++y) {
    Eigen::Vector3d row = Eigen::Vector3d::Zero();
    for (int x = 0; x < m.width; ++x) {
      const Vec3 s = equirect_direction((x + 0.5) / m.width, (y + 0.5) / m.height);
      row += rho(s.dot(r)) * m.texel(x, y).cast<double>();
    }
    acc += texel_omega(m, y) * row;
  }
  return acc;
}

Eigen::Vector3d total_power(const EnvironmentMap& m) { return test::map_power(m); }

EnvironmentMap make_map(int w, const std::function<Eigen::Vector3d(const Vec3&)>& f) { return test::map_from(w, f); }

// A sky with detail at several scales: a gradient, three soft lobes, a bright 6° patch.
EnvironmentMap detailed_sky(int w) {
  const Vec3 a = Vec3(0.3, 0.8, -0.5).normalized(), b = Vec3(-0.7, 0.1, 0.7).normalized();
  const Vec3 c = Vec3(0.1, -0.9, 0.4).normalized(), d = Vec3(0.6, 0.45, 0.66).normalized();
  return make_map(w, [&](const Vec3& s) {
    const double g = 0.4 + 0.3 * s.y();
    const double l1 = 3 * std::exp(20 * (s.dot(a) - 1)), l2 = 2 * std::exp(60 * (s.dot(b) - 1));
    const double l3 = std::exp(5 * (s.dot(c) - 1)), patch = s.dot(d) > std::cos(6 * kPi / 180) ? 20.0 : 0.0;
    return Eigen::Vector3d(g + l1 + patch, g + l2 + 0.5 * patch, g + l3 + 0.2 * patch);
  });
}

std::vector<Vec3> random_directions(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g;
  std::vector<Vec3> d;
  for (int i = 0; i < n; ++i) d.push_back(Vec3(g(rng), g(rng), g(rng)).normalized());
  d.push_back(Vec3::UnitY());   // the poles, where the grid is thinnest
  d.push_back(-Vec3::UnitY());
  return d;
}

}  // namespace

TEST(Prefilter, RebinConservesPowerAndConstants) {
  const EnvironmentMap m = detailed_sky(128);
  const Eigen::Vector3d p = total_power(m);
  for (auto [w, h] : {std::pair{48, 24}, {100, 50}, {7, 3}, {256, 128}}) {
    const EnvironmentMap r = rebin_environment(m, w, h);
    EXPECT_LT((total_power(r) - p).norm() / p.norm(), 1e-6) << w << "x" << h;
  }
  const EnvironmentMap one = make_map(64, [](const Vec3&) { return Eigen::Vector3d(1, 2, 3); });
  const EnvironmentMap r = rebin_environment(one, 37, 19);
  for (float v : r.rgb) EXPECT_NEAR(v, std::round(v), 1e-5);
}

// A constant map c: P(r) = c ∫ρ ds = c for the normalised Phong kernels, everywhere.
TEST(Prefilter, ConstantMapGivesTheKernelIntegral) {
  const EnvironmentMap one = make_map(512, [](const Vec3&) { return Eigen::Vector3d(1, 0.5, 0.25); });
  for (double alpha : {0.0, 8.0, 128.0}) {
    const PrefilteredEnvironment p = prefilter_environment(one, phong_kernel(alpha), KernelDomain::kHemisphere, "p");
    for (const Vec3& r : random_directions(20, 3)) {
      const Eigen::Vector3f v = p.lookup(r);
      EXPECT_NEAR(v.x(), 1.0, 2e-3) << "alpha " << alpha;
      EXPECT_NEAR(v.z(), 0.25, 1e-3) << "alpha " << alpha;
    }
  }
}

// Against direct quadrature over all texels of the 512 x 256 map: Phong α = 1 ... 128, a
// smooth exponential kernel about r, and a kernel on the whole sphere.
TEST(Prefilter, MatchesDirectQuadrature) {
  const EnvironmentMap m = detailed_sky(512);
  struct Case {
    const char* name;
    Kernel1D rho;
    KernelDomain domain;
    double tol;  // of the largest |P| over the directions
  };
  const Kernel1D exp16 = [](double z) { return z > 0 ? std::exp(16 * (z - 1)) * 16 / (2 * kPi) : 0.0; };
  const std::vector<Case> cases = {
      {"phong_1", phong_kernel(1), KernelDomain::kHemisphere, 5e-3},
      {"phong_8", phong_kernel(8), KernelDomain::kHemisphere, 5e-3},
      {"phong_32", phong_kernel(32), KernelDomain::kHemisphere, 5e-3},
      {"phong_128", phong_kernel(128), KernelDomain::kHemisphere, 5e-3},
      {"exp_16", exp16, KernelDomain::kHemisphere, 5e-3},
      {"sphere", [](double z) { return (1 + z) * (1 + z) / (16 * kPi / 3); }, KernelDomain::kSphere, 5e-3},
  };
  for (const Case& c : cases) {
    const PrefilteredEnvironment p = prefilter_environment(m, c.rho, c.domain, c.name);
    double worst = 0, scale = 0;
    for (const Vec3& r : random_directions(60, 11)) {
      const Eigen::Vector3d want = direct(m, c.rho, r);
      worst = std::max(worst, (p.lookup(r).cast<double>() - want).cwiseAbs().maxCoeff());
      scale = std::max(scale, want.cwiseAbs().maxCoeff());
    }
    EXPECT_LT(worst / scale, c.tol) << c.name << ": " << worst << " of " << scale;
    RecordProperty(std::string("relative_error_") + c.name, std::to_string(worst / scale));
  }
}

// A disc of radiance 1 and radius β about d: P_α(d) = ∫_0^β (α+1) cos^α θ sin θ dθ = 1 - cos^{α+1} β.
TEST(Prefilter, DiscAboutTheLookupDirection) {
  const Vec3 d = Vec3(0.2, 0.5, -0.84).normalized();
  const double beta = 25 * kPi / 180;
  const EnvironmentMap m =
      make_map(768, [&](const Vec3& s) { return Eigen::Vector3d::Constant(s.dot(d) > std::cos(beta) ? 1.0 : 0.0); });
  for (double alpha : {1.0, 8.0, 32.0}) {
    const PrefilteredEnvironment p = prefilter_environment(m, phong_kernel(alpha), KernelDomain::kHemisphere, "p");
    const double want = 1 - std::pow(std::cos(beta), alpha + 1);
    EXPECT_NEAR(p.lookup(d).x(), want, 0.01 * want + 2e-3) << "alpha " << alpha;
  }
}

// The chain at a level is that level; between levels its log(α+1) mix is within 2 % of the
// prefilter at that α, measured at α = 45 and 90 (between the half-octaves 32·√2 ≈ 45.3 ... 64 ... 90.5).
TEST(Prefilter, PhongChainInterpolatesInAlpha) {
  const EnvironmentMap m = detailed_sky(128);
  const std::vector<double> alphas = {8, 11.3137, 16, 22.6274, 32, 45.2548, 64, 90.5097, 128};
  const PhongPrefilterChain chain = phong_prefilter_chain(m, alphas);
  for (const Vec3& r : random_directions(10, 5))
    EXPECT_LT((chain.lookup(32, r) - chain.levels[4].lookup(r)).norm(), 1e-6);
  for (double a : {20.0, 40.0, 77.0}) {
    const PrefilteredEnvironment exact = prefilter_environment(m, phong_kernel(a), KernelDomain::kHemisphere, "x");
    double worst = 0, scale = 0;
    for (const Vec3& r : random_directions(40, 9)) {
      worst = std::max(worst, double((chain.lookup(a, r) - exact.lookup(r)).cwiseAbs().maxCoeff()));
      scale = std::max(scale, double(exact.lookup(r).cwiseAbs().maxCoeff()));
    }
    EXPECT_LT(worst / scale, 0.02) << "alpha " << a;
  }
  EXPECT_EQ(default_phong_chain_alphas().size(), 20u);
  EXPECT_EQ(default_phong_chain_alphas().back(), 512.0);
}

TEST(Prefilter, BadInputIsAnError) {
  EnvironmentMap empty;
  EXPECT_NE(test::expect_error([&] { rebin_environment(empty, 8, 4); }).find("empty or inconsistent"), std::string::npos);
  const EnvironmentMap m = detailed_sky(32);
  EXPECT_NE(test::expect_error([&] { rebin_environment(m, 0, 4); }).find("at least 1x1"), std::string::npos);
  EXPECT_NE(test::expect_error([&] {
              prefilter_environment(m, [](double) { return 0.0; }, KernelDomain::kHemisphere, "zero");
            }).find("not positive"),
            std::string::npos);
  EXPECT_NE(test::expect_error([&] {
              prefilter_environment(m, phong_kernel(2), KernelDomain::kHemisphere, "p", {.width = 4});
            }).find("[8, 8192]"),
            std::string::npos);
  EXPECT_NE(test::expect_error([&] { phong_prefilter_chain(m, {4, 2}); }).find("ascending"), std::string::npos);
  EXPECT_NE(test::expect_error([&] { phong_kernel(-1); }).find(">= 0"), std::string::npos);
}
