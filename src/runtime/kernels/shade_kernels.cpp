// The fast CPU kernels of METHOD.md §5 steps 0-5 and §6 for structure-of-arrays blocks of W = 16
// vertices (shade_kernels.hpp). One source compiled once per ISA (CMakeLists.txt: an object library
// per ISA with its flags and ZHSKIN_KERNEL_ISA = 0 scalar, 1 avx2, 2 avx512), each into its own
// namespace zhskin::fast::<isa>; shade_fast.cpp picks one at run time (zhskin/runtime/isa.hpp).
// Steps 2-5 are one function per step: each a lane loop over plain float arrays that the compiler
// vectorises for the ISA (16 lanes: one AVX-512 register, two AVX2 ones; the scalar build has no
// vector code). Steps 0 and 1 use VF, 16 lanes of float in this ISA's registers. Nothing here may
// instantiate a header's inline function out of line (ODR: the linker would keep one ISA's copy for
// every caller): the SH basis (sh_eval_unit) is inlined into ZH_LANES functions, and
// tests/runtime/shade_isa_test checks the objects' symbols.
//
// How the lane loops vectorise with GCC: a function with a lane loop is ZH_LANES (everything it
// calls is inlined: sh_eval_unit, sqrt), every loop inside a lane's work is ZH_UNROLL (unrolled
// before the vectoriser), and a lane loop's body declares no arrays (omp simd would privatise
// them as per-lane arrays that do not vectorise): per-lane work with arrays is an inline
// *_lane function called from the loop. The objects are compiled with -fno-math-errno, so that
// sqrt vectorises, and -fno-trapping-math, so that selects around divisions and conversions are
// if-converted on AVX2 too (no masks there).
#include <immintrin.h>

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "../shade_kernels.hpp"
#if ZHSKIN_KERNEL_ISA == 2 && defined(ZHSKIN_HAVE_AMX_KERNELS)
#include "../crowd_tiles.hpp"
#define ZHSKIN_TILES 1  // this object also serves Isa::amx (kernels_amx)
#else
#define ZHSKIN_TILES 0
#endif
#include "zhskin/runtime/sh.hpp"
#include "zhskin/runtime/zh.hpp"
#include "zhskin/runtime/skinning.hpp"

#if !defined(ZHSKIN_KERNEL_ISA)
#error "compiled per ISA by CMakeLists.txt with ZHSKIN_KERNEL_ISA"
#elif ZHSKIN_KERNEL_ISA == 2
#define ZHSKIN_KERNEL_NS avx512
#elif ZHSKIN_KERNEL_ISA == 1
#define ZHSKIN_KERNEL_NS avx2
#else
#define ZHSKIN_KERNEL_NS scalar
#endif
#if ZHSKIN_KERNEL_ISA == 0
#define ZH_SIMD
#else
#define ZH_SIMD _Pragma("omp simd")
#endif
#define ZH_LANES [[gnu::flatten]]
#define ZH_UNROLL _Pragma("GCC unroll 16")

namespace zhskin::fast {
namespace ZHSKIN_KERNEL_NS {
namespace {

constexpr float kBandFactor[4] = {float(kZhBandFactor[0]), float(kZhBandFactor[1]), float(kZhBandFactor[2]),
                                  float(kZhBandFactor[3])};

// Step 1's result for a block, transposed: P[q][lane].
struct ParamBlock {
  alignas(64) float p[kMaxParams][W];
};

// ---- 16 lanes of float in registers (steps 0 and 1) -----------------------------------------

#if ZHSKIN_KERNEL_ISA == 2
struct VF {
  __m512 v;
};
inline VF vzero() { return {_mm512_setzero_ps()}; }
inline VF vload(const float* x) { return {_mm512_load_ps(x)}; }
inline VF vload(const std::uint16_t* x) {
  return {_mm512_cvtph_ps(_mm256_load_si256(reinterpret_cast<const __m256i*>(x)))};
}
inline VF vload(const std::int8_t* x) {
  return {_mm512_cvtepi32_ps(_mm512_cvtepi8_epi32(_mm_load_si128(reinterpret_cast<const __m128i*>(x))))};
}
inline void vfma(VF& acc, float u, const VF& x) { acc.v = _mm512_fmadd_ps(_mm512_set1_ps(u), x.v, acc.v); }
inline void vstore(float* p, const VF& a) { _mm512_store_ps(p, a.v); }
constexpr int kGroup = 8;    // step 1, one character: 8 accumulators (8 independent FMA chains)
constexpr int kCrowdNQ = 4;  // a crowd: 4 parameters × kCrowdChunk characters = 24 accumulators
#elif ZHSKIN_KERNEL_ISA == 1
struct VF {
  __m256 lo, hi;
};
inline VF vzero() { return {_mm256_setzero_ps(), _mm256_setzero_ps()}; }
inline VF vload(const float* x) { return {_mm256_load_ps(x), _mm256_load_ps(x + 8)}; }
inline VF vload(const std::uint16_t* x) {
  return {_mm256_cvtph_ps(_mm_load_si128(reinterpret_cast<const __m128i*>(x))),
          _mm256_cvtph_ps(_mm_load_si128(reinterpret_cast<const __m128i*>(x + 8)))};
}
inline VF vload(const std::int8_t* x) {
  return {_mm256_cvtepi32_ps(_mm256_cvtepi8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(x)))),
          _mm256_cvtepi32_ps(_mm256_cvtepi8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(x + 8))))};
}
inline void vfma(VF& acc, float u, const VF& x) {
  const __m256 s = _mm256_set1_ps(u);
  acc.lo = _mm256_fmadd_ps(s, x.lo, acc.lo);
  acc.hi = _mm256_fmadd_ps(s, x.hi, acc.hi);
}

inline void vstore(float* p, const VF& a) { _mm256_store_ps(p, a.lo), _mm256_store_ps(p + 8, a.hi); }
constexpr int kGroup = 4;    // 8 ymm accumulators
constexpr int kCrowdNQ = 1;  // 12 ymm accumulators
#else
struct VF {
  float v[W];
};
// IEEE half -> float, exact (subnormals, infinities and NaN included).
inline float half_to_float(std::uint16_t h) {
  const std::uint32_t sign = std::uint32_t(h & 0x8000u) << 16, e = (h >> 10) & 0x1fu, m = h & 0x3ffu;
  std::uint32_t bits;
  if (e == 0x1f) bits = sign | 0x7f800000u | (m << 13);
  else if (e != 0) bits = sign | ((e + 112) << 23) | (m << 13);
  else if (m == 0) bits = sign;
  else {
    int s = 0;
    std::uint32_t mm = m;
    while ((mm & 0x400u) == 0) mm <<= 1, ++s;
    bits = sign | (std::uint32_t(113 - s) << 23) | ((mm & 0x3ffu) << 13);
  }
  float f;
  __builtin_memcpy(&f, &bits, 4);
  return f;
}
inline VF vzero() { return VF{}; }
inline VF vload(const float* x) {
  VF r;
  for (int i = 0; i < W; ++i) r.v[i] = x[i];
  return r;
}
inline VF vload(const std::uint16_t* x) {
  VF r;
  for (int i = 0; i < W; ++i) r.v[i] = half_to_float(x[i]);
  return r;
}
inline VF vload(const std::int8_t* x) {
  VF r;
  for (int i = 0; i < W; ++i) r.v[i] = float(x[i]);
  return r;
}
inline void vfma(VF& acc, float u, const VF& x) {
  for (int i = 0; i < W; ++i) acc.v[i] = __builtin_fmaf(u, x.v[i], acc.v[i]);
}

inline void vstore(float* p, const VF& a) {
  for (int i = 0; i < W; ++i) p[i] = a.v[i];
}
constexpr int kGroup = 4;
constexpr int kCrowdNQ = 1;
#endif

inline int imin(int a, int b) { return a < b ? a : b; }
inline std::size_t zmin(std::size_t a, std::size_t b) { return a < b ? a : b; }

// ---- lane blocks ---------------------------------------------------------------------------

// Step 0's output for the block's lanes: position p and frame F = [t b n].
struct VertexLanes {
  alignas(64) float px[W], py[W], pz[W], tx[W], ty[W], tz[W], bx[W], by[W], bz[W], nx[W], ny[W], nz[W];
};
// One rotation per lane, row-major: r[i][j][lane].
struct RotationLanes {
  alignas(64) float r[3][3][W];
};
// 16 SH coefficients per lane.
struct ShLanes {
  alignas(64) float c[kShCoeffs][W];
};
// One ZH lobe per lane: unit axis a and zonal coefficients g_l.
struct LobeLanes {
  alignas(64) float ax[W], ay[W], az[W], g[4][W];
};
struct RgbLanes {
  alignas(64) float c[3][W];
};

// The SH basis at a fixed axis u rotated by lane i's rotation: y(R u) (sh.hpp's polynomials).
inline void sh_at_rotated(const RotationLanes& R, int i, const float* u, float* yv) {
  sh_eval_unit(R.r[0][0][i] * u[0] + R.r[0][1][i] * u[1] + R.r[0][2][i] * u[2],
               R.r[1][0][i] * u[0] + R.r[1][1][i] * u[1] + R.r[1][2][i] * u[2],
               R.r[2][0][i] * u[0] + R.r[2][1][i] * u[1] + R.r[2][2][i] * u[2], yv);
}

// Step 5's band L: s_c += Σ_k w^c_Lk (t_L · y_L(Q u_k)).
template <int L>
inline void add_band_lighting(const RotationLanes& Q, int i, const ShLanes& t, const float (&u)[2 * L + 1][3],
                              const float (&w)[3][2 * L + 1], float* s) {
  ZH_UNROLL
  for (int k = 0; k < 2 * L + 1; ++k) {
    float yv[kShCoeffs];
    sh_at_rotated(Q, i, u[k], yv);
    float dot = 0;
    ZH_UNROLL
    for (int q = L * L; q < (L + 1) * (L + 1); ++q) dot += t.c[q][i] * yv[q];
    ZH_UNROLL
    for (int ch = 0; ch < 3; ++ch) s[ch] += w[ch][k] * dot;
  }
}

// Step 0 from a skinned mesh (shade_skinned).
void load_vertices(const SkinnedMesh& m, std::size_t base, VertexLanes& x) {
  const std::size_t last = m.count - 1;
  for (int i = 0; i < W; ++i) {
    const std::size_t v = base + std::size_t(i) < last ? base + std::size_t(i) : last;
    x.px[i] = m.px[v], x.py[i] = m.py[v], x.pz[i] = m.pz[v];
    x.tx[i] = m.tx[v], x.ty[i] = m.ty[v], x.tz[i] = m.tz[v];
    x.bx[i] = m.bx[v], x.by[i] = m.by[v], x.bz[i] = m.bz[v];
    x.nx[i] = m.nx[v], x.ny[i] = m.ny[v], x.nz[i] = m.nz[v];
  }
}

// ---- steps 2 and 3: the lobe frame and the visibility in it -----------------------------------

#include "shade_steps_2_3.inl"

// ---- step 4: the BRDF operator ----------------------------------------------------------------

// t = M v* per |m| block (+m and -m share it): 44 multiply-adds.
ZH_LANES void apply_operator(const FrameConsts& c, const ShLanes& v, ShLanes& t) {
  constexpr int g0i[4] = {0, 2, 6, 12};
  constexpr int p1[3] = {3, 7, 13}, n1[3] = {1, 5, 11};
  constexpr int p2[2] = {8, 14}, n2[2] = {4, 10};
  ZH_SIMD
  for (int i = 0; i < W; ++i) {
    ZH_UNROLL
    for (int a = 0; a < 4; ++a) {
      float s = 0;
      ZH_UNROLL
      for (int b = 0; b < 4; ++b) s += c.m0[a][b] * v.c[g0i[b]][i];
      t.c[g0i[a]][i] = s;
    }
    ZH_UNROLL
    for (int a = 0; a < 3; ++a) {
      float sp = 0, sn = 0;
      ZH_UNROLL
      for (int b = 0; b < 3; ++b) sp += c.m1[a][b] * v.c[p1[b]][i], sn += c.m1[a][b] * v.c[n1[b]][i];
      t.c[p1[a]][i] = sp, t.c[n1[a]][i] = sn;
    }
    ZH_UNROLL
    for (int a = 0; a < 2; ++a) {
      float sp = 0, sn = 0;
      ZH_UNROLL
      for (int b = 0; b < 2; ++b) sp += c.m2[a][b] * v.c[p2[b]][i], sn += c.m2[a][b] * v.c[n2[b]][i];
      t.c[p2[a]][i] = sp, t.c[n2[a]][i] = sn;
    }
    t.c[15][i] = c.m3 * v.c[15][i];
    t.c[9][i] = c.m3 * v.c[9][i];
  }
}

// ---- step 5: the shade ------------------------------------------------------------------------

// Q = R Fᵀ (world -> lobe frame).
ZH_LANES void world_to_lobe_frame(const RotationLanes& R, const VertexLanes& x, RotationLanes& Q) {
  ZH_SIMD
  for (int i = 0; i < W; ++i) {
    ZH_UNROLL
    for (int a = 0; a < 3; ++a) {
      Q.r[a][0][i] = R.r[a][0][i] * x.tx[i] + R.r[a][1][i] * x.bx[i] + R.r[a][2][i] * x.nx[i];
      Q.r[a][1][i] = R.r[a][0][i] * x.ty[i] + R.r[a][1][i] * x.by[i] + R.r[a][2][i] * x.ny[i];
      Q.r[a][2][i] = R.r[a][0][i] * x.tz[i] + R.r[a][1][i] * x.bz[i] + R.r[a][2][i] * x.nz[i];
    }
  }
}

// shade_c = t · D(Q) L_c without D(Q): t0 L0_c + Σ_l Σ_k w^c_lk (t_l · y_l(Q u_k)) (15 rotated
// axes, shared by the three channels).
inline void shade_lighting_lane(const FrameConsts& c, const ZonalTables& z, const RotationLanes& Q, const ShLanes& t,
                                int i, RgbLanes& out) {
  float s[3];
  ZH_UNROLL
  for (int ch = 0; ch < 3; ++ch) s[ch] = t.c[0][i] * c.L0[ch];
  add_band_lighting<1>(Q, i, t, z.u1, c.w1, s);
  add_band_lighting<2>(Q, i, t, z.u2, c.w2, s);
  add_band_lighting<3>(Q, i, t, z.u3, c.w3, s);
  ZH_UNROLL
  for (int ch = 0; ch < 3; ++ch) out.c[ch][i] = s[ch];
}
ZH_LANES void shade_lighting(const FrameConsts& c, const ZonalTables& z, const RotationLanes& Q, const ShLanes& t,
                             RgbLanes& out) {
  ZH_SIMD
  for (int i = 0; i < W; ++i) shade_lighting_lane(c, z, Q, t, i, out);
}

// §6: + τ Σ_l b_l sqrt(4π/(2l+1)) Σ_m y_lm(-n) L_lm,c: the unshadowed zonal back lobe about -n
// needs no rotation, only y(n) (the parity (-1)^l is folded into c.back).
inline void add_back_term_lane(const FrameConsts& c, const VertexLanes& x, int i, RgbLanes& out) {
  float yv[kShCoeffs];
  sh_eval_unit(x.nx[i], x.ny[i], x.nz[i], yv);
  ZH_UNROLL
  for (int ch = 0; ch < 3; ++ch) {
    float s = 0;
    ZH_UNROLL
    for (int q = 0; q < kShCoeffs; ++q) s += c.back[ch][q] * yv[q];
    out.c[ch][i] += s;
  }
}
ZH_LANES void add_back_term(const FrameConsts& c, const VertexLanes& x, RgbLanes& out) {
  ZH_SIMD
  for (int i = 0; i < W; ++i) add_back_term_lane(c, x, i, out);
}

// ---- the lit modes (after step 5) ---------------------------------------------------------------

#include "shade_lit_lanes.inl"

// ---- step 0: skinning ------------------------------------------------------------------------

// Linear blend skinning of block b (METHOD.md §2, §5 step 0): M = Σ_j w_j S_j over the block's bones
// (one broadcast FMA per bone and entry for all lanes), then
//   p' = M p,  n' = sign(det A) cof(A) n / |.|,  t' = A t - (A t · n') n' normalised,  b' = n' × t',
// with cof(A) = [a1×a2, a2×a0, a0×a1] (columns) = det(A)·A⁻ᵀ. A collapsed blend (|n'| or |t'| ≈ 0)
// is repaired per lane by repair_collapsed_frame.
struct BlendLanes {
  alignas(64) float m[12][W];  // rows of the 3x4 M per lane
};
void blend_bones(const SkinBlocks& s, const float* mats, std::size_t b, BlendLanes& out) {
  VF m[12];
  for (int e = 0; e < 12; ++e) m[e] = vzero();
  for (std::uint32_t r = s.bone_rows[b]; r < s.bone_rows[b + 1]; ++r) {
    const float* M = mats + 12 * std::size_t(s.bone[r]);
    const VF w = vload(&s.weight[std::size_t(r) * W]);
    for (int e = 0; e < 12; ++e) vfma(m[e], M[e], w);
  }
  for (int e = 0; e < 12; ++e) vstore(out.m[e], m[e]);
}

// max(q, 1e-30) for q >= 0 by the bits (select_bits: keeps the AVX2 loop vectorised).
inline float max_tiny(float q) {
  return select_bits(-std::int32_t(__builtin_bit_cast(std::int32_t, q) > __builtin_bit_cast(std::int32_t, 1e-30f)), q, 1e-30f);
}

ZH_LANES void skin_frames(const BlendLanes& B, const float* rest, VertexLanes& x) {
  ZH_SIMD
  for (int i = 0; i < W; ++i) {
    const float px = rest[0 * W + i], py = rest[1 * W + i], pz = rest[2 * W + i];
    const float nx = rest[3 * W + i], ny = rest[4 * W + i], nz = rest[5 * W + i];
    const float tx = rest[6 * W + i], ty = rest[7 * W + i], tz = rest[8 * W + i];
    const float a0x = B.m[0][i], a0y = B.m[4][i], a0z = B.m[8][i];
    const float a1x = B.m[1][i], a1y = B.m[5][i], a1z = B.m[9][i];
    const float a2x = B.m[2][i], a2y = B.m[6][i], a2z = B.m[10][i];
    x.px[i] = a0x * px + a1x * py + a2x * pz + B.m[3][i];
    x.py[i] = a0y * px + a1y * py + a2y * pz + B.m[7][i];
    x.pz[i] = a0z * px + a1z * py + a2z * pz + B.m[11][i];
    const float c0x = a1y * a2z - a1z * a2y, c0y = a1z * a2x - a1x * a2z, c0z = a1x * a2y - a1y * a2x;
    const float c1x = a2y * a0z - a2z * a0y, c1y = a2z * a0x - a2x * a0z, c1z = a2x * a0y - a2y * a0x;
    const float c2x = a0y * a1z - a0z * a1y, c2y = a0z * a1x - a0x * a1z, c2z = a0x * a1y - a0y * a1x;
    const float det = a0x * c0x + a0y * c0y + a0z * c0z;
    float qx = c0x * nx + c1x * ny + c2x * nz, qy = c0y * nx + c1y * ny + c2y * nz, qz = c0z * nx + c1z * ny + c2z * nz;
    const float nl2 = qx * qx + qy * qy + qz * qz;
    const float ninv = __builtin_copysignf(1.0f, det) / std::sqrt(max_tiny(nl2));
    qx *= ninv, qy *= ninv, qz *= ninv;
    float ux = a0x * tx + a1x * ty + a2x * tz, uy = a0y * tx + a1y * ty + a2y * tz, uz = a0z * tx + a1z * ty + a2z * tz;
    const float d = ux * qx + uy * qy + uz * qz;
    ux -= d * qx, uy -= d * qy, uz -= d * qz;
    const float tl2 = ux * ux + uy * uy + uz * uz;
    const float tinv = 1.0f / std::sqrt(max_tiny(tl2));
    ux *= tinv, uy *= tinv, uz *= tinv;
    x.nx[i] = qx, x.ny[i] = qy, x.nz[i] = qz;
    x.tx[i] = ux, x.ty[i] = uy, x.tz[i] = uz;
    x.bx[i] = qy * uz - qz * uy, x.by[i] = qz * ux - qx * uz, x.bz[i] = qx * uy - qy * ux;
  }
}

void skin_lanes(const SkinBlocks& s, const float* mats, std::size_t b, VertexLanes& x) {
  BlendLanes B;
  blend_bones(s, mats, b, B);
  const float* rest = &s.rest[b * 9 * W];
  skin_frames(B, rest, x);
  for (int i = 0; i < W; ++i) {
    const bool n_zero = x.nx[i] * x.nx[i] + x.ny[i] * x.ny[i] + x.nz[i] * x.nz[i] < 0.5f;
    const bool t_zero = x.tx[i] * x.tx[i] + x.ty[i] * x.ty[i] + x.tz[i] * x.tz[i] < 0.5f;
    if (!n_zero && !t_zero) continue;
    const float a[9] = {B.m[0][i], B.m[1][i], B.m[2][i], B.m[4][i], B.m[5][i], B.m[6][i], B.m[8][i], B.m[9][i], B.m[10][i]};
    const float n0[3] = {rest[3 * W + i], rest[4 * W + i], rest[5 * W + i]};
    float t[3], bt[3], n[3];
    repair_collapsed_frame(a, n0, n_zero, t, bt, n);
    x.tx[i] = t[0], x.ty[i] = t[1], x.tz[i] = t[2];
    x.bx[i] = bt[0], x.by[i] = bt[1], x.bz[i] = bt[2];
    x.nx[i] = n[0], x.ny[i] = n[1], x.nz[i] = n[2];
  }
}

#include "shade_step_1.inl"

// Given parameters (n × d, the model's form) for the block's lanes.
void gather_block(const float* params, int d, std::size_t n, std::size_t base, ParamBlock& P) {
  for (int i = 0; i < W; ++i) {
    const std::size_t p = zmin(base + std::size_t(i), n - 1);
    for (int q = 0; q < d; ++q) P.p[q][i] = params[p * d + q];
  }
}

// ---- steps 2-5 of one block ------------------------------------------------------------------

// Steps 2-5 and §6 for the lanes x (lanes past count are computed on the last vertex and not
// written); P holds the lanes' parameters (ignored when c.hemisphere). rgb: the block's first vertex.
// lit: the lit modes' terms (shade_lit_lanes.inl), or null; vis: the caller's light visibility
// for the block's first vertex, or null.
void shade_lanes(const FrameConsts& c, const LitConsts* lit, const ZonalTables& z, const VertexLanes& x,
                 const ParamBlock& P, int count, const float* vis, float* rgb) {
  const bool lobes = c.hemisphere || !c.sh_target;
  RotationLanes R;  // step 2
  AngleLanes A;
  if (c.view && !lobes) reflection_rotation_zyz(c, x, R, A);
  else if (c.view) reflection_rotation(c, x, R);
  else identity_rotation(R);
  ShLanes v;  // step 3: v* in the lobe frame
  if (lobes) lobes_to_sh(c, P, R, v);
  else if (c.view) rotate_sh_visibility(c, z, P, A, v);
  else sh_visibility(c, z, P, v);
  ShLanes t;  // step 4
  apply_operator(c, v, t);
  RotationLanes Q;  // step 5
  world_to_lobe_frame(R, x, Q);
  RgbLanes s, open;
  if (lit != nullptr && lit->hybrid) shade_lighting_open(c, *lit, z, Q, t, s, open);  // and S(1)
  else shade_lighting(c, z, Q, t, s);
  if (c.translucent) add_back_term(c, x, s);  // §6 (hybrid: off in c, τ P(-n) instead)
  if (lit != nullptr) add_lit_terms(*lit, x, Q, v, open, vis, count, s);
  for (int i = 0; i < count; ++i) rgb[3 * i] = s.c[0][i], rgb[3 * i + 1] = s.c[1][i], rgb[3 * i + 2] = s.c[2][i];
}

// ---- the frame: blocks outer, characters inner -------------------------------------------------

// job.tiles (Isa::amx): a crowd of 16 or more with int8 rows runs step 1 on AMX tiles, 16
// characters per chunk (crowd_tiles.hpp; work holds the block's tile operands, run_blocks sizes it).
void shade_blocks(const BlockJob& job, float* work, std::size_t b0, std::size_t b1) {
  const FrameConsts& c = *job.c;
  const RowTables& T = job.rows;
  const int d = T.d;
  const bool synthesize = !c.hemisphere && job.chars[0].inputs != nullptr;  // else given parameters, or none
  const bool crowd = synthesize && job.K > 1;  // work and job.inputs_t are set (run_blocks)
#if ZHSKIN_TILES
  constexpr std::size_t kMaxChunk = tiles::kTile;
  const bool tiles = job.tiles && crowd && T.i8 != nullptr && job.K >= tiles::kTile;
  if (tiles) tiles::begin();
  std::uint32_t *tile_a = nullptr, *tile_b = nullptr;  // the block's tile operands, in work
#else
  constexpr std::size_t kMaxChunk = kCrowdChunk;
  constexpr bool tiles = false;
#endif
  const std::size_t chunk = tiles ? kMaxChunk : kCrowdChunk;
  for (std::size_t b = b0; b < b1; ++b) {
    const std::size_t base = b * W, r0 = T.rows[b], rows = T.rows[b + 1] - r0;
    const int count = int(zmin(W, job.n - base));
    const float* w = nullptr;
    const float* X = crowd && !tiles ? crowd_block_rows(job, r0, rows, work, w) : nullptr;
#if ZHSKIN_TILES
    if (tiles) {
      tile_b = reinterpret_cast<std::uint32_t*>(work);
      tile_a = tile_b + std::size_t(d) * tiles::padded(rows) * W;
      tiles::pack_rows(T.i8 + r0 * std::size_t(d) * W, rows, d, T.group, tile_b);
      tiles::pack_weights(job.inputs_kj, job.F, job.K, T.inputs + r0, T.scales + r0, rows, tile_a);
    }
#endif
    for (std::size_t k0 = 0; k0 < job.K; k0 += chunk) {
      const int kc = int(zmin(chunk, job.K - k0));
      const CharacterJob* ch = job.chars + k0;
      ParamBlock P[kMaxChunk];
#if ZHSKIN_TILES
      if (tiles) tiles::multiply(tile_a + k0 * tiles::padded(rows), tile_b, rows, d, &P[0].p[0][0], sizeof(ParamBlock));
      else
#endif
      if (crowd) synthesize_crowd_chunk(kc, X, w + k0, job.K, rows, d, P);
      else if (synthesize) synthesize_one(T, r0, rows, ch[0].inputs, P[0]);
      else if (!c.hemisphere)
        for (int j = 0; j < kc; ++j) gather_block(ch[j].params, d, job.n, base, P[j]);
      for (int j = 0; j < kc; ++j) {
        VertexLanes x;
        if (ch[j].mats != nullptr) skin_lanes(*job.skin, ch[j].mats, b, x);
        else load_vertices(*ch[j].mesh, base, x);
        const float* vis = nullptr;  // the caller's light visibility: (character × n + vertex) × lights
        if (job.lit != nullptr && job.lit->vis != nullptr)
          vis = job.lit->vis + ((k0 + std::size_t(j)) * job.n + base) * std::size_t(job.lit->lights);
        shade_lanes(c, job.lit, *job.z, x, P[j], count, vis, ch[j].rgb + 3 * base);
      }
    }
  }
#if ZHSKIN_TILES
  if (tiles) tiles::end();
#endif
}

}  // namespace

constexpr Kernels kTable{ZHSKIN_KERNEL_ISA == 2 ? Isa::avx512 : ZHSKIN_KERNEL_ISA == 1 ? Isa::avx2 : Isa::scalar, kGroup,
                         &shade_blocks, &rotate_sh};
#if ZHSKIN_TILES
constexpr Kernels kTableTiles{Isa::amx, kGroup, &shade_blocks, &rotate_sh};  // run_blocks sets BlockJob::tiles
#endif

}  // namespace ZHSKIN_KERNEL_NS

#define ZHSKIN_CAT2(a, b) a##b
#define ZHSKIN_CAT(a, b) ZHSKIN_CAT2(a, b)
const Kernels& ZHSKIN_CAT(kernels_, ZHSKIN_KERNEL_NS)() { return ZHSKIN_KERNEL_NS::kTable; }
#if ZHSKIN_TILES
const Kernels& kernels_amx() { return ZHSKIN_KERNEL_NS::kTableTiles; }
#endif

}  // namespace zhskin::fast
