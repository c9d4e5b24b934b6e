// The shading modes sh, lights and hybrid (zhskin/runtime/lit_shading.hpp) on a procedural case with a
// known answer: one vertex under a map made of a band-1 sky (exact in order-4 SH) and a 0.6°
// sun, with and without a cone occluder. The truth is the sum over every texel of the map of
// L V ρ Ω with the exact visibility (independent of the SH, the prefilter and the lights).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "env_maps.hpp"
#include "test_support.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/lit_shading.hpp"
#include "zhskin/runtime/skinning.hpp"

using namespace zhskin;

namespace {

constexpr double kPi = 3.14159265358979323846;

const Vec3 kNormal = Vec3(0.2, 0.9, 0.3).normalized();
const Vec3 kSun = Vec3(0.55, 0.7, -0.45).normalized();
// The eye for which the reflection axis about n is 3° from the sun: ω_o = 2(n·r)n - r.
const Vec3 kEye = [] {
  const Vec3 r = Eigen::AngleAxisd(3 * 3.14159265358979323846 / 180, kNormal.cross(kSun).normalized()) * kSun;
  return Vec3(4.0 * (2 * kNormal.dot(r) * kNormal - r));
}();
const double kSunRadius = 0.6 * kPi / 180;

Eigen::Vector3d sky(const Vec3& s) { return Eigen::Vector3d(0.5 + 0.3 * s.y(), 0.6 + 0.2 * s.y() + 0.1 * s.x(), 0.9 - 0.1 * s.z()); }

EnvironmentMap test_map(int w = 1024) {
  return test::map_from(w, [](const Vec3& s) {
    return s.dot(kSun) > std::cos(kSunRadius) ? Eigen::Vector3d(3e4, 2.8e4, 2.4e4) : sky(s);
  });
}

// A one-vertex mesh at the origin with frame F = frame_from_z(n).
SkinnedMesh one_vertex(const Mat3& F) {
  SkinnedMesh m;
  m.resize(1);
  m.px[0] = m.py[0] = m.pz[0] = 0;
  m.tx[0] = float(F(0, 0)), m.ty[0] = float(F(1, 0)), m.tz[0] = float(F(2, 0));
  m.bx[0] = float(F(0, 1)), m.by[0] = float(F(1, 1)), m.bz[0] = float(F(2, 1));
  m.nx[0] = float(F(0, 2)), m.ny[0] = float(F(1, 2)), m.nz[0] = float(F(2, 2));
  return m;
}

using Visibility = std::function<double(const Vec3&)>;  // world direction -> V

// Σ_texels L V ρ(s·a) Ω (+ translucency's back τ Σ L max(0, -s·n)/π): the truth. horizon =
// false sums V ρ below the tangent plane too (for a band-limited ṽ, which rings there).
Eigen::Vector3d texel_truth(const EnvironmentMap& m, const Visibility& V, const LitKernel& k, const Vec3& a,
                            const Vec3& n, bool horizon = true) {
  Eigen::Vector3d acc = Eigen::Vector3d::Zero();
  for (int y = 0; y < m.height; ++y) {
    const double om = equirect_texel_solid_angle(y, m.width, m.height);
    for (int x = 0; x < m.width; ++x) {
      const Vec3 s = equirect_direction((x + 0.5) / m.width, (y + 0.5) / m.height);
      double w = s.dot(n) > 0 || !horizon ? V(s) * k.rho(s.dot(a)) : 0.0;
      if (k.translucency()) w += k.brdf.tau * std::max(0.0, -s.dot(n)) / kPi;
      acc += om * w * m.texel(x, y).cast<double>();
    }
  }
  return acc;
}

// Σ_texels ρ(s·a) L Ω: the prefiltered map by quadrature (no horizon).
Eigen::Vector3d texel_prefilter(const EnvironmentMap& m, const Kernel1D& rho, const Vec3& a) {
  Eigen::Vector3d acc = Eigen::Vector3d::Zero();
  for (int y = 0; y < m.height; ++y) {
    const double om = equirect_texel_solid_angle(y, m.width, m.height);
    for (int x = 0; x < m.width; ++x)
      acc += om * rho(equirect_direction((x + 0.5) / m.width, (y + 0.5) / m.height).dot(a)) * m.texel(x, y).cast<double>();
  }
  return acc;
}

// The SH projection of V in frame F (coefficients of V(F s_local)).
ShVector project_visibility(const Visibility& V, const Mat3& F) {
  return sh_project([&](const Vec3& l) { return V(F * l); }, 1 << 18);
}

double rel(const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return (a - b).norm() / b.norm(); }

struct Fixture {
  EnvironmentMap map = test_map();
  LitEnvironment env = lit_environment(map, {.lights = 1});
  Mat3 F = frame_from_z(kNormal);
  SkinnedMesh mesh = one_vertex(F);
  std::vector<LitKernel> kernels = {lit_kernel(diffuse_brdf()), lit_kernel(phong_brdf(8)), lit_kernel(phong_brdf(32)),
                                    lit_kernel(phong_brdf(128)), lit_kernel(translucency_brdf(0.4))};
  Fixture() {
    for (const LitKernel& k : kernels) add_prefiltered(env, k);
  }
  Eigen::Vector3d shade(const std::vector<float>& vis, const LitKernel& k, LightingMode mode,
                        const std::vector<float>& light_vis = {}) const {
    return shade_lit_mesh(mesh, vis, env, kEye, k, mode, light_vis)[0].cast<double>();
  }
  Vec3 axis(const LitKernel& k) const { return lit_axis(k.brdf, kNormal, Vec3::Zero(), kEye); }
};

const Fixture& fixture() {
  static const Fixture f;
  return f;
}

std::vector<float> as_floats(const ShVector& v) {
  std::vector<float> out(kShCoeffs);
  for (int i = 0; i < kShCoeffs; ++i) out[i] = float(v(i));
  return out;
}

}  // namespace

TEST(LitShading, TheSunIsTheMapsDominantLight) {
  const Fixture& f = fixture();
  ASSERT_EQ(f.env.lights.size(), 1u);
  EXPECT_GT(f.env.lights[0].direction.dot(kSun), std::cos(0.1 * kPi / 180));
  EXPECT_GT(f.env.lights[0].share, 0.5);
  EXPECT_NEAR(kSun.dot(f.axis(f.kernels[2])), std::cos(3 * kPi / 180), 1e-9);  // the Phong lobe sees it
}

// No occluder: lights and hybrid against the texel truth for every kernel; sh, whose order-4
// lighting cannot hold the sun, far off for the glossy ones. lights mode errs by exactly the
// order-4 truncation of the hemisphere against the sky, ∫ρ (H̃ - H) L_sky (the light term is
// exact): checked to 1e-3 of the shade.
TEST(LitShading, UnshadowedModesMatchTheTruth) {
  const Fixture& f = fixture();
  const Visibility open = [](const Vec3&) { return 1.0; };
  const ShVector h = unoccluded_hemisphere_sh();
  const Visibility ht = [&](const Vec3& s) { return sh_reconstruct(h, f.F.transpose() * s); };
  for (const LitKernel& k : f.kernels) {
    SCOPED_TRACE(k.name + (k.translucency() ? " (translucency)" : ""));
    const Eigen::Vector3d truth = texel_truth(f.map, open, k, f.axis(k), kNormal);
    const Eigen::Vector3d sh_err =
        texel_truth(f.env.residual, ht, k, f.axis(k), kNormal, false) - texel_truth(f.env.residual, open, k, f.axis(k), kNormal);
    const Eigen::Vector3d lights = f.shade({}, k, LightingMode::lights);
    EXPECT_LT((lights - truth - sh_err).norm(), 1e-3 * truth.norm());
    const double e_sh = rel(f.shade({}, k, LightingMode::sh), truth);
    const double e_lights = rel(lights, truth);
    const double e_hybrid = rel(f.shade({}, k, LightingMode::hybrid), truth);
    EXPECT_LT(e_lights, 2e-2);
    EXPECT_LT(e_hybrid, 2e-2);
    if (k.brdf.mode == BrdfMode::kPhong && k.brdf.alpha >= 32) {
      EXPECT_GT(e_sh, 0.1);
    }
    RecordProperty("errors_" + k.name, std::to_string(e_sh) + " " + std::to_string(e_lights) + " " + std::to_string(e_hybrid));
  }
}

// A cone occluder of 40° about b, with the sun outside it (lit) or inside it (shadowed). With the
// light's visibility given exactly (a ray), lights mode errs by exactly the SH truncation of the
// visibility against the sky, ∫ρ (ṽ - V) L_sky: the light term is exact. lights_shvis differs
// from it by exactly (V_sh - V) E ρ. hybrid is P ⊙ clamp(S(ṽ)/S(1)) + V E ρ with P checked by
// quadrature of the residual map.
TEST(LitShading, ShadowedModesDecomposeAsStated) {
  const Fixture& f = fixture();
  for (const bool sun_hidden : {false, true}) {
    SCOPED_TRACE(sun_hidden ? "sun behind the occluder" : "sun lit");
    const Vec3 b = sun_hidden ? Vec3(kSun + 0.3 * kNormal).normalized() : Vec3(kNormal.cross(kSun) + 0.5 * kNormal).normalized();
    const Visibility V = [&](const Vec3& s) { return s.dot(kNormal) > 0 && s.dot(b) < std::cos(40 * kPi / 180) ? 1.0 : 0.0; };
    ASSERT_EQ(V(kSun), sun_hidden ? 0.0 : 1.0);
    const ShVector v = project_visibility(V, f.F);
    const std::vector<float> vis = as_floats(v), ray = {float(V(kSun))};
    const Visibility vt = [&](const Vec3& s) { return sh_reconstruct(v, f.F.transpose() * s); };  // ṽ
    for (const LitKernel& k : f.kernels) {
      SCOPED_TRACE(k.name + (k.translucency() ? " (translucency)" : ""));
      const Vec3 a = f.axis(k);
      const Eigen::Vector3d truth = texel_truth(f.map, V, k, a, kNormal);
      // ∫ρ (ṽ - V) L over the sky alone (the sun's texels carry the fill, which is the sky there).
      const Eigen::Vector3d sh_err = texel_truth(f.env.residual, vt, k, a, kNormal, false) - texel_truth(f.env.residual, V, k, a, kNormal);
      const Eigen::Vector3d lights = f.shade(vis, k, LightingMode::lights, ray);
      EXPECT_LT((lights - truth - sh_err).norm(), 1e-3 * lights.norm())
          << "lights " << lights.transpose() << " truth " << truth.transpose() << " sh_err " << sh_err.transpose();
      // The SH visibility at the light, instead of the ray.
      const double vsh = sh_visibility_at(v, f.F, f.env.lights[0].direction);
      const double direct = std::clamp(sh_reconstruct(v, f.F.transpose() * f.env.lights[0].direction), 0.0, 1.0);
      EXPECT_NEAR(vsh, direct, 1e-12);
      const Eigen::Vector3d light_term = light_front(f.env.lights[0], k, a, kNormal);
      const Eigen::Vector3d lights_sh = f.shade(vis, k, LightingMode::lights);
      EXPECT_LT((lights_sh - lights - (vsh - V(kSun)) * light_term).norm(), 1e-5 * (lights.norm() + light_term.norm()));
      // hybrid, piece by piece: P by quadrature of the residual map, S from the runtime.
      const Eigen::Vector3d P = texel_prefilter(f.env.residual, k.rho, a);
      const Eigen::Vector3d s = shade_vertex_sh(f.F, Vec3::Zero(), kEye, v, f.env.residual_sh, k.front_brdf());
      ShVector one = ShVector::Zero();
      one(0) = std::sqrt(4 * kPi);
      const Eigen::Vector3d u = shade_vertex_sh(f.F, Vec3::Zero(), kEye, one, f.env.residual_sh, k.front_brdf());
      Eigen::Vector3d want = P.cwiseProduct(hybrid_ratio(s, u)) + V(kSun) * light_term;
      if (k.translucency()) {
        want += k.brdf.tau * texel_prefilter(f.env.residual, k.rho, -kNormal) + light_back(f.env.lights[0], k, kNormal);
      }
      const Eigen::Vector3d hybrid = f.shade(vis, k, LightingMode::hybrid, ray);
      EXPECT_LT(rel(hybrid, want), 1e-2);
      // And what the modes are for: with the sun lit, both beat sh for the glossy kernels.
      if (!sun_hidden && k.brdf.mode == BrdfMode::kPhong && k.brdf.alpha >= 32) {
        const double e_sh = rel(f.shade(vis, k, LightingMode::sh), truth);
        EXPECT_LT(rel(lights, truth), 0.5 * e_sh);
        EXPECT_LT(rel(hybrid, truth), 0.5 * e_sh);
      }
    }
  }
}

// The environment turned by R shades a vertex turned by R (frame, position, eye) the same.
TEST(LitShading, RotatingTheMapMovesEverythingWithIt) {
  const Fixture& f = fixture();
  const Mat3 R = Eigen::AngleAxisd(1.1, Vec3(0.3, -1, 0.5).normalized()).toRotationMatrix();
  const LitEnvironment turned = rotate_lit_environment(f.env, R);
  const SkinnedMesh mesh = one_vertex(R * f.F);
  const ShVector v = project_visibility([](const Vec3& s) { return s.dot(kNormal) > 0 && s.x() < 0.3 ? 1.0 : 0.0; }, f.F);
  const std::vector<float> vis = as_floats(v);  // in the vertex frame: unchanged by the turn
  for (const LitKernel& k : f.kernels)
    for (LightingMode m : {LightingMode::sh, LightingMode::lights, LightingMode::hybrid}) {
      const Eigen::Vector3d a = f.shade(vis, k, m);
      const Eigen::Vector3d b = shade_lit_mesh(mesh, vis, turned, R * kEye, k, m)[0].cast<double>();
      EXPECT_LT(rel(b, a), 1e-4) << k.name << " " << lighting_mode_name(m);
    }
}

TEST(LitShading, NamesAndBadInput) {
  for (LightingMode m : {LightingMode::sh, LightingMode::lights, LightingMode::hybrid})
    EXPECT_EQ(parse_lighting_mode(lighting_mode_name(m)), m);
  EXPECT_NE(test::expect_error([] { parse_lighting_mode("lots"); }).find("expected sh, lights or hybrid"), std::string::npos);
  const Brdf table = kernel_brdf(KernelTable{KernelDomain::kHemisphere, {0.0, 0.2, 0.3}}, BrdfAxis::kReflection, "t");
  EXPECT_NE(test::expect_error([&] { lit_kernel(table); }).find("needs its kernel function"), std::string::npos);
  const Fixture& f = fixture();
  EXPECT_NE(test::expect_error([&] { f.shade(std::vector<float>(5), f.kernels[0], LightingMode::lights); }).find("SH values"),
            std::string::npos);
  EXPECT_NE(test::expect_error([&] { f.shade({}, f.kernels[0], LightingMode::lights, {1, 1}); }).find("light visibilities"),
            std::string::npos);
  const LitKernel other = lit_kernel(phong_brdf(3));
  EXPECT_NE(test::expect_error([&] { f.shade({}, other, LightingMode::hybrid); }).find("no prefiltered residual for kernel 'phong:3'"),
            std::string::npos);
  EXPECT_EQ(hybrid_ratio(Eigen::Vector3d(2, -1, 0.5), Eigen::Vector3d(1, 1, 1)), Eigen::Vector3d(1, 0, 0.5));
  EXPECT_EQ(hybrid_ratio(Eigen::Vector3d(0.2, 0.2, 0.2), Eigen::Vector3d(0, 0, 0)), Eigen::Vector3d(1, 1, 1));
}
