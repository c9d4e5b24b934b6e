// Issue 26's costs on the default character (X/BCN_Epileptic.X) under city.exr's sun
// (docs/lighting.md §6): shadow rays for one light per frame, the tree refitted against rebuilt
// (a new pose every iteration, walking the clip); the SH visibility at the light instead; the
// double reference of each shading mode; extraction and prefiltering of a map.
#include <benchmark/benchmark.h>

#include <filesystem>

#include "zhskin/offline/import.hpp"
#include "zhskin/offline/light_shadows.hpp"
#include "zhskin/runtime/lit_shading.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"

namespace {

using namespace zhskin;

const char* kDefault = "/usr/share/assimp/models/X/BCN_Epileptic.X";
const char* kCity = "/usr/share/blender/datafiles/studiolights/world/city.exr";

struct Fixture {
  Character character;
  std::vector<SkinnedMesh> poses;  // 24 poses over the clip
  EnvironmentMap map;
  LitEnvironment env;
  bool ok = false;
};

const Fixture& fixture() {
  static const Fixture f = [] {
    Fixture x;
    if (!std::filesystem::exists(kDefault) || !std::filesystem::exists(kCity)) return x;
    x.character = import_character(kDefault).character;
    const Skinner skinner(x.character);
    for (int i = 0; i < 24; ++i) {
      SkinnedMesh m;
      skinner.skin_pose(sample_clip(x.character, x.character.clips[0], x.character.clips[0].duration * i / 24), m);
      x.poses.push_back(std::move(m));
    }
    x.map = load_environment(kCity);
    x.env = lit_environment(x.map, {.lights = 1});
    x.ok = true;
    return x;
  }();
  return f;
}

// One light's shadow rays per frame: the tree updated to the pose (refit or rebuild), then one
// ray per vertex.
void BM_LightShadowRays(benchmark::State& state) {
  const Fixture& f = fixture();
  if (!f.ok) return state.SkipWithError("default character or city.exr missing");
  LightShadowSettings s;
  s.offset = float(1e-4 * bounding_box(f.character.rest_positions).diagonal());
  s.quality = state.range(0) ? BvhQuality::refit : BvhQuality::medium;
  LightShadows shadows(s);
  std::vector<float> v;
  double update = 0, trace = 0;
  std::size_t rays = 0, frame = 0;
  for (auto _ : state) {
    shadows.trace(f.poses[frame++ % f.poses.size()], f.character.triangles, f.env.lights, v);
    update += shadows.update_ms, trace += shadows.trace_ms, rays += shadows.rays;
  }
  state.counters["update_ms"] = update / double(state.iterations());
  state.counters["trace_ms"] = trace / double(state.iterations());
  state.counters["rays_per_s"] = benchmark::Counter(double(rays), benchmark::Counter::kIsRate);
  state.SetLabel(state.range(0) ? "refit" : "rebuild");
}
BENCHMARK(BM_LightShadowRays)->Arg(1)->Arg(0)->Unit(benchmark::kMicrosecond)->UseRealTime();

// The same light's visibility from the SH visibility instead (every vertex, double).
void BM_LightShVisibility(benchmark::State& state) {
  const Fixture& f = fixture();
  if (!f.ok) return state.SkipWithError("default character or city.exr missing");
  const SkinnedMesh& m = f.poses[0];
  const ShVector v = unoccluded_hemisphere_sh();
  for (auto _ : state) {
    double sum = 0;
    for (std::size_t i = 0; i < m.count; ++i) sum += sh_visibility_at(v, m.frame(i).cast<double>(), f.env.lights[0].direction);
    benchmark::DoNotOptimize(sum);
  }
}
BENCHMARK(BM_LightShVisibility)->Unit(benchmark::kMicrosecond);

// The double reference of each mode, Phong 32, shadows off (the unoccluded hemisphere), per frame.
void BM_LitReference(benchmark::State& state) {
  const Fixture& f = fixture();
  if (!f.ok) return state.SkipWithError("default character or city.exr missing");
  static LitEnvironment env = [&] {
    LitEnvironment e = f.env;
    add_prefiltered(e, lit_kernel(phong_brdf(32)));
    return e;
  }();
  const LitKernel k = lit_kernel(phong_brdf(32));
  const LightingMode mode = LightingMode(state.range(0));
  for (auto _ : state) benchmark::DoNotOptimize(shade_lit_mesh(f.poses[0], {}, env, Vec3(0, 0.5, 4), k, mode));
  state.SetLabel(lighting_mode_name(mode));
}
BENCHMARK(BM_LitReference)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);

// Per map: the lights and the residual's SH, and the prefiltered residual for one Phong exponent.
void BM_ExtractLights(benchmark::State& state) {
  const Fixture& f = fixture();
  if (!f.ok) return state.SkipWithError("default character or city.exr missing");
  for (auto _ : state) benchmark::DoNotOptimize(lit_environment(f.map, {.lights = 1}));
}
BENCHMARK(BM_ExtractLights)->Unit(benchmark::kMillisecond);

void BM_PrefilterPhong(benchmark::State& state) {
  const Fixture& f = fixture();
  if (!f.ok) return state.SkipWithError("default character or city.exr missing");
  const double alpha = double(state.range(0));
  for (auto _ : state)
    benchmark::DoNotOptimize(prefilter_environment(f.env.residual, phong_kernel(alpha), KernelDomain::kHemisphere, "p"));
}
BENCHMARK(BM_PrefilterPhong)->Arg(1)->Arg(8)->Arg(32)->Arg(128)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace
