// Light extraction (zhskin/runtime/lights.hpp): a disc sun on a constant sky comes out exactly (its
// power against the texel sum and the cap's closed form, the residual the sky), power is
// conserved, the brightest light comes first, growth stops at the solid-angle cap, a light
// over a pole is one light, the pieces, rotation, and bad input.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "env_maps.hpp"
#include "test_support.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/lights.hpp"

using namespace zhskin;

namespace {

constexpr double kPi = 3.14159265358979323846;

double omega(const EnvironmentMap& m, int y) { return equirect_texel_solid_angle(y, m.width, m.height); }

struct Disc {
  Vec3 d;
  double radius;
  Eigen::Vector3d radiance;
};

// sky(s) everywhere, the disc's radiance instead inside each disc (texel centres).
EnvironmentMap map_with(int w, const std::function<Eigen::Vector3d(const Vec3&)>& sky, const std::vector<Disc>& discs) {
  return test::map_from(w, [&](const Vec3& s) {
    Eigen::Vector3d c = sky(s);
    for (const Disc& d : discs)
      if (s.dot(d.d) > std::cos(d.radius)) c = d.radiance;
    return c;
  });
}

Eigen::Vector3d power_of(const EnvironmentMap& m) { return test::map_power(m); }

const Eigen::Vector3d kSky(0.5, 0.6, 0.8);
Eigen::Vector3d constant_sky(const Vec3&) { return kSky; }

}  // namespace

TEST(Lights, DiscSunOnConstantSkyComesOutExactly) {
  const Vec3 d = Vec3(0.4, 0.6, -0.7).normalized();
  const double r = 2.0 * kPi / 180;
  const Eigen::Vector3d sun(1000, 900, 700);
  const EnvironmentMap m = map_with(512, constant_sky, {{d, r, sun}});
  const LightExtraction x = extract_lights(m, {.lights = 1});
  ASSERT_EQ(x.lights.size(), 1u);
  const EnvironmentLight& L = x.lights[0];
  // Its power is Σ (sun - sky) Ω over the disc's texels, summed here independently ...
  Eigen::Vector3d want = Eigen::Vector3d::Zero();
  double area = 0;
  for (int y = 0; y < m.height; ++y)
    for (int xx = 0; xx < m.width; ++xx)
      if (equirect_direction((xx + 0.5) / m.width, (y + 0.5) / m.height).dot(d) > std::cos(r))
        want += omega(m, y) * (sun - kSky), area += omega(m, y);
  EXPECT_LT((L.power - want).norm() / want.norm(), 1e-5);
  EXPECT_NEAR(L.solid_angle, area, 1e-9);
  // ... and the cap's closed form (sun - sky) 2π (1 - cos r) up to the rim rasterised in 0.7°
  // texels (2° disc: 4 % measured).
  const Eigen::Vector3d cap = (sun - kSky) * 2 * kPi * (1 - std::cos(r));
  EXPECT_LT((L.power - cap).norm() / cap.norm(), 0.06);
  EXPECT_LT(std::acos(std::min(1.0, L.direction.dot(d))), 0.1 * kPi / 180);
  EXPECT_NEAR(L.radius, r, 0.1 * r);
  EXPECT_NEAR(L.peak, luminance(sun), 1e-2);
  EXPECT_NEAR(L.share, luminance(want) / luminance(power_of(m)), 1e-6);
  // The residual is the sky, everywhere (the fill is the sky bordering the disc).
  for (std::size_t t = 0; t < x.residual.rgb.size(); ++t) ASSERT_NEAR(x.residual.rgb[t], kSky[t % 3], 1e-6) << t;
}

TEST(Lights, PowerIsConservedAndTheBrightestComesFirst) {
  const auto sky = [](const Vec3& s) { return Eigen::Vector3d(0.3 + 0.2 * s.y(), 0.4 + 0.1 * s.x(), 0.5 + 0.3 * s.y() * s.y()); };
  const std::vector<Disc> discs = {{Vec3(1, 0.2, 0).normalized(), 0.02, Eigen::Vector3d(50, 40, 30)},
                                   {Vec3(-0.3, 0.5, 0.8).normalized(), 0.01, Eigen::Vector3d(300, 300, 250)}};
  const EnvironmentMap m = map_with(256, sky, discs);
  const LightExtraction x = extract_lights(m, {.lights = 2});
  ASSERT_EQ(x.lights.size(), 2u);
  EXPECT_GT(x.lights[0].peak, x.lights[1].peak);
  EXPECT_GT(x.lights[0].direction.dot(discs[1].d), 0.999);
  EXPECT_GT(x.lights[1].direction.dot(discs[0].d), 0.999);
  const Eigen::Vector3d total = power_of(x.residual) + x.lights[0].power + x.lights[1].power;
  EXPECT_LT((total - power_of(m)).norm() / power_of(m).norm(), 1e-6);
  // Band 0 of the SH projections adds up exactly too (y_0 is constant).
  const ShLighting sum = project_environment(x.residual) + project_lights(x.lights);
  EXPECT_LT((sum.row(0) - project_environment(m).row(0)).norm() / project_environment(m).row(0).norm(), 1e-6);
  // The residual never exceeds the map.
  for (std::size_t t = 0; t < m.rgb.size(); ++t) ASSERT_LE(x.residual.rgb[t], m.rgb[t]);
}

// A uniform map: every texel passes the threshold, so the light stops at max_solid_angle and
// its fill is the map itself: a light of no power.
TEST(Lights, GrowthStopsAtTheSolidAngleCap) {
  const EnvironmentMap m = map_with(128, constant_sky, {});
  const LightExtraction x = extract_lights(m, {.lights = 1, .max_solid_angle = 0.2});
  ASSERT_EQ(x.lights.size(), 1u);
  EXPECT_LE(x.lights[0].solid_angle, 0.2);
  EXPECT_GT(x.lights[0].solid_angle, 0.2 - 2 * omega(m, m.height / 2));
  EXPECT_LT(x.lights[0].power.norm(), 1e-6);
}

TEST(Lights, ALightOverThePoleIsOneLight) {
  const EnvironmentMap m = map_with(256, constant_sky, {{Vec3::UnitY(), 3 * kPi / 180, Eigen::Vector3d(100, 100, 100)}});
  const LightExtraction x = extract_lights(m, {.lights = 2});
  ASSERT_GE(x.lights.size(), 1u);
  EXPECT_GT(x.lights[0].direction.y(), 0.9999);
  double want = 0;  // Σ (100 - sky) Ω over the texels inside the cap
  for (int y = 0; y < m.height; ++y)
    for (int xx = 0; xx < m.width; ++xx)
      if (equirect_direction((xx + 0.5) / m.width, (y + 0.5) / m.height).y() > std::cos(3 * kPi / 180))
        want += omega(m, y) * (100 - luminance(kSky));
  EXPECT_NEAR(x.lights[0].share, want / luminance(power_of(m)), 1e-6);
  if (x.lights.size() > 1) {
    EXPECT_LT(x.lights[1].share, 1e-6);  // what is left is flat sky
  }
}

TEST(Lights, PiecesSumToThePowerAndRotate) {
  const Vec3 d = Vec3(0.2, 0.3, 0.9).normalized();
  const EnvironmentMap m = map_with(512, constant_sky, {{d, 4 * kPi / 180, Eigen::Vector3d(80, 60, 40)}});
  for (int pieces : {1, 4, 16, 64}) {
    const LightExtraction x = extract_lights(m, {.lights = 1, .max_samples = pieces});
    const EnvironmentLight& L = x.lights[0];
    ASSERT_GE(L.samples.size(), 1u);
    EXPECT_LE(L.samples.size(), std::size_t(pieces));
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (const LightSample& p : L.samples) {
      sum += p.power;
      EXPECT_GT(p.direction.dot(d), std::cos(5 * kPi / 180));
    }
    EXPECT_LT((sum - L.power).norm() / L.power.norm(), 1e-12);
    if (pieces == 1) {
      EXPECT_LT((L.samples[0].direction - L.direction).norm(), 1e-12);
    }
  }
  const LightExtraction x = extract_lights(m, {.lights = 1});
  const Mat3 R = Eigen::AngleAxisd(0.7, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  const std::vector<EnvironmentLight> turned = rotate_lights(x.lights, R);
  EXPECT_LT((turned[0].direction - R * x.lights[0].direction).norm(), 1e-12);
  EXPECT_LT((turned[0].samples.back().direction - R * x.lights[0].samples.back().direction).norm(), 1e-12);
}

TEST(Lights, BadInputIsAnError) {
  EnvironmentMap empty;
  EXPECT_NE(test::expect_error([&] { extract_lights(empty); }).find("empty or inconsistent"), std::string::npos);
  const EnvironmentMap m = map_with(16, constant_sky, {});
  EXPECT_NE(test::expect_error([&] { extract_lights(m, {.lights = -1}); }).find(">= 0"), std::string::npos);
  EXPECT_NE(test::expect_error([&] { extract_lights(m, {.threshold = 0}); }).find("threshold"), std::string::npos);
  EXPECT_NE(test::expect_error([&] { extract_lights(m, {.max_solid_angle = 0}); }).find("max_solid_angle"),
            std::string::npos);
  EXPECT_NE(test::expect_error([&] { extract_lights(m, {.max_samples = 0}); }).find("max_samples"), std::string::npos);
  // A black map has no light to take.
  EnvironmentMap black = m;
  std::fill(black.rgb.begin(), black.rgb.end(), 0.0f);
  EXPECT_TRUE(extract_lights(black, {.lights = 3}).lights.empty());
}
