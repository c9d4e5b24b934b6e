// The GPU shading path (gpu_shade.hpp) beside the CPU fast path on the same procedural tube with a
// dense synthetic model (~2750 vertices, 2 lobes, as shade_bench.cpp): one frame of steps 0-5
// ending when the GPU has finished, step 1 on the GPU or on the CPU, and the same with the shades
// read back. Skipped with the reason when there is no OpenGL 4.5 device. Whole-character figures
// come from `zhskin bench --paths cpu,gpu` (docs/gpu.md).
#include <benchmark/benchmark.h>

#include <memory>

#include "zhskin/runtime/error.hpp"
#include "zhskin/gl/gl_context.hpp"
#include "zhskin/gl/gpu_shade.hpp"
#include "zhskin/runtime/synthetic_model.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;

namespace {

const PoseModel& gpu_model() {
  static const PoseModel m = synthetic_model(make_bending_tube({.segments = 48, .rings = 57}).character,
                                             {.target = ModelTarget::lobes, .encoding = ZhAxisEncoding::kHemisphereXY});
  return m;
}

// One context for the process; null (with the reason) when there is no OpenGL 4.5.
gl::HeadlessContext* gpu_context(std::string& why) {
  static std::string reason;
  static std::unique_ptr<gl::HeadlessContext> c = [] {
    try {
      return gl::HeadlessContext::create();
    } catch (const Error& e) {
      reason = e.what();
      return std::unique_ptr<gl::HeadlessContext>();
    }
  }();
  why = reason;
  return c.get();
}

// range(0): 0 = step 1 on the GPU, 1 = on the CPU; range(1): 1 = read the shades back.
void BM_GpuShadeFrame(benchmark::State& state) {
  std::string why;
  gl::HeadlessContext* context = gpu_context(why);
  if (!context) {
    state.SkipWithError(("no OpenGL 4.5: " + why).c_str());
    return;
  }
  context->make_current();
  const gl::Synthesis synthesis = state.range(0) ? gl::Synthesis::cpu : gl::Synthesis::gpu;
  gl::GpuShadeEngine engine(gpu_model(), {.synthesis = synthesis});
  const Character& c = gpu_model().character;
  const ShLighting L = ShLighting::Random();
  std::vector<Eigen::Vector3f> rgb;
  double t = 0;
  for (auto _ : state) {
    const Brdf brdf = phong_brdf(2 + 30 * t);
    const Pose pose = sample_clip(c, c.clips[0], t);
    engine.shade(pose, {}, {.lighting = L, .eye = Vec3(1, -3, 1 + t), .brdf = &brdf});
    if (state.range(1)) engine.read_shades(rgb);
    else engine.finish();
    t = t > 0.95 ? 0 : t + 0.05;
  }
  state.SetLabel(context->renderer());
  state.SetItemsProcessed(state.iterations() * gpu_model().vertex_count());
}
BENCHMARK(BM_GpuShadeFrame)->Args({0, 0})->Args({1, 0})->Args({0, 1})->Unit(benchmark::kMicrosecond)->UseRealTime();

// The CPU fast path on the same model in the same process, for the ratio.
void BM_GpuBenchCpuReference(benchmark::State& state) {
  ShadeEngine engine(gpu_model());
  const Character& c = gpu_model().character;
  const ShLighting L = ShLighting::Random();
  std::vector<Eigen::Vector3f> rgb;
  double t = 0;
  for (auto _ : state) {
    const Brdf brdf = phong_brdf(2 + 30 * t);
    const Pose pose = sample_clip(c, c.clips[0], t);
    engine.shade(pose, {}, {.lighting = L, .eye = Vec3(1, -3, 1 + t), .brdf = &brdf}, rgb);
    benchmark::DoNotOptimize(rgb.data());
    t = t > 0.95 ? 0 : t + 0.05;
  }
  state.SetItemsProcessed(state.iterations() * gpu_model().vertex_count());
}
BENCHMARK(BM_GpuBenchCpuReference)->Unit(benchmark::kMicrosecond)->UseRealTime();

}  // namespace
