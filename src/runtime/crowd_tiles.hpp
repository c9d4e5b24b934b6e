// Internal: a crowd's step 1 on AMX tiles (Isa::amx; kernels/crowd_tiles.cpp, built with the AMX
// flags where the compiler has them; docs/runtime.md, "AMX tiles"). For one vertex block and 16
// characters at a time, C = A·B with
//   A[k][r] = the bf16 pair (hi, lo) of w = u_k[j_r] S_r (hi = w rounded to bf16's 8 bits, lo =
//             w - hi rounded: hi + lo = w to 2⁻¹⁶ relative),
//   B[q][r][lane] = the bf16 pair (x, x) of the block's int8 value X[r][q][lane] (exact),
// so that C[k][q][lane] = Σ_r (hi x + lo x) with exact products and float sums: the FMA path's
// Σ_r (u_j S_r) x to within 2·10⁻⁵ of Σ_r |w x| (a few 10⁻⁶ measured), not bit for bit. Rows are padded with zeros
// to whole tiles of 16, characters to whole tiles of 16. A thread calls begin() before and end()
// after its blocks (the tile configuration is per thread).
#pragma once

#include <cstddef>
#include <cstdint>

namespace zhskin::fast::tiles {

inline constexpr std::size_t kTile = 16;  // characters per tile (A, C); rows per tile (B)

inline std::size_t padded(std::size_t n) { return (n + kTile - 1) / kTile * kTile; }

void begin();  // this thread: 8 tiles of 16 rows × 64 bytes
void end();    // this thread: the tiles released

// B for a block's `rows` int8 rows X (the RowTables layout: parameter groups of `group`, X at the
// block's first row): B[(q · padded(rows) + r) · 16 + lane], rows past `rows` zero.
void pack_rows(const std::int8_t* X, std::size_t rows, int d, int group, std::uint32_t* B);

// A for the crowd's K characters, inputs u [k][j] (F per character), the block rows' inputs j_r
// and scales S_r: A[k · padded(rows) + r]; rows past `rows` and characters up to padded(K) zero.
void pack_weights(const float* u, std::size_t F, std::size_t K, const std::uint16_t* inputs, const float* S,
                  std::size_t rows, std::uint32_t* A);

// For the 16 characters whose A rows start at A: P + k · p_stride bytes + q · 64 bytes holds
// C[k][q][0..15] for q < d (P 64-byte aligned).
void multiply(const std::uint32_t* A, const std::uint32_t* B, std::size_t rows, int d, float* P, std::size_t p_stride);

}  // namespace zhskin::fast::tiles
