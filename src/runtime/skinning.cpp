// Linear blend skinning of positions, normals and rest tangents into the per-vertex
// frames F = [t b n] (METHOD.md §2, §5 step 0; zhskin/runtime/character.hpp).
//
// Skinner: single precision, vertices in blocks of 8 lanes (structure of arrays: one
// AVX2 register per attribute, with a portable scalar fallback), a fixed k influences
// per vertex padded with zero weights, blocks spread over oneTBB workers. skin_reference: the same formulas in
// scalar double precision for tests.
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/LU>
#if defined(__AVX2__) && defined(__FMA__)
#include <immintrin.h>
#endif
#include <algorithm>
#include <array>
#include <cmath>

#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/sh.hpp"

namespace zhskin {

namespace {
constexpr int kLanes = 8;
constexpr int kAttrs = 9;            // rest px py pz nx ny nz tx ty tz
constexpr std::size_t kMaxStackBones = 512;
constexpr std::size_t kGrainBlocks = 48;  // 384 vertices per task

// One block of 8 vertices: m = Σ_k w_k S_k (12 rows x 8 lanes), then
//   p' = M p,  n' = sign(det A) cof(A) n / |.|,  t' = A t - (A t · n') n' normalised,
//   b' = n' × t',
// with cof(A) = [a1×a2, a2×a0, a0×a1] (columns) = det(A)·A⁻ᵀ. A collapsed blend leaves
// |n'| or |t'| ≈ 0 (branch-free here; repaired by the caller).
#if defined(__AVX2__) && defined(__FMA__)
inline __m256 fmadd(__m256 a, __m256 b, __m256 c) { return _mm256_fmadd_ps(a, b, c); }
inline __m256 fmsub(__m256 a, __m256 b, __m256 c) { return _mm256_fmsub_ps(a, b, c); }

// In-register transpose of an 8x8 float matrix (rows r[0..7] become its columns).
inline void transpose8(__m256 r[8]) {
  const __m256 t0 = _mm256_unpacklo_ps(r[0], r[1]), t1 = _mm256_unpackhi_ps(r[0], r[1]);
  const __m256 t2 = _mm256_unpacklo_ps(r[2], r[3]), t3 = _mm256_unpackhi_ps(r[2], r[3]);
  const __m256 t4 = _mm256_unpacklo_ps(r[4], r[5]), t5 = _mm256_unpackhi_ps(r[4], r[5]);
  const __m256 t6 = _mm256_unpacklo_ps(r[6], r[7]), t7 = _mm256_unpackhi_ps(r[6], r[7]);
  const __m256 u0 = _mm256_shuffle_ps(t0, t2, _MM_SHUFFLE(1, 0, 1, 0)), u1 = _mm256_shuffle_ps(t0, t2, _MM_SHUFFLE(3, 2, 3, 2));
  const __m256 u2 = _mm256_shuffle_ps(t1, t3, _MM_SHUFFLE(1, 0, 1, 0)), u3 = _mm256_shuffle_ps(t1, t3, _MM_SHUFFLE(3, 2, 3, 2));
  const __m256 u4 = _mm256_shuffle_ps(t4, t6, _MM_SHUFFLE(1, 0, 1, 0)), u5 = _mm256_shuffle_ps(t4, t6, _MM_SHUFFLE(3, 2, 3, 2));
  const __m256 u6 = _mm256_shuffle_ps(t5, t7, _MM_SHUFFLE(1, 0, 1, 0)), u7 = _mm256_shuffle_ps(t5, t7, _MM_SHUFFLE(3, 2, 3, 2));
  r[0] = _mm256_permute2f128_ps(u0, u4, 0x20), r[1] = _mm256_permute2f128_ps(u1, u5, 0x20);
  r[2] = _mm256_permute2f128_ps(u2, u6, 0x20), r[3] = _mm256_permute2f128_ps(u3, u7, 0x20);
  r[4] = _mm256_permute2f128_ps(u0, u4, 0x31), r[5] = _mm256_permute2f128_ps(u1, u5, 0x31);
  r[6] = _mm256_permute2f128_ps(u2, u6, 0x31), r[7] = _mm256_permute2f128_ps(u3, u7, 0x31);
}

void skin_block(const float* mats, const std::uint32_t* bi, const float* wi, int k, const float* r,
                float m_out[12][kLanes], float o[12][kLanes]) {
  // Blend per lane from contiguous bone rows (two loads per influence), then transpose
  // the 8 lanes x 12 entries into 12 registers of 8 lanes.
  alignas(32) float ma[kLanes][16];
  for (int l = 0; l < kLanes; ++l) {
    __m256 lo = _mm256_setzero_ps();
    __m128 hi = _mm_setzero_ps();
    for (int q = 0; q < k; ++q) {
      const float w = wi[q * kLanes + l];
      const float* s = mats + 12 * std::size_t(bi[q * kLanes + l]);
      lo = fmadd(_mm256_set1_ps(w), _mm256_loadu_ps(s), lo);
      hi = _mm_fmadd_ps(_mm_set1_ps(w), _mm_loadu_ps(s + 8), hi);
    }
    _mm256_store_ps(ma[l], lo);
    _mm_store_ps(ma[l] + 8, hi);
    _mm_store_ps(ma[l] + 12, _mm_setzero_ps());
  }
  __m256 m[16];
  for (int half = 0; half < 2; ++half) {
    __m256 rr[8];
    for (int l = 0; l < kLanes; ++l) rr[l] = _mm256_load_ps(ma[l] + 8 * half);
    transpose8(rr);
    for (int e = 0; e < 8; ++e) m[8 * half + e] = rr[e];
  }
  for (int e = 0; e < 12; ++e) _mm256_store_ps(m_out[e], m[e]);
  auto ld = [&](int a) { return _mm256_loadu_ps(r + a * kLanes); };
  const __m256 px = ld(0), py = ld(1), pz = ld(2), nx = ld(3), ny = ld(4), nz = ld(5), tx = ld(6), ty = ld(7), tz = ld(8);
  const __m256 a0x = m[0], a0y = m[4], a0z = m[8];
  const __m256 a1x = m[1], a1y = m[5], a1z = m[9];
  const __m256 a2x = m[2], a2y = m[6], a2z = m[10];
  _mm256_store_ps(o[0], fmadd(a0x, px, fmadd(a1x, py, fmadd(a2x, pz, m[3]))));
  _mm256_store_ps(o[1], fmadd(a0y, px, fmadd(a1y, py, fmadd(a2y, pz, m[7]))));
  _mm256_store_ps(o[2], fmadd(a0z, px, fmadd(a1z, py, fmadd(a2z, pz, m[11]))));
  const __m256 c0x = fmsub(a1y, a2z, _mm256_mul_ps(a1z, a2y)), c0y = fmsub(a1z, a2x, _mm256_mul_ps(a1x, a2z)),
               c0z = fmsub(a1x, a2y, _mm256_mul_ps(a1y, a2x));
  const __m256 c1x = fmsub(a2y, a0z, _mm256_mul_ps(a2z, a0y)), c1y = fmsub(a2z, a0x, _mm256_mul_ps(a2x, a0z)),
               c1z = fmsub(a2x, a0y, _mm256_mul_ps(a2y, a0x));
  const __m256 c2x = fmsub(a0y, a1z, _mm256_mul_ps(a0z, a1y)), c2y = fmsub(a0z, a1x, _mm256_mul_ps(a0x, a1z)),
               c2z = fmsub(a0x, a1y, _mm256_mul_ps(a0y, a1x));
  const __m256 det = fmadd(a0x, c0x, fmadd(a0y, c0y, _mm256_mul_ps(a0z, c0z)));
  __m256 qx = fmadd(c0x, nx, fmadd(c1x, ny, _mm256_mul_ps(c2x, nz)));
  __m256 qy = fmadd(c0y, nx, fmadd(c1y, ny, _mm256_mul_ps(c2y, nz)));
  __m256 qz = fmadd(c0z, nx, fmadd(c1z, ny, _mm256_mul_ps(c2z, nz)));
  const __m256 tiny = _mm256_set1_ps(1e-30f), one = _mm256_set1_ps(1.0f);
  const __m256 sign = _mm256_or_ps(_mm256_and_ps(det, _mm256_set1_ps(-0.0f)), one);
  const __m256 nlen2 = fmadd(qx, qx, fmadd(qy, qy, _mm256_mul_ps(qz, qz)));
  const __m256 ninv = _mm256_div_ps(sign, _mm256_sqrt_ps(_mm256_max_ps(nlen2, tiny)));
  qx = _mm256_mul_ps(qx, ninv), qy = _mm256_mul_ps(qy, ninv), qz = _mm256_mul_ps(qz, ninv);
  __m256 ux = fmadd(a0x, tx, fmadd(a1x, ty, _mm256_mul_ps(a2x, tz)));
  __m256 uy = fmadd(a0y, tx, fmadd(a1y, ty, _mm256_mul_ps(a2y, tz)));
  __m256 uz = fmadd(a0z, tx, fmadd(a1z, ty, _mm256_mul_ps(a2z, tz)));
  const __m256 d = fmadd(ux, qx, fmadd(uy, qy, _mm256_mul_ps(uz, qz)));
  ux = _mm256_fnmadd_ps(d, qx, ux), uy = _mm256_fnmadd_ps(d, qy, uy), uz = _mm256_fnmadd_ps(d, qz, uz);
  const __m256 tlen2 = fmadd(ux, ux, fmadd(uy, uy, _mm256_mul_ps(uz, uz)));
  const __m256 tinv = _mm256_div_ps(one, _mm256_sqrt_ps(_mm256_max_ps(tlen2, tiny)));
  ux = _mm256_mul_ps(ux, tinv), uy = _mm256_mul_ps(uy, tinv), uz = _mm256_mul_ps(uz, tinv);
  _mm256_store_ps(o[3], qx), _mm256_store_ps(o[4], qy), _mm256_store_ps(o[5], qz);
  _mm256_store_ps(o[6], ux), _mm256_store_ps(o[7], uy), _mm256_store_ps(o[8], uz);
  _mm256_store_ps(o[9], fmsub(qy, uz, _mm256_mul_ps(qz, uy)));
  _mm256_store_ps(o[10], fmsub(qz, ux, _mm256_mul_ps(qx, uz)));
  _mm256_store_ps(o[11], fmsub(qx, uy, _mm256_mul_ps(qy, ux)));
}
#else
void skin_block(const float* mats, const std::uint32_t* bi, const float* wi, int k, const float* r,
                float m[12][kLanes], float o[12][kLanes]) {
  for (int e = 0; e < 12; ++e)
    for (int l = 0; l < kLanes; ++l) m[e][l] = 0;
  for (int q = 0; q < k; ++q)
    for (int e = 0; e < 12; ++e)
      for (int l = 0; l < kLanes; ++l) m[e][l] += wi[q * kLanes + l] * mats[12 * bi[q * kLanes + l] + e];
  for (int l = 0; l < kLanes; ++l) {
    const float px = r[0 * kLanes + l], py = r[1 * kLanes + l], pz = r[2 * kLanes + l];
    const float nx = r[3 * kLanes + l], ny = r[4 * kLanes + l], nz = r[5 * kLanes + l];
    const float tx = r[6 * kLanes + l], ty = r[7 * kLanes + l], tz = r[8 * kLanes + l];
    const float a0x = m[0][l], a0y = m[4][l], a0z = m[8][l];
    const float a1x = m[1][l], a1y = m[5][l], a1z = m[9][l];
    const float a2x = m[2][l], a2y = m[6][l], a2z = m[10][l];
    o[0][l] = a0x * px + a1x * py + a2x * pz + m[3][l];
    o[1][l] = a0y * px + a1y * py + a2y * pz + m[7][l];
    o[2][l] = a0z * px + a1z * py + a2z * pz + m[11][l];
    const float c0x = a1y * a2z - a1z * a2y, c0y = a1z * a2x - a1x * a2z, c0z = a1x * a2y - a1y * a2x;
    const float c1x = a2y * a0z - a2z * a0y, c1y = a2z * a0x - a2x * a0z, c1z = a2x * a0y - a2y * a0x;
    const float c2x = a0y * a1z - a0z * a1y, c2y = a0z * a1x - a0x * a1z, c2z = a0x * a1y - a0y * a1x;
    const float det = a0x * c0x + a0y * c0y + a0z * c0z;
    float qx = c0x * nx + c1x * ny + c2x * nz, qy = c0y * nx + c1y * ny + c2y * nz, qz = c0z * nx + c1z * ny + c2z * nz;
    const float ninv = std::copysign(1.0f, det) / std::sqrt(std::max(qx * qx + qy * qy + qz * qz, 1e-30f));
    qx *= ninv, qy *= ninv, qz *= ninv;
    float ux = a0x * tx + a1x * ty + a2x * tz, uy = a0y * tx + a1y * ty + a2y * tz, uz = a0z * tx + a1z * ty + a2z * tz;
    const float d = ux * qx + uy * qy + uz * qz;
    ux -= d * qx, uy -= d * qy, uz -= d * qz;
    const float tinv = 1.0f / std::sqrt(std::max(ux * ux + uy * uy + uz * uz, 1e-30f));
    ux *= tinv, uy *= tinv, uz *= tinv;
    o[3][l] = qx, o[4][l] = qy, o[5][l] = qz;
    o[6][l] = ux, o[7][l] = uy, o[8][l] = uz;
    o[9][l] = qy * uz - qz * uy, o[10][l] = qz * ux - qx * uz, o[11][l] = qx * uy - qy * ux;
  }
}
#endif

}  // namespace

void SkinnedMesh::resize(std::size_t n) {
  count = n;
  for (auto* v : {&px, &py, &pz, &nx, &ny, &nz, &tx, &ty, &tz, &bx, &by, &bz}) v->resize(n);
}

Eigen::Matrix3f SkinnedMesh::frame(std::size_t i) const {
  Eigen::Matrix3f f;
  f.col(0) = tangent(i);
  f.col(1) = bitangent(i);
  f.col(2) = normal(i);
  return f;
}

std::vector<Vec3f> SkinnedMesh::positions() const {
  std::vector<Vec3f> v(count);
  for (std::size_t i = 0; i < count; ++i) v[i] = position(i);
  return v;
}

std::vector<Vec3f> SkinnedMesh::normals() const {
  std::vector<Vec3f> v(count);
  for (std::size_t i = 0; i < count; ++i) v[i] = normal(i);
  return v;
}

Skinner::Skinner(const Character& c) : c_(&c), n_(c.vertex_count()) {
  if (c.weights.offsets.size() != n_ + 1 || c.rest_normals.size() != n_ || c.rest_tangents.size() != n_)
    fail("skinner: inconsistent character (validate() it first)");
  k_ = std::max<int>(1, static_cast<int>(c.weights.max_influences()));
  const std::size_t blocks = (n_ + kLanes - 1) / kLanes;
  rest_.assign(blocks * kAttrs * kLanes, 0.0f);
  bone_.assign(blocks * k_ * kLanes, 0);
  weight_.assign(blocks * k_ * kLanes, 0.0f);
  for (std::size_t blk = 0; blk < blocks; ++blk) {
    for (int lane = 0; lane < kLanes; ++lane) {
      // Padding lanes repeat the last vertex (finite arithmetic, never stored).
      const std::size_t v = std::min(blk * kLanes + lane, n_ - 1);
      float* r = &rest_[blk * kAttrs * kLanes];
      const Vec3f& p = c.rest_positions[v];
      const Vec3f& nn = c.rest_normals[v];
      const Vec3f& t = c.rest_tangents[v];
      const float vals[kAttrs] = {p.x(), p.y(), p.z(), nn.x(), nn.y(), nn.z(), t.x(), t.y(), t.z()};
      for (int a = 0; a < kAttrs; ++a) r[a * kLanes + lane] = vals[a];
      const auto b = c.weights.offsets[v], e = c.weights.offsets[v + 1];
      for (auto q = b; q < e; ++q) {
        const std::size_t slot = (blk * k_ + (q - b)) * kLanes + lane;
        bone_[slot] = c.weights.bones[q];
        weight_[slot] = c.weights.values[q];
      }
    }
  }
}

void Skinner::skin(const std::vector<Mat4>& skinning, SkinnedMesh& out, Threading threading) const {
  const std::size_t nb = c_->bones.size();
  if (skinning.size() != nb)
    fail("skinning: " + std::to_string(skinning.size()) + " matrices for " + std::to_string(nb) + " bones");
  // Bone matrices as float 3x4, row-major (rows of M; the last row is 0 0 0 1).
  std::array<float, 12 * kMaxStackBones> stack_mats;
  std::vector<float> heap_mats;
  float* mats = stack_mats.data();
  if (nb > kMaxStackBones) {
    heap_mats.resize(12 * nb);
    mats = heap_mats.data();
  }
  for (std::size_t b = 0; b < nb; ++b)
    for (int r = 0; r < 3; ++r)
      for (int col = 0; col < 4; ++col) mats[12 * b + 4 * r + col] = static_cast<float>(skinning[b](r, col));
  if (out.count != n_) out.resize(n_);

  const int k = k_;
  const std::size_t n = n_;
  auto run_blocks = [&, mats](std::size_t b0, std::size_t b1) {
    for (std::size_t blk = b0; blk < b1; ++blk) {
      alignas(32) float m[12][kLanes];  // blended M = Σ_k w_k S_k per lane (rows of the 3x4)
      alignas(32) float o[12][kLanes];  // p, n, t, b per lane
      const float* r = &rest_[blk * kAttrs * kLanes];
      skin_block(mats, &bone_[blk * k * kLanes], &weight_[blk * k * kLanes], k, r, m, o);
      const std::size_t v0 = blk * kLanes;
      const int lanes = static_cast<int>(std::min<std::size_t>(kLanes, n - v0));
      float* dst[12] = {out.px.data(), out.py.data(), out.pz.data(), out.nx.data(), out.ny.data(), out.nz.data(),
                        out.tx.data(), out.ty.data(), out.tz.data(), out.bx.data(), out.by.data(), out.bz.data()};
      if (lanes == kLanes) {
        for (int a = 0; a < 12; ++a)
          for (int l = 0; l < kLanes; ++l) dst[a][v0 + l] = o[a][l];
      } else {
        for (int a = 0; a < 12; ++a)
          for (int l = 0; l < lanes; ++l) dst[a][v0 + l] = o[a][l];
      }
      // A blend that collapses the tangent plane (e.g. 50/50 across a half turn) leaves
      // n' or t' undefined (zero): n' = A n_rest (else n_rest), t from its Frisvad basis.
      for (int l = 0; l < lanes; ++l) {
        const bool n_zero = o[3][l] * o[3][l] + o[4][l] * o[4][l] + o[5][l] * o[5][l] < 0.5f;
        const bool t_zero = o[6][l] * o[6][l] + o[7][l] * o[7][l] + o[8][l] * o[8][l] < 0.5f;
        if (!n_zero && !t_zero) continue;
        Vec3 nn(o[3][l], o[4][l], o[5][l]);
        if (n_zero) {
          const Vec3 n0(r[3 * kLanes + l], r[4 * kLanes + l], r[5 * kLanes + l]);
          Mat3 a;
          a << m[0][l], m[1][l], m[2][l], m[4][l], m[5][l], m[6][l], m[8][l], m[9][l], m[10][l];
          nn = a * n0;
          if (!(nn.norm() > 1e-12)) nn = n0;
        }
        const Mat3 f = frame_from_z(nn.normalized());
        const std::size_t v = v0 + l;
        out.nx[v] = float(f(0, 2)), out.ny[v] = float(f(1, 2)), out.nz[v] = float(f(2, 2));
        out.tx[v] = float(f(0, 0)), out.ty[v] = float(f(1, 0)), out.tz[v] = float(f(2, 0));
        out.bx[v] = float(f(0, 1)), out.by[v] = float(f(1, 1)), out.bz[v] = float(f(2, 1));
      }
    }
  };
  const std::size_t blocks = (n_ + kLanes - 1) / kLanes;
  if (threading == Threading::serial || blocks <= kGrainBlocks) {
    run_blocks(0, blocks);
  } else {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks, kGrainBlocks),
                      [&](const tbb::blocked_range<std::size_t>& r) { run_blocks(r.begin(), r.end()); });
  }
}

void Skinner::skin_pose(const Pose& pose, SkinnedMesh& out, Threading threading) const {
  skin(pose_skinning_matrices(*c_, pose), out, threading);
}

SkinnedMeshD skin_reference(const Character& c, const std::vector<Mat4>& skinning) {
  if (skinning.size() != c.bones.size())
    fail("skinning: " + std::to_string(skinning.size()) + " matrices for " + std::to_string(c.bones.size()) + " bones");
  const std::size_t n = c.vertex_count();
  SkinnedMeshD out;
  out.positions.resize(n);
  out.normals.resize(n);
  out.tangents.resize(n);
  out.bitangents.resize(n);
  for (std::size_t v = 0; v < n; ++v) {
    Mat4 m = Mat4::Zero();
    for (auto q = c.weights.offsets[v]; q < c.weights.offsets[v + 1]; ++q)
      m += static_cast<double>(c.weights.values[q]) * skinning[c.weights.bones[q]];
    const Mat3 a = m.topLeftCorner<3, 3>();
    out.positions[v] = a * c.rest_positions[v].cast<double>() + m.topRightCorner<3, 1>();
    // Normals by the inverse transpose (the skinner's cofactor form differs by det > 0).
    const Vec3 n0 = c.rest_normals[v].cast<double>();
    const double det = a.determinant();
    Vec3 nrm = std::abs(det) > 1e-12 * std::pow(a.norm(), 3) ? Vec3((a.inverse().transpose() * n0).normalized()) : Vec3(a * n0);
    if (!(nrm.norm() > 1e-12)) nrm = n0;  // collapsed blend: the skinner's fallback
    nrm.normalize();
    Vec3 t = a * c.rest_tangents[v].cast<double>();
    t -= t.dot(nrm) * nrm;
    t = t.norm() > 1e-15 ? Vec3(t.normalized()) : Vec3(frame_from_z(nrm).col(0));
    out.normals[v] = nrm;
    out.tangents[v] = t;
    out.bitangents[v] = nrm.cross(t);
  }
  return out;
}

}  // namespace zhskin
