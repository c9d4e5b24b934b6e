// The fast CPU shading (runtime_fast.hpp) on a procedural tube with a dense (global-style)
// hand-built model: one frame (skin + synthesize + shade), serial and parallel, and the crowd
// synthesis mat-mat. Whole-character figures come from `zhskin bench` (docs/runtime.md).
#include <benchmark/benchmark.h>

#include <random>

#include "zhskin/runtime_fast.hpp"

using namespace zhskin;

namespace {

PoseModel bench_model() {
  const Tube tube = make_bending_tube({.segments = 48, .rings = 57});  // ~2750 vertices
  PoseModel m;
  m.character = tube.character;
  m.feature_spec = {moving_joints(m.character), FeatureEncoding::axis_angle};
  m.lobes = 2;
  m.params_per_vertex = 11;
  const std::size_t nv = m.vertex_count(), F = m.feature_count();
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> U(-0.5f, 0.5f);
  for (std::size_t p = 0; p < nv; ++p) {
    m.feature_offsets.push_back(std::uint32_t(p * F));
    for (std::size_t j = 0; j < F; ++j) {
      m.feature_index.push_back(std::uint16_t(j));
      for (int q = 0; q < 11; ++q) m.coefficients.push_back(q == 2 && j + 1 == F ? 1.6f : U(rng));
    }
  }
  m.feature_offsets.push_back(std::uint32_t(nv * F));
  return m;
}

const PoseModel& model() {
  static const PoseModel m = bench_model();
  return m;
}

void BM_ShadeFrame(benchmark::State& state) {
  ShadeEngine engine(model());
  const Character& c = model().character;
  const Threading th = state.range(0) ? Threading::parallel : Threading::serial;
  ShLighting L = ShLighting::Random();
  std::vector<Eigen::Vector3f> rgb;
  double t = 0;
  for (auto _ : state) {
    const Brdf brdf = phong_brdf(2 + 30 * t);
    const Pose pose = sample_clip(c, c.clips[0], t);
    engine.shade(pose, {}, {.lighting = L, .eye = Vec3(1, -3, 1 + t), .brdf = &brdf}, rgb, th);
    benchmark::DoNotOptimize(rgb.data());
    t = t > 0.95 ? 0 : t + 0.05;
  }
  state.counters["vertices"] = double(model().vertex_count());
  state.SetItemsProcessed(state.iterations() * model().vertex_count());
}
BENCHMARK(BM_ShadeFrame)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

void BM_CrowdSynthesis(benchmark::State& state) {
  ShadeEngine engine(model());
  const std::size_t K = state.range(0), F = model().feature_count();
  std::vector<float> f(K * F, 0.3f), params;
  for (auto _ : state) {
    engine.synthesize_crowd(f, K, params, Threading::serial);
    benchmark::DoNotOptimize(params.data());
  }
  state.counters["GFLOP/s"] =
      benchmark::Counter(double(K) * engine.synthesis_flops() * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_CrowdSynthesis)->Arg(16)->Arg(256)->Unit(benchmark::kMillisecond);

}  // namespace
