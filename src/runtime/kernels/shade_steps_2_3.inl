// Steps 2 and 3 of a lane block (METHOD.md §5), included by shade_kernels.cpp inside its per-ISA
// anonymous namespace (the lane types and ZH_* macros are its own): the lobe frame (the
// reflection rotation, or its ZYZ angles for SH targets), then the visibility in that frame:
// lobe targets decoded, rotated and turned into SH; SH targets rotated band by band (two z
// rotations and the fixed X(90°) per band, or the zonal rows).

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
