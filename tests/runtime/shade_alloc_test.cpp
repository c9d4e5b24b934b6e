// ShadeEngine::shade allocates nothing once warmed up (shade_fast.hpp): this test binary
// replaces the global operator new with a counting one and shades an SH pose-code model (and a
// lobe model) frame after frame, serial and parallel, new poses, views, α and lightings.
#include <gtest/gtest.h>

#include <cmath>

#include <Eigen/Geometry>
#include <atomic>
#include <cstdlib>
#include <new>

#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/synthetic_model.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/procedural.hpp"

namespace {
std::atomic<long> g_allocations{0};
std::atomic<bool> g_counting{false};
}  // namespace

void* operator new(std::size_t n) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

using namespace zhskin;

namespace {

// Allocations made by f (counted on every thread).
template <class F>
long allocations_in(F&& f) {
  g_allocations = 0;
  g_counting = true;
  f();
  g_counting = false;
  return g_allocations.load();
}

ShLighting lighting(int seed) {
  ShLighting L = ShLighting::Zero();
  for (int i = 0; i < 16; ++i)
    for (int c = 0; c < 3; ++c) L(i, c) = (i == 0 ? 2.0 : 0.0) + 0.1 * std::sin(seed + 3.0 * i + c);
  return L;
}

}  // namespace

TEST(ShadeAlloc, ShadeAllocatesNothingAfterTheFirstFrame) {
  const Character c = make_bending_tube({.segments = 24, .rings = 13}).character;  // > 4 blocks: threads
  SyntheticModelOptions sh_code;
  sh_code.target = ModelTarget::sh;
  sh_code.code_outputs = 9;
  SyntheticModelOptions lobes;
  lobes.target = ModelTarget::lobes;
  for (const SyntheticModelOptions& o : {sh_code, lobes}) {
    const PoseModel model = synthetic_model(c, o);
    for (CoefficientStorage storage : {CoefficientStorage::f32, CoefficientStorage::f16, CoefficientStorage::i8}) {
      ShadeEngine engine(model, storage);
      std::vector<Eigen::Vector3f> rgb;
      std::vector<Pose> poses;
      for (int f = 0; f < 6; ++f) poses.push_back(sample_clip(c, c.clip("bend"), f / 5.0));
      const std::vector<Brdf> brdfs = {phong_brdf(4), phong_brdf(30), diffuse_brdf(), translucency_brdf(0.5)};
      const auto frame = [&](int f, Threading threading) {
        const FastShadeFrame fr{.lighting = lighting(f), .eye = Vec3(0.5, -2.5 + 0.1 * f, 1), .brdf = &brdfs[f % 4],
                                .shadows = f % 5 != 4};
        engine.shade(poses[f % 6], {}, fr, rgb, threading);
      };
      frame(0, Threading::parallel);  // the first frame grows the workspaces
      for (Threading threading : {Threading::serial, Threading::parallel}) {
        const long n = allocations_in([&] {
          for (int f = 1; f < 12; ++f) frame(f, threading);
        });
        EXPECT_EQ(n, 0) << model_target_name(model.target) << (model.is_pose_code() ? " pose code" : "")
                        << (threading == Threading::serial ? " serial" : " parallel");
      }
      // The counter itself works (the test can fail).
      const FastShadeFrame fr{.lighting = lighting(1), .brdf = &brdfs[0]};
      EXPECT_GT(allocations_in([&] {
                  std::vector<Eigen::Vector3f> fresh;
                  engine.shade(poses[1], {}, fr, fresh);
                }),
                0);
    }
  }
}

// The crowd path too: K characters in different poses each frame, serial and parallel, every
// storage (step 1 shared by the characters of a chunk, the pose code in batches).
TEST(ShadeAlloc, CrowdAllocatesNothingAfterTheFirstFrame) {
  const Character c = make_bending_tube({.segments = 24, .rings = 13}).character;
  SyntheticModelOptions sh_code;
  sh_code.target = ModelTarget::sh;
  sh_code.code_outputs = 9;
  for (CoefficientStorage storage : {CoefficientStorage::f32, CoefficientStorage::f16, CoefficientStorage::i8}) {
    const PoseModel model = synthetic_model(c, sh_code);
    ShadeEngine engine(model, storage);
    const Brdf brdf = phong_brdf(12);
    std::vector<std::vector<Eigen::Vector3f>> rgb;
    std::vector<Pose> poses(13);  // two whole chunks of the kernels' 6 characters and a rest
    const auto frame = [&](int f, Threading threading) {
      for (std::size_t k = 0; k < poses.size(); ++k) sample_clip(c, c.clip("bend"), std::fmod(0.07 * double(k + f), 1.0), poses[k]);
      const FastShadeFrame fr{.lighting = lighting(f), .eye = Vec3(0.5, -2.5, 1), .brdf = &brdf};
      engine.shade_crowd(poses, {}, fr, rgb, threading);
    };
    frame(0, Threading::parallel);
    for (Threading threading : {Threading::serial, Threading::parallel}) {
      const long n = allocations_in([&] {
        for (int f = 1; f < 6; ++f) frame(f, threading);
      });
      EXPECT_EQ(n, 0) << coefficient_storage_name(storage) << (threading == Threading::serial ? " serial" : " parallel");
    }
  }
}

// The lit modes (FastLitFrame) too: hybrid with the SH visibility at the light and with the
// caller's visibility array, lights mode, Phong α on and between chain levels, translucency, the
// map turned each frame by rotate_lit_lighting.
TEST(ShadeAlloc, LitModesAllocateNothingAfterTheFirstFrame) {
  const Character c = make_bending_tube({.segments = 24, .rings = 13}).character;
  SyntheticModelOptions o;
  o.target = ModelTarget::sh;
  o.code_outputs = 9;
  const PoseModel model = synthetic_model(c, o);
  EnvironmentMap map;
  map.width = 64, map.height = 32;
  for (int y = 0; y < map.height; ++y)
    for (int x = 0; x < map.width; ++x) {
      const float sun = x == 20 && y == 9 ? 500.0f : 0.0f;
      map.rgb.insert(map.rgb.end(), {1.0f + sun + 0.01f * x, 0.8f + sun, 0.6f + sun + 0.02f * y});
    }
  const LitEnvironment env = lit_environment(map, {});
  const PhongPrefilterChain chain = phong_prefilter_chain(env.residual, {0, 1, 4, 16});
  ShadeEngine engine(model);
  std::vector<Eigen::Vector3f> rgb;
  std::vector<Pose> poses;
  for (int f = 0; f < 6; ++f) poses.push_back(sample_clip(c, c.clip("bend"), f / 5.0));
  const std::vector<float> vis(model.vertex_count() * env.lights.size(), 0.5f);
  const std::vector<Brdf> brdfs = {phong_brdf(4), phong_brdf(9), diffuse_brdf(), translucency_brdf(0.5)};
  LitEnvironment turned;  // the map turned per frame (rotate_lit_lighting: no map copies)
  const auto frame = [&](int f, Threading threading) {
    rotate_lit_lighting(env, Eigen::AngleAxisd(0.3 * f, Vec3(0.2, 1, 0.1).normalized()).toRotationMatrix(), turned);
    const FastLitFrame lit{.mode = f % 3 == 2 ? LightingMode::lights : LightingMode::hybrid, .env = &turned,
                           .chain = &chain, .light_visibility = f % 2 == 0 ? std::span<const float>(vis)
                                                                           : std::span<const float>()};
    const FastShadeFrame fr{.eye = Vec3(0.5, -2.5 + 0.1 * f, 1), .brdf = &brdfs[f % 4], .shadows = f % 5 != 4,
                            .lit = &lit};
    engine.shade(poses[f % 6], {}, fr, rgb, threading);
  };
  frame(0, Threading::parallel);
  for (Threading threading : {Threading::serial, Threading::parallel}) {
    const long n = allocations_in([&] {
      for (int f = 1; f < 12; ++f) frame(f, threading);
    });
    EXPECT_EQ(n, 0) << (threading == Threading::serial ? " serial" : " parallel");
  }
}
