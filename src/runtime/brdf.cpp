// BrdfOperator: storage, element access and the sparse applies (METHOD.md §5 step 4).
// Every 1D-kernel operator is one symmetric block per |m| over bands l = |m|..3,
// shared by +m and -m; see include/zhskin/runtime/brdf.hpp and docs/brdf.md.
#include "zhskin/runtime/brdf.hpp"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <string>

#include "zhskin/runtime/error.hpp"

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

// out = M x for one 16-vector, written out: 44 multiply-adds. The inputs are
// read before any output is written, so in == out is fine. Block layout as kBlocks.
template <class C, class T>
inline void apply_one(const C* b, const T* in, T* out) {
  // |m| = 0: rows 0, 2, 6, 12 (b[0..15])
  const T a0 = in[0], a1 = in[2], a2 = in[6], a3 = in[12];
  // |m| = 1: +1 rows 3, 7, 13; -1 rows 1, 5, 11 (b[16..24])
  const T p0 = in[3], p1 = in[7], p2 = in[13], n0 = in[1], n1 = in[5], n2 = in[11];
  // |m| = 2: +2 rows 8, 14; -2 rows 4, 10 (b[25..28]); |m| = 3: rows 15, 9 (b[29])
  const T q0 = in[8], q1 = in[14], r0 = in[4], r1 = in[10], s0 = in[15], t0 = in[9];
  out[0] = b[0] * a0 + b[1] * a1 + b[2] * a2 + b[3] * a3;
  out[2] = b[4] * a0 + b[5] * a1 + b[6] * a2 + b[7] * a3;
  out[6] = b[8] * a0 + b[9] * a1 + b[10] * a2 + b[11] * a3;
  out[12] = b[12] * a0 + b[13] * a1 + b[14] * a2 + b[15] * a3;
  out[3] = b[16] * p0 + b[17] * p1 + b[18] * p2;
  out[7] = b[19] * p0 + b[20] * p1 + b[21] * p2;
  out[13] = b[22] * p0 + b[23] * p1 + b[24] * p2;
  out[1] = b[16] * n0 + b[17] * n1 + b[18] * n2;
  out[5] = b[19] * n0 + b[20] * n1 + b[21] * n2;
  out[11] = b[22] * n0 + b[23] * n1 + b[24] * n2;
  out[8] = b[25] * q0 + b[26] * q1;
  out[14] = b[27] * q0 + b[28] * q1;
  out[4] = b[25] * r0 + b[26] * r1;
  out[10] = b[27] * r0 + b[28] * r1;
  out[15] = b[29] * s0;
  out[9] = b[29] * t0;
}

// SoA: one pass per block (|m| = 0, ±1, ±2, ±3) over all n vectors, eight at a
// time as one 8-lane value per SH row (GCC/Clang vector extension: one AVX
// register under x86-64-v3, two SSE registers otherwise). A pass touches only its
// block's N rows, so few rows stream at once (16 rows a large power-of-two stride
// apart would collide in the L1 sets); the block's loads come before its stores,
// so in place is fine.
using Lanes8 = float __attribute__((vector_size(32)));
inline Lanes8 load8(const float* p) {
  Lanes8 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
inline void store8(float* p, Lanes8 v) { std::memcpy(p, &v, sizeof v); }

template <int N>
void block_pass(const float* B, const int* rows, const float* in, float* out, std::size_t stride,
                std::size_t n) {
  const float* src[N];
  float* dst[N];
  for (int a = 0; a < N; ++a) {
    src[a] = in + rows[a] * stride;
    dst[a] = out + rows[a] * stride;
  }
  std::size_t k = 0;
  for (; k + 8 <= n; k += 8) {
    Lanes8 x[N], y[N];
    for (int c = 0; c < N; ++c) x[c] = load8(src[c] + k);
    for (int a = 0; a < N; ++a) {
      y[a] = B[a * N] * x[0];
      for (int c = 1; c < N; ++c) y[a] += B[a * N + c] * x[c];
    }
    for (int a = 0; a < N; ++a) store8(dst[a] + k, y[a]);
  }
  for (; k < n; ++k) {
    float x[N], y[N];
    for (int c = 0; c < N; ++c) x[c] = src[c][k];
    for (int a = 0; a < N; ++a) {
      y[a] = B[a * N] * x[0];
      for (int c = 1; c < N; ++c) y[a] += B[a * N + c] * x[c];
    }
    for (int a = 0; a < N; ++a) dst[a][k] = y[a];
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
      fail("BRDF operator input: SH coefficient " + std::to_string(i) + " is not finite (" +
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
  const float* b = bf_.data();
  for (const BlockLayout& blk : kBlocks) {
    for (int sign = 0; sign < (blk.m == 0 ? 1 : 2); ++sign) {
      const int* rows = sign == 0 ? blk.plus : blk.minus;
      switch (blk.n) {
        case 4: block_pass<4>(b + blk.offset, rows, in, out, stride, n); break;
        case 3: block_pass<3>(b + blk.offset, rows, in, out, stride, n); break;
        case 2: block_pass<2>(b + blk.offset, rows, in, out, stride, n); break;
        default: block_pass<1>(b + blk.offset, rows, in, out, stride, n); break;
      }
    }
  }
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
