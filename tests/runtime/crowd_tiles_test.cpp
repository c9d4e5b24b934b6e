// A crowd's step 1 on AMX tiles (src/runtime/crowd_tiles.hpp, Isa::amx) against a double sum
// Σ_r u_k[j_r] S_r X[r] over the rows, for row counts within one tile, at a tile's edge and over
// four tiles, contiguous and sparse inputs, an odd parameter count and a partial tile of
// characters. Skipped where the build has no tile kernels (ZHSKIN_TEST_HAVE_TILES) or the CPU (or
// Linux) does not give this process the tiles.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "../../src/runtime/crowd_tiles.hpp"
#include "../../src/runtime/shade_kernels.hpp"
#include "zhskin/runtime/isa.hpp"

using namespace zhskin;
using fast::W;
namespace tiles = fast::tiles;

#if ZHSKIN_TEST_HAVE_TILES
namespace {

struct Case {
  std::size_t rows;
  int d, group;
  bool contiguous;
};

// The largest |C - Σ| / Σ_r |u S X| over every output of K characters.
void check(const Case& t, std::size_t K) {
  std::mt19937 rng(unsigned(t.rows * 131 + t.d));
  std::uniform_int_distribution<int> q8(-127, 127);
  std::uniform_real_distribution<float> uni(-2.0f, 2.0f), scale(1e-4f, 1e-2f);
  const std::size_t F = 80, R = tiles::padded(t.rows), Kp = tiles::padded(K);
  std::vector<std::uint16_t> inputs(t.rows);
  for (std::size_t r = 0; r < t.rows; ++r) inputs[r] = std::uint16_t(t.contiguous ? 3 + r : r * (F - 1) / t.rows);
  fast::AlignedVector<std::int8_t> X(t.rows * std::size_t(t.d) * W);
  for (auto& x : X) x = std::int8_t(q8(rng));
  std::vector<float> S(t.rows), u(K * F);
  for (auto& s : S) s = scale(rng);
  for (auto& v : u) v = uni(rng);
  fast::AlignedVector<std::uint32_t> A(Kp * R), B(std::size_t(t.d) * R * W);
  tiles::pack_rows(X.data(), t.rows, t.d, t.group, B.data());
  tiles::pack_weights(u.data(), F, K, inputs.data(), S.data(), t.rows, A.data());
  struct alignas(64) Block {
    float p[fast::kMaxParams][W];
  };
  std::vector<Block, fast::AlignedAllocator<Block>> P(Kp);
  tiles::begin();
  for (std::size_t k0 = 0; k0 < K; k0 += tiles::kTile)
    tiles::multiply(A.data() + k0 * R, B.data(), t.rows, t.d, &P[k0].p[0][0], sizeof(Block));
  tiles::end();
  double worst = 0;
  for (std::size_t k = 0; k < K; ++k)
    for (int q = 0; q < t.d; ++q)
      for (int lane = 0; lane < W; ++lane) {
        double sum = 0, mag = 0;
        for (std::size_t r = 0; r < t.rows; ++r) {
          const double x = X[fast::row_layout_index(0, t.rows, t.d, t.group, r, q, lane)];
          const double term = double(u[k * F + inputs[r]]) * double(S[r]) * x;
          sum += term, mag += std::abs(term);
        }
        worst = std::max(worst, std::abs(double(P[k].p[q][lane]) - sum) / mag);
      }
  // Products are exact and hi + lo = u S to 2⁻¹⁶ (1.5e-5); the float sums add a few units of 2⁻²⁴
  // per row. The hi halves alone would leave up to 2⁻⁸.
  EXPECT_LT(worst, 2e-5) << t.rows << " rows, d " << t.d << ", " << K << " characters";
  EXPECT_GT(worst, 0.0);  // float sums: not the double sum exactly
  std::printf("%3zu rows, d %2d, %s, %zu characters: %.3g of sum |terms|\n", t.rows, t.d,
              t.contiguous ? "contiguous" : "sparse    ", K, worst);
}

}  // namespace

#endif

TEST(CrowdTiles, MultiplyMatchesTheDoubleSum) {
#if !ZHSKIN_TEST_HAVE_TILES
  GTEST_SKIP() << "this build has no tile kernels (the compiler lacks -mamx-tile -mamx-bf16)";
#else
  if (!isa_supported(Isa::amx)) GTEST_SKIP() << "no AMX tiles on this machine";
  for (const Case& t : {Case{61, 16, 8, true}, Case{16, 16, 8, true}, Case{5, 11, 4, false}, Case{49, 11, 8, false},
                        Case{64, 16, 4, true}, Case{70, 21, 8, false}})
    for (std::size_t K : {16, 37})
      check(t, K);
#endif
}
