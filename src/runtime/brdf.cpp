// BrdfOperator: storage, element access and the sparse applies (METHOD.md §5 step 4).
// Every 1D-kernel operator is one symmetric block per |m| over bands l = |m|..3,
// shared by +m and -m; see include/zhskin/brdf.hpp and docs/brdf.md.
#include "zhskin/brdf.hpp"

#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "zhskin/error.hpp"

namespace zhskin {
namespace {

// One |m| block: its size (bands m..3), offset in the block storage, and the SH
// indices i = l(l+1) ± m of its rows for +m and -m (METHOD.md §1 index rule).
struct BlockLayout {
  int m, n, offset;
  int plus[4];
  int minus[4];
};
constexpr BlockLayout kBlocks[4] = {
    {0, 4, 0, {0, 2, 6, 12}, {0, 2, 6, 12}},
    {1, 3, 16, {3, 7, 13}, {1, 5, 11}},
    {2, 2, 25, {8, 14}, {4, 10}},
    {3, 1, 29, {15}, {9}},
};

constexpr BrdfOperator::Key kUniqueKeys[BrdfOperator::kUniqueEntries] = {
    {0, 0, 0}, {0, 0, 1}, {0, 0, 2}, {0, 0, 3}, {0, 1, 1}, {0, 1, 2}, {0, 1, 3},
    {0, 2, 2}, {0, 2, 3}, {0, 3, 3}, {1, 1, 1}, {1, 1, 2}, {1, 1, 3}, {1, 2, 2},
    {1, 2, 3}, {1, 3, 3}, {2, 2, 2}, {2, 2, 3}, {2, 3, 3}, {3, 3, 3},
};

constexpr int block_slot(int m, int l1, int l2) {
  const BlockLayout& b = kBlocks[m];
  return b.offset + (l1 - m) * b.n + (l2 - m);
}

// out = M x for one 16-vector; x is copied first so in == out is fine.
template <class T>
inline void apply_one(const T* b, const T* in, T* out) {
  T x[kShCoeffs];
  for (int i = 0; i < kShCoeffs; ++i) x[i] = in[i];
  for (const BlockLayout& blk : kBlocks) {
    for (int sign = 0; sign < (blk.m == 0 ? 1 : 2); ++sign) {
      const int* idx = sign == 0 ? blk.plus : blk.minus;
      for (int a = 0; a < blk.n; ++a) {
        T acc = T(0);
        for (int c = 0; c < blk.n; ++c) acc += b[blk.offset + a * blk.n + c] * x[idx[c]];
        out[idx[a]] = acc;
      }
    }
  }
}

// W consecutive vectors of the SoA layout. The inputs of the chunk are loaded
// before any output is written, so in-place use is fine.
template <int W>
inline void apply_chunk(const float* b, const float* in, float* out, std::size_t stride) {
  float x[kShCoeffs][W];
  for (int i = 0; i < kShCoeffs; ++i)
    for (int w = 0; w < W; ++w) x[i][w] = in[i * stride + w];
  for (const BlockLayout& blk : kBlocks) {
    for (int sign = 0; sign < (blk.m == 0 ? 1 : 2); ++sign) {
      const int* idx = sign == 0 ? blk.plus : blk.minus;
      for (int a = 0; a < blk.n; ++a) {
        float acc[W] = {};
        for (int c = 0; c < blk.n; ++c) {
          const float coef = b[blk.offset + a * blk.n + c];
          for (int w = 0; w < W; ++w) acc[w] += coef * x[idx[c]][w];
        }
        float* dst = out + idx[a] * stride;
        for (int w = 0; w < W; ++w) dst[w] = acc[w];
      }
    }
  }
}

}  // namespace

BrdfOperator::Key BrdfOperator::unique_key(int u) {
  if (u < 0 || u >= kUniqueEntries) throw std::out_of_range("BrdfOperator::unique_key: index");
  return kUniqueKeys[u];
}

BrdfOperator BrdfOperator::from_unique(const std::array<double, kUniqueEntries>& u) {
  BrdfOperator op;
  for (int k = 0; k < kUniqueEntries; ++k) {
    const Key& key = kUniqueKeys[k];
    op.b_[block_slot(key.m, key.l1, key.l2)] = u[k];
    op.b_[block_slot(key.m, key.l2, key.l1)] = u[k];
  }
  for (int k = 0; k < kBlockValues; ++k) op.bf_[k] = static_cast<float>(op.b_[k]);
  return op;
}

std::array<double, BrdfOperator::kUniqueEntries> BrdfOperator::unique() const {
  std::array<double, kUniqueEntries> u{};
  for (int k = 0; k < kUniqueEntries; ++k) {
    const Key& key = kUniqueKeys[k];
    u[k] = b_[block_slot(key.m, key.l1, key.l2)];
  }
  return u;
}

double BrdfOperator::block(int m, int l1, int l2) const {
  if (m < 0 || m > 3 || l1 < m || l1 > 3 || l2 < m || l2 > 3)
    throw std::out_of_range("BrdfOperator::block: need 0 <= m <= l1, l2 <= 3");
  return b_[block_slot(m, l1, l2)];
}

double BrdfOperator::operator()(int i, int j) const {
  if (i < 0 || i >= kShCoeffs || j < 0 || j >= kShCoeffs)
    throw std::out_of_range("BrdfOperator: index outside 0..15");
  const int mi = sh_order_m(i), mj = sh_order_m(j);
  if (mi != mj) return 0.0;  // the φ integral selects m_i = m_j
  return b_[block_slot(std::abs(mi), sh_band(i), sh_band(j))];
}

ShMatrix BrdfOperator::dense() const {
  ShMatrix d;
  for (int i = 0; i < kShCoeffs; ++i)
    for (int j = 0; j < kShCoeffs; ++j) d(i, j) = (*this)(i, j);
  return d;
}

int BrdfOperator::nonzeros(double tol) const {
  int count = 0;
  for (int i = 0; i < kShCoeffs; ++i)
    for (int j = 0; j < kShCoeffs; ++j)
      if (std::abs((*this)(i, j)) > tol) ++count;
  return count;
}

ShVector BrdfOperator::apply(const ShVector& v) const {
  for (int i = 0; i < kShCoeffs; ++i)
    if (!std::isfinite(v[i]))
      fail("", "BRDF operator input: SH coefficient " + std::to_string(i) + " is not finite (" +
                   std::to_string(v[i]) + ")");
  ShVector t;
  apply_one(b_.data(), v.data(), t.data());
  return t;
}

void BrdfOperator::apply(const double* in, double* out) const noexcept {
  apply_one(b_.data(), in, out);
}

void BrdfOperator::apply(const float* in, float* out) const noexcept {
  apply_one(bf_.data(), in, out);
}

void BrdfOperator::apply_soa(const float* in, float* out, std::size_t n,
                             std::size_t stride) const noexcept {
  if (stride == 0) stride = n;
  constexpr int W = 16;
  std::size_t k = 0;
  for (; k + W <= n; k += W) apply_chunk<W>(bf_.data(), in + k, out + k, stride);
  for (; k < n; ++k) apply_chunk<1>(bf_.data(), in + k, out + k, stride);
}

std::string format_operator_table(const BrdfOperator& op, int digits, double tol) {
  std::string s = "| \\|m\\| | l | l' | entries (i, j) | value |\n|---|---|---|---|---|\n";
  const auto u = op.unique();
  char buf[64];
  for (int k = 0; k < BrdfOperator::kUniqueEntries; ++k) {
    if (!(std::abs(u[k]) > tol)) continue;
    const BrdfOperator::Key key = BrdfOperator::unique_key(k);
    std::string where;
    for (int sign : {1, -1}) {
      if (key.m == 0 && sign < 0) break;
      const int i = sh_index(key.l1, sign * key.m), j = sh_index(key.l2, sign * key.m);
      if (!where.empty()) where += ", ";
      std::snprintf(buf, sizeof buf, "(%d, %d)", i, j);
      where += buf;
      if (i != j) {
        std::snprintf(buf, sizeof buf, " (%d, %d)", j, i);
        where += buf;
      }
    }
    std::snprintf(buf, sizeof buf, "| %d | %d | %d | ", key.m, key.l1, key.l2);
    s += buf;
    s += where;
    std::snprintf(buf, sizeof buf, " | %.*g |\n", digits, u[k]);
    s += buf;
  }
  return s;
}

}  // namespace zhskin
