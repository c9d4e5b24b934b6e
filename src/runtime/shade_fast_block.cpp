// METHOD.md §5 steps 2-5 and §6 for one SoA block of kShadeLanes vertices (shade_fast_block.hpp),
// one function per step. Every lane loop is a `#pragma omp simd` loop over plain float arrays; the
// SH basis is sh.hpp's sh_eval_unit<float> everywhere (inlined; the unused bands drop out). This
// file is compiled with -fno-math-errno (CMakeLists.txt), so that sqrt vectorises.
#include "shade_fast_block.hpp"

#include <algorithm>
#include <cmath>

#include "zhskin/error.hpp"
#include "zhskin/sh_axes.hpp"

#define ZH_SIMD _Pragma("omp simd")
// How the lane loops vectorise with GCC: a function with a lane loop is ZH_LANES (everything it
// calls is inlined: sh_eval_unit, sqrt), every loop inside a lane's work is ZH_UNROLL (unrolled
// before the vectoriser), and a lane loop's body declares no arrays (omp simd would privatise
// them as per-lane arrays that do not vectorise): per-lane work with arrays is an inline
// *_lane function called from the loop.
#define ZH_LANES [[gnu::flatten]]
#define ZH_UNROLL _Pragma("GCC unroll 16")

namespace zhskin::fast {
namespace {


// ---- tables --------------------------------------------------------------------------------

// The fixed zonal axes of sh_axes.hpp in float, with the band matrices of bands 2 and 3.
struct ZonalTables {
  float u1[3][3], u2[5][3], u3[7][3];  // [axis][xyz]
  float band2[5][5], band3[7][7];      // Y_l(U)[m][k] = y_lm(u_k): zonal weights -> SH band
  float inv2[5][5], inv3[7][7];        // Y_l(U)⁻¹[k][m]: SH band -> zonal weights
};

const ZonalTables& zonal_tables() {
  static const ZonalTables t = [] {
    const ShZonalAxes& B = sh_zonal_axes();
    ZonalTables z;
    for (int j = 0; j < 3; ++j) {
      for (int k = 0; k < 3; ++k) z.u1[k][j] = float(B.u1[k](j));
      for (int k = 0; k < 5; ++k) z.u2[k][j] = float(B.u2[k](j));
      for (int k = 0; k < 7; ++k) z.u3[k][j] = float(B.u3[k](j));
    }
    for (int a = 0; a < 5; ++a)
      for (int b = 0; b < 5; ++b) z.band2[a][b] = float(B.band2(a, b)), z.inv2[a][b] = float(B.inv2(a, b));
    for (int a = 0; a < 7; ++a)
      for (int b = 0; b < 7; ++b) z.band3[a][b] = float(B.band3(a, b)), z.inv3[a][b] = float(B.inv3(a, b));
    return z;
  }();
  return t;
}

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

// Band L of a function given by its zonal weights w_k about the fixed axes u_k, rotated by R:
// acc_L += Σ_k w_k y_L(R u_k) (D_L(R) y_L(u) = y_L(R u)).
template <int L>
inline void add_rotated_zonal_band(const RotationLanes& R, int i, const float (&u)[2 * L + 1][3], const float* w,
                                   float* acc) {
  ZH_UNROLL
  for (int k = 0; k < 2 * L + 1; ++k) {
    float yv[kShCoeffs];
    sh_at_rotated(R, i, u[k], yv);
    ZH_UNROLL
    for (int q = L * L; q < (L + 1) * (L + 1); ++q) acc[q] += w[k] * yv[q];
  }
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

void load_vertices(const SkinnedMesh& m, std::size_t base, VertexLanes& x) {
  const std::size_t last = m.count - 1;
  for (int i = 0; i < W; ++i) {
    const std::size_t v = std::min(base + std::size_t(i), last);
    x.px[i] = m.px[v], x.py[i] = m.py[v], x.pz[i] = m.pz[v];
    x.tx[i] = m.tx[v], x.ty[i] = m.ty[v], x.tz[i] = m.tz[v];
    x.bx[i] = m.bx[v], x.by[i] = m.by[v], x.bz[i] = m.bz[v];
    x.nx[i] = m.nx[v], x.ny[i] = m.ny[v], x.nz[i] = m.nz[v];
  }
}

// ---- step 2: the lobe frame ------------------------------------------------------------------

// R = R_r: ω_o = normalize(eye - p), r = 2(n·ω_o)n - ω_o, u = Fᵀr normalised, R the minimal
// rotation taking u' = diag(1,s,s) u to +z (s = sign u_z: a half turn about x first when u_z < 0,
// so it stays exact near -z), then R = R_min diag(1,s,s).
ZH_LANES void reflection_rotation(const FrameConsts& c, const VertexLanes& x, RotationLanes& R) {
  const float ex = c.eye[0], ey = c.eye[1], ez = c.eye[2];
  ZH_SIMD
  for (int i = 0; i < W; ++i) {
    float wx = ex - x.px[i], wy = ey - x.py[i], wz = ez - x.pz[i];
    const float inv = 1.0f / std::sqrt(wx * wx + wy * wy + wz * wz);
    wx *= inv, wy *= inv, wz *= inv;  // ω_o
    const float nd = x.nx[i] * wx + x.ny[i] * wy + x.nz[i] * wz;
    const float rx = 2 * nd * x.nx[i] - wx, ry = 2 * nd * x.ny[i] - wy, rz = 2 * nd * x.nz[i] - wz;  // r
    float ux = x.tx[i] * rx + x.ty[i] * ry + x.tz[i] * rz;  // u = Fᵀ r
    float uy = x.bx[i] * rx + x.by[i] * ry + x.bz[i] * rz;
    float uz = x.nx[i] * rx + x.ny[i] * ry + x.nz[i] * rz;
    const float un = 1.0f / std::sqrt(ux * ux + uy * uy + uz * uz);
    ux *= un, uy *= un, uz *= un;
    const float s = uz < 0 ? -1.0f : 1.0f;
    const float vy = s * uy, vz = s * uz;
    const float k = 1.0f / (1.0f + vz);
    R.r[0][0][i] = 1 - ux * ux * k, R.r[0][1][i] = -s * ux * vy * k, R.r[0][2][i] = -s * ux;
    R.r[1][0][i] = -ux * vy * k, R.r[1][1][i] = s * (1 - vy * vy * k), R.r[1][2][i] = -s * vy;
    R.r[2][0][i] = ux, R.r[2][1][i] = s * vy, R.r[2][2][i] = s * vz;
  }
}

// Diffuse, translucency, kernels about n: the axis is n, step 2 is skipped (R = I).
void identity_rotation(RotationLanes& R) {
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b)
      for (int i = 0; i < W; ++i) R.r[a][b][i] = a == b ? 1.0f : 0.0f;
}

// ---- step 3, lobe targets: decode, rotate, ZH -> SH -------------------------------------------

// Shadows off: the unoccluded hemisphere, one lobe about +z (runtime.hpp).
void hemisphere_lobe(LobeLanes& a) {
  const ZhLobe h = unoccluded_hemisphere_lobe();
  for (int i = 0; i < W; ++i) {
    a.ax[i] = 0, a.ay[i] = 0, a.az[i] = 1;
    for (int l = 0; l < 4; ++l) a.g[l][i] = float(h.g(l));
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
  for (int l = 0; l < 4; ++l) h[l] = float(kZhBandFactor[l]) * a.g[l][i];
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
    hemisphere_lobe(a);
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
void sh_visibility(const FrameConsts& c, const ParamBlock& P, ShLanes& v) {
  const ZonalTables& z = zonal_tables();
  if (c.sh_rows == ShRows::zonal) return transform_bands_2_3(z.band2, z.band3, P.p, v.c);  // v_l = Y_l(U) w_l
  ZH_UNROLL
  for (int q = 0; q < kShCoeffs; ++q)
    for (int i = 0; i < W; ++i) v.c[q][i] = P.p[q][i];
}

// v* = D(R) v by the fixed-axis zonal factorisation (METHOD.md §4, last bullet), from zonal rows Z:
//   band 0 is invariant;
//   band 1 is the linear function c a·s with a = (-v_3, -v_1, v_2), so a* = R a and
//     v*_1 = -a*_y, v*_2 = a*_z, v*_3 = -a*_x (the coordinate axes' factorisation, written out);
//   bands 2, 3: v*_l = Σ_k w_lk y_l(R u_k).
inline void rotate_zonal_visibility_lane(const ZonalTables& z, const ParamBlock& Z, const RotationLanes& R, int i,
                                         ShLanes& v) {
  float acc[kShCoeffs] = {};
  acc[0] = Z.p[0][i];
  const float a[3] = {-Z.p[3][i], -Z.p[1][i], Z.p[2][i]};
  float ra[3];
  ZH_UNROLL
  for (int j = 0; j < 3; ++j) ra[j] = R.r[j][0][i] * a[0] + R.r[j][1][i] * a[1] + R.r[j][2][i] * a[2];
  acc[1] = -ra[1], acc[2] = ra[2], acc[3] = -ra[0];
  float w2[5], w3[7];
  ZH_UNROLL
  for (int k = 0; k < 5; ++k) w2[k] = Z.p[4 + k][i];
  ZH_UNROLL
  for (int k = 0; k < 7; ++k) w3[k] = Z.p[9 + k][i];
  add_rotated_zonal_band<2>(R, i, z.u2, w2, acc);
  add_rotated_zonal_band<3>(R, i, z.u3, w3, acc);
  ZH_UNROLL
  for (int q = 0; q < kShCoeffs; ++q) v.c[q][i] = acc[q];
}
ZH_LANES void rotate_zonal_visibility(const ParamBlock& Z, const RotationLanes& R, ShLanes& v) {
  const ZonalTables& z = zonal_tables();
  ZH_SIMD
  for (int i = 0; i < W; ++i) rotate_zonal_visibility_lane(z, Z, R, i, v);
}

// v* = D(R) v for the lanes' SH (rows in either form).
void rotate_sh_visibility(const FrameConsts& c, const ParamBlock& P, const RotationLanes& R, ShLanes& v) {
  if (c.sh_rows == ShRows::zonal) return rotate_zonal_visibility(P, R, v);
  const ZonalTables& z = zonal_tables();
  ParamBlock Z;
  transform_bands_2_3(z.inv2, z.inv3, P.p, Z.p);  // w_l = Y_l(U)⁻¹ v_l
  rotate_zonal_visibility(Z, R, v);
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
ZH_LANES void shade_lighting(const FrameConsts& c, const RotationLanes& Q, const ShLanes& t, RgbLanes& out) {
  const ZonalTables& z = zonal_tables();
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

}  // namespace

FrameConsts make_consts(const PoseModel& model, const FastShadeFrame& f, ShRows sh_rows) {
  if (f.brdf == nullptr) fail("", "shade: no BRDF");
  if (!f.lighting.allFinite()) fail("", "shade: lighting is not finite");
  if (!f.eye.allFinite()) fail("", "shade: eye is not finite");
  const Brdf& brdf = *f.brdf;
  FrameConsts c;
  c.view = brdf.view_dependent();
  c.translucent = brdf.mode == BrdfMode::kTranslucency;
  c.hemisphere = !f.shadows;
  c.sh_target = model.target == ModelTarget::sh;
  c.sh_rows = sh_rows;
  for (int i = 0; i < 3; ++i) c.eye[i] = float(f.eye(i));
  for (int a = 0; a < 4; ++a)
    for (int b = 0; b < 4; ++b) c.m0[a][b] = float(brdf.op.block(0, a, b));
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) c.m1[a][b] = float(brdf.op.block(1, a + 1, b + 1));
  for (int a = 0; a < 2; ++a)
    for (int b = 0; b < 2; ++b) c.m2[a][b] = float(brdf.op.block(2, a + 2, b + 2));
  c.m3 = float(brdf.op.block(3, 3, 3));
  for (int ch = 0; ch < 3; ++ch) {
    const ShVector L = f.lighting.col(ch);
    c.L0[ch] = float(L(0));
    const std::array<double, kZonalWeights> w = sh_zonal_weights(L);
    for (int k = 0; k < 3; ++k) c.w1[ch][k] = float(w[k]);
    for (int k = 0; k < 5; ++k) c.w2[ch][k] = float(w[3 + k]);
    for (int k = 0; k < 7; ++k) c.w3[ch][k] = float(w[8 + k]);
    for (int i = 0; i < kShCoeffs; ++i) {
      const int l = sh_band(i);
      const double parity = (l % 2 == 0) ? 1.0 : -1.0;  // y_i(-n) = (-1)^l y_i(n)
      c.back[ch][i] = c.translucent ? float(brdf.tau * brdf.back(sh_index(l, 0)) * kZhBandFactor[l] * parity * L(i))
                                    : 0.0f;
    }
  }
  c.lobes = model.lobes;
  c.d = model.params_per_vertex;
  c.encoding = model.encoding;
  return c;
}

void shade_block(const FrameConsts& c, const SkinnedMesh& m, std::size_t base, int count, const ParamBlock& P,
                 Eigen::Vector3f* out) {
  VertexLanes x;
  load_vertices(m, base, x);
  RotationLanes R;  // step 2
  if (c.view) reflection_rotation(c, x, R);
  else identity_rotation(R);
  ShLanes v;  // step 3: v* in the lobe frame
  if (c.hemisphere || !c.sh_target) lobes_to_sh(c, P, R, v);
  else if (c.view) rotate_sh_visibility(c, P, R, v);
  else sh_visibility(c, P, v);
  ShLanes t;  // step 4
  apply_operator(c, v, t);
  RotationLanes Q;  // step 5
  world_to_lobe_frame(R, x, Q);
  RgbLanes s;
  shade_lighting(c, Q, t, s);
  if (c.translucent) add_back_term(c, x, s);  // §6
  for (int i = 0; i < count; ++i) out[base + i] = Eigen::Vector3f(s.c[0][i], s.c[1][i], s.c[2][i]);
}

void sh_rows_to_zonal(const double* v, double* zonal) {
  const ShZonalAxes& B = sh_zonal_axes();
  for (int q = 0; q < 4; ++q) zonal[q] = v[q];  // bands 0 and 1 as they are
  Eigen::Map<Eigen::Matrix<double, 5, 1>>(zonal + 4) = B.inv2 * Eigen::Map<const Eigen::Matrix<double, 5, 1>>(v + 4);
  Eigen::Map<Eigen::Matrix<double, 7, 1>>(zonal + 9) = B.inv3 * Eigen::Map<const Eigen::Matrix<double, 7, 1>>(v + 9);
}

}  // namespace zhskin::fast
