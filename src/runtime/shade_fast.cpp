// The fast float shading (runtime_fast.hpp, docs/runtime.md): METHOD.md §5 steps 1-5 and §6
// in SoA blocks of kShadeLanes vertices. Every lane loop is a `#pragma omp simd` loop over
// plain float arrays; sqrt is allowed to vectorise (no errno) in this file only.
#include <immintrin.h>

#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <random>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "zhskin/error.hpp"
#include "zhskin/runtime_fast.hpp"
#include "zhskin/sh_axes.hpp"

// After the includes: only this file's own functions get vectorisable sqrt.
#pragma GCC optimize("no-math-errno")

namespace zhskin {
namespace {

constexpr int W = kShadeLanes;
constexpr int kMaxParams = 3 * 7;  // d <= 19 (kUnitXYZ, 3 lobes)
constexpr double kPi = 3.14159265358979323846;


// ---- per-frame constants ---------------------------------------------------------------
struct FrameConsts {
  bool view = false, translucent = false, hemisphere = false;
  float eye[3];
  // M blocks (brdf.hpp): |m| = 0 over l = 0..3, 1 over 1..3, 2 over 2..3, 3.
  float m0[4][4], m1[3][3], m2[2][2], m3;
  float L0[3];      // band 0: rotation invariant
  float w1[3][3];   // [channel][axis]
  float w2[3][5];
  float w3[3][7];
  float u1[3][3], u2[5][3], u3[7][3];  // axes
  float back[3][16];  // translucency: τ b_l sqrt(4π/(2l+1)) (-1)^l L_i,c, dotted with y(n)
  int lobes = 2, d = 11;
  ZhAxisEncoding encoding = ZhAxisEncoding::kHemisphereXY;
};

FrameConsts make_consts(const PoseModel& model, const FastShadeFrame& f) {
  if (f.brdf == nullptr) fail("", "shade: no BRDF");
  if (!f.lighting.allFinite()) fail("", "shade: lighting is not finite");
  if (!f.eye.allFinite()) fail("", "shade: eye is not finite");
  const Brdf& brdf = *f.brdf;
  FrameConsts c;
  c.view = brdf.view_dependent();
  c.translucent = brdf.mode == BrdfMode::kTranslucency;
  c.hemisphere = !f.shadows;
  for (int i = 0; i < 3; ++i) c.eye[i] = float(f.eye(i));
  for (int a = 0; a < 4; ++a)
    for (int b = 0; b < 4; ++b) c.m0[a][b] = float(brdf.op.block(0, a, b));
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) c.m1[a][b] = float(brdf.op.block(1, a + 1, b + 1));
  for (int a = 0; a < 2; ++a)
    for (int b = 0; b < 2; ++b) c.m2[a][b] = float(brdf.op.block(2, a + 2, b + 2));
  c.m3 = float(brdf.op.block(3, 3, 3));

  const ShZonalAxes& B = sh_zonal_axes();
  for (int ch = 0; ch < 3; ++ch) {
    const ShVector L = f.lighting.col(ch);
    c.L0[ch] = float(L(0));
    const Eigen::Vector3d w1 = B.inv1 * L.segment<3>(1);
    const Eigen::Matrix<double, 5, 1> w2 = B.inv2 * L.segment<5>(4);
    const Eigen::Matrix<double, 7, 1> w3 = B.inv3 * L.segment<7>(9);
    for (int k = 0; k < 3; ++k) c.w1[ch][k] = float(w1(k));
    for (int k = 0; k < 5; ++k) c.w2[ch][k] = float(w2(k));
    for (int k = 0; k < 7; ++k) c.w3[ch][k] = float(w3(k));
    for (int i = 0; i < kShCoeffs; ++i) {
      const int l = sh_band(i);
      const double parity = (l % 2 == 0) ? 1.0 : -1.0;  // y_i(-n) = (-1)^l y_i(n)
      c.back[ch][i] = c.translucent ? float(brdf.tau * brdf.back(sh_index(l, 0)) * kZhBandFactor[l] * parity * L(i))
                                    : 0.0f;
    }
  }
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 3; ++j) c.u1[k][j] = float(B.u1[k](j));
  for (int k = 0; k < 5; ++k)
    for (int j = 0; j < 3; ++j) c.u2[k][j] = float(B.u2[k](j));
  for (int k = 0; k < 7; ++k)
    for (int j = 0; j < 3; ++j) c.u3[k][j] = float(B.u3[k](j));
  c.lobes = model.lobes;
  c.d = model.params_per_vertex;
  c.encoding = model.encoding;
  return c;
}

// SH constants (sh.hpp's sh_eval_unit).
constexpr float kY0 = 0.28209479177387814f, kY1 = 0.48860251190291992f, kY4 = 1.0925484305920792f,
                kY6 = 0.31539156525252005f, kY8 = 0.54627421529603959f, kY9 = 0.59004358992664352f,
                kY10 = 2.8906114426405538f, kY11 = 0.45704579946446572f, kY12 = 0.3731763325901154f,
                kY14 = 1.4453057213202769f;

#define ZH_SIMD _Pragma("omp simd")

// Block of lobe parameters, transposed: P[q][lane].
struct ParamBlock {
  alignas(64) float p[kMaxParams][W];
};

// Steps 2-5 for one block (lanes with index >= count are computed on clamped data and not
// written). P holds the lanes' lobe parameters (ignored when c.hemisphere).
void shade_block(const FrameConsts& c, const SkinnedMesh& m, std::size_t base, int count, const ParamBlock& P,
                 Eigen::Vector3f* out) {
  alignas(64) float px[W], py[W], pz[W], tx[W], ty[W], tz[W], bx[W], by[W], bz[W], nx[W], ny[W], nz[W];
  const std::size_t last = m.count - 1;
  for (int i = 0; i < W; ++i) {
    const std::size_t v = std::min(base + std::size_t(i), last);
    px[i] = m.px[v], py[i] = m.py[v], pz[i] = m.pz[v];
    tx[i] = m.tx[v], ty[i] = m.ty[v], tz[i] = m.tz[v];
    bx[i] = m.bx[v], by[i] = m.by[v], bz[i] = m.bz[v];
    nx[i] = m.nx[v], ny[i] = m.ny[v], nz[i] = m.nz[v];
  }
  // Step 2: R (rows R[i][j]); Q = R Fᵀ.
  alignas(64) float R[3][3][W];
  if (c.view) {
    const float ex = c.eye[0], ey = c.eye[1], ez = c.eye[2];
    ZH_SIMD
    for (int i = 0; i < W; ++i) {
      float wx = ex - px[i], wy = ey - py[i], wz = ez - pz[i];
      const float inv = 1.0f / std::sqrt(wx * wx + wy * wy + wz * wz);
      wx *= inv, wy *= inv, wz *= inv;                                   // ω_o
      const float nd = nx[i] * wx + ny[i] * wy + nz[i] * wz;
      const float rx = 2 * nd * nx[i] - wx, ry = 2 * nd * ny[i] - wy, rz = 2 * nd * nz[i] - wz;  // r
      float ux = tx[i] * rx + ty[i] * ry + tz[i] * rz;                  // u = Fᵀ r
      float uy = bx[i] * rx + by[i] * ry + bz[i] * rz;
      float uz = nx[i] * rx + ny[i] * ry + nz[i] * rz;
      const float un = 1.0f / std::sqrt(ux * ux + uy * uy + uz * uz);
      ux *= un, uy *= un, uz *= un;
      // Minimal rotation taking u' = diag(1,s,s) u to +z, then R = R_min diag(1,s,s).
      const float s = uz < 0 ? -1.0f : 1.0f;
      const float vy = s * uy, vz = s * uz;
      const float k = 1.0f / (1.0f + vz);
      R[0][0][i] = 1 - ux * ux * k, R[0][1][i] = -s * ux * vy * k, R[0][2][i] = -s * ux;
      R[1][0][i] = -ux * vy * k, R[1][1][i] = s * (1 - vy * vy * k), R[1][2][i] = -s * vy;
      R[2][0][i] = ux, R[2][1][i] = s * vy, R[2][2][i] = s * vz;
    }
  } else {
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        for (int i = 0; i < W; ++i) R[a][b][i] = a == b ? 1.0f : 0.0f;
  }

  // Step 3: v* = Σ_x zh_to_sh(R a_x, g^x).
  alignas(64) float v[16][W];
  for (int q = 0; q < 16; ++q)
    for (int i = 0; i < W; ++i) v[q][i] = 0;
  const int lobes = c.hemisphere ? 1 : c.lobes;
  int off = 0;
  for (int x = 0; x < lobes; ++x) {
    alignas(64) float ax[W], ay[W], az[W], g0[W], g1[W], g2[W], g3[W];
    if (c.hemisphere) {
      const ZhLobe h = unoccluded_hemisphere_lobe();
      for (int i = 0; i < W; ++i) {
        ax[i] = 0, ay[i] = 0, az[i] = 1;
        g0[i] = float(h.g(0)), g1[i] = float(h.g(1)), g2[i] = float(h.g(2)), g3[i] = float(h.g(3));
      }
    } else if (c.encoding == ZhAxisEncoding::kHemisphereXY) {
      const float* X = P.p[off];
      const float* Y = P.p[off + 1];
      ZH_SIMD
      for (int i = 0; i < W; ++i) {  // zh.cpp decode_lobe, kHemisphereXY
        float a = X[i], b = Y[i];
        const float r2 = a * a + b * b;
        float z = 0;
        if (r2 > 1) {
          const float s = 1.0f / std::sqrt(r2);
          a *= s, b *= s;
        } else {
          z = std::sqrt(1 - r2);
        }
        const float nn = 1.0f / std::sqrt(a * a + b * b + z * z);
        ax[i] = a * nn, ay[i] = b * nn, az[i] = z * nn;
      }
      const int gb = off + 2;
      if (x == 0) {
        for (int i = 0; i < W; ++i) g0[i] = P.p[gb][i], g1[i] = P.p[gb + 1][i], g2[i] = P.p[gb + 2][i], g3[i] = P.p[gb + 3][i];
        off += 6;
      } else {
        for (int i = 0; i < W; ++i) g0[i] = 0, g1[i] = P.p[gb][i], g2[i] = P.p[gb + 1][i], g3[i] = P.p[gb + 2][i];
        off += 5;
      }
    } else if (c.encoding == ZhAxisEncoding::kBand1Vector || c.encoding == ZhAxisEncoding::kUnitXYZ) {
      // zh.cpp decode_lobe: [w_x w_y w_z (g0) g2 g3'] with a = w/|w|, g1 = |w| (kBand1Vector),
      // or [a_x a_y a_z (g0) g1 g2 g3] normalised (kUnitXYZ); a zero or non-finite vector -> +z.
      const bool band1 = c.encoding == ZhAxisEncoding::kBand1Vector;
      const float* X = P.p[off];
      const float* Y = P.p[off + 1];
      const float* Z = P.p[off + 2];
      ZH_SIMD
      for (int i = 0; i < W; ++i) {
        const float a = X[i], b = Y[i], z = Z[i];
        const float nn = std::sqrt(a * a + b * b + z * z);
        const bool ok = nn > 0 && nn < INFINITY;
        const float inv = ok ? 1.0f / nn : 0.0f;
        ax[i] = ok ? a * inv : 0.0f, ay[i] = ok ? b * inv : 0.0f, az[i] = ok ? z * inv : 1.0f;
        g1[i] = nn;
      }
      int k = off + 3;
      if (x == 0) {
        for (int i = 0; i < W; ++i) g0[i] = P.p[k][i];
        ++k;
      } else {
        for (int i = 0; i < W; ++i) g0[i] = 0;
      }
      if (!band1) {
        for (int i = 0; i < W; ++i) g1[i] = P.p[k][i];
        ++k;
      }
      for (int i = 0; i < W; ++i) g2[i] = P.p[k][i], g3[i] = P.p[k + 1][i];
      off = k + 2;
    } else {  // any other encoding: the library's scalar decoder, lane by lane
      const int per = zh_param_count(c.lobes, c.encoding);
      for (int i = 0; i < W; ++i) {
        float buf[kMaxParams];
        for (int q = 0; q < per; ++q) buf[q] = P.p[q][i];
        ZhLobeF lf[kZhMaxLobes];
        zh_decode(buf, c.lobes, c.encoding, lf);
        ax[i] = lf[x].axis[0], ay[i] = lf[x].axis[1], az[i] = lf[x].axis[2];
        g0[i] = lf[x].g[0], g1[i] = lf[x].g[1], g2[i] = lf[x].g[2], g3[i] = lf[x].g[3];
      }
    }
    const float f0 = float(kZhBandFactor[0]), f1 = float(kZhBandFactor[1]), f2 = float(kZhBandFactor[2]),
                f3 = float(kZhBandFactor[3]);
    ZH_SIMD
    for (int i = 0; i < W; ++i) {
      const float x_ = R[0][0][i] * ax[i] + R[0][1][i] * ay[i] + R[0][2][i] * az[i];
      const float y_ = R[1][0][i] * ax[i] + R[1][1][i] * ay[i] + R[1][2][i] * az[i];
      const float z_ = R[2][0][i] * ax[i] + R[2][1][i] * ay[i] + R[2][2][i] * az[i];
      const float h0 = f0 * g0[i], h1 = f1 * g1[i], h2 = f2 * g2[i], h3 = f3 * g3[i];
      const float x2 = x_ * x_, y2 = y_ * y_, z2 = z_ * z_;
      v[0][i] += h0 * kY0;
      v[1][i] += h1 * (-kY1 * y_);
      v[2][i] += h1 * (kY1 * z_);
      v[3][i] += h1 * (-kY1 * x_);
      v[4][i] += h2 * (kY4 * x_ * y_);
      v[5][i] += h2 * (-kY4 * y_ * z_);
      v[6][i] += h2 * (kY6 * (3 * z2 - 1));
      v[7][i] += h2 * (-kY4 * x_ * z_);
      v[8][i] += h2 * (kY8 * (x2 - y2));
      v[9][i] += h3 * (-kY9 * y_ * (3 * x2 - y2));
      v[10][i] += h3 * (kY10 * x_ * y_ * z_);
      v[11][i] += h3 * (-kY11 * y_ * (5 * z2 - 1));
      v[12][i] += h3 * (kY12 * z_ * (5 * z2 - 3));
      v[13][i] += h3 * (-kY11 * x_ * (5 * z2 - 1));
      v[14][i] += h3 * (kY14 * z_ * (x2 - y2));
      v[15][i] += h3 * (-kY9 * x_ * (x2 - 3 * y2));
    }
  }

  // Step 4: t = M v* (per |m| block; +m and -m share it).
  alignas(64) float t[16][W];
  {
    constexpr int g0i[4] = {0, 2, 6, 12};
    constexpr int p1[3] = {3, 7, 13}, n1[3] = {1, 5, 11};
    constexpr int p2[2] = {8, 14}, n2[2] = {4, 10};
    ZH_SIMD
    for (int i = 0; i < W; ++i) {
      for (int a = 0; a < 4; ++a) {
        float s = 0;
        for (int b = 0; b < 4; ++b) s += c.m0[a][b] * v[g0i[b]][i];
        t[g0i[a]][i] = s;
      }
      for (int a = 0; a < 3; ++a) {
        float sp = 0, sn = 0;
        for (int b = 0; b < 3; ++b) sp += c.m1[a][b] * v[p1[b]][i], sn += c.m1[a][b] * v[n1[b]][i];
        t[p1[a]][i] = sp, t[n1[a]][i] = sn;
      }
      for (int a = 0; a < 2; ++a) {
        float sp = 0, sn = 0;
        for (int b = 0; b < 2; ++b) sp += c.m2[a][b] * v[p2[b]][i], sn += c.m2[a][b] * v[n2[b]][i];
        t[p2[a]][i] = sp, t[n2[a]][i] = sn;
      }
      t[15][i] = c.m3 * v[15][i];
      t[9][i] = c.m3 * v[9][i];
    }
  }

  // Step 5: shade_c = t0 L0_c + Σ_l Σ_k w^c_lk (t_l · y_l(Q u_k)), Q = R Fᵀ.
  alignas(64) float Q[3][3][W];
  ZH_SIMD
  for (int i = 0; i < W; ++i) {
    for (int a = 0; a < 3; ++a) {
      Q[a][0][i] = R[a][0][i] * tx[i] + R[a][1][i] * bx[i] + R[a][2][i] * nx[i];
      Q[a][1][i] = R[a][0][i] * ty[i] + R[a][1][i] * by[i] + R[a][2][i] * ny[i];
      Q[a][2][i] = R[a][0][i] * tz[i] + R[a][1][i] * bz[i] + R[a][2][i] * nz[i];
    }
  }
  alignas(64) float outr[W], outg[W], outb[W];
  ZH_SIMD
  for (int i = 0; i < W; ++i) {
    float s0 = t[0][i] * c.L0[0], s1 = t[0][i] * c.L0[1], s2 = t[0][i] * c.L0[2];
    for (int k = 0; k < 3; ++k) {
      const float* u = c.u1[k];
      const float x = Q[0][0][i] * u[0] + Q[0][1][i] * u[1] + Q[0][2][i] * u[2];
      const float y = Q[1][0][i] * u[0] + Q[1][1][i] * u[1] + Q[1][2][i] * u[2];
      const float z = Q[2][0][i] * u[0] + Q[2][1][i] * u[1] + Q[2][2][i] * u[2];
      const float dot = kY1 * (-t[1][i] * y + t[2][i] * z - t[3][i] * x);
      s0 += c.w1[0][k] * dot, s1 += c.w1[1][k] * dot, s2 += c.w1[2][k] * dot;
    }
    for (int k = 0; k < 5; ++k) {
      const float* u = c.u2[k];
      const float x = Q[0][0][i] * u[0] + Q[0][1][i] * u[1] + Q[0][2][i] * u[2];
      const float y = Q[1][0][i] * u[0] + Q[1][1][i] * u[1] + Q[1][2][i] * u[2];
      const float z = Q[2][0][i] * u[0] + Q[2][1][i] * u[1] + Q[2][2][i] * u[2];
      const float dot = t[4][i] * (kY4 * x * y) - t[5][i] * (kY4 * y * z) + t[6][i] * (kY6 * (3 * z * z - 1)) -
                        t[7][i] * (kY4 * x * z) + t[8][i] * (kY8 * (x * x - y * y));
      s0 += c.w2[0][k] * dot, s1 += c.w2[1][k] * dot, s2 += c.w2[2][k] * dot;
    }
    for (int k = 0; k < 7; ++k) {
      const float* u = c.u3[k];
      const float x = Q[0][0][i] * u[0] + Q[0][1][i] * u[1] + Q[0][2][i] * u[2];
      const float y = Q[1][0][i] * u[0] + Q[1][1][i] * u[1] + Q[1][2][i] * u[2];
      const float z = Q[2][0][i] * u[0] + Q[2][1][i] * u[1] + Q[2][2][i] * u[2];
      const float x2 = x * x, y2 = y * y, z2 = z * z;
      const float dot = -t[9][i] * (kY9 * y * (3 * x2 - y2)) + t[10][i] * (kY10 * x * y * z) -
                        t[11][i] * (kY11 * y * (5 * z2 - 1)) + t[12][i] * (kY12 * z * (5 * z2 - 3)) -
                        t[13][i] * (kY11 * x * (5 * z2 - 1)) + t[14][i] * (kY14 * z * (x2 - y2)) -
                        t[15][i] * (kY9 * x * (x2 - 3 * y2));
      s0 += c.w3[0][k] * dot, s1 += c.w3[1][k] * dot, s2 += c.w3[2][k] * dot;
    }
    outr[i] = s0, outg[i] = s1, outb[i] = s2;
  }
  // §6: the unshadowed zonal back lobe about -n (world), y(-n) folded into c.back's parity.
  if (c.translucent) {
    ZH_SIMD
    for (int i = 0; i < W; ++i) {
      const float x = nx[i], y = ny[i], z = nz[i];
      const float x2 = x * x, y2 = y * y, z2 = z * z;
      const float yv[16] = {kY0,
                            -kY1 * y,
                            kY1 * z,
                            -kY1 * x,
                            kY4 * x * y,
                            -kY4 * y * z,
                            kY6 * (3 * z2 - 1),
                            -kY4 * x * z,
                            kY8 * (x2 - y2),
                            -kY9 * y * (3 * x2 - y2),
                            kY10 * x * y * z,
                            -kY11 * y * (5 * z2 - 1),
                            kY12 * z * (5 * z2 - 3),
                            -kY11 * x * (5 * z2 - 1),
                            kY14 * z * (x2 - y2),
                            -kY9 * x * (x2 - 3 * y2)};
      float a = 0, b = 0, d = 0;
      for (int q = 0; q < 16; ++q) a += c.back[0][q] * yv[q], b += c.back[1][q] * yv[q], d += c.back[2][q] * yv[q];
      outr[i] += a, outg[i] += b, outb[i] += d;
    }
  }
  for (int i = 0; i < count; ++i) out[base + i] = Eigen::Vector3f(outr[i], outg[i], outb[i]);
}

// Step 1 for one block from the lane-contiguous layout: P[q][lane] = Σ_rows f_j X[row][q][lane].
void synthesize_block(const float* X, const std::uint16_t* feat, std::uint32_t r0, std::uint32_t r1, int d,
                      const float* f, ParamBlock& P) {
  for (int q = 0; q < d; ++q)
    for (int i = 0; i < W; ++i) P.p[q][i] = 0;
  for (std::uint32_t r = r0; r < r1; ++r) {
    const float fj = f[feat[r]];
    const float* x = X + std::size_t(r) * d * W;
    for (int q = 0; q < d; ++q) {
      ZH_SIMD
      for (int i = 0; i < W; ++i) P.p[q][i] += fj * x[q * W + i];
    }
  }
}

// The same from float16 coefficients: each row's 16 lanes are two F16C conversions.
void synthesize_block_f16(const std::uint16_t* X, const std::uint16_t* feat, std::uint32_t r0, std::uint32_t r1,
                          int d, const float* f, ParamBlock& P) {
  static_assert(W == 16, "the float16 path converts 16 lanes as two groups of 8");
  for (int q = 0; q < d; ++q) {
    __m256 lo = _mm256_setzero_ps(), hi = _mm256_setzero_ps();
    for (std::uint32_t r = r0; r < r1; ++r) {
      const __m256 fj = _mm256_set1_ps(f[feat[r]]);
      const std::uint16_t* x = X + (std::size_t(r) * d + q) * W;
      lo = _mm256_fmadd_ps(fj, _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(x))), lo);
      hi = _mm256_fmadd_ps(fj, _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(x + 8))), hi);
    }
    _mm256_storeu_ps(&P.p[q][0], lo);
    _mm256_storeu_ps(&P.p[q][8], hi);
  }
}

void gather_block(const float* params, int d, std::size_t n, std::size_t base, ParamBlock& P) {
  for (int i = 0; i < W; ++i) {
    const std::size_t p = std::min(base + std::size_t(i), n - 1);
    for (int q = 0; q < d; ++q) P.p[q][i] = params[p * d + q];
  }
}

template <class F>
void for_blocks(std::size_t blocks, Threading threading, F&& body) {
  if (threading == Threading::serial || blocks < 4) {
    for (std::size_t b = 0; b < blocks; ++b) body(b);
    return;
  }
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks, 4), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t b = r.begin(); b != r.end(); ++b) body(b);
  });
}

const PoseModel& validated(const PoseModel& m) {
  m.validate("model");
  if (m.params_per_vertex > kMaxParams) fail("", "model: too many parameters per vertex");
  if (m.vertex_count() == 0) fail("", "model: no vertices");
  return m;
}

}  // namespace

const std::vector<float>& checked_inputs(const PoseModel& model, std::span<const double> features, InputScratch& s) {
  if (features.size() != model.feature_count())
    fail("", "shade: feature vector has " + std::to_string(features.size()) + " values, the model expects " +
                 std::to_string(model.feature_count()));
  s.features.resize(features.size());
  for (std::size_t j = 0; j < features.size(); ++j) {
    if (!std::isfinite(features[j])) fail("", "shade: feature " + std::to_string(j) + " is not finite");
    s.features[j] = float(features[j]);
  }
  model.clamp_features(s.features.data());  // into the training range, once
  s.inputs.resize(model.input_count());
  model.inputs(s.features.data(), s.inputs.data(), s.code);
  return s.inputs;
}

ShadeEngine::ShadeEngine(const PoseModel& model, CoefficientStorage storage)
    : model_(&validated(model)), n_(model.vertex_count()), skinner_(model.character), storage_(storage) {
  (void)sh_zonal_axes();  // build the tables once, outside the first frame
  const int d = model.params_per_vertex;
  const std::size_t blocks = (n_ + W - 1) / W;
  block_rows_.assign(1, 0);
  std::vector<int> slot(model.input_count(), -1);
  for (std::size_t b = 0; b < blocks; ++b) {
    const std::size_t p0 = b * W, p1 = std::min(n_, p0 + W);
    std::vector<std::uint16_t> used;
    for (std::size_t p = p0; p < p1; ++p)
      for (std::uint32_t r = model.feature_offsets[p]; r < model.feature_offsets[p + 1]; ++r)
        used.push_back(model.feature_index[r]);
    std::sort(used.begin(), used.end());
    used.erase(std::unique(used.begin(), used.end()), used.end());
    const std::size_t row0 = block_features_.size();
    for (std::size_t k = 0; k < used.size(); ++k) slot[used[k]] = int(k);
    block_features_.insert(block_features_.end(), used.begin(), used.end());
    block_coeffs_.resize(block_features_.size() * d * W, 0.0f);
    for (std::size_t p = p0; p < p1; ++p)
      for (std::uint32_t r = model.feature_offsets[p]; r < model.feature_offsets[p + 1]; ++r) {
        const std::size_t row = row0 + std::size_t(slot[model.feature_index[r]]);
        for (int q = 0; q < d; ++q)
          block_coeffs_[(row * d + q) * W + (p - p0)] = model.coefficients[std::size_t(r) * d + q];
      }
    block_rows_.push_back(std::uint32_t(block_features_.size()));
  }
  if (storage_ == CoefficientStorage::f16) {
    block_coeffs16_.resize(block_coeffs_.size());
    for (std::size_t i = 0; i < block_coeffs_.size(); ++i)
      block_coeffs16_[i] = static_cast<std::uint16_t>(_cvtss_sh(block_coeffs_[i], _MM_FROUND_TO_NEAREST_INT));
  }
}

void ShadeEngine::shade(const Pose& pose_in, std::span<const double> features, const FastShadeFrame& frame,
                        std::vector<Eigen::Vector3f>& rgb, Threading threading) {
  const Character& c = model_->character;
  const Pose pose = pose_in.empty() ? rest_pose(c) : pose_in;
  check_pose(c, pose, "shade");
  if (features.empty()) {
    pose_features_.resize(model_->feature_count());
    pose_features(c, model_->feature_spec, pose, pose_features_.data());
    features = pose_features_;
  }
  checked_inputs(*model_, features, inputs_);
  skinner_.skin_pose(pose, mesh_, threading);
  shade_skinned(mesh_, inputs_.inputs, frame, rgb, threading);
}

void ShadeEngine::shade_skinned(const SkinnedMesh& mesh, std::span<const float> inputs, const FastShadeFrame& frame,
                                std::vector<Eigen::Vector3f>& rgb, Threading threading) {
  if (mesh.count != n_) fail("", "shade: skinned mesh has the wrong vertex count");
  if (inputs.size() != model_->input_count()) fail("", "shade: step-1 inputs of the wrong length");
  const FrameConsts c = make_consts(*model_, frame);
  rgb.resize(n_);
  const std::size_t blocks = (n_ + W - 1) / W;
  const float* f = inputs.data();
  for_blocks(blocks, threading, [&](std::size_t b) {
    const std::size_t base = b * W;
    const int count = int(std::min<std::size_t>(W, n_ - base));
    ParamBlock P;
    if (!c.hemisphere) {
      if (storage_ == CoefficientStorage::f16)
        synthesize_block_f16(block_coeffs16_.data(), block_features_.data(), block_rows_[b], block_rows_[b + 1],
                             model_->params_per_vertex, f, P);
      else
        synthesize_block(block_coeffs_.data(), block_features_.data(), block_rows_[b], block_rows_[b + 1],
                         model_->params_per_vertex, f, P);
    }
    shade_block(c, mesh, base, count, P, rgb.data());
  });
}

void ShadeEngine::shade_params(const SkinnedMesh& mesh, std::span<const float> params, const FastShadeFrame& frame,
                               std::vector<Eigen::Vector3f>& rgb, Threading threading) {
  if (mesh.count != n_) fail("", "shade: skinned mesh has the wrong vertex count");
  const int d = model_->params_per_vertex;
  if (params.size() != n_ * std::size_t(d)) fail("", "shade: lobe parameters of the wrong length");
  const FrameConsts c = make_consts(*model_, frame);
  rgb.resize(n_);
  const std::size_t blocks = (n_ + W - 1) / W;
  for_blocks(blocks, threading, [&](std::size_t b) {
    const std::size_t base = b * W;
    const int count = int(std::min<std::size_t>(W, n_ - base));
    ParamBlock P;
    if (!c.hemisphere) gather_block(params.data(), d, n_, base, P);
    shade_block(c, mesh, base, count, P, rgb.data());
  });
}

}  // namespace zhskin
