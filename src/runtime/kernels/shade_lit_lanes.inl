// The lit modes' lanes (FastLitFrame, shade_fast.hpp; docs/lighting.md §8), included by
// shade_kernels.cpp inside its per-ISA anonymous namespace (the lane types and ZH_* macros are
// its own): after step 5, per vertex with lobe axis a = Qᵀ e_z (Q's third row: r or n),
//   hybrid: s = P(Rᵀa) ⊙ clamp(s / s_1, 0, 1) (+ τ P(-n)),  s_1 = S(1): shade_lighting_open
//   both:   s += Σ_j V_j Σ_k E_jk ρ(ω_jk·a) [ω_jk·n > 0]  (+ τ Σ_k E_jk max(0, -ω_jk·n)/π)
// The float math below has no libm calls, so the lane loops vectorise (ZHSKIN_KERNEL_ISA).

// ---- float math for the lanes ------------------------------------------------------------------

inline float as_float(std::uint32_t b) {
  float f;
  __builtin_memcpy(&f, &b, 4);
  return f;
}
inline std::uint32_t as_bits(float f) {
  std::uint32_t b;
  __builtin_memcpy(&b, &f, 4);
  return b;
}

// log2 x for a normal x > 0 (finite for any x >= 0): x = 2^e m, m in [√½, √2), ln m = 2 atanh(s), s = (m-1)/(m+1), |s| <= 0.172,
// the series to s^9 (truncation < 1e-9).
inline float log2_positive(float x) {
  const std::uint32_t b = as_bits(x);
  float m = as_float((b & 0x007fffffu) | 0x3f800000u);
  float e = float(int((b >> 23) & 0xffu) - 127);
  const bool high = m > 1.41421356f;
  m = high ? 0.5f * m : m;
  e = high ? e + 1 : e;
  const float s = (m - 1) / (m + 1), s2 = s * s;
  const float ln = 2 * s * (1 + s2 * (1.0f / 3 + s2 * (1.0f / 5 + s2 * (1.0f / 7 + s2 * (1.0f / 9)))));
  return e + ln * 1.44269504f;
}

// 2^y for y ∈ [-1.3·10^8, 10^-6] (0 below -126): 2^n 2^f, n = floor(y), 2^f = √2 exp((f - ½) ln 2) by its
// series to the 7th power (|x| <= 0.347: truncation < 1e-8). The float -> int conversion comes
// first and every select after it (GCC does not vectorise a select feeding a conversion).
inline float exp2_nonpositive(float y) {
  const int ti = int(y);  // in range: α <= 10^6, log2 z >= -127
  const float tr = float(ti);
  const bool down = tr > y;
  const int n0 = down ? ti - 1 : ti;
  const float x = (y - (down ? tr - 1 : tr) - 0.5f) * 0.693147181f;
  const float p =
      1 + x * (1 + x * (0.5f + x * (1.0f / 6 + x * (1.0f / 24 + x * (1.0f / 120 + x * (1.0f / 720 + x * (1.0f / 5040)))))));
  const bool under = n0 < -126;
  const float scale = as_float(std::uint32_t((under ? -126 : n0) + 127) << 23);
  const float r = 1.41421356f * p * scale;
  return under ? 0.0f : r;
}

// ρ(z) = norm z^α for z > 0, else 0 (Phong; α = 1 for diffuse). No clamp before the pow: log2 of
// |z|'s bits is finite for any z (>= -127 for 0 and subnormals, which give 2^(-127α) ≈ 0, or 1 for
// α = 0 as z^0), and z a rounding above 1 gives 2^(+tiny) ≈ 1; the select comes last.
inline float lit_rho(const LitConsts& k, float z) {
  const float v = k.norm * exp2_nonpositive(k.alpha * log2_positive(__builtin_fabsf(z)));
  return z > 0 ? v : 0.0f;
}

// atan2(y, x) in (-π, π] (Cephes' atanf on |u| <= tan(π/8), about 1e-7).
inline float atan2_lanes(float y, float x) {
  const float ax = __builtin_fabsf(x), ay = __builtin_fabsf(y);
  const float mx = ax > ay ? ax : ay, mn = ax > ay ? ay : ax;
  const float t = mx > 0 ? mn / mx : 0.0f;
  const bool big = t > 0.414213562f;
  const float u = big ? (t - 1) / (t + 1) : t, z = u * u;
  float r = (((8.05374449538e-2f * z - 1.38776856032e-1f) * z + 1.99777106478e-1f) * z - 3.33329491539e-1f) * z * u + u;
  r = big ? r + 0.785398163f : r;
  r = ay > ax ? 1.57079633f - r : r;
  r = x < 0 ? 3.14159265f - r : r;
  return y < 0 ? -r : r;
}

// ---- P: the prefiltered residual ----------------------------------------------------------------

// Equirect texel coordinates (lighting.hpp's convention) of the map direction d = Rᵀ w:
// u = atan2(d_x, -d_z)/2π + ½, v = acos(d_y)/π (= atan2(|d_xz|, d_y)/π: no normalisation needed).
struct UvLanes {
  alignas(64) float u[W], v[W];
};
ZH_LANES void map_uv(const LitConsts& k, const float* wx, const float* wy, const float* wz, float sign, UvLanes& uv) {
  ZH_SIMD
  for (int i = 0; i < W; ++i) {
    const float x = sign * wx[i], y = sign * wy[i], z = sign * wz[i];
    const float dx = k.to_map[0][0] * x + k.to_map[0][1] * y + k.to_map[0][2] * z;
    const float dy = k.to_map[1][0] * x + k.to_map[1][1] * y + k.to_map[1][2] * z;
    const float dz = k.to_map[2][0] * x + k.to_map[2][1] * y + k.to_map[2][2] * z;
    uv.u[i] = atan2_lanes(dx, -dz) * 0.159154943f + 0.5f;
    uv.v[i] = atan2_lanes(std::sqrt(dx * dx + dz * dz), dy) * 0.318309886f;
  }
}

// PrefilteredEnvironment::lookup's four taps for the lanes: texel offsets (×3 floats) and bilinear
// weights (× the level's weight), wrapping in longitude and across the poles (the row beyond a
// pole is the first or last row half a turn away). Integer selects only: the loop vectorises.
struct TapLanes {
  alignas(64) int at[4][W];
  alignas(64) float w[4][W];
};
ZH_LANES void level_taps(const LitLevel& L, const UvLanes& uv, TapLanes& t) {
  const int Wd = L.width, H = L.height, half = L.width / 2;
  const float fw = float(L.width), fh = float(L.height), lw = L.weight;
  ZH_SIMD
  for (int i = 0; i < W; ++i) {
    // fx ∈ [-0.5, W - 0.5] up to rounding, so floor is int(f + 2) - 2 (floorf would not
    // vectorise); the integer is clamped after the conversion (a NaN direction: any texel).
    const float fx = uv.u[i] * fw + 1.5f, fy = uv.v[i] * fh + 1.5f;  // (u W - ½) + 2
    int ix = int(fx), iy = int(fy);
    const float ax = fx - float(ix), ay = fy - float(iy);  // before any select (vectorisation)
    ix = ix < 0 ? 0 : ix > 2 * Wd ? 2 * Wd : ix;
    iy = iy < 0 ? 0 : iy > 2 * H ? 2 * H : iy;
    const int x0 = ix - 2, y0 = iy - 2;
    ZH_UNROLL
    for (int c = 0; c < 4; ++c) {
      int x = x0 + (c & 1), y = y0 + (c >> 1);
      x = unsigned(y) >= unsigned(H) ? x + half : x;  // beyond a pole (one compare: vectorises)
      y = y < 0 ? 0 : y >= H ? H - 1 : y;
      x = x < 0 ? x + Wd : x >= Wd ? x - Wd : x;  // x ∈ [-1, 3W]: no modulo
      x = x >= 0 && x < Wd ? x : 0;               // far outside (a NaN direction): any texel
      t.at[c][i] = 3 * (y * Wd + x);
      t.w[c][i] = lw * ((c & 1) ? ax : 1 - ax) * ((c >> 1) ? ay : 1 - ay);
    }
  }
}

// P += Σ_taps w · texel (gathers).
ZH_LANES void accumulate_taps(const float* rgb, const TapLanes& t, RgbLanes& P) {
  ZH_SIMD
  for (int i = 0; i < W; ++i) {
    ZH_UNROLL
    for (int c = 0; c < 4; ++c) {
      const int a = t.at[c][i];
      const float w = t.w[c][i];
      P.c[0][i] += w * rgb[a], P.c[1][i] += w * rgb[a + 1], P.c[2][i] += w * rgb[a + 2];
    }
  }
}

// P at the lanes' directions ±w (world): Σ_levels weight · lookup.
void prefiltered_lanes(const LitConsts& k, const float* wx, const float* wy, const float* wz, float sign, RgbLanes& P) {
  UvLanes uv;
  map_uv(k, wx, wy, wz, sign, uv);
  for (int c = 0; c < 3; ++c)
    for (int i = 0; i < W; ++i) P.c[c][i] = 0;
  TapLanes t;
  for (int l = 0; l < k.levels; ++l) {
    level_taps(k.level[l], uv, t);
    accumulate_taps(k.level[l].rgb, t, P);
  }
}

// ---- S(1) and the ratio -------------------------------------------------------------------------

// Step 5's band L for s and for s_1 = S(1) together: t_1 = open_t is zonal (m = 0 only), so its dot
// with y_L(Q u_k) is one product, sharing the axes the shade evaluates.
template <int L>
inline void add_band_lighting_open(const RotationLanes& Q, int i, const ShLanes& t, float t1,
                                   const float (&u)[2 * L + 1][3], const float (&w)[3][2 * L + 1], float* s,
                                   float* s1) {
  ZH_UNROLL
  for (int k = 0; k < 2 * L + 1; ++k) {
    float yv[kShCoeffs];
    sh_at_rotated(Q, i, u[k], yv);
    float dot = 0;
    ZH_UNROLL
    for (int q = L * L; q < (L + 1) * (L + 1); ++q) dot += t.c[q][i] * yv[q];
    const float dot1 = t1 * yv[L * (L + 1)];
    ZH_UNROLL
    for (int ch = 0; ch < 3; ++ch) s[ch] += w[ch][k] * dot, s1[ch] += w[ch][k] * dot1;
  }
}
inline void shade_lighting_open_lane(const FrameConsts& c, const LitConsts& lk, const ZonalTables& z,
                                     const RotationLanes& Q, const ShLanes& t, int i, RgbLanes& out, RgbLanes& open) {
  float s[3], s1[3];
  ZH_UNROLL
  for (int ch = 0; ch < 3; ++ch) s[ch] = t.c[0][i] * c.L0[ch], s1[ch] = lk.open_t[0] * c.L0[ch];
  add_band_lighting_open<1>(Q, i, t, lk.open_t[1], z.u1, c.w1, s, s1);
  add_band_lighting_open<2>(Q, i, t, lk.open_t[2], z.u2, c.w2, s, s1);
  add_band_lighting_open<3>(Q, i, t, lk.open_t[3], z.u3, c.w3, s, s1);
  ZH_UNROLL
  for (int ch = 0; ch < 3; ++ch) out.c[ch][i] = s[ch], open.c[ch][i] = s1[ch];
}
ZH_LANES void shade_lighting_open(const FrameConsts& c, const LitConsts& lk, const ZonalTables& z,
                                  const RotationLanes& Q, const ShLanes& t, RgbLanes& out, RgbLanes& open) {
  ZH_SIMD
  for (int i = 0; i < W; ++i) shade_lighting_open_lane(c, lk, z, Q, t, i, out, open);
}

// clamp(x, 0, 1), NaN -> 0 (the reference skips a NaN visibility: V > 0 is false).
inline float clamp01(float x) { return x > 0 ? (x < 1 ? x : 1.0f) : 0.0f; }

// s = P ⊙ hybrid_ratio(s, s_1) (lit_shading.cpp: per channel; the ratio of the channel sums where
// a channel's s_1 is <= 1e-6 of the largest, and 1 where that is not positive either).
ZH_LANES void apply_hybrid_ratio(const RgbLanes& P, const RgbLanes& open, RgbLanes& s) {
  ZH_SIMD
  for (int i = 0; i < W; ++i) {
    const float o0 = open.c[0][i], o1 = open.c[1][i], o2 = open.c[2][i];
    const float a0 = __builtin_fabsf(o0), a1 = __builtin_fabsf(o1), a2 = __builtin_fabsf(o2);
    const float big = a0 > a1 ? (a0 > a2 ? a0 : a2) : (a1 > a2 ? a1 : a2);
    const float su = o0 + o1 + o2, ss = s.c[0][i] + s.c[1][i] + s.c[2][i];
    const float fallback = su > 0 ? clamp01(ss / su) : 1.0f;
    const float lim = 1e-6f * big;
    const float r0 = o0 > lim && big > 0 ? clamp01(s.c[0][i] / o0) : fallback;
    const float r1 = o1 > lim && big > 0 ? clamp01(s.c[1][i] / o1) : fallback;
    const float r2 = o2 > lim && big > 0 ? clamp01(s.c[2][i] / o2) : fallback;
    s.c[0][i] = P.c[0][i] * r0, s.c[1][i] = P.c[1][i] * r1, s.c[2][i] = P.c[2][i] * r2;
  }
}

// ---- the light terms ------------------------------------------------------------------------------

// V_j = clamp(v*·y(Q ω_j), 0, 1) (= sh_visibility_at: v·y(Fᵀω) with v* = D(R) v), 0 for ω_j·n <= 0;
// shadows off: [ω_j·n > 0].
inline float sh_light_visibility_lane(const LitConsts& k, const VertexLanes& x, const RotationLanes& Q,
                                      const ShLanes& v, int j, int i) {
  const float* w = k.dir[j];
  const float up = x.nx[i] * w[0] + x.ny[i] * w[1] + x.nz[i] * w[2];
  if (k.hemisphere) return up > 0 ? 1.0f : 0.0f;
  float yv[kShCoeffs];
  sh_eval_unit(Q.r[0][0][i] * w[0] + Q.r[0][1][i] * w[1] + Q.r[0][2][i] * w[2],
               Q.r[1][0][i] * w[0] + Q.r[1][1][i] * w[1] + Q.r[1][2][i] * w[2],
               Q.r[2][0][i] * w[0] + Q.r[2][1][i] * w[1] + Q.r[2][2][i] * w[2], yv);
  float s = 0;
  ZH_UNROLL
  for (int q = 0; q < kShCoeffs; ++q) s += v.c[q][i] * yv[q];
  return up > 0 ? clamp01(s) : 0.0f;
}
ZH_LANES void sh_light_visibility(const LitConsts& k, const VertexLanes& x, const RotationLanes& Q, const ShLanes& v,
                                  int j, float* V) {
  ZH_SIMD
  for (int i = 0; i < W; ++i) V[i] = sh_light_visibility_lane(k, x, Q, v, j, i);
}

// s += V_j Σ_k E_k ρ(ω_k·a) [ω_k·n > 0] (+ translucency's unshadowed back τ Σ_k E_k max(0, -ω_k·n)/π).
ZH_LANES void add_light_pieces(const LitConsts& k, const VertexLanes& x, const RotationLanes& Q, int j,
                               const float* V, RgbLanes& s) {
  for (int p = k.first[j]; p < k.first[j + 1]; ++p) {
    const float wx = k.pdir[p][0], wy = k.pdir[p][1], wz = k.pdir[p][2];
    const float e0 = k.ppow[p][0], e1 = k.ppow[p][1], e2 = k.ppow[p][2];
    const float back = k.tau * 0.318309886f;  // τ/π (τ = 0 unless translucency)
    ZH_SIMD
    for (int i = 0; i < W; ++i) {
      const float up = x.nx[i] * wx + x.ny[i] * wy + x.nz[i] * wz;
      const float za = Q.r[2][0][i] * wx + Q.r[2][1][i] * wy + Q.r[2][2][i] * wz;  // ω·a
      const float rho = lit_rho(k, za);  // computed on every lane, then selected: no control flow
      const float f = up > 0 ? V[i] * rho : 0.0f;
      const float b = back * (up < 0 ? -up : 0.0f);
      s.c[0][i] += (f + b) * e0, s.c[1][i] += (f + b) * e1, s.c[2][i] += (f + b) * e2;
    }
  }
}

// The lit terms for a block after step 5 (s: the residual's SH shade; open: S(1), hybrid only).
// vis: the caller's V for the block's first vertex (lights per vertex), or null; count: real lanes.
void add_lit_terms(const LitConsts& k, const VertexLanes& x, const RotationLanes& Q, const ShLanes& v,
                   const RgbLanes& open, const float* vis, int count, RgbLanes& s) {
  if (k.hybrid) {
    RgbLanes P;
    prefiltered_lanes(k, Q.r[2][0], Q.r[2][1], Q.r[2][2], 1.0f, P);  // P(Rᵀa)
    apply_hybrid_ratio(P, open, s);
    if (k.translucent) {
      prefiltered_lanes(k, x.nx, x.ny, x.nz, -1.0f, P);  // τ P(-n)
      for (int c = 0; c < 3; ++c)
        for (int i = 0; i < W; ++i) s.c[c][i] += k.tau * P.c[c][i];
    }
  }
  alignas(64) float V[W];
  for (int j = 0; j < k.lights; ++j) {
    if (vis != nullptr)
      for (int i = 0; i < W; ++i) V[i] = i < count ? clamp01(vis[std::size_t(i) * std::size_t(k.lights) + j]) : 0.0f;
    else sh_light_visibility(k, x, Q, v, j, V);
    add_light_pieces(k, x, Q, j, V, s);
  }
}
