// SH core micro-benchmarks: evaluation (single and batched), D(R) build and apply,
// float rotation through the 7-axis zonal factorisation, environment projection.
#include <benchmark/benchmark.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <random>

#include "zhskin/runtime/lighting.hpp"
#include "zhskin/runtime/sh.hpp"

namespace {

using namespace zhskin;

Mat3 some_rotation(int i) {
  return Eigen::AngleAxisd(0.3 + 0.01 * i, Vec3(0.2, 0.5, 0.8).normalized()).toRotationMatrix();
}

void BM_ShEvalUnitDouble(benchmark::State& state) {
  double y[kShCoeffs];
  double x = 0.3, yy = 0.4, z = std::sqrt(1 - 0.25);
  for (auto _ : state) {
    sh_eval_unit(x, yy, z, y);
    benchmark::DoNotOptimize(y);
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_ShEvalUnitDouble);

void BM_ShEvalChecked(benchmark::State& state) {
  const Vec3 d(0.3, 0.4, 0.5);
  for (auto _ : state) benchmark::DoNotOptimize(sh_eval(d));
}
BENCHMARK(BM_ShEvalChecked);

void BM_ShEvalBatch(benchmark::State& state) {
  const std::size_t n = state.range(0);
  std::vector<float> x(n), y(n), z(n), out(16 * n);
  const auto dirs = spherical_fibonacci(n);
  for (std::size_t k = 0; k < n; ++k) x[k] = float(dirs[k].x()), y[k] = float(dirs[k].y()), z[k] = float(dirs[k].z());
  for (auto _ : state) {
    sh_eval_batch(x.data(), y.data(), z.data(), n, out.data());
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * n);  // directions per second
}
BENCHMARK(BM_ShEvalBatch)->Arg(1024)->Arg(65536);

void BM_ShRotationBuild(benchmark::State& state) {
  (void)sh_rotation(Mat3::Identity());  // the one-time basis search stays out of the timing
  int i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(sh_rotation(some_rotation(i++ & 63)));
}
BENCHMARK(BM_ShRotationBuild);

void BM_ShRotationApply(benchmark::State& state) {
  const ShRotation D = sh_rotation(some_rotation(1));
  ShVector f = ShVector::LinSpaced(16, -1, 1);
  for (auto _ : state) {
    f = D.apply(f);
    benchmark::DoNotOptimize(f);
  }
}
BENCHMARK(BM_ShRotationApply);

void BM_ShRotateFloatZonal(benchmark::State& state) {
  (void)sh_rotation(Mat3::Identity());
  const Eigen::Matrix3f R = some_rotation(2).cast<float>();
  float in[16], out[16];
  for (int i = 0; i < 16; ++i) in[i] = 0.1f * i;
  for (auto _ : state) {
    sh_rotate(R, in, out);
    benchmark::DoNotOptimize(out);
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_ShRotateFloatZonal);

void BM_ProjectEnvironment(benchmark::State& state) {
  const std::string forest = "/usr/share/blender/datafiles/studiolights/world/forest.exr";
  if (!std::filesystem::exists(forest)) return state.SkipWithError("blender-data not installed");
  const EnvironmentMap env = load_environment(forest);
  for (auto _ : state) benchmark::DoNotOptimize(project_environment(env));
  state.SetItemsProcessed(state.iterations() * env.width * env.height);  // texels per second
}
BENCHMARK(BM_ProjectEnvironment)->Unit(benchmark::kMillisecond);

}  // namespace
