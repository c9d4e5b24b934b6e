// Micro-benchmarks of the BRDF operators (include/zhskin/runtime/brdf.hpp): building M_α
// for a new α (a live UI slider), the sparse applies, and M_ρ from a function.
#include <benchmark/benchmark.h>

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "zhskin/runtime/brdf.hpp"

namespace {

using namespace zhskin;

// A different α every iteration, so nothing can be hoisted or cached.
void BM_PhongBuild(benchmark::State& state) {
  double alpha = 1.0;
  for (auto _ : state) {
    alpha = alpha < 200 ? alpha + 0.37 : 1.0;
    BrdfOperator op = phong_operator(alpha);
    benchmark::DoNotOptimize(op);
  }
}
BENCHMARK(BM_PhongBuild);

void BM_PhongRhBuild(benchmark::State& state) {
  double alpha = 1.0;
  for (auto _ : state) {
    alpha = alpha < 200 ? alpha + 0.37 : 1.0;
    BrdfOperator op = phong_operator_rh(alpha);
    benchmark::DoNotOptimize(op);
  }
}
BENCHMARK(BM_PhongRhBuild);

ShVector random_vector() {
  std::mt19937 rng(1);
  std::normal_distribution<double> n;
  ShVector v;
  for (int i = 0; i < 16; ++i) v[i] = n(rng);
  return v;
}

void BM_ApplyDoubleChecked(benchmark::State& state) {
  const BrdfOperator op = phong_operator(7.3);
  ShVector v = random_vector();
  for (auto _ : state) {
    benchmark::DoNotOptimize(v);
    ShVector t = op.apply(v);
    benchmark::DoNotOptimize(t);
  }
}
BENCHMARK(BM_ApplyDoubleChecked);

void BM_ApplyDouble(benchmark::State& state) {
  const BrdfOperator op = phong_operator(7.3);
  ShVector v = random_vector(), t;
  for (auto _ : state) {
    benchmark::DoNotOptimize(v.data());
    op.apply(v.data(), t.data());
    benchmark::DoNotOptimize(t.data());
  }
}
BENCHMARK(BM_ApplyDouble);

void BM_ApplyDenseDouble(benchmark::State& state) {  // reference: the dense 16x16 product
  const ShMatrix M = phong_operator(7.3).dense();
  ShVector v = random_vector();
  for (auto _ : state) {
    benchmark::DoNotOptimize(v.data());
    ShVector t = M * v;
    benchmark::DoNotOptimize(t.data());
  }
}
BENCHMARK(BM_ApplyDenseDouble);

void BM_ApplyFloat(benchmark::State& state) {
  const BrdfOperator op = phong_operator(7.3);
  const ShVector d = random_vector();
  float v[16], t[16];
  for (int i = 0; i < 16; ++i) v[i] = static_cast<float>(d[i]);
  for (auto _ : state) {
    benchmark::DoNotOptimize(v);
    op.apply(v, t);
    benchmark::DoNotOptimize(t);
  }
}
BENCHMARK(BM_ApplyFloat);

// SoA over n vectors (16 rows of n floats); items = vectors, so the report's
// items_per_second inverts to ns per vector.
void BM_ApplySoa(benchmark::State& state) {
  const std::size_t n = static_cast<std::size_t>(state.range(0));
  const BrdfOperator op = phong_operator(7.3);
  std::mt19937 rng(2);
  std::normal_distribution<float> g;
  std::vector<float> in(16 * n), out(16 * n);
  for (float& x : in) x = g(rng);
  for (auto _ : state) {
    op.apply_soa(in.data(), out.data(), n);
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()) * static_cast<int64_t>(n));
  state.counters["ns_per_vector"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * static_cast<double>(n),
      benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_ApplySoa)->Arg(256)->Arg(4096)->Arg(65536);

void BM_KernelBuildFunction(benchmark::State& state) {
  const int nodes = static_cast<int>(state.range(0));
  double k = 16;
  for (auto _ : state) {
    k = k < 32 ? k + 0.1 : 16;
    const Kernel1D rho = [k](double z) { return std::exp(k * (z - 1)); };
    BrdfOperator op = kernel_operator(rho, KernelDomain::kSphere, nodes);
    benchmark::DoNotOptimize(op);
  }
}
BENCHMARK(BM_KernelBuildFunction)->Arg(64)->Arg(256);

void BM_KernelBuildTable(benchmark::State& state) {
  KernelTable t;
  const int n = static_cast<int>(state.range(0));
  for (int k = 0; k < n; ++k) t.values.push_back(std::exp(16.0 * (double(k) / (n - 1) - 1)));
  for (auto _ : state) {
    BrdfOperator op = kernel_operator(t);
    benchmark::DoNotOptimize(op);
  }
}
BENCHMARK(BM_KernelBuildTable)->Arg(257);

}  // namespace
