// Shadow maps for the dominant lights (zhskin/gl/shadow_map.hpp) on the headless context
// (llvmpipe here), on a case with a known answer built in code: a box floating over a plate.
// The plate's shadowed vertices match the box's analytic shadow (a slab test along the
// light), the box's own faces are lit or back-facing, the per-vertex V agrees with the Embree
// shadow rays (light_shadows.hpp, when the offline library is built) on >= 97 % of the
// vertices, and without the bias the plate shows shadow acne (the bias is what keeps it off).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "gl_fixtures.hpp"
#include "test_support.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/gl/gl_context.hpp"
#include "zhskin/gl/shadow_map.hpp"
#ifdef ZHSKIN_TEST_HAVE_RAYS
#include "zhskin/offline/light_shadows.hpp"
#include "zhskin/runtime/skinning.hpp"
#endif

namespace zhskin::gl {
namespace {

using test::expect_error;

class ShadowMap : public test::PerTestGlContext {};

struct Scene {
  SkinnedMesh mesh;
  std::vector<std::uint32_t> triangles;
  std::size_t plate_vertices = 0;  // the plate's vertices come first
};

// A grid of (q+1)² vertices over origin + [0,1]·e1 + [0,1]·e2 with the normal n (flat).
void add_grid(Scene& s, const Eigen::Vector3f& origin, const Eigen::Vector3f& e1, const Eigen::Vector3f& e2,
              const Eigen::Vector3f& n, int q) {
  const auto base = std::uint32_t(s.mesh.count);
  s.mesh.resize(s.mesh.count + std::size_t(q + 1) * (q + 1));
  for (int b = 0; b <= q; ++b)
    for (int a = 0; a <= q; ++a) {
      const std::size_t i = base + std::size_t(b) * (q + 1) + a;
      const Eigen::Vector3f p = origin + e1 * (float(a) / q) + e2 * (float(b) / q);
      s.mesh.px[i] = p.x(), s.mesh.py[i] = p.y(), s.mesh.pz[i] = p.z();
      s.mesh.nx[i] = n.x(), s.mesh.ny[i] = n.y(), s.mesh.nz[i] = n.z();
    }
  for (int b = 0; b < q; ++b)
    for (int a = 0; a < q; ++a) {
      const std::uint32_t v = base + std::uint32_t(b * (q + 1) + a), r = std::uint32_t(q + 1);
      for (std::uint32_t k : {v, v + 1, v + r + 1, v, v + r + 1, v + r}) s.triangles.push_back(k);
    }
}

// The box [-0.5, 0.5]² × [0.5, 1.5] (z up, one flat-shaded grid per face) over the plate
// [-3, 3]² at z = 0 (60 × 60 quads, vertices every 0.1).
constexpr float kBoxLo[3] = {-0.5f, -0.5f, 0.5f}, kBoxHi[3] = {0.5f, 0.5f, 1.5f};

Scene box_over_plate() {
  Scene s;
  add_grid(s, {-3, -3, 0}, {6, 0, 0}, {0, 6, 0}, {0, 0, 1}, 60);
  s.plate_vertices = s.mesh.count;
  const Eigen::Vector3f lo(kBoxLo[0], kBoxLo[1], kBoxLo[2]), hi(kBoxHi[0], kBoxHi[1], kBoxHi[2]), d = hi - lo;
  const Eigen::Vector3f X(d.x(), 0, 0), Y(0, d.y(), 0), Z(0, 0, d.z());
  add_grid(s, lo, Y, X, {0, 0, -1}, 10);                    // bottom
  add_grid(s, lo + Z, X, Y, {0, 0, 1}, 10);                 // top
  add_grid(s, lo, X, Z, {0, -1, 0}, 10);                    // -y
  add_grid(s, lo + Y, Z, X, {0, 1, 0}, 10);                 // +y
  add_grid(s, lo, Z, Y, {-1, 0, 0}, 10);                    // -x
  add_grid(s, lo + X, Y, Z, {1, 0, 0}, 10);                 // +x
  return s;
}

std::vector<EnvironmentLight> two_lights() {
  std::vector<EnvironmentLight> L(2);
  L[0].direction = Vec3(0.3, 0.2, 1).normalized();
  L[1].direction = Vec3(-0.6, 0.15, 0.8).normalized();
  return L;
}

// Does the ray p + t ω, t > 0, meet the box? (slab test)
bool in_box_shadow(const Eigen::Vector3d& p, const Vec3& w) {
  double t0 = 1e-6, t1 = 1e300;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(w[k]) < 1e-12) {
      if (p[k] < kBoxLo[k] || p[k] > kBoxHi[k]) return false;
      continue;
    }
    double a = (kBoxLo[k] - p[k]) / w[k], b = (kBoxHi[k] - p[k]) / w[k];
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a), t1 = std::min(t1, b);
  }
  return t0 <= t1;
}

// The analytic answer for vertex i and light w: the plate's vertices are lit unless in the
// box's shadow, the box's lit unless facing away (nothing is above the box).
float analytic_visibility(const Scene& s, std::size_t i, const Vec3& w) {
  const Vec3 n = s.mesh.normal(i).cast<double>();
  if (n.dot(w) <= 0) return 0;
  if (i >= s.plate_vertices) return 1;
  return in_box_shadow(s.mesh.position(i).cast<double>(), w) ? 0.0f : 1.0f;
}

// A plate vertex within `d` of the shadow's outline (the answer changes within d).
bool near_outline(const Scene& s, std::size_t i, const Vec3& w, double d) {
  const Eigen::Vector3d p = s.mesh.position(i).cast<double>();
  const bool here = in_box_shadow(p, w);
  for (int k = 0; k < 8; ++k) {
    const double a = k * 3.14159265358979 / 4;
    if (in_box_shadow(p + d * Eigen::Vector3d(std::cos(a), std::sin(a), 0), w) != here) return true;
  }
  return false;
}

TEST_F(ShadowMap, BoxShadowOnThePlateMatchesTheAnalyticShadow) {
  const Scene s = box_over_plate();
  const auto lights = two_lights();
  ShadowMaps maps;
  std::vector<float> V;
  maps.compute(s.mesh, s.triangles, lights, V);
  ASSERT_EQ(V.size(), s.mesh.count * 2);
  for (std::size_t j = 0; j < 2; ++j) {
    const double texel = maps.texel_size[j];
    EXPECT_GT(texel, 0.0);
    EXPECT_LT(texel, 0.02);  // ~7.5 m across the map / 1024
    std::size_t shadowed = 0, away = 0, wrong_away = 0, wrong = 0;
    double dark = 0, bright = 0;
    std::size_t n_dark = 0, n_bright = 0;
    for (std::size_t i = 0; i < s.plate_vertices; ++i) {
      const float want = analytic_visibility(s, i, lights[j].direction), got = V[i * 2 + j];
      ASSERT_GE(got, 0.0f);
      ASSERT_LE(got, 1.0f);
      const bool agree = std::abs(got - want) <= 0.5f;
      wrong += !agree;
      if (want == 0) ++shadowed;
      if (near_outline(s, i, lights[j].direction, 4 * texel)) continue;
      ++away;
      wrong_away += !agree;
      (want == 0 ? dark : bright) += got;
      ++(want == 0 ? n_dark : n_bright);
    }
    // The box's shadow covers ~1 m² of the plate at these angles: > 50 vertices of 3721.
    EXPECT_GT(shadowed, 50u) << "light " << j;
    EXPECT_EQ(wrong_away, 0u) << "light " << j << ": " << wrong_away << " of " << away
                              << " plate vertices away from the outline disagree with the analytic shadow";
    EXPECT_LE(double(wrong), 0.01 * double(s.plate_vertices)) << "light " << j;
    ASSERT_GT(n_dark, 0u);
    EXPECT_LT(dark / double(n_dark), 0.01) << "light " << j << ": the umbra is not dark";
    EXPECT_GT(bright / double(n_bright), 0.99) << "light " << j << ": the lit plate is not lit";
  }
  // The box: its faces toward each light are lit, the others 0 (no ray below the tangent plane).
  std::size_t box_wrong = 0;
  for (std::size_t i = s.plate_vertices; i < s.mesh.count; ++i)
    for (std::size_t j = 0; j < 2; ++j)
      box_wrong += std::abs(V[i * 2 + j] - analytic_visibility(s, i, lights[j].direction)) > 0.5f;
  EXPECT_LE(double(box_wrong), 0.03 * double(2 * (s.mesh.count - s.plate_vertices)));
}

TEST_F(ShadowMap, WithoutTheBiasThePlateHasShadowAcne) {
  const Scene s = box_over_plate();
  const auto lights = two_lights();
  ShadowMaps unbiased({.pcf_radius = 0, .bias = 0, .slope_bias = 0, .normal_offset = 0});
  std::vector<float> V;
  unbiased.compute(s.mesh, s.triangles, lights, V);
  std::size_t acne = 0, lit = 0;
  for (std::size_t i = 0; i < s.plate_vertices; ++i)
    if (analytic_visibility(s, i, lights[0].direction) == 1) ++lit, acne += V[i * 2] < 0.5f;
  // Self-shadowing of the plate on roughly half its texels: the test above is not trivial.
  EXPECT_GT(double(acne), 0.05 * double(lit));
}

#ifdef ZHSKIN_TEST_HAVE_RAYS
TEST_F(ShadowMap, AgreesWithTheEmbreeShadowRays) {
  const Scene s = box_over_plate();
  const auto lights = two_lights();
  ShadowMaps maps;
  std::vector<float> V, R;
  maps.compute(s.mesh, s.triangles, lights, V);
  LightShadows rays;
  rays.trace(s.mesh, s.triangles, lights, R);
  ASSERT_EQ(V.size(), R.size());
  std::size_t agree = 0;
  double diff = 0;
  for (std::size_t k = 0; k < V.size(); ++k) agree += std::abs(V[k] - R[k]) <= 0.5f, diff += std::abs(V[k] - R[k]);
  std::printf("shadow map vs rays: %zu of %zu vertex-light pairs agree (%.2f %%), mean |dV| %.4f\n", agree, V.size(),
              100.0 * double(agree) / double(V.size()), diff / double(V.size()));
  EXPECT_GE(double(agree), 0.97 * double(V.size())) << agree << " of " << V.size() << " vertex-light pairs agree";
}
#endif

TEST_F(ShadowMap, LayoutIsVertexAfterVertexAndLightsBelowTheTangentPlaneAreZero) {
  const Scene s = box_over_plate();
  std::vector<EnvironmentLight> lights(3);
  lights[0].direction = Vec3(0, 0, 1);   // straight down onto the plate
  lights[1].direction = Vec3(0, 0, -1);  // from below: only the box's bottom sees it
  lights[2].direction = Vec3(1, 0, 0);   // grazing the plate: V = 0 there (n·ω = 0)
  ShadowMaps maps;
  std::vector<float> V;
  maps.compute(s.mesh, s.triangles, lights, V);
  ASSERT_EQ(V.size(), 3 * s.mesh.count);
  const std::size_t corner = 0;  // the plate's corner (-3, -3, 0): open sky
  EXPECT_EQ(V[corner * 3 + 0], 1.0f);
  EXPECT_EQ(V[corner * 3 + 1], 0.0f);
  EXPECT_EQ(V[corner * 3 + 2], 0.0f);
  const std::size_t centre = 30 * 61 + 30;  // (0, 0, 0): under the box
  EXPECT_EQ(V[centre * 3 + 0], 0.0f);
  const std::size_t bottom_centre = s.plate_vertices + 5 * 11 + 5;  // the box's bottom face, facing the plate
  EXPECT_EQ(V[bottom_centre * 3 + 1], 0.0f);  // the plate is below it
  EXPECT_EQ(V[bottom_centre * 3 + 0], 0.0f);
}

TEST_F(ShadowMap, BadInputIsAnError) {
  EXPECT_NE(expect_error([] { ShadowMaps({.resolution = 8}); }).find("resolution"), std::string::npos);
  EXPECT_NE(expect_error([] { ShadowMaps({.pcf_radius = 9}); }).find("PCF"), std::string::npos);
  EXPECT_NE(expect_error([] { ShadowMaps({.bias = -1}); }).find("bias"), std::string::npos);
  Scene s = box_over_plate();
  ShadowMaps maps;
  std::vector<float> V;
  auto tri = s.triangles;
  tri.back() = std::uint32_t(s.mesh.count);
  EXPECT_NE(expect_error([&] { maps.compute(s.mesh, tri, two_lights(), V); }).find("out of range"),
            std::string::npos);
  s.mesh.px[3] = std::nanf("");
  EXPECT_NE(expect_error([&] { maps.compute(s.mesh, s.triangles, two_lights(), V); }).find("not finite"),
            std::string::npos);
  s.mesh.nz.pop_back();
  EXPECT_NE(expect_error([&] { maps.compute(s.mesh, s.triangles, two_lights(), V); }).find("disagree"),
            std::string::npos);
}

}  // namespace
}  // namespace zhskin::gl
