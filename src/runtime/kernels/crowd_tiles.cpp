// A crowd's step 1 on AMX-BF16 tiles (crowd_tiles.hpp). Built with -mamx-tile -mamx-bf16
// -mavx512bf16 (CMakeLists.txt) and called only where isa_supported(Isa::amx): the CPU has the
// instructions and Linux granted this process the tile state (isa.cpp).
#include "../crowd_tiles.hpp"

#include <immintrin.h>

#include <cstring>

namespace zhskin::fast::tiles {
namespace {

// LDTILECFG's 64-byte operand, palette 1.
struct alignas(64) TileConfig {
  std::uint8_t palette = 1, start_row = 0;
  std::uint8_t reserved[14] = {};
  std::uint16_t colsb[16] = {};
  std::uint8_t rows[16] = {};
};

// Lanes of 16-bit bf16 in the low halves of 32-bit lanes -> their float values.
inline __m512 bf16_to_float(__m256bh h) {
  return _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_cvtepu16_epi32(reinterpret_cast<__m256i&>(h)), 16));
}

constexpr TileConfig tile_config() {
  TileConfig c;
  for (int t = 0; t < 8; ++t) c.colsb[t] = 64, c.rows[t] = kTile;
  return c;
}
// In static storage: GCC 12 does not see LDTILECFG read its operand and drops the stores that
// would fill one on the stack.
constexpr TileConfig kTileConfig = tile_config();

}  // namespace

void begin() { _tile_loadconfig(&kTileConfig); }

void end() { _tile_release(); }

void pack_rows(const std::int8_t* X, std::size_t rows, int d, int group, std::uint32_t* B) {
  const std::size_t R = padded(rows);
  for (int q0 = 0; q0 < d; q0 += group) {
    const int nq = d - q0 < group ? d - q0 : group;
    const std::int8_t* g = X + std::size_t(q0) * rows * kTile;
    for (int t = 0; t < nq; ++t) {
      std::uint32_t* out = B + std::size_t(q0 + t) * R * kTile;
      for (std::size_t r = 0; r < rows; ++r) {
        const __m128i x = _mm_load_si128(reinterpret_cast<const __m128i*>(g + (r * nq + t) * kTile));
        // An int8 as float has at most 8 significant bits: its top 16 bits are its bf16, exactly.
        const __m512i f = _mm512_castps_si512(_mm512_cvtepi32_ps(_mm512_cvtepi8_epi32(x)));
        _mm512_store_si512(out + r * kTile, _mm512_or_si512(f, _mm512_srli_epi32(f, 16)));
      }
      for (std::size_t r = rows; r < R; ++r) _mm512_store_si512(out + r * kTile, _mm512_setzero_si512());
    }
  }
}

void pack_weights(const float* u, std::size_t F, std::size_t K, const std::uint16_t* inputs, const float* S,
                  std::size_t rows, std::uint32_t* A) {
  const std::size_t R = padded(rows);
  const bool contiguous = std::size_t(inputs[rows - 1] - inputs[0]) == rows - 1;  // inputs ascend in a block
  for (std::size_t k = 0; k < K; ++k) {
    const float* uk = u + k * F;
    std::uint32_t* out = A + k * R;
    for (std::size_t r0 = 0; r0 < R; r0 += kTile) {
      const std::size_t left = rows > r0 ? rows - r0 : 0;
      const __mmask16 m = left >= kTile ? __mmask16(0xffff) : __mmask16((1u << left) - 1);
      const __m512 s = _mm512_maskz_loadu_ps(m, S + r0);
      __m512 x;
      if (contiguous) {
        x = _mm512_maskz_loadu_ps(m, uk + inputs[0] + r0);
      } else {
        const __m512i j = _mm512_cvtepu16_epi32(_mm256_maskz_loadu_epi16(m, inputs + r0));
        x = _mm512_mask_i32gather_ps(_mm512_setzero_ps(), m, j, uk, 4);
      }
      const __m512 w = _mm512_mul_ps(x, s);  // u_j S_r, the product the FMA path forms
      const __m256bh hi = _mm512_cvtneps_pbh(w);
      const __m256bh lo = _mm512_cvtneps_pbh(_mm512_sub_ps(w, bf16_to_float(hi)));
      const __m512i pair = _mm512_or_si512(_mm512_cvtepu16_epi32(reinterpret_cast<const __m256i&>(hi)),
                                           _mm512_slli_epi32(_mm512_cvtepu16_epi32(reinterpret_cast<const __m256i&>(lo)), 16));
      _mm512_storeu_si512(out + r0, pair);
    }
  }
  for (std::size_t k = K; k < padded(K); ++k) std::memset(A + k * R, 0, R * sizeof(std::uint32_t));
}

// A row tile of the 16 characters' A into tile 0, of two parameters' B into tiles 4 and 5, their
// C in tiles 6 and 7. (Holding A in tiles 0-3 across the parameters measured the same.)
void multiply(const std::uint32_t* A, const std::uint32_t* B, std::size_t rows, int d, float* P, std::size_t p_stride) {
  const std::size_t R = padded(rows), a_stride = R * sizeof(std::uint32_t);
  for (int q = 0; q < d; q += 2) {
    const bool two = q + 1 < d;
    const std::uint32_t* b0 = B + std::size_t(q) * R * kTile;
    const std::uint32_t* b1 = b0 + R * kTile;
    _tile_zero(6);
    _tile_zero(7);
    for (std::size_t r = 0; r < R; r += kTile) {
      _tile_loadd(0, A + r, a_stride);
      _tile_loadd(4, b0 + r * kTile, 64);
      _tile_dpbf16ps(6, 0, 4);
      if (two) {
        _tile_loadd(5, b1 + r * kTile, 64);
        _tile_dpbf16ps(7, 0, 5);
      }
    }
    _tile_stored(6, P + std::size_t(q) * kTile, p_stride);
    if (two) _tile_stored(7, P + std::size_t(q + 1) * kTile, p_stride);
  }
}

}  // namespace zhskin::fast::tiles
