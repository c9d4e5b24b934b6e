// The pose code's MLP layer for 32 characters at once in AVX-512 registers (pose_code_kernels.hpp),
// compiled with -march=x86-64-v4 (CMakeLists.txt) and called by PoseCode::evaluate_batch when the
// shading runs AVX-512 (default_isa). The characters lie across the lanes, so each (row, character)
// value is the chain pose_code.cpp computes for that character alone: FMAs over the inputs in
// order from zero, the same bits. Raw pointers and intrinsics only: nothing here may instantiate a
// header's inline function (ODR, as in shade_kernels.cpp).
#include <immintrin.h>

#include <cstddef>

#include "../pose_code_kernels.hpp"

namespace zhskin::mlp {
namespace {

// Rows [o, o + R) for the 32 characters (two registers): 2R accumulators, per input R weight
// broadcasts and two loads.
template <int R>
void rows_of_32(const float* WT, int in, int out, int o, const float* h, float* y) {
  __m512 acc[R][2];
  for (int r = 0; r < R; ++r) acc[r][0] = acc[r][1] = _mm512_setzero_ps();
#pragma GCC unroll 2
  for (int i = 0; i < in; ++i) {
    const __m512 h0 = _mm512_load_ps(h + std::size_t(i) * kBatchLanes);
    const __m512 h1 = _mm512_load_ps(h + std::size_t(i) * kBatchLanes + 16);
    const float* w = WT + std::size_t(i) * std::size_t(out) + std::size_t(o);
    for (int r = 0; r < R; ++r) {
      const __m512 wb = _mm512_set1_ps(w[r]);
      acc[r][0] = _mm512_fmadd_ps(wb, h0, acc[r][0]);
      acc[r][1] = _mm512_fmadd_ps(wb, h1, acc[r][1]);
    }
  }
  for (int r = 0; r < R; ++r) {
    _mm512_store_ps(y + std::size_t(o + r) * kBatchLanes, acc[r][0]);
    _mm512_store_ps(y + std::size_t(o + r) * kBatchLanes + 16, acc[r][1]);
  }
}

}  // namespace

void layer_batch_avx512(const float* WT, int in, int out, const float* h, float* y) {
  int o = 0;
  for (; o + 12 <= out; o += 12) rows_of_32<12>(WT, in, out, o, h, y);
  for (; o < out; ++o) rows_of_32<1>(WT, in, out, o, h, y);
}

}  // namespace zhskin::mlp
