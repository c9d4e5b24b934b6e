// zhskin bench's machine measurements (bench_support.hpp): a STREAM-like triad and an
// FMA-throughput loop, measured in the same run as the shading, and a case's bounds from them.
#include <immintrin.h>

#include <algorithm>
#include <vector>

#include <tbb/parallel_for.h>

#include "bench_support.hpp"
#include "zhskin/runtime/threads.hpp"

namespace zhskin::cli::bench {
namespace {

// Independent FMA chains per thread: GFLOP/s (an FMA = 2 flops per lane), in the widest registers
// of the ISA the shading runs (AVX-512: 16 lanes, else AVX2: 8; scalar is measured as AVX2, the
// machine's own FMA peak for a build without vector code).
template <class Loop>
double fma_gflops_with(int threads, int lanes, Loop loop) {
  const ThreadLimit gc(threads);
  const long iters = 20'000'000;
  double best = 1e300;
  for (int rep = 0; rep < 3; ++rep) {
    const auto t0 = Clock::now();
    tbb::parallel_for(0, threads, [&](int) { loop(iters); });
    best = std::min(best, seconds_since(t0));
  }
  return double(threads) * iters * 10 * 2 * lanes / best / 1e9;
}

void fma_loop_avx2(long iters) {
  __m256 acc[10];
  for (int k = 0; k < 10; ++k) acc[k] = _mm256_set1_ps(float(k));
  const __m256 m = _mm256_set1_ps(0.999999f), ad = _mm256_set1_ps(1e-7f);
  for (long i = 0; i < iters; ++i)
    for (int k = 0; k < 10; ++k) acc[k] = _mm256_fmadd_ps(acc[k], m, ad);
  float out[8];
  __m256 s = acc[0];
  for (int k = 1; k < 10; ++k) s = _mm256_add_ps(s, acc[k]);
  _mm256_storeu_ps(out, s);
  volatile float sink = out[0];
  (void)sink;
}

[[gnu::target("avx512f")]] void fma_loop_avx512(long iters) {
  __m512 acc[10];
  for (int k = 0; k < 10; ++k) acc[k] = _mm512_set1_ps(float(k));
  const __m512 m = _mm512_set1_ps(0.999999f), ad = _mm512_set1_ps(1e-7f);
  for (long i = 0; i < iters; ++i)
    for (int k = 0; k < 10; ++k) acc[k] = _mm512_fmadd_ps(acc[k], m, ad);
  __m512 s = acc[0];
  for (int k = 1; k < 10; ++k) s = _mm512_add_ps(s, acc[k]);
  volatile float sink = _mm512_reduce_add_ps(s);
  (void)sink;
}

}  // namespace

double stream_triad_gbps(int threads) {
  const ThreadLimit gc(threads);
  const std::size_t n = std::size_t(8) << 20;
  std::vector<float> a(n, 0.0f), b(n, 1.0f), c(n, 2.0f);
  double best = 1e300;
  for (int rep = 0; rep < 5; ++rep) {
    const auto t0 = Clock::now();
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1 << 16), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i != r.end(); ++i) a[i] = b[i] + 1.5f * c[i];
    });
    best = std::min(best, seconds_since(t0));
  }
  volatile float sink = a[n / 2];
  (void)sink;
  return 3.0 * 4.0 * double(n) / best / 1e9;
}

double fma_gflops(int threads, Isa isa) {
  if (isa == Isa::avx512) return fma_gflops_with(threads, 16, fma_loop_avx512);
  return fma_gflops_with(threads, 8, fma_loop_avx2);
}

nlohmann::json bounds_json(double bytes, double flops, double fps, const Roofs& roof) {
  const double bw = roof.gbps * 1e9 / bytes, fl = roof.gflops * 1e9 / flops, lower = std::min(bw, fl);
  return {{"bandwidth_bound_fps", bw},
          {"flop_bound_fps", fl},
          {"bound", bw < fl ? "bandwidth" : "flops"},
          {"fraction_of_bound", fps / lower},
          {"roof_gbps", roof.gbps},
          {"roof_gflops", roof.gflops}};
}

}  // namespace zhskin::cli::bench
