// The GPU path's lit modes (FastLitFrame, shade_fast.hpp: lights and hybrid; docs/lighting.md
// §8, docs/gpu.md) against the CPU fast path's (itself tested against shade_lit_reference, which
// is tested against quadrature: tests/runtime/shade_fast_lit_test.cpp, lit_shading_test.cpp), on
// whatever OpenGL 4.5 device EGL offers (Mesa llvmpipe in CI): Phong on and between the chain's
// levels and with a kernel's own table, diffuse, translucency, shadows off; the SH visibility at
// the light and a caller array (values outside [0, 1]: the clamp); a lobe model and an SH
// pose-code model; both synthesis placements; a crowd; that the lit terms change the shade;
// bad input. As gpu_shade_test.cpp, no OpenGL 4.5 is a test FAILURE (CI has llvmpipe).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "gl_fixtures.hpp"
#include "env_maps.hpp"
#include "shading_cases.hpp"
#include "test_support.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/gl/gl_context.hpp"
#include "zhskin/gl/gpu_shade.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/synthetic_model.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;
using zhskin::gl::GpuShadeEngine;
using zhskin::gl::Synthesis;
using test::max_abs;
using test::relative_error;

namespace {

class GpuLit : public test::SharedGlContext {};

// A positive sky and a 4° sun of 200 (shade_fast_lit_test.cpp's map), 2 lights of at most 8
// pieces, a short Phong chain of the residual, and the exact table at α = 20 (between levels).
struct LitCase {
  LitEnvironment env;
  PhongPrefilterChain chain;
};
const LitCase& lit_case() {
  static const LitCase c = [] {
    const Vec3 sun = Vec3(0.4, 0.75, -0.5).normalized();
    const EnvironmentMap map = test::map_from(128, [&](const Vec3& s) {
      if (s.dot(sun) > std::cos(4 * 3.14159265358979323846 / 180)) return Eigen::Vector3d(200, 180, 150);
      return Eigen::Vector3d(1.0 + 0.4 * s.y(), 1.1 + 0.3 * s.y() + 0.2 * s.x(), 1.3 - 0.2 * s.z() + 0.1 * s.x() * s.y());
    });
    LitCase k;
    LightExtractionSettings s;
    s.lights = 2;
    s.max_samples = 8;
    k.env = lit_environment(map, s);
    k.chain = phong_prefilter_chain(k.env.residual, {0, 1, 8, 16, 32});
    add_prefiltered(k.env, lit_kernel(phong_brdf(20)));
    return k;
  }();
  return c;
}

std::vector<float> random_visibility(std::size_t count, std::uint32_t seed) {  // [-0.3, 1.3]: the clamp
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> U(-0.3f, 1.3f);
  std::vector<float> v(count);
  for (float& x : v) x = U(rng);
  return v;
}

// max_p |a_p - b_p|_∞ / max(|b_p|_∞, 5 % of max_q |b_q|_∞): per vertex, as shade_fast_lit_test.
double vertex_error(const std::vector<Eigen::Vector3f>& a, const std::vector<Eigen::Vector3f>& b) {
  if (a.size() != b.size()) return 1e30;
  double big = 0, e = 0;
  for (const auto& v : b) big = std::max(big, double(v.cwiseAbs().maxCoeff()));
  for (std::size_t i = 0; i < a.size(); ++i)
    e = std::max(e, double((a[i] - b[i]).cwiseAbs().maxCoeff()) / std::max(double(b[i].cwiseAbs().maxCoeff()), 0.05 * big));
  return e;
}

PoseModel lobe_model() {
  SyntheticModelOptions o;
  o.target = ModelTarget::lobes;
  return synthetic_model(make_bending_tube({.segments = 12, .rings = 9}).character, o);
}

const Vec3 kEyes[2] = {Vec3(0.7, -2.5, 1.4), Vec3(-3, 0.5, 0.2)};

struct Worst {
  double relative = 0, vertex = 0;
  int frames = 0;
};

// One model: Phong 8, 32 (chain levels), 20 (two levels mixed; and the exact table), diffuse,
// translucency 0.4, Phong 16 unshadowed; lights and hybrid; SH visibility and a caller array; two
// map rotations, poses and views; step 1 on the GPU and on the CPU.
void gpu_vs_cpu(const PoseModel& model, const std::string& what, Worst& w) {
  const LitCase& lc = lit_case();
  const Character& c = model.character;
  const std::size_t n = model.vertex_count(), L = lc.env.lights.size();
  ShadeEngine cpu(model);
  struct B {
    Brdf brdf;
    bool shadows, table;
  };
  const std::vector<B> brdfs = {{phong_brdf(8), true, false},  {phong_brdf(32), true, false},
                                {phong_brdf(20), true, false}, {phong_brdf(20), true, true},
                                {diffuse_brdf(), true, false}, {translucency_brdf(0.4), true, false},
                                {phong_brdf(16), false, false}};
  for (Synthesis synthesis : {Synthesis::gpu, Synthesis::cpu}) {
    GpuShadeEngine gpu(model, {.synthesis = synthesis});
    for (int turn = 0; turn < 2; ++turn) {
      const LitEnvironment env = rotate_lit_environment(
          lc.env, Eigen::AngleAxisd(0.9 * turn + 0.4, Vec3(1, -2, 3).normalized()).toRotationMatrix());
      const Pose pose = sample_clip(c, c.clip("bend"), 0.25 + 0.5 * turn);
      for (const B& b : brdfs)
        for (LightingMode mode : {LightingMode::lights, LightingMode::hybrid})
          for (bool given : {false, true}) {
            const std::vector<float> vis = given ? random_visibility(n * L, 11 + w.frames) : std::vector<float>{};
            const FastLitFrame lit{.mode = mode,
                                   .env = &env,
                                   .chain = b.table ? nullptr : &lc.chain,
                                   .prefiltered = b.table ? &env.prefiltered_for(lit_kernel(b.brdf)) : nullptr,
                                   .light_visibility = vis};
            const FastShadeFrame frame{.eye = kEyes[turn], .brdf = &b.brdf, .shadows = b.shadows, .lit = &lit};
            std::vector<Eigen::Vector3f> want, got;
            cpu.shade(pose, {}, frame, want);
            gpu.shade(pose, {}, frame, got);
            const double r = relative_error(got, want), v = vertex_error(got, want);
            const std::string label = b.brdf.spec + (b.table ? " (table)" : "") + " " + lighting_mode_name(mode) +
                                      (given ? " given V" : " SH V") + " shadows " + std::to_string(b.shadows) +
                                      " turn " + std::to_string(turn) + " " + what + " synthesis " +
                                      gl::synthesis_name(synthesis);
            EXPECT_LT(r, 1e-4) << label;
            EXPECT_LT(v, 1e-4) << label;
            EXPECT_GT(max_abs(want), 0.0) << label;
            w.relative = std::max(w.relative, r), w.vertex = std::max(w.vertex, v);
            ++w.frames;
          }
    }
  }
}

}  // namespace

// lights and hybrid, every BRDF the lit fast path takes, both visibility sources, a lobe model
// and an SH pose-code model, both synthesis placements: GPU = CPU fast path.
TEST_F(GpuLit, LitModesMatchCpuFastPath) {
  Worst w;
  gpu_vs_cpu(lobe_model(), "lobes", w);
  gpu_vs_cpu(test::sh_tube_model(7), "SH pose code", w);
  EXPECT_EQ(w.frames, 2 * 2 * 2 * 7 * 2 * 2);
  std::printf("lit modes: worst GPU vs CPU fast path %.3g relative (max |Δ| / max |shade|), %.3g per vertex, "
              "over %d frames\n",
              w.relative, w.vertex, w.frames);
}

// A crowd of 3 in one dispatch (the caller's visibility character after character, or the SH
// visibility): character k = the CPU's shade of pose k with its slice of the array.
TEST_F(GpuLit, CrowdMatchesCpu) {
  const LitCase& lc = lit_case();
  const PoseModel model = test::sh_tube_model(7);
  const Character& c = model.character;
  const std::size_t n = model.vertex_count(), L = lc.env.lights.size();
  ShadeEngine cpu(model);
  std::vector<Pose> poses;
  for (int k = 0; k < 3; ++k) poses.push_back(sample_clip(c, c.clip("bend"), 0.2 + 0.3 * k));
  const std::vector<float> vis = random_visibility(3 * n * L, 3);
  double worst = 0;
  for (Synthesis synthesis : {Synthesis::gpu, Synthesis::cpu}) {
    GpuShadeEngine gpu(model, {.synthesis = synthesis});
    for (const Brdf& brdf : {phong_brdf(32), diffuse_brdf(), translucency_brdf(0.5)})
      for (LightingMode mode : {LightingMode::hybrid, LightingMode::lights})
        for (bool given : {false, true}) {
          const auto slice = [&](std::size_t k, std::size_t count) {
            return given ? std::span<const float>(vis).subspan(k * n * L, count * n * L) : std::span<const float>();
          };
          const FastLitFrame lit{.mode = mode, .env = &lc.env, .chain = &lc.chain, .light_visibility = slice(0, 3)};
          gpu.shade_crowd(poses, {}, {.eye = Vec3(0.3, -3, 0.8), .brdf = &brdf, .lit = &lit});
          ASSERT_EQ(gpu.characters(), 3u);
          for (std::size_t k = 0; k < poses.size(); ++k) {
            const FastLitFrame one{.mode = mode, .env = &lc.env, .chain = &lc.chain, .light_visibility = slice(k, 1)};
            std::vector<Eigen::Vector3f> want, got;
            cpu.shade(poses[k], {}, {.eye = Vec3(0.3, -3, 0.8), .brdf = &brdf, .lit = &one}, want);
            gpu.read_shades(got, k);
            const double e = std::max(relative_error(got, want), vertex_error(got, want));
            EXPECT_LT(e, 1e-4) << "character " << k << " " << brdf.spec << " " << lighting_mode_name(mode)
                               << " given " << given << " " << gl::synthesis_name(synthesis);
            worst = std::max(worst, e);
          }
        }
  }
  std::printf("lit crowd of 3: worst GPU vs CPU %.3g\n", worst);
}

// The lit terms are really there (so the tests above can fail): V = 0 everywhere equals lights
// without power, V = 1 differs from V = 0 and from the SH visibility, hybrid differs from sh; the
// sh mode is the plain frame with the map's SH; the tables follow a switch between a chain and
// a single table (uploaded again) on one engine.
TEST_F(GpuLit, LitTermsChangeTheShadeAndTablesFollowTheFrame) {
  const LitCase& lc = lit_case();
  const PoseModel model = test::sh_tube_model(0);
  const Character& c = model.character;
  const std::size_t n = model.vertex_count(), L = lc.env.lights.size();
  const Pose pose = sample_clip(c, c.clip("bend"), 0.5);
  GpuShadeEngine gpu(model);
  ShadeEngine cpu(model);
  const Brdf brdf = phong_brdf(8);
  const std::vector<float> zero(n * L, 0.0f), one(n * L, 1.0f);
  LitEnvironment dark = lc.env;
  for (EnvironmentLight& l : dark.lights)
    for (LightSample& p : l.samples) p.power.setZero();
  const auto shade = [&](LightingMode mode, const LitEnvironment& e, std::span<const float> v) {
    const FastLitFrame lit{.mode = mode, .env = &e, .chain = &lc.chain, .light_visibility = v};
    std::vector<Eigen::Vector3f> rgb;
    gpu.shade(pose, {}, {.eye = Vec3(0.5, -2.5, 1), .brdf = &brdf, .lit = &lit}, rgb);
    return rgb;
  };
  const auto v0 = shade(LightingMode::hybrid, lc.env, zero), v1 = shade(LightingMode::hybrid, lc.env, one);
  const auto shvis = shade(LightingMode::hybrid, lc.env, {}), sh = shade(LightingMode::sh, lc.env, {});
  EXPECT_LT(relative_error(v0, shade(LightingMode::hybrid, dark, {})), 1e-6);
  EXPECT_GT(relative_error(v1, v0), 0.1);
  EXPECT_GT(relative_error(v1, shvis), 1e-3);
  EXPECT_GT(relative_error(shvis, sh), 1e-2);
  std::vector<Eigen::Vector3f> plain;
  gpu.shade(pose, {}, {.lighting = lc.env.sh, .eye = Vec3(0.5, -2.5, 1), .brdf = &brdf}, plain);
  EXPECT_LT(relative_error(sh, plain), 1e-7);
  // Chain, one table, chain again, the table again, then the table rewritten in place (same
  // storage) with reload_lit_tables(): each frame = the CPU's.
  const Brdf p20 = phong_brdf(20);
  PrefilteredEnvironment table = lc.env.prefiltered_for(lit_kernel(p20));
  const FastLitFrame by_chain{.env = &lc.env, .chain = &lc.chain}, by_table{.env = &lc.env, .prefiltered = &table};
  std::vector<Eigen::Vector3f> want, got, before;
  const FastLitFrame* frames[5] = {&by_chain, &by_table, &by_chain, &by_table, &by_table};
  for (int f = 0; f < 5; ++f) {
    if (f == 4) {
      before = got;
      for (float& x : table.map.rgb) x *= 2;  // same storage, new texels
      gpu.reload_lit_tables();
    }
    cpu.shade(pose, {}, {.eye = Vec3(0.5, -2.5, 1), .brdf = &p20, .lit = frames[f]}, want);
    gpu.shade(pose, {}, {.eye = Vec3(0.5, -2.5, 1), .brdf = &p20, .lit = frames[f]}, got);
    EXPECT_LT(vertex_error(got, want), 1e-4) << "frame " << f;
  }
  EXPECT_GT(relative_error(got, before), 1e-2);  // the doubled table is what the last frame read
}

// The lit frame's errors are the CPU path's, one line each; the engine keeps working after them.
TEST_F(GpuLit, BadInputIsAClearError) {
  const LitCase& lc = lit_case();
  const PoseModel model = test::sh_tube_model(0);
  GpuShadeEngine gpu(model);
  const Pose rest = rest_pose(model.character);
  std::vector<Eigen::Vector3f> rgb;
  const auto error = [&](const FastLitFrame& lit, const Brdf& b) {
    return test::expect_error([&] { gpu.shade(rest, {}, {.brdf = &b, .lit = &lit}, rgb); });
  };
  const Brdf brdf = phong_brdf(8);
  EXPECT_NE(error({.env = nullptr, .chain = &lc.chain}, brdf).find("no lit environment"), std::string::npos);
  EXPECT_NE(error({.env = &lc.env}, brdf).find("prefiltered residual"), std::string::npos);
  const std::vector<float> short_vis(3, 1.0f);
  EXPECT_NE(error({.env = &lc.env, .chain = &lc.chain, .light_visibility = short_vis}, brdf).find("light visibilities"),
            std::string::npos);
  const Brdf kern = kernel_brdf(kernel_operator([](double z) { return 1 + z; }, KernelDomain::kHemisphere),
                                BrdfAxis::kNormal, "lin");
  EXPECT_NE(error({.env = &lc.env, .chain = &lc.chain}, kern).find("kernel BRDFs"), std::string::npos);
  LitEnvironment many = lc.env;
  many.lights.assign(kMaxFastLights + 1, lc.env.lights[0]);
  EXPECT_NE(error({.env = &many, .chain = &lc.chain}, brdf).find("lights (at most"), std::string::npos);
  LitEnvironment bad = lc.env;
  bad.lights[0].samples[0].power.x() = NAN;
  EXPECT_NE(error({.env = &bad, .chain = &lc.chain}, brdf).find("non-finite piece"), std::string::npos);
  const FastLitFrame lights{.mode = LightingMode::lights, .env = &lc.env};  // needs no table
  gpu.shade(rest, {}, {.brdf = &brdf, .lit = &lights}, rgb);
  EXPECT_EQ(rgb.size(), model.vertex_count());
  EXPECT_GT(max_abs(rgb), 0.0);
}
