// Micro-benchmarks of ZH lobes (docs/zh.md): ZH -> SH (double and the float runtime
// path) and lobe fits, cold and warm-started along a smooth path as in a bake.
#include <benchmark/benchmark.h>

#include <cmath>
#include <vector>

#include "zhskin/runtime/zh.hpp"

namespace {

using namespace zhskin;
constexpr double kPi = 3.14159265358979323846;

// SH of the upper hemisphere minus two caps (visibility-like), Fibonacci quadrature.
ShVector capped_hemisphere(const Vec3& c1, double cos1, const Vec3& c2, double cos2) {
  ShVector v = ShVector::Zero();
  const int n = 8000;
  const double golden = kPi * (3 - std::sqrt(5.0));
  for (int i = 0; i < n / 2; ++i) {
    const double z = 1 - 2 * (i + 0.5) / n, r = std::sqrt(1 - z * z);
    const Vec3 s(r * std::cos(golden * i), r * std::sin(golden * i), z);
    if (s.dot(c1) > cos1 || s.dot(c2) > cos2) continue;
    double y[16];
    sh_eval_unit(s.x(), s.y(), s.z(), y);
    for (int q = 0; q < 16; ++q) v[q] += y[q] * 4 * kPi / n;
  }
  return v;
}

// A smooth path of 128 visibility-like vectors (the caps move ~1 degree per frame).
const std::vector<ShVector>& path() {
  static const std::vector<ShVector> p = [] {
    std::vector<ShVector> out;
    for (int t = 0; t < 128; ++t) {
      const double ph = 0.02 * t;
      out.push_back(capped_hemisphere(Vec3(std::cos(ph), std::sin(ph), 0.3).normalized(), std::cos(0.6),
                                      Vec3(-0.5, std::cos(0.5 * ph), 0.6).normalized(), std::cos(0.4)));
    }
    return out;
  }();
  return p;
}

// 64 unrelated visibility-like vectors for cold fits.
const std::vector<ShVector>& scattered() {
  static const std::vector<ShVector> p = [] {
    std::vector<ShVector> out;
    for (int t = 0; t < 64; ++t) {
      const double a = 0.7 * t, b = 1.3 * t + 0.4;
      out.push_back(capped_hemisphere(Vec3(std::cos(a), std::sin(a), 0.2 + 0.01 * t).normalized(),
                                      std::cos(0.3 + 0.01 * t), Vec3(std::sin(b), std::cos(b), 0.5).normalized(),
                                      std::cos(0.5)));
    }
    return out;
  }();
  return p;
}

std::vector<ZhLobe> two_lobes() {
  return {ZhLobe{Vec3(0.3, -0.2, 0.93).normalized(), Eigen::Vector4d(1.2, 1.1, 0.4, -0.2)},
          ZhLobe{Vec3(0.8, 0.3, 0.5).normalized(), Eigen::Vector4d(0.0, 0.6, -0.5, 0.3)}};
}

void BM_ZhToSh_TwoLobes_Double(benchmark::State& state) {
  const std::vector<ZhLobe> lobes = two_lobes();
  for (auto _ : state) {
    ShVector h = zh_to_sh(lobes);
    benchmark::DoNotOptimize(h);
  }
}
BENCHMARK(BM_ZhToSh_TwoLobes_Double);

void BM_ZhToSh_TwoLobes_Float(benchmark::State& state) {
  ZhLobeF lf[2];
  const std::vector<ZhLobe> lobes = two_lobes();
  for (int x = 0; x < 2; ++x) {
    for (int j = 0; j < 3; ++j) lf[x].axis[j] = static_cast<float>(lobes[x].axis[j]);
    for (int l = 0; l < 4; ++l) lf[x].g[l] = static_cast<float>(lobes[x].g[l]);
  }
  float out[16];
  for (auto _ : state) {
    benchmark::DoNotOptimize(lf);
    zh_to_sh(lf, 2, out);
    benchmark::DoNotOptimize(out);
  }
}
BENCHMARK(BM_ZhToSh_TwoLobes_Float);

void BM_ZhDecode_TwoLobes_Float(benchmark::State& state) {
  std::vector<double> p(zh_param_count(2));
  zh_encode(two_lobes(), p);
  const std::vector<float> pf(p.begin(), p.end());
  ZhLobeF lf[2];
  for (auto _ : state) {
    benchmark::DoNotOptimize(pf.data());
    zh_decode(pf.data(), 2, ZhAxisEncoding::kHemisphereXY, lf);
    benchmark::DoNotOptimize(lf);
  }
}
BENCHMARK(BM_ZhDecode_TwoLobes_Float);

// Cold fit of c lobes, cycling over 64 unrelated visibility-like vectors.
void BM_ZhFit_Cold(benchmark::State& state) {
  const int c = static_cast<int>(state.range(0));
  const auto& vs = scattered();
  std::size_t k = 0;
  long iterations = 0;
  for (auto _ : state) {
    const ZhFit fit = zh_fit(vs[k], c);
    iterations += fit.iterations;
    benchmark::DoNotOptimize(fit.residual);
    k = (k + 1) % vs.size();
  }
  state.counters["lm_iters"] = static_cast<double>(iterations) / static_cast<double>(state.iterations());
}
BENCHMARK(BM_ZhFit_Cold)->Arg(1)->Arg(2)->Arg(3);

// Warm-started fit of frame t from the fit of frame t-1 along a smooth path (the bake's
// per-vertex step): the warm lobes are precomputed, so each call is one frame's fit.
void BM_ZhFit_Warm(benchmark::State& state) {
  const int c = static_cast<int>(state.range(0));
  const auto& vs = path();
  std::vector<ZhFit> prev(vs.size());
  prev[0] = zh_fit(vs[0], c);
  for (std::size_t t = 1; t < vs.size(); ++t) prev[t] = zh_fit_warm(vs[t], prev[t - 1].lobes.span());
  std::size_t t = 1;
  long iterations = 0;
  for (auto _ : state) {
    const ZhFit fit = zh_fit_warm(vs[t], prev[t - 1].lobes.span());
    iterations += fit.iterations;
    benchmark::DoNotOptimize(fit.residual);
    t = t + 1 < vs.size() ? t + 1 : 1;
  }
  state.counters["lm_iters"] = static_cast<double>(iterations) / static_cast<double>(state.iterations());
}
BENCHMARK(BM_ZhFit_Warm)->Arg(1)->Arg(2)->Arg(3);

}  // namespace
