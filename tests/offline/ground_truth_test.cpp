// The ground-truth integrator (zhskin/offline/eval.hpp) against closed forms on the procedural tube,
// against the bake's cosine-weighted visibility, and its noise as the ray count grows.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/eval.hpp"
#include "zhskin/offline/raycast.hpp"
#include "zhskin/runtime/shade_reference.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;

namespace {

constexpr double kPi = 3.14159265358979323846;

struct Posed {
  Tube tube = make_bending_tube();
  SkinnedMesh mesh;
  RayScene scene;
  explicit Posed(double t) {
    const Pose pose = t < 0 ? rest_pose(tube.character) : sample_clip(tube.character, tube.character.clips[0], t);
    Skinner(tube.character).skin_pose(pose, mesh);
    scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, tube.character.triangles);
  }
};

EnvironmentMap constant_map(float c) {
  EnvironmentMap m;
  m.width = 16, m.height = 8;
  m.rgb.assign(std::size_t(16 * 8 * 3), c);
  return m;
}

Kernel1D exp16() {
  return normalize_kernel([](double z) { return std::exp(16 * (z - 1)); }, KernelDomain::kHemisphere, 256);
}

std::vector<TruthKernel> kernels() {
  return {phong_truth(1, BrdfAxis::kNormal), phong_truth(8), phong_truth(32), phong_truth(128),
          kernel_truth("exp_16", exp16()), translucency_truth(0.5)};
}

// Band-limited lighting: a disc light plus a dim constant.
ShLighting test_lighting() {
  return disc_light(Vec3(0.3, -0.5, 0.8).normalized(), 0.6, Eigen::Vector3d(2.0, 1.0, 0.5)) +
         constant_lighting(Eigen::Vector3d(0.2, 0.3, 0.4));
}

}  // namespace

// An unoccluded convex vertex (the tip at rest) with the eye straight above (r = n): under a
// constant environment 1 every normalised kernel shades to its integral, 1 (translucency:
// front 1 + τ·1). Phong sampling is exact (weight 1 for every sample); the tabulated kernel
// is unbiased, within 4 standard errors.
TEST(GroundTruth, ConstantEnvironmentShadesToKernelIntegral) {
  Posed s(-1);
  const int tip = s.tube.top_centre();
  const Vec3 eye = s.mesh.position(tip).cast<double>() + Vec3(0, 0, 5);
  const auto K = kernels();
  const ShLighting L = constant_lighting(Eigen::Vector3d::Ones());
  const EnvironmentMap env = constant_map(1.0f);
  TruthSettings ts;
  ts.rays = 512;
  ts.offset = 1e-5f;
  const TruthFrame gt = ground_truth(s.mesh, s.scene, eye, K, &L, &env, ts);
  for (std::size_t k = 0; k < K.size(); ++k) {
    const double expect = K[k].translucency ? 1.5 : 1.0;
    for (int c = 0; c < 3; ++c) {
      const double sd = std::sqrt(gt.sh_var[k][tip][c]);
      EXPECT_NEAR(gt.sh[k][tip][c], expect, 4 * sd + 1e-5) << K[k].name;
      EXPECT_NEAR(gt.env[k][tip][c], expect, 4 * std::sqrt(gt.env_var[k][tip][c]) + 1e-5) << K[k].name;
      if (K[k].phong_alpha >= 0 && !K[k].rho && !K[k].translucency)
        EXPECT_NEAR(gt.sh[k][tip][c], 1.0, 1e-6) << K[k].name;  // exact sampling: every weight is 1
    }
  }
}

// Under band-limited SH lighting the unoccluded tip (r = n) integrates ρ·L̃ over the
// hemisphere exactly; since ρ = 0 below it, that is (M_ρ √(4π) e_0)·L̃*: the reference shading
// (closed-form operator) with visibility ≡ 1 (one ZH lobe g_0 = √(4π)).
TEST(GroundTruth, UnoccludedVertexMatchesClosedFormUnderShLighting) {
  Posed s(-1);
  const int tip = s.tube.top_centre();
  const Vec3 pos = s.mesh.position(tip).cast<double>();
  const Vec3 eye = pos + Vec3(0, 0, 5);
  const auto K = kernels();
  const ShLighting L = test_lighting();
  TruthSettings ts;
  ts.rays = 4096;
  ts.offset = 1e-5f;
  const TruthFrame gt = ground_truth(s.mesh, s.scene, eye, K, &L, nullptr, ts);
  EXPECT_TRUE(gt.env[0].empty());
  ZhLobe one;
  one.axis = Vec3::UnitZ();
  one.g = Eigen::Vector4d(std::sqrt(4 * kPi), 0, 0, 0);
  const std::vector<Brdf> brdfs = {diffuse_brdf(), phong_brdf(8), phong_brdf(32), phong_brdf(128),
                                   kernel_brdf(kernel_operator(exp16(), KernelDomain::kHemisphere, 256),
                                               BrdfAxis::kReflection, "exp16"),
                                   translucency_brdf(0.5)};
  const Mat3 F = s.mesh.frame(tip).cast<double>();
  for (std::size_t k = 0; k < K.size(); ++k) {
    const Eigen::Vector3d ref = shade_vertex(F, pos, eye, std::span<const ZhLobe>(&one, 1), L, brdfs[k]);
    for (int c = 0; c < 3; ++c) {
      const double sd = std::sqrt(gt.sh_var[k][tip][c]);
      EXPECT_NEAR(gt.sh[k][tip][c], ref(c), 4 * sd + 1e-4 * std::abs(ref(c))) << K[k].name << " channel " << c;
    }
  }
}

// At a bent pose, diffuse ground truth under SH lighting equals ∫ (cos/π) V L̃ ds =
// (1/π) v^cos · D(Fᵀ) L exactly for the true V; the bake's v^cos estimates it with its own
// 512 traced rays. Agreement within the two Monte Carlo errors, and far from the
// unshadowed answer (so occlusion is really seen).
TEST(GroundTruth, AgreesWithBakeOnTrainingFrames) {
  Tube tube = make_bending_tube();
  BakeSettings bs;
  bs.frames = 4;
  bs.rays = 1024;
  const Bake bake = bake_visibility(tube.character, bs).bake;
  const std::size_t f = 3, nv = bake.vertex_count();
  SkinnedMesh mesh;
  Skinner(bake.character).skin_pose(bake.pose(f), mesh);
  RayScene scene;
  scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, bake.character.triangles);
  const ShLighting L = test_lighting();
  const std::vector<TruthKernel> K = {phong_truth(1, BrdfAxis::kNormal)};
  TruthSettings ts;
  ts.rays = 2048;
  ts.offset = float(bs.offset_fraction * bounding_box(bake.character.rest_positions).diagonal());
  const TruthFrame gt = ground_truth(mesh, scene, Vec3(0, -5, 1), K, &L, nullptr, ts);
  double num = 0, num_free = 0, den = 0, var = 0;
  const ShVector hemi_cos = sh_project([](const Vec3& s) { return std::max(0.0, s.z()); }, 1 << 16);
  for (std::size_t p = 0; p < nv; ++p) {
    const Mat3 F = mesh.frame(p).cast<double>();
    const ShLighting LF = rotate_lighting(L, F.transpose());
    ShVector vc;
    for (int i = 0; i < kShCoeffs; ++i) vc(i) = bake.vis_cos(f, p)[i];
    const Eigen::Vector3d bake_shade = LF.transpose() * vc / kPi;
    const Eigen::Vector3d free_shade = LF.transpose() * hemi_cos / kPi;
    num += (gt.sh[0][p].cast<double>() - bake_shade).squaredNorm();
    num_free += (gt.sh[0][p].cast<double>() - free_shade).squaredNorm();
    den += bake_shade.squaredNorm();
    var += gt.sh_var[0][p].sum();
  }
  const double rel = std::sqrt(num / den), noise = std::sqrt(var / den), rel_free = std::sqrt(num_free / den);
  std::printf("truth vs bake: relative RMS %.4f (truth noise %.4f), unshadowed %.4f\n", rel, noise, rel_free);
  // Measured 0.0044: the variance estimate (2 %) overstates the stratified lattice's noise.
  EXPECT_LT(rel, std::min(0.015, 3 * noise)) << "ground truth noise " << noise;
  EXPECT_GT(rel_free, 5 * rel) << "the bent pose must be visibly shadowed";
}

// Noise falls with more rays: two independent runs (seeds) differ less at 1024 rays than at
// 64 (Monte Carlo: 4×; the stratified lattice does better), and the variance estimate falls too.
TEST(GroundTruth, NoiseFallsWithMoreRays) {
  Posed s(0.8);
  const ShLighting L = test_lighting();
  const std::vector<TruthKernel> K = {phong_truth(32), kernel_truth("exp_16", exp16())};
  auto spread = [&](int rays, double& var_mean) {
    TruthSettings a, b;
    a.rays = b.rays = rays;
    a.offset = b.offset = 1e-5f;
    a.seed = 11, b.seed = 12;
    const TruthFrame x = ground_truth(s.mesh, s.scene, Vec3(0, -5, 1), K, &L, nullptr, a);
    const TruthFrame y = ground_truth(s.mesh, s.scene, Vec3(0, -5, 1), K, &L, nullptr, b);
    double num = 0, den = 0, var = 0;
    for (std::size_t k = 0; k < K.size(); ++k)
      for (std::size_t p = 0; p < s.mesh.count; ++p)
        num += (x.sh[k][p] - y.sh[k][p]).cast<double>().squaredNorm(), den += x.sh[k][p].cast<double>().squaredNorm(),
            var += x.sh_var[k][p].sum();
    var_mean = var / den;
    return std::sqrt(num / den);
  };
  double v64, v1024;
  const double d64 = spread(64, v64), d1024 = spread(1024, v1024);
  std::printf("two-seed spread: %.4f at 64 rays, %.4f at 1024\n", d64, d1024);
  EXPECT_GT(d64, 0.0);
  EXPECT_LT(d1024, d64 / 3) << d64 << " -> " << d1024;
  EXPECT_LT(v1024, v64 / 8);
}

// The tabulated-CDF sampler (any kernel) agrees with exact Phong sampling when given the
// Phong kernel itself, at a shadowed pose, within their Monte Carlo errors.
TEST(GroundTruth, TabulatedKernelSamplerMatchesPhongSampler) {
  Posed s(0.8);
  const ShLighting L = test_lighting();
  const double a = 16;
  const std::vector<TruthKernel> K = {
      phong_truth(a), kernel_truth("phong16", [a](double z) { return (a + 1) / (2 * kPi) * std::pow(z, a); })};
  TruthSettings ts;
  ts.rays = 1024;
  ts.offset = 1e-5f;
  const TruthFrame gt = ground_truth(s.mesh, s.scene, Vec3(0, -5, 1), K, &L, nullptr, ts);
  double num = 0, den = 0, var = 0;
  for (std::size_t p = 0; p < s.mesh.count; ++p) {
    num += (gt.sh[0][p] - gt.sh[1][p]).cast<double>().squaredNorm();
    den += gt.sh[0][p].cast<double>().squaredNorm();
    var += (gt.sh_var[0][p] + gt.sh_var[1][p]).cast<double>().sum();
  }
  EXPECT_LT(std::sqrt(num / den), 3 * std::sqrt(var / den) + 1e-3);
}

// The full map with a small, very bright "sun" (multiple importance sampling of kernel and
// map): the unoccluded tip (r = n) against a dense deterministic quadrature of
// ∫ ρ(z) L(s) ds over the hemisphere (2000 × 2000 midpoint cells in z and φ).
TEST(GroundTruth, EnvironmentMapMatchesQuadratureWithSun) {
  Posed s(-1);
  const int tip = s.tube.top_centre();
  const Vec3 eye = s.mesh.position(tip).cast<double>() + Vec3(0, 0, 5);
  EnvironmentMap env;
  env.width = 64, env.height = 32;
  for (int y = 0; y < env.height; ++y)
    for (int x = 0; x < env.width; ++x) {
      // one sun about 50° off +z (world), one 4° off it (in the narrow lobes)
      const bool sun = ((x == 56 || x == 57) && (y == 9 || y == 10)) || ((x == 62 || x == 63) && (y == 15 || y == 16));
      const float base = 0.2f + 0.6f * float(y) / env.height;
      env.rgb.insert(env.rgb.end(), {sun ? 500.0f : base, sun ? 400.0f : base, base});
    }
  const std::vector<TruthKernel> K = {phong_truth(1, BrdfAxis::kNormal), phong_truth(8),
                                      kernel_truth("exp_16", exp16())};
  TruthSettings ts;
  ts.rays = 1024;
  ts.offset = 1e-5f;
  const TruthFrame gt = ground_truth(s.mesh, s.scene, eye, K, nullptr, &env, ts);
  const Mat3 T = frame_from_z(s.mesh.normal(tip).cast<double>());
  const Kernel1D e16 = exp16();
  const std::vector<Kernel1D> rho = {[](double z) { return z / kPi; },
                                     [](double z) { return 9 / (2 * kPi) * std::pow(z, 8); }, e16};
  const int nz = 2000, nphi = 2000;
  for (std::size_t k = 0; k < K.size(); ++k) {
    Eigen::Vector3d q = Eigen::Vector3d::Zero();
    for (int i = 0; i < nz; ++i) {
      const double z = (i + 0.5) / nz, st = std::sqrt(1 - z * z), r = rho[k](z);
      for (int j = 0; j < nphi; ++j) {
        const double ph = 2 * kPi * (j + 0.5) / nphi;
        q += r * sample_environment(env, T * Vec3(st * std::cos(ph), st * std::sin(ph), z)).cast<double>();
      }
    }
    q *= 2 * kPi / (double(nz) * nphi);
    EXPECT_GT(q(0), 2 * q(2)) << "the suns must be in the lobe";
    for (int c = 0; c < 3; ++c)
      EXPECT_NEAR(gt.env[k][tip][c], q(c), 4 * std::sqrt(gt.env_var[k][tip][c]) + 2e-3 * q(c)) << K[k].name << " " << c;
  }
}

TEST(GroundTruth, RejectsBadSettings) {
  Posed s(-1);
  const ShLighting L = test_lighting();
  const auto K = kernels();
  TruthSettings ts;
  ts.rays = 8;
  EXPECT_THROW(ground_truth(s.mesh, s.scene, Vec3(0, 0, 5), K, &L, nullptr, ts), Error);
  ts.rays = 64;
  EXPECT_THROW(ground_truth(s.mesh, s.scene, Vec3(0, 0, 5), K, nullptr, nullptr, ts), Error);
}
