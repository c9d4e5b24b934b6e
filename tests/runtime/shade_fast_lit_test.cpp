// The fast CPU path's lit modes (FastLitFrame, shade_fast.hpp) against the double reference
// shade_lit_reference (lit_shading.hpp, itself tested against quadrature in lit_shading_test):
// hybrid and lights, SH visibility at the light (hybrid_shvis) and the caller's visibility array,
// on the tube's lobe model, SH model and SH pose-code model, every BRDF the fast path takes,
// shadows on and off, rotated maps. Run once per ISA (tests/CMakeLists.txt, ZHSKIN_ISA).
//
// Tolerances:
// - on a chain level (α = 1, 8, 32: the reference is given that very level as its prefiltered
//   table) the two compute the same sums, float against double: the SH side agrees to 1e-5 of
//   the shade (shade_fast_test), the light terms' pow by a polynomial log2/exp2 to α·1e-7, the
//   lookups' texel coordinates to 1e-4 texel. Bound: 2e-4 of max(|ref_p|, 5 % of the largest).
// - between levels (α = 20) the chain mixes two levels in log(α+1): within 2 % of the exact
//   prefilter (docs/lighting.md §3, prefilter_test), so fast - ref <= 2 % of max |P| + the above.
#include <gtest/gtest.h>

#include "shading_cases.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <functional>
#include <random>

#include "env_maps.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/synthetic_model.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;

namespace {

const Vec3 kSun = Vec3(0.4, 0.75, -0.5).normalized();

// A positive sky (its order-4 SH stays positive) and a 4° sun of 200: one dominant light.
EnvironmentMap sun_sky_map() {
  return test::map_from(256, [](const Vec3& s) {
    if (s.dot(kSun) > std::cos(4 * 3.14159265358979323846 / 180)) return Eigen::Vector3d(200, 180, 150);
    return Eigen::Vector3d(1.0 + 0.4 * s.y(), 1.1 + 0.3 * s.y() + 0.2 * s.x(), 1.3 - 0.2 * s.z() + 0.1 * s.x() * s.y());
  });
}

// The map's lit environment and a short Phong chain of its residual (shared by the tests).
struct LitCase {
  LitEnvironment env;
  PhongPrefilterChain chain;
};
const LitCase& lit_case() {
  static const LitCase c = [] {
    LitCase k;
    LightExtractionSettings s;
    s.lights = 2;
    s.max_samples = 8;
    k.env = lit_environment(sun_sky_map(), s);
    k.chain = phong_prefilter_chain(k.env.residual, {0, 1, 8, 16, 32});
    return k;
  }();
  return c;
}

// The reference's environment for a kernel: env turned by R, with the chain's level at α as the
// kernel's prefiltered table (so the reference and the fast path read the same table).
LitEnvironment with_level(const LitEnvironment& env, const PhongPrefilterChain& chain, double alpha,
                          const std::string& name) {
  LitEnvironment e = env;
  for (std::size_t i = 0; i < chain.alphas.size(); ++i)
    if (chain.alphas[i] == alpha) {
      e.prefiltered = {chain.levels[i]};
      e.prefiltered[0].name = name;
    }
  EXPECT_EQ(e.prefiltered.size(), 1u) << "α " << alpha << " is not a chain level";
  return e;
}

Mat3 rotation(int seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> G(0, 1);
  return Eigen::Quaterniond(G(rng), G(rng), G(rng), G(rng)).normalized().toRotationMatrix();
}

// max_p |a_p - b_p|_∞ / max(|b_p|_∞, floor · max_q |b_q|_∞)
double vertex_error(const std::vector<Eigen::Vector3f>& a, const std::vector<Eigen::Vector3f>& b, double floor = 0.05) {
  EXPECT_EQ(a.size(), b.size());
  double big = 0, e = 0;
  for (const auto& v : b) big = std::max(big, double(v.cwiseAbs().maxCoeff()));
  for (std::size_t i = 0; i < a.size() && i < b.size(); ++i)
    e = std::max(e, double((a[i] - b[i]).cwiseAbs().maxCoeff()) / std::max(double(b[i].cwiseAbs().maxCoeff()), floor * big));
  return e;
}

// Values in [-0.3, 1.3] (clamped by both paths), vertex after vertex.
std::vector<float> random_visibility(std::size_t n, std::size_t lights, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> U(-0.3f, 1.3f);
  std::vector<float> v(n * lights);
  for (float& x : v) x = U(rng);
  return v;
}

struct Models {
  PoseModel lobes, sh, sh_code;
};
const Models& models() {
  static const Models m = [] {
    Models k;
    SyntheticModelOptions o;
    o.target = ModelTarget::lobes;
    k.lobes = synthetic_model(make_bending_tube({.segments = 12, .rings = 9}).character, o);
    k.sh = test::sh_tube_model(0);
    k.sh_code = test::sh_tube_model(7);
    return k;
  }();
  return m;
}

// Fast against reference for one model over BRDFs on chain levels, both modes, both visibility
// sources, shadows on and off, two map rotations; returns the worst vertex_error, counts cases.
double fast_vs_reference_on_levels(const PoseModel& model, int& cases) {
  const LitCase& lc = lit_case();
  const Character& c = model.character;
  ShadeEngine engine(model);
  const std::size_t n = model.vertex_count(), L = lc.env.lights.size();
  struct B {
    Brdf brdf;
    double level;  // the chain level the kernel is
    bool shadows;
  };
  const std::vector<B> brdfs = {{phong_brdf(8), 8, true},   {phong_brdf(32), 32, true}, {diffuse_brdf(), 1, true},
                                {translucency_brdf(0.4), 1, true}, {phong_brdf(16), 16, false}};
  double worst = 0;
  for (int turn = 0; turn < 2; ++turn) {
    const LitEnvironment env = rotate_lit_environment(lc.env, rotation(30 + turn));
    for (const B& b : brdfs) {
      const LitKernel kernel = lit_kernel(b.brdf);
      const LitEnvironment ref_env = with_level(env, lc.chain, b.level, kernel.name);
      for (LightingMode mode : {LightingMode::hybrid, LightingMode::lights}) {
        for (bool given : {false, true}) {
          const Pose pose = sample_clip(c, c.clip("bend"), 0.25 + 0.5 * turn);
          const Vec3 eye = turn == 0 ? Vec3(0.7, -2.5, 1.4) : Vec3(-3, 0.5, 0.2);
          const std::vector<float> vis = given ? random_visibility(n, L, 7 + cases) : std::vector<float>{};
          const ShadeInput in = test::shade_input(model, pose, ShLighting::Zero(), eye, b.brdf, b.shadows);
          const std::vector<Eigen::Vector3f> ref = shade_lit_reference(in, ref_env, kernel, mode, vis);
          const FastLitFrame lit{.mode = mode, .env = &env, .chain = &lc.chain, .light_visibility = vis};
          std::vector<Eigen::Vector3f> fast;
          engine.shade(pose, {}, {.eye = eye, .brdf = &b.brdf, .shadows = b.shadows, .lit = &lit}, fast);
          const double e = vertex_error(fast, ref);
          EXPECT_LT(e, 2e-4) << b.brdf.spec << " " << lighting_mode_name(mode) << (given ? " given V" : " SH V")
                             << " shadows " << b.shadows << " turn " << turn;
          worst = std::max(worst, e);
          ++cases;
        }
      }
    }
  }
  return worst;
}

}  // namespace

TEST(ShadeFastLit, MatchesReferenceOnChainLevelsForEveryModel) {
  int cases = 0;
  for (const PoseModel* m : {&models().lobes, &models().sh, &models().sh_code}) {
    const double worst = fast_vs_reference_on_levels(*m, cases);
    std::printf("%s%s (%s): worst vertex error fast vs reference %.3g\n", model_target_name(m->target),
                m->is_pose_code() ? " (pose code)" : "", isa_name(ShadeEngine(*m).isa()), worst);
  }
  EXPECT_EQ(cases, 3 * 2 * 5 * 2 * 2);
}

// Between chain levels (α = 20, between 16 and 32) against the reference with the EXACT
// prefilter at α = 20: the chain's 2 % bound on P; and with the exact table given to the fast
// path too (FastLitFrame::prefiltered), the tight bound again.
TEST(ShadeFastLit, ChainBetweenLevelsStaysWithinThePrefilterBound) {
  const LitCase& lc = lit_case();
  const PoseModel& model = models().sh_code;
  const Character& c = model.character;
  const Brdf brdf = phong_brdf(20);
  const LitKernel kernel = lit_kernel(brdf);
  LitEnvironment env = lc.env;
  add_prefiltered(env, kernel);
  const Pose pose = sample_clip(c, c.clip("bend"), 0.6);
  const Vec3 eye(0.4, -2.6, 1.2);
  const ShadeInput in = test::shade_input(model, pose, ShLighting::Zero(), eye, brdf);
  const std::vector<Eigen::Vector3f> ref = shade_lit_reference(in, env, kernel, LightingMode::hybrid);
  ShadeEngine engine(model);
  std::vector<Eigen::Vector3f> chained, exact;
  const FastLitFrame by_chain{.env = &env, .chain = &lc.chain};
  engine.shade(pose, {}, {.eye = eye, .brdf = &brdf, .lit = &by_chain}, chained);
  const FastLitFrame by_table{.env = &env, .prefiltered = &env.prefiltered_for(kernel)};
  engine.shade(pose, {}, {.eye = eye, .brdf = &brdf, .lit = &by_table}, exact);
  // max |P| over the vertices' axes (the bound's scale).
  double pmax = 0;
  for (int y = 0; y < env.prefiltered[0].map.height; ++y)
    for (int x = 0; x < env.prefiltered[0].map.width; ++x)
      pmax = std::max(pmax, double(env.prefiltered[0].map.texel(x, y).maxCoeff()));
  double worst = 0, differs = 0;
  for (std::size_t i = 0; i < ref.size(); ++i) {
    worst = std::max(worst, double((chained[i] - ref[i]).cwiseAbs().maxCoeff()));
    differs = std::max(differs, double((chained[i] - exact[i]).cwiseAbs().maxCoeff()));
  }
  EXPECT_LT(worst, 0.02 * pmax);
  EXPECT_GT(differs, 0.0);  // the chain really is another table
  EXPECT_LT(vertex_error(exact, ref), 2e-4);
  std::printf("α = 20 by the chain: worst |fast - exact reference| = %.3g of max P\n", worst / pmax);
}

// The caller's visibility is what the light term uses: V = 0 everywhere removes the lights
// (hybrid then equals the residual's part alone), V = 1 everywhere differs from the SH visibility.
TEST(ShadeFastLit, CallerVisibilityDrivesTheLightTerms) {
  const LitCase& lc = lit_case();
  const PoseModel& model = models().sh;
  const Character& c = model.character;
  ShadeEngine engine(model);
  const Brdf brdf = phong_brdf(8);
  const std::size_t n = model.vertex_count(), L = lc.env.lights.size();
  const Pose pose = sample_clip(c, c.clip("bend"), 0.5);
  const std::vector<float> zero(n * L, 0.0f), one(n * L, 1.0f);
  LitEnvironment dark = lc.env;
  for (EnvironmentLight& l : dark.lights)
    for (LightSample& p : l.samples) p.power.setZero();
  std::vector<Eigen::Vector3f> v0, v1, shvis, unlit;
  const auto shade = [&](const LitEnvironment& e, std::span<const float> vis, std::vector<Eigen::Vector3f>& out) {
    const FastLitFrame lit{.env = &e, .chain = &lc.chain, .light_visibility = vis};
    engine.shade(pose, {}, {.eye = Vec3(0.5, -2.5, 1), .brdf = &brdf, .lit = &lit}, out);
  };
  shade(lc.env, zero, v0);
  shade(lc.env, one, v1);
  shade(lc.env, {}, shvis);
  shade(dark, {}, unlit);
  EXPECT_LT(vertex_error(v0, unlit), 1e-6);
  EXPECT_GT(vertex_error(v1, v0), 0.1);
  EXPECT_GT(vertex_error(v1, shvis), 1e-3);
}

TEST(ShadeFastLit, SerialEqualsParallelAndCrowdEqualsSingles) {
  const LitCase& lc = lit_case();
  const PoseModel& model = models().sh_code;
  const Character& c = model.character;
  ShadeEngine engine(model);
  const Brdf brdf = phong_brdf(32);
  const std::size_t n = model.vertex_count(), L = lc.env.lights.size();
  const std::vector<Pose> poses = {sample_clip(c, c.clip("bend"), 0.1), sample_clip(c, c.clip("bend"), 0.9)};
  const std::vector<float> vis = random_visibility(2 * n, L, 3);  // character after character
  const FastLitFrame crowd_lit{.env = &lc.env, .chain = &lc.chain, .light_visibility = vis};
  const FastShadeFrame frame{.eye = Vec3(1, -2, 1), .brdf = &brdf, .lit = &crowd_lit};
  std::vector<std::vector<Eigen::Vector3f>> crowd;
  engine.shade_crowd(poses, {}, frame, crowd);
  for (std::size_t k = 0; k < 2; ++k) {
    const FastLitFrame one{.env = &lc.env, .chain = &lc.chain,
                           .light_visibility = std::span<const float>(vis).subspan(k * n * L, n * L)};
    std::vector<Eigen::Vector3f> a, b;
    engine.shade(poses[k], {}, {.eye = Vec3(1, -2, 1), .brdf = &brdf, .lit = &one}, a, Threading::serial);
    engine.shade(poses[k], {}, {.eye = Vec3(1, -2, 1), .brdf = &brdf, .lit = &one}, b, Threading::parallel);
    ASSERT_EQ(a.size(), n);
    for (std::size_t i = 0; i < n; ++i) {
      EXPECT_EQ(a[i], b[i]) << i;
      EXPECT_EQ(a[i], crowd[k][i]) << "character " << k << " vertex " << i;
    }
  }
}

TEST(ShadeFastLit, BadInputIsAClearError) {
  const LitCase& lc = lit_case();
  const PoseModel& model = models().sh;
  ShadeEngine engine(model);
  const Brdf brdf = phong_brdf(8);
  std::vector<Eigen::Vector3f> rgb;
  const Pose rest = rest_pose(model.character);
  const auto expect_error = [&](const FastLitFrame& lit, const Brdf& b, const std::string& needle) {
    try {
      engine.shade(rest, {}, {.brdf = &b, .lit = &lit}, rgb);
      ADD_FAILURE() << "no error for " << needle;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  expect_error({.env = nullptr, .chain = &lc.chain}, brdf, "no lit environment");
  expect_error({.env = &lc.env}, brdf, "prefiltered residual");
  const PrefilteredEnvironment& level = lc.chain.levels[2];
  expect_error({.env = &lc.env, .chain = &lc.chain, .prefiltered = &level}, brdf, "exactly one");
  const std::vector<float> short_vis(3, 1.0f);
  expect_error({.env = &lc.env, .chain = &lc.chain, .light_visibility = short_vis}, brdf, "light visibilities");
  const Brdf kern = kernel_brdf(kernel_operator([](double z) { return 1 + z; }, KernelDomain::kHemisphere),
                                BrdfAxis::kNormal, "lin");
  expect_error({.env = &lc.env, .chain = &lc.chain}, kern, "kernel BRDFs");
  LitEnvironment many = lc.env;
  many.lights.assign(kMaxFastLights + 1, lc.env.lights[0]);
  expect_error({.env = &many, .chain = &lc.chain}, brdf, "lights (at most");
  LitEnvironment bad = lc.env;
  bad.lights[0].samples[0].power.x() = NAN;
  expect_error({.env = &bad, .chain = &lc.chain}, brdf, "non-finite piece");
  // The lights mode needs no prefiltered table; sh is the plain path with the map's SH.
  const FastLitFrame lights{.mode = LightingMode::lights, .env = &lc.env};
  EXPECT_NO_THROW(engine.shade(rest, {}, {.brdf = &brdf, .lit = &lights}, rgb));
  const FastLitFrame sh{.mode = LightingMode::sh, .env = &lc.env};
  std::vector<Eigen::Vector3f> plain;
  engine.shade(rest, {}, {.brdf = &brdf, .lit = &sh}, rgb);
  engine.shade(rest, {}, {.lighting = lc.env.sh, .brdf = &brdf}, plain);
  for (std::size_t i = 0; i < rgb.size(); ++i) EXPECT_EQ(rgb[i], plain[i]);
}

// rotate_lit_lighting (per frame, no map copies) turns the SH, lights and rotation exactly as
// rotate_lit_environment, so the fast path shades the same.
TEST(ShadeFastLit, RotateLitLightingEqualsRotateLitEnvironment) {
  const LitCase& lc = lit_case();
  const Mat3 R = rotation(99);
  const LitEnvironment full = rotate_lit_environment(lc.env, R);
  LitEnvironment light;
  rotate_lit_lighting(lc.env, R, light);
  EXPECT_TRUE(light.prefiltered.empty());
  EXPECT_EQ(light.residual.rgb.size(), 0u);
  EXPECT_LT((light.sh - full.sh).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((light.residual_sh - full.residual_sh).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((light.rotation - full.rotation).cwiseAbs().maxCoeff(), 1e-15);
  ASSERT_EQ(light.lights.size(), full.lights.size());
  for (std::size_t j = 0; j < full.lights.size(); ++j) {
    EXPECT_LT((light.lights[j].direction - full.lights[j].direction).norm(), 1e-15);
    ASSERT_EQ(light.lights[j].samples.size(), full.lights[j].samples.size());
    for (std::size_t k = 0; k < full.lights[j].samples.size(); ++k) {
      EXPECT_LT((light.lights[j].samples[k].direction - full.lights[j].samples[k].direction).norm(), 1e-15);
      EXPECT_EQ(light.lights[j].samples[k].power, full.lights[j].samples[k].power);
    }
  }
  // The turn is not the identity (the test can fail).
  EXPECT_GT((light.lights[0].direction - lc.env.lights[0].direction).norm(), 1e-2);
}

// shade_skinned (given mesh and step-1 inputs) and shade_params (given SH) take the lit frame as
// shade() does: the same shades to float rounding (the fused skinning and step 1 aside).
TEST(ShadeFastLit, SkinnedAndParamsEntryPointsShadeAsShade) {
  const LitCase& lc = lit_case();
  const PoseModel& model = models().sh_code;
  const Character& c = model.character;
  ShadeEngine engine(model);
  const Brdf brdf = phong_brdf(8);
  const Pose pose = sample_clip(c, c.clip("bend"), 0.35);
  const std::vector<double> features = pose_features(c, model.feature_spec, pose);
  SkinnedMesh mesh;
  Skinner(c).skin_pose(pose, mesh, Threading::serial);
  InputScratch scratch;
  const std::vector<float> inputs = checked_inputs(model, features, scratch);
  std::vector<float> sh;
  model.synthesize_sh(features, sh);
  const std::vector<float> vis = random_visibility(model.vertex_count(), lc.env.lights.size(), 5);
  const FastLitFrame lit{.env = &lc.env, .chain = &lc.chain, .light_visibility = vis};
  const FastShadeFrame frame{.eye = Vec3(0.6, -2.4, 1.1), .brdf = &brdf, .lit = &lit};
  std::vector<Eigen::Vector3f> a, b, p;
  engine.shade(pose, {}, frame, a);
  engine.shade_skinned(mesh, inputs, frame, b);
  engine.shade_params(mesh, sh, frame, p);
  EXPECT_LT(vertex_error(b, a), 1e-4);
  EXPECT_LT(vertex_error(p, a), 1e-4);
}
