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

// ---- step 2: the lobe frame ------------------------------------------------------------------

// Lane i's reflection axis in its vertex frame: ω_o = normalize(eye - p), r = 2(n·ω_o)n - ω_o,
// u = Fᵀr normalised (steps 2 of both targets).
inline void reflection_axis_lane(const FrameConsts& c, const VertexLanes& x, int i, float& ux, float& uy, float& uz) {
  float wx = c.eye[0] - x.px[i], wy = c.eye[1] - x.py[i], wz = c.eye[2] - x.pz[i];
  const float inv = 1.0f / std::sqrt(wx * wx + wy * wy + wz * wz);
  wx *= inv, wy *= inv, wz *= inv;  // ω_o
  const float nd = x.nx[i] * wx + x.ny[i] * wy + x.nz[i] * wz;
  const float rx = 2 * nd * x.nx[i] - wx, ry = 2 * nd * x.ny[i] - wy, rz = 2 * nd * x.nz[i] - wz;  // r
  ux = x.tx[i] * rx + x.ty[i] * ry + x.tz[i] * rz;  // u = Fᵀ r
  uy = x.bx[i] * rx + x.by[i] * ry + x.bz[i] * rz;
  uz = x.nx[i] * rx + x.ny[i] * ry + x.nz[i] * rz;
  const float un = 1.0f / std::sqrt(ux * ux + uy * uy + uz * uz);
  ux *= un, uy *= un, uz *= un;
}

// R = R_r: ω_o = normalize(eye - p), r = 2(n·ω_o)n - ω_o, u = Fᵀr normalised, R the minimal
// rotation taking u' = diag(1,s,s) u to +z (s = sign u_z: a half turn about x first when u_z < 0,
// so it stays exact near -z), then R = R_min diag(1,s,s).
ZH_LANES void reflection_rotation(const FrameConsts& c, const VertexLanes& x, RotationLanes& R) {
  ZH_SIMD
  for (int i = 0; i < W; ++i) {
    float ux, uy, uz;
    reflection_axis_lane(c, x, i, ux, uy, uz);
    const float s = uz < 0 ? -1.0f : 1.0f;
    const float vy = s * uy, vz = s * uz;
    const float k = 1.0f / (1.0f + vz);
    R.r[0][0][i] = 1 - ux * ux * k, R.r[0][1][i] = -s * ux * vy * k, R.r[0][2][i] = -s * ux;
    R.r[1][0][i] = -ux * vy * k, R.r[1][1][i] = s * (1 - vy * vy * k), R.r[1][2][i] = -s * vy;
    R.r[2][0][i] = ux, R.r[2][1][i] = s * vy, R.r[2][2][i] = s * vz;
  }
}

// The reflection rotation's angles for SH targets: u = (sin θ cos φ, sin θ sin φ, cos θ) and
// (cos, sin) of θ and φ per lane, θ in [0, π] (φ = 0 where sin θ = 0).
struct AngleLanes {
  alignas(64) float cp[W], sp[W], ct[W], st[W];
};

// mask ? a : b by the bits (mask all ones or all zeros).
inline float select_bits(std::int32_t mask, float a, float b) {
  return __builtin_bit_cast(float, (__builtin_bit_cast(std::int32_t, a) & mask) | (__builtin_bit_cast(std::int32_t, b) & ~mask));
}

// Step 2 for SH targets: u as in reflection_rotation, but R = Y(-θ) Z(-φ): a rotation taking u to
// +z that differs from reflection_rotation's by a twist about z (which the shade does not see,
// METHOD.md §5 step 2), chosen because D(R) is then two z rotations and two fixed matrices
// (rotate_sh_zyz). No division by 1 + u_z: exact near -z too.
ZH_LANES void reflection_rotation_zyz(const FrameConsts& c, const VertexLanes& x, RotationLanes& R, AngleLanes& A) {
  ZH_SIMD
  for (int i = 0; i < W; ++i) {
    float ux, uy, uz;
    reflection_axis_lane(c, x, i, ux, uy, uz);
    // Off the z axis (rr > 1e-30) the angles from (u_x, u_y); on it φ = 0 and sin θ = 0. Selected
    // by an integer mask (rr >= 0, so its bits order as the floats): a floating-point compare
    // feeding floating-point work keeps GCC from vectorising the AVX2 loop (-ftrapping-math).
    const float rr = ux * ux + uy * uy;
    const std::int32_t on = -std::int32_t(__builtin_bit_cast(std::int32_t, rr) > __builtin_bit_cast(std::int32_t, 1e-30f));
    const float ri = 1.0f / std::sqrt(select_bits(on, rr, 1.0f));
    const float cp = select_bits(on, ux * ri, 1.0f), sp = select_bits(on, uy * ri, 0.0f);
    const float st = select_bits(on, rr * ri, 0.0f), ct = uz;
    A.cp[i] = cp, A.sp[i] = sp, A.ct[i] = ct, A.st[i] = st;
    R.r[0][0][i] = ct * cp, R.r[0][1][i] = ct * sp, R.r[0][2][i] = -st;
    R.r[1][0][i] = -sp, R.r[1][1][i] = cp, R.r[1][2][i] = 0;
    R.r[2][0][i] = st * cp, R.r[2][1][i] = st * sp, R.r[2][2][i] = ct;
  }
}

// Diffuse, translucency, kernels about n: the axis is n, step 2 is skipped (R = I).
void identity_rotation(RotationLanes& R) {
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b)
      for (int i = 0; i < W; ++i) R.r[a][b][i] = a == b ? 1.0f : 0.0f;
}

// ---- step 3, lobe targets: decode, rotate, ZH -> SH -------------------------------------------

// Shadows off: the unoccluded hemisphere, one lobe about +z (shade_reference.hpp).
void hemisphere_lobe(const FrameConsts& c, LobeLanes& a) {
  for (int i = 0; i < W; ++i) {
    a.ax[i] = 0, a.ay[i] = 0, a.az[i] = 1;
    for (int l = 0; l < 4; ++l) a.g[l][i] = c.hemisphere_g[l];
  }
}

// zh.cpp decode_lobe, kHemisphereXY: [a_x a_y (g0) g1 g2 g3], a_z = sqrt(1 - a_x² - a_y²) after
// scaling (a_x, a_y) to norm <= 1. Lobe x >= 1 has no g0 (METHOD.md §3). Returns the next offset.
ZH_LANES int decode_hemisphere_xy(const ParamBlock& P, int x, int off, LobeLanes& a) {
  const float* X = P.p[off];
  const float* Y = P.p[off + 1];
  ZH_SIMD
  for (int i = 0; i < W; ++i) {
    float ax = X[i], ay = Y[i];
    const float r2 = ax * ax + ay * ay;
    float az = 0;
    if (r2 > 1) {
      const float s = 1.0f / std::sqrt(r2);
      ax *= s, ay *= s;
    } else {
      az = std::sqrt(1 - r2);
    }
    const float nn = 1.0f / std::sqrt(ax * ax + ay * ay + az * az);
    a.ax[i] = ax * nn, a.ay[i] = ay * nn, a.az[i] = az * nn;
  }
  const int gb = off + 2, with_g0 = x == 0 ? 1 : 0;
  for (int i = 0; i < W; ++i) {
    a.g[0][i] = with_g0 ? P.p[gb][i] : 0.0f;
    ZH_UNROLL
    for (int l = 1; l < 4; ++l) a.g[l][i] = P.p[gb + l - 1 + with_g0][i];
  }
  return gb + 3 + with_g0;
}

// zh.cpp decode_lobe, kBand1Vector [w_x w_y w_z (g0) g2 g3] with a = w/|w|, g1 = |w|, or kUnitXYZ
// [a_x a_y a_z (g0) g1 g2 g3] normalised; a zero or non-finite vector gives +z. Returns the next offset.
ZH_LANES int decode_axis_vector(const ParamBlock& P, int x, int off, bool band1, LobeLanes& a) {
  const float* X = P.p[off];
  const float* Y = P.p[off + 1];
  const float* Z = P.p[off + 2];
  ZH_SIMD
  for (int i = 0; i < W; ++i) {
    const float wx = X[i], wy = Y[i], wz = Z[i];
    const float nn = std::sqrt(wx * wx + wy * wy + wz * wz);
    const bool ok = nn > 0 && nn < INFINITY;
    const float inv = ok ? 1.0f / nn : 0.0f;
    a.ax[i] = ok ? wx * inv : 0.0f, a.ay[i] = ok ? wy * inv : 0.0f, a.az[i] = ok ? wz * inv : 1.0f;
    a.g[1][i] = nn;
  }
  int k = off + 3;
  for (int i = 0; i < W; ++i) a.g[0][i] = x == 0 ? P.p[k][i] : 0.0f;
  if (x == 0) ++k;
  if (!band1) {
    for (int i = 0; i < W; ++i) a.g[1][i] = P.p[k][i];
    ++k;
  }
  for (int i = 0; i < W; ++i) a.g[2][i] = P.p[k][i], a.g[3][i] = P.p[k + 1][i];
  return k + 2;
}

// v*_i += sqrt(4π/(2l+1)) g_l y_i(R a) (paper eq. 1; the rotated axis a* = R a of step 2).
inline void add_rotated_lobe_lane(const RotationLanes& R, const LobeLanes& a, int i, ShLanes& v) {
  const float x = R.r[0][0][i] * a.ax[i] + R.r[0][1][i] * a.ay[i] + R.r[0][2][i] * a.az[i];
  const float y = R.r[1][0][i] * a.ax[i] + R.r[1][1][i] * a.ay[i] + R.r[1][2][i] * a.az[i];
  const float z = R.r[2][0][i] * a.ax[i] + R.r[2][1][i] * a.ay[i] + R.r[2][2][i] * a.az[i];
  float yv[kShCoeffs];
  sh_eval_unit(x, y, z, yv);
  float h[4];
  ZH_UNROLL
  for (int l = 0; l < 4; ++l) h[l] = kBandFactor[l] * a.g[l][i];
  ZH_UNROLL
  for (int q = 0; q < kShCoeffs; ++q) v.c[q][i] += h[sh_band(q)] * yv[q];
}
ZH_LANES void add_rotated_lobe(const RotationLanes& R, const LobeLanes& a, ShLanes& v) {
  ZH_SIMD
  for (int i = 0; i < W; ++i) add_rotated_lobe_lane(R, a, i, v);
}

// v* = Σ_x zh_to_sh(R a_x, g^x) over the lanes' decoded lobes (or the hemisphere lobe).
void lobes_to_sh(const FrameConsts& c, const ParamBlock& P, const RotationLanes& R, ShLanes& v) {
  ZH_UNROLL
  for (int q = 0; q < kShCoeffs; ++q)
    for (int i = 0; i < W; ++i) v.c[q][i] = 0;
  LobeLanes a;
  if (c.hemisphere) {
    hemisphere_lobe(c, a);
    add_rotated_lobe(R, a, v);
    return;
  }
  int off = 0;
  ZH_UNROLL
  for (int x = 0; x < c.lobes; ++x) {
    if (c.encoding == ZhAxisEncoding::kHemisphereXY) off = decode_hemisphere_xy(P, x, off, a);
    else off = decode_axis_vector(P, x, off, c.encoding == ZhAxisEncoding::kBand1Vector, a);
    add_rotated_lobe(R, a, v);
  }
}

// ---- step 3, SH targets -----------------------------------------------------------------------

// out_l = B_l in_l for bands 2 and 3 of 16-row lane arrays (bands 0 and 1 copied), with B_l =
// Y_l(U) (zonal weights -> SH) or Y_l(U)⁻¹ (SH -> zonal weights).
ZH_LANES void transform_bands_2_3(const float (&b2)[5][5], const float (&b3)[7][7], const float (*in)[W],
                                  float (*out)[W]) {
  ZH_UNROLL
  for (int q = 0; q < 4; ++q)
    for (int i = 0; i < W; ++i) out[q][i] = in[q][i];
  ZH_SIMD
  for (int i = 0; i < W; ++i) {
    ZH_UNROLL
    for (int a = 0; a < 5; ++a) {
      float s = 0;
      ZH_UNROLL
      for (int b = 0; b < 5; ++b) s += b2[a][b] * in[4 + b][i];
      out[4 + a][i] = s;
    }
    ZH_UNROLL
    for (int a = 0; a < 7; ++a) {
      float s = 0;
      ZH_UNROLL
      for (int b = 0; b < 7; ++b) s += b3[a][b] * in[9 + b][i];
      out[9 + a][i] = s;
    }
  }
}

// R = I (axis n): v* = v.
void sh_visibility(const FrameConsts& c, const ZonalTables& z, const ParamBlock& P, ShLanes& v) {
  if (c.sh_rows == ShRows::zonal) return transform_bands_2_3(z.band2, z.band3, P.p, v.c);  // v_l = Y_l(U) w_l
  ZH_UNROLL
  for (int q = 0; q < kShCoeffs; ++q)
    for (int i = 0; i < W; ++i) v.c[q][i] = P.p[q][i];
}

// SH rotations in ZYZ form (sh.hpp's real basis, whose y_{l,m} and y_{l,-m} are one factor times
// cos mφ and sin mφ): for R = Z(α) Y(β) Z(γ),
//   D(R) = D(Z(α)) Xᵀ D(Z(β)) X D(Z(γ)),  X = D(X(90°)), since Y(β) = X(-90°) Z(β) X(90°);
// D(Z(α)) is a 2x2 rotation by mα of each (m, -m) pair, X a fixed sparse matrix per band (its
// entries: 0, ±1, ±1/2, ±√3/2, ±1/4, ±√6/4, ±√10/4, ±√15/4; tests/runtime/shade_isa_test checks
// the whole against sh_rotation). About 100 flops for bands 1-3, where evaluating the basis at 12
// rotated axes took some 500.

// (v_m, v_-m) <- (c v_m - s v_-m, s v_m + c v_-m).
inline void rotate_pair(float& p, float& n, float c, float s) {
  const float a = p, b = n;
  p = c * a - s * b;
  n = s * a + c * b;
}

// v <- D(Z(α)) v on bands 1-3, (c, s) = (cos α, sin α); cos mα, sin mα by the angle-sum recurrence.
inline void rotate_z_bands(float* v, float c, float s) {
  const float c2 = c * c - s * s, s2 = 2 * c * s;
  const float c3 = c * c2 - s * s2, s3 = s * c2 + c * s2;
  rotate_pair(v[3], v[1], c, s);
  rotate_pair(v[7], v[5], c, s), rotate_pair(v[8], v[4], c2, s2);
  rotate_pair(v[13], v[11], c, s), rotate_pair(v[14], v[10], c2, s2), rotate_pair(v[15], v[9], c3, s3);
}

constexpr float kH3 = 0.86602540378443865f;   // √3/2
constexpr float kQ6 = 0.61237243569579452f;   // √6/4
constexpr float kQ10 = 0.79056941504209483f;  // √10/4
constexpr float kQ15 = 0.96824583655185422f;  // √15/4

// v <- X v (kTranspose: Xᵀ v) on bands 1-3, X = D(X(90°)) (X(90°) takes y to z).
template <bool kTranspose>
inline void rotate_x90_bands(float* v) {
  const float a1 = v[1], a2 = v[2], a3 = v[3];
  const float b0 = v[4], b1 = v[5], b2 = v[6], b3 = v[7], b4 = v[8];
  const float c0 = v[9], c1 = v[10], c2 = v[11], c3 = v[12], c4 = v[13], c5 = v[14], c6 = v[15];
  if constexpr (!kTranspose) {
    v[1] = a2, v[2] = -a1, v[3] = a3;
    v[4] = b3, v[5] = -b1, v[6] = -0.5f * b2 - kH3 * b4, v[7] = -b0, v[8] = -kH3 * b2 + 0.5f * b4;
    v[9] = -kQ10 * c3 + kQ6 * c5, v[10] = -c1, v[11] = -kQ6 * c3 - kQ10 * c5, v[12] = kQ10 * c0 + kQ6 * c2;
    v[13] = -0.25f * c4 - kQ15 * c6, v[14] = -kQ6 * c0 + kQ10 * c2, v[15] = -kQ15 * c4 + 0.25f * c6;
  } else {
    v[1] = -a2, v[2] = a1, v[3] = a3;
    v[4] = -b3, v[5] = -b1, v[6] = -0.5f * b2 - kH3 * b4, v[7] = b0, v[8] = -kH3 * b2 + 0.5f * b4;
    v[9] = kQ10 * c3 - kQ6 * c5, v[10] = -c1, v[11] = kQ6 * c3 + kQ10 * c5, v[12] = -kQ10 * c0 - kQ6 * c2;
    v[13] = -0.25f * c4 - kQ15 * c6, v[14] = kQ6 * c0 - kQ10 * c2, v[15] = -kQ15 * c4 + 0.25f * c6;
  }
}

// v <- D(Z(α) Y(β) Z(γ)) v, angles as (cos, sin); kAlpha = false: α = 0.
template <bool kAlpha>
inline void rotate_zyz(float* v, float cg, float sg, float cb, float sb, float ca, float sa) {
  rotate_z_bands(v, cg, sg);
  rotate_x90_bands<false>(v);
  rotate_z_bands(v, cb, sb);
  rotate_x90_bands<true>(v);
  if constexpr (kAlpha) rotate_z_bands(v, ca, sa);
}

// Lane i: v* = D(Y(-θ) Z(-φ)) v, v from the step-1 rows in (zonal: v_l = Y_l(U) w_l for l = 2, 3).
template <bool kZonal>
inline void rotate_sh_visibility_lane(const ZonalTables& z, const ParamBlock& P, const AngleLanes& A, int i,
                                      ShLanes& out) {
  float v[kShCoeffs];
  ZH_UNROLL
  for (int q = 0; q < 4; ++q) v[q] = P.p[q][i];
  if constexpr (kZonal) {
    ZH_UNROLL
    for (int a = 0; a < 5; ++a) {
      float s = 0;
      ZH_UNROLL
      for (int b = 0; b < 5; ++b) s += z.band2[a][b] * P.p[4 + b][i];
      v[4 + a] = s;
    }
    ZH_UNROLL
    for (int a = 0; a < 7; ++a) {
      float s = 0;
      ZH_UNROLL
      for (int b = 0; b < 7; ++b) s += z.band3[a][b] * P.p[9 + b][i];
      v[9 + a] = s;
    }
  } else {
    ZH_UNROLL
    for (int q = 4; q < kShCoeffs; ++q) v[q] = P.p[q][i];
  }
  rotate_zyz<false>(v, A.cp[i], -A.sp[i], A.ct[i], -A.st[i], 1.0f, 0.0f);
  ZH_UNROLL
  for (int q = 0; q < kShCoeffs; ++q) out.c[q][i] = v[q];
}
template <bool kZonal>
ZH_LANES void rotate_sh_visibility_zyz(const ZonalTables& z, const ParamBlock& P, const AngleLanes& A, ShLanes& v) {
  ZH_SIMD
  for (int i = 0; i < W; ++i) rotate_sh_visibility_lane<kZonal>(z, P, A, i, v);
}

// v* = D(R) v for the lanes' SH (rows in either form), R = Y(-θ) Z(-φ) (reflection_rotation_zyz).
void rotate_sh_visibility(const FrameConsts& c, const ZonalTables& z, const ParamBlock& P, const AngleLanes& A,
                          ShLanes& v) {
  if (c.sh_rows == ShRows::zonal) rotate_sh_visibility_zyz<true>(z, P, A, v);
  else rotate_sh_visibility_zyz<false>(z, P, A, v);
}

// The test hook (Kernels::rotate_sh): out = D(Z(α) Y(β) Z(γ)) in for W lanes, angles[6][W] =
// cos γ, sin γ, cos β, sin β, cos α, sin α; in, out [16][W].
inline void rotate_sh_lane(const float* angles, const float* in, float* out, int i) {
  float v[kShCoeffs];
  ZH_UNROLL
  for (int q = 0; q < kShCoeffs; ++q) v[q] = in[q * W + i];
  rotate_zyz<true>(v, angles[i], angles[W + i], angles[2 * W + i], angles[3 * W + i], angles[4 * W + i],
                   angles[5 * W + i]);
  ZH_UNROLL
  for (int q = 0; q < kShCoeffs; ++q) out[q * W + i] = v[q];
}
ZH_LANES void rotate_sh(const float* angles, const float* in, float* out) {
  ZH_SIMD
  for (int i = 0; i < W; ++i) rotate_sh_lane(angles, in, out, i);
}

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

// ---- step 1: synthesis -----------------------------------------------------------------------

// One pass over a block's rows: P_c[q + t][lane] = Σ_r u_c[j_r] X[r][q + t][lane] for NQ parameters
// starting at q and KC characters. X points at row 0's parameter q, rows are `stride` values apart.
// The NQ·KC accumulators stay in registers, each coefficient load serves KC characters, and every
// accumulator is one chain of FMAs in row order (so any NQ, KC gives the same sums).
template <int NQ, int KC, class T>
void synthesize_pass(const T* X, std::size_t stride, const std::uint16_t* inputs, std::size_t rows,
                     const float* const* u, ParamBlock* const* P, int q) {
  VF acc[KC][NQ];
  for (int c = 0; c < KC; ++c)
    for (int t = 0; t < NQ; ++t) acc[c][t] = vzero();
  for (std::size_t r = 0; r < rows; ++r) {
    const T* x = X + r * stride;
    VF xv[NQ];
    for (int t = 0; t < NQ; ++t) xv[t] = vload(x + t * W);
    const std::uint16_t j = inputs[r];
    for (int c = 0; c < KC; ++c) {
      const float uj = u[c][j];
      for (int t = 0; t < NQ; ++t) vfma(acc[c][t], uj, xv[t]);
    }
  }
  for (int c = 0; c < KC; ++c)
    for (int t = 0; t < NQ; ++t) vstore(P[c]->p[q + t], acc[c][t]);
}

// synthesize_pass<nq, KC> for a run-time nq in 1..N.
template <int N, int KC, class T>
void synthesize_pass_n(int nq, const T* X, std::size_t stride, const std::uint16_t* inputs, std::size_t rows,
                       const float* const* u, ParamBlock* const* P, int q) {
  if constexpr (N > 1)
    if (nq < N) return synthesize_pass_n<N - 1, KC>(nq, X, stride, inputs, rows, u, P, q);
  synthesize_pass<N, KC>(X, stride, inputs, rows, u, P, q);
}

// Step 1 for one block and KC characters: params_p = Σ_{j ∈ J_p} u_j X_p[j] (model.hpp), from the
// row layout (X at the block's first row). One character: a pass per parameter group (kGroup
// accumulators); several: passes of kCrowdNQ parameters, every load shared by the KC characters.
template <int KC, class T>
void synthesize_block(const T* X, const std::uint16_t* inputs, std::size_t rows, int d, const float* const* u,
                      ParamBlock* const* P) {
  for (int q0 = 0; q0 < d; q0 += kGroup) {
    const int nq = imin(kGroup, d - q0);
    const T* group = X + std::size_t(q0) * rows * W;
    const std::size_t stride = std::size_t(nq) * W;
    if constexpr (KC == 1) {
      synthesize_pass_n<kGroup, 1>(nq, group, stride, inputs, rows, u, P, q0);
    } else {
      for (int t = 0; t < nq; t += kCrowdNQ)
        synthesize_pass_n<kCrowdNQ, KC>(imin(kCrowdNQ, nq - t), group + t * W, stride, inputs, rows, u, P, q0 + t);
    }
  }
}

// Step 1 for kc <= kCrowdChunk characters (a crowd's chunk, or one character).
template <class T>
void synthesize_characters(int kc, const T* X, const std::uint16_t* inputs, std::size_t rows, int d,
                           const float* const* u, ParamBlock* const* P) {
  static_assert(kCrowdChunk == 6, "synthesize_characters dispatches 1..6");
  switch (kc) {
    case 1: return synthesize_block<1>(X, inputs, rows, d, u, P);
    case 2: return synthesize_block<2>(X, inputs, rows, d, u, P);
    case 3: return synthesize_block<3>(X, inputs, rows, d, u, P);
    case 4: return synthesize_block<4>(X, inputs, rows, d, u, P);
    case 5: return synthesize_block<5>(X, inputs, rows, d, u, P);
    default: return synthesize_block<6>(X, inputs, rows, d, u, P);
  }
}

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

void shade_blocks(const BlockJob& job, std::size_t b0, std::size_t b1) {
  const FrameConsts& c = *job.c;
  const RowTables& T = job.rows;
  const int d = T.d;
  for (std::size_t b = b0; b < b1; ++b) {
    const std::size_t base = b * W, r0 = T.rows[b], rows = T.rows[b + 1] - r0;
    const int count = int(zmin(W, job.n - base));
    for (std::size_t k0 = 0; k0 < job.K; k0 += kCrowdChunk) {
      const int kc = int(zmin(kCrowdChunk, job.K - k0));
      const CharacterJob* ch = job.chars + k0;
      ParamBlock P[kCrowdChunk];
      if (!c.hemisphere) {
        if (ch[0].inputs != nullptr) {
          ParamBlock* Pk[kCrowdChunk];
          const float* u[kCrowdChunk];
          for (int j = 0; j < kc; ++j) Pk[j] = &P[j], u[j] = ch[j].inputs;
          if (T.f16 != nullptr) synthesize_characters(kc, T.f16 + r0 * d * W, T.inputs + r0, rows, d, u, Pk);
          else synthesize_characters(kc, T.f32 + r0 * d * W, T.inputs + r0, rows, d, u, Pk);
        } else {
          for (int j = 0; j < kc; ++j) gather_block(ch[j].params, d, job.n, base, P[j]);
        }
      }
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
}

}  // namespace

constexpr Kernels kTable{ZHSKIN_KERNEL_ISA == 2 ? Isa::avx512 : ZHSKIN_KERNEL_ISA == 1 ? Isa::avx2 : Isa::scalar, kGroup,
                         &shade_blocks, &rotate_sh};

}  // namespace ZHSKIN_KERNEL_NS

#define ZHSKIN_CAT2(a, b) a##b
#define ZHSKIN_CAT(a, b) ZHSKIN_CAT2(a, b)
const Kernels& ZHSKIN_CAT(kernels_, ZHSKIN_KERNEL_NS)() { return ZHSKIN_KERNEL_NS::kTable; }

}  // namespace zhskin::fast
