// Drawing one shaded frame of the default character (X/BCN_Epileptic.X, 2730 vertices) at
// 512 × 512: the OpenGL renderer (gl_render.hpp: bone matrices and colours uploaded, skinned
// in the vertex shader, 4× MSAA, resolved and read back) against the software rasteriser
// (software_render.hpp: CPU skinning, then rasterisation), both in this one run on whatever headless
// OpenGL the machine has (llvmpipe here). Time per frame. Skipped without OpenGL 4.5.
// Then the lit modes' light visibility per frame (docs/lighting.md "Light visibility"): a
// shadow map per light (shadow_map.hpp) against one Embree shadow ray per vertex and light
// (light_shadows.hpp), on the same 24 poses over the clip under city.exr's K brightest lights,
// with the shadow maps' agreement with the rays as counters.
#include <benchmark/benchmark.h>

#include <cmath>
#include <filesystem>
#include <memory>

#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/offline/import.hpp"
#include "zhskin/gl/gl_context.hpp"
#include "zhskin/gl/gl_render.hpp"
#include "zhskin/offline/raycast.hpp"
#include "zhskin/runtime/software_render.hpp"
#include "zhskin/offline/light_shadows.hpp"
#include "zhskin/runtime/lit_shading.hpp"
#include "zhskin/gl/shadow_map.hpp"

namespace {

struct Scene {
  zhskin::Character c;
  zhskin::Pose pose;
  std::vector<zhskin::Mat4> skinning;
  std::vector<Eigen::Vector3f> colours;
  zhskin::Camera camera;
};

const Scene& scene() {
  static const Scene s = [] {
    Scene s;
    s.c = zhskin::import_character("/usr/share/assimp/models/X/BCN_Epileptic.X").character;
    const auto& clip = s.c.clips.front();
    s.pose = zhskin::sample_clip(s.c, clip, 0.4 * clip.duration);
    s.skinning = zhskin::pose_skinning_matrices(s.c, s.pose);
    zhskin::SkinnedMesh m;
    zhskin::Skinner(s.c).skin(s.skinning, m);
    s.camera = zhskin::character_camera(zhskin::bounding_box(m.positions()));
    s.colours.resize(m.count);
    for (std::size_t i = 0; i < m.count; ++i) s.colours[i] = 0.5f * (m.normal(i) + zhskin::Vec3f::Ones());
    return s;
  }();
  return s;
}

void BM_RenderFrameOpenGL(benchmark::State& state) {
  std::string why;
  if (!zhskin::gl::headless_gl_available(&why)) {
    state.SkipWithError(("no OpenGL 4.5: " + why).c_str());
    return;
  }
  const Scene& s = scene();
  auto context = zhskin::gl::HeadlessContext::create();
  zhskin::gl::CharacterDraw draw(s.c);
  zhskin::gl::OffscreenTarget target(512, 512, int(state.range(0)));
  for (auto _ : state) {
    draw.set_skinning(s.skinning);
    draw.set_colours(s.colours);
    const zhskin::ImageRGB8 img = zhskin::gl::render_image(draw, target, s.camera, {.exposure = 1.0f});
    benchmark::DoNotOptimize(img.rgb.data());
  }
  state.counters["msaa"] = target.samples();
  state.SetLabel(context->renderer());
}
BENCHMARK(BM_RenderFrameOpenGL)->Arg(1)->Arg(4)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_RenderFrameSoftware(benchmark::State& state) {
  const Scene& s = scene();
  const zhskin::Skinner skinner(s.c);
  zhskin::SkinnedMesh m;
  const std::vector<zhskin::Vec3f> colours(s.colours.begin(), s.colours.end());
  for (auto _ : state) {
    skinner.skin(s.skinning, m);
    const zhskin::ImageRGB8 img = zhskin::render_mesh(m.positions(), colours, s.c.triangles, s.camera, 512, 512);
    benchmark::DoNotOptimize(img.rgb.data());
  }
}
BENCHMARK(BM_RenderFrameSoftware)->Unit(benchmark::kMillisecond)->UseRealTime();

// ---- light visibility: shadow maps against shadow rays ------------------------------------

struct LitPoses {
  std::vector<zhskin::SkinnedMesh> poses;          // 24 poses over the first clip
  std::vector<zhskin::EnvironmentLight> lights;    // city.exr's 4 brightest
  float ray_offset = 0;
  bool ok = false;
};

const LitPoses& lit_poses() {
  static const LitPoses f = [] {
    LitPoses x;
    const char* city = "/usr/share/blender/datafiles/studiolights/world/city.exr";
    if (!std::filesystem::exists(city)) return x;
    const zhskin::Character& c = scene().c;
    const zhskin::Skinner skinner(c);
    for (int i = 0; i < 24; ++i) {
      zhskin::SkinnedMesh m;
      skinner.skin_pose(zhskin::sample_clip(c, c.clips[0], c.clips[0].duration * i / 24), m);
      x.poses.push_back(std::move(m));
    }
    x.lights = zhskin::lit_environment(zhskin::load_environment(city), {.lights = 4}).lights;
    x.ray_offset = float(1e-4 * zhskin::bounding_box(c.rest_positions).diagonal());  // as lights_bench.cpp
    x.ok = true;
    return x;
  }();
  return f;
}

zhskin::LightShadows light_rays(const LitPoses& f) {
  zhskin::LightShadowSettings s;
  s.offset = f.ray_offset;
  return zhskin::LightShadows(s);
}

// Args: K lights, map resolution. Counters: agree (the fraction of vertex-light pairs with
// |V_map - V_ray| <= 0.5 over the 24 poses), mean_abs_dV, render_ms and lookup_ms per frame.
void BM_LightVisibilityShadowMap(benchmark::State& state) {
  std::string why;
  if (!zhskin::gl::headless_gl_available(&why)) return state.SkipWithError(("no OpenGL 4.5: " + why).c_str());
  const LitPoses& f = lit_poses();
  if (!f.ok) return state.SkipWithError("city.exr missing");
  const std::vector<zhskin::EnvironmentLight> lights(f.lights.begin(), f.lights.begin() + state.range(0));
  auto context = zhskin::gl::HeadlessContext::create();
  zhskin::gl::ShadowMaps maps({.resolution = int(state.range(1))});
  const auto& triangles = scene().c.triangles;
  // Agreement with the rays on every pose (outside the timing).
  zhskin::LightShadows rays = light_rays(f);
  std::vector<float> vm, vr;
  std::size_t agree = 0, pairs = 0;
  double diff = 0;
  for (const auto& m : f.poses) {
    maps.compute(m, triangles, lights, vm);
    rays.trace(m, triangles, lights, vr);
    for (std::size_t k = 0; k < vm.size(); ++k) agree += std::abs(vm[k] - vr[k]) <= 0.5f, diff += std::abs(vm[k] - vr[k]);
    pairs += vm.size();
  }
  double render = 0, lookup = 0;
  std::size_t frame = 0;
  for (auto _ : state) {
    maps.compute(f.poses[frame++ % f.poses.size()], triangles, lights, vm);
    render += maps.render_ms, lookup += maps.lookup_ms;
    benchmark::DoNotOptimize(vm.data());
  }
  state.counters["agree"] = double(agree) / double(pairs);
  state.counters["mean_abs_dV"] = diff / double(pairs);
  state.counters["render_ms"] = render / double(state.iterations());
  state.counters["lookup_ms"] = lookup / double(state.iterations());
  state.SetLabel(context->renderer());
}
BENCHMARK(BM_LightVisibilityShadowMap)
    ->Args({1, 1024})->Args({4, 1024})->Args({1, 2048})->Args({1, 512})
    ->Unit(benchmark::kMillisecond)->UseRealTime();

// The same frames by one Embree shadow ray per vertex and light (the tree refitted per pose).
void BM_LightVisibilityRays(benchmark::State& state) {
  const LitPoses& f = lit_poses();
  if (!f.ok) return state.SkipWithError("city.exr missing");
  const std::vector<zhskin::EnvironmentLight> lights(f.lights.begin(), f.lights.begin() + state.range(0));
  zhskin::LightShadows rays = light_rays(f);
  std::vector<float> v;
  std::size_t frame = 0;
  for (auto _ : state) {
    rays.trace(f.poses[frame++ % f.poses.size()], scene().c.triangles, lights, v);
    benchmark::DoNotOptimize(v.data());
  }
}
BENCHMARK(BM_LightVisibilityRays)->Arg(1)->Arg(4)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
