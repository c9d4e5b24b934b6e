// The lit modes on the GPU (FastLitFrame, shade_fast.hpp; docs/lighting.md §8, docs/gpu.md):
// the per-frame constants (the CPU path's own fast::make_lit_consts, so the validation, the
// chain's level weights and the kernel are the CPU's) packed after the SH constants, and the
// GLSL that evaluates shade_lit_lanes.inl's formulas per invocation after step 5
// (lit_shading.hpp's notation):
//   hybrid: s = P(Rᵀa) ⊙ clamp(S(v, L̃_res) / S(1, L̃_res), 0, 1) (+ τ P(-n))
//   both:   s += Σ_j V_j Σ_k E_jk ρ(ω_jk·a) [ω_jk·n > 0]  (+ τ Σ_k E_jk max(0, -ω_jk·n)/π)
// with a = Q's third row (r or n), V_j the caller's value clamped to [0, 1] or
// clamp(v*·y(Qω_j), 0, 1) (0 for ω_j·n <= 0; shadows off [ω_j·n > 0]), ρ exact per piece.
#include <bit>
#include <cstdint>
#include <cstdio>

#include "../runtime/shade_kernels.hpp"
#include "gpu_shade_detail.hpp"
#include "zhskin/runtime/error.hpp"

namespace zhskin::gl::detail {
namespace {

float int_bits(std::int64_t v) { return std::bit_cast<float>(std::int32_t(v)); }

std::string define(const char* name, int value) { return std::string("#define ") + name + " " + std::to_string(value) + "\n"; }

}  // namespace

void set_level_offset(std::vector<float>& c, int level, std::size_t offset) {
  c[kLitLevel + 4 * level + 3] = int_bits(std::int64_t(offset));
}

int lit_constants(const FastShadeFrame& frame, std::size_t n, std::size_t characters, std::vector<float>& c,
                  LitTables& tables) {
  const fast::LitConsts k = fast::make_lit_consts(frame, n, characters);  // the CPU path's checks and numbers
  const FastLitFrame& lit = *frame.lit;
  c[kLitAlpha] = k.alpha;  // ρ(z) = norm z^α (Phong; diffuse and translucency's front α = 1)
  c[kLitNorm] = k.norm;
  c[kLitTau] = k.tau;
  c[kLitLights] = int_bits(k.lights);
  c[kLitLevels] = int_bits(k.levels);
  for (int l = 0; l < 4; ++l) c[kLitOpen + l] = k.open_t[l];  // S(1): t = √(4π) M e_0
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) c[kLitToMap + 3 * a + b] = k.to_map[a][b];  // Rᵀ
  tables.levels = k.levels;
  for (int l = 0; l < k.levels; ++l) {
    c[kLitLevel + 4 * l] = int_bits(k.level[l].width);
    c[kLitLevel + 4 * l + 1] = int_bits(k.level[l].height);
    c[kLitLevel + 4 * l + 2] = k.level[l].weight;  // the chain's log(α+1) mix
    tables.level_rgb[l] = k.level[l].rgb;
  }
  for (int j = 0; j <= k.lights; ++j) c[kLitFirst + j] = int_bits(k.first[j]);
  for (int j = 0; j < k.lights; ++j)
    for (int a = 0; a < 3; ++a) c[kLitDir + 3 * j + a] = k.dir[j][a];
  for (int p = 0; p < k.first[k.lights]; ++p)
    for (int a = 0; a < 3; ++a) c[kLitPieceDir + 3 * p + a] = k.pdir[p][a], c[kLitPiecePow + 3 * p + a] = k.ppow[p][a];
  // What the table buffer holds: the whole chain (any α of later frames reads it without an
  // upload), or the one table. clear + push_back: no allocation once grown.
  tables.source.clear();
  if (k.hybrid) {
    if (lit.chain != nullptr)
      for (const PrefilteredEnvironment& level : lit.chain->levels) tables.source.push_back(level.map.rgb);
    else tables.source.push_back(lit.prefiltered->map.rgb);
  }
  tables.visibility = lit.light_visibility;
  return kFlagLit | (k.hybrid ? kFlagHybrid : 0) | (lit.light_visibility.empty() ? 0 : kFlagGivenVisibility);
}

std::string lit_shader_defines() {
  return define("CL_ALPHA", kLitAlpha) + define("CL_NORM", kLitNorm) + define("CL_TAU", kLitTau) +
         define("CL_LIGHTS", kLitLights) + define("CL_LEVELS", kLitLevels) + define("CL_OPEN", kLitOpen) +
         define("CL_TOMAP", kLitToMap) + define("CL_LEVEL", kLitLevel) + define("CL_FIRST", kLitFirst) +
         define("CL_DIR", kLitDir) + define("CL_PDIR", kLitPieceDir) + define("CL_PPOW", kLitPiecePow) +
         define("F_LIT", kFlagLit) + define("F_HYBRID", kFlagHybrid) + define("F_GIVEN_VIS", kFlagGivenVisibility) +
         define("B_LITTAB", kBindLitTables) + define("B_LVIS", kBindLightVisibility);
}

std::string lit_shader_functions() {
  return R"GLSL(
// ---- the lit modes (gpu_shade_lit.cpp; shade_lit_lanes.inl's formulas per invocation) --------
layout(std430, binding = B_LITTAB) readonly buffer LitTables { float littab[]; };  // prefiltered levels, rgb
layout(std430, binding = B_LVIS) readonly buffer LightVis { float lvis[]; };        // (character·n + vertex)·lights + j

int Ci(int at) { return floatBitsToInt(C[at]); }
vec3 C3(int at) { return vec3(C[at], C[at + 1], C[at + 2]); }
// clamp(x, 0, 1), NaN -> 0 (the reference skips a NaN visibility).
float clamp01(float x) { return x > 0.0 ? (x < 1.0 ? x : 1.0) : 0.0; }

// ρ(z) = (α+1)/(2π) z^α for z > 0, else 0 (Phong; diffuse and translucency's front: α = 1, z/π).
float lit_rho(float z) { return z > 0.0 ? C[CL_NORM] * exp2(C[CL_ALPHA] * log2(z)) : 0.0; }

// atan2(y, x) in (-π, π], defined at (0, 0) (the CPU lanes' Cephes polynomial, about 1e-7).
float atan2_poly(float y, float x) {
  float ax = abs(x), ay = abs(y);
  float mx = ax > ay ? ax : ay, mn = ax > ay ? ay : ax;
  float t = mx > 0.0 ? mn / mx : 0.0;
  bool big = t > 0.414213562;
  float u = big ? (t - 1.0) / (t + 1.0) : t, z = u * u;
  float r = (((8.05374449538e-2 * z - 1.38776856032e-1) * z + 1.99777106478e-1) * z - 3.33329491539e-1) * z * u + u;
  r = big ? r + 0.785398163 : r;
  r = ay > ax ? 1.57079633 - r : r;
  r = x < 0.0 ? 3.14159265 - r : r;
  return y < 0.0 ? -r : r;
}

// P at world direction w: Σ_levels weight · PrefilteredEnvironment::lookup(Rᵀw), bilinear in the
// equirect table (u = atan2(d_x, -d_z)/2π + ½, v = acos(d_y)/π), wrapping in longitude and across
// the poles (the row beyond a pole is the first or last row half a turn away).
vec3 prefiltered(vec3 w) {
  vec3 d = vec3(dot(C3(CL_TOMAP), w), dot(C3(CL_TOMAP + 3), w), dot(C3(CL_TOMAP + 6), w));
  float u = atan2_poly(d.x, -d.z) * 0.159154943 + 0.5;
  float v = atan2_poly(sqrt(d.x * d.x + d.z * d.z), d.y) * 0.318309886;
  vec3 P = vec3(0.0);
  int levels = Ci(CL_LEVELS);
  for (int l = 0; l < levels; ++l) {
    int Wd = Ci(CL_LEVEL + 4 * l), H = Ci(CL_LEVEL + 4 * l + 1), base = Ci(CL_LEVEL + 4 * l + 3);
    float lw = C[CL_LEVEL + 4 * l + 2];
    int half_turn = Wd / 2;
    float fx = u * float(Wd) + 1.5, fy = v * float(H) + 1.5;  // (u W - ½) + 2 >= 0: int() is floor
    int ix = int(fx), iy = int(fy);
    float ax = fx - float(ix), ay = fy - float(iy);
    ix = clamp(ix, 0, 2 * Wd), iy = clamp(iy, 0, 2 * H);
    int x0 = ix - 2, y0 = iy - 2;
    for (int c = 0; c < 4; ++c) {
      int x = x0 + (c & 1), y = y0 + (c >> 1);
      x = (y < 0 || y >= H) ? x + half_turn : x;  // beyond a pole
      y = clamp(y, 0, H - 1);
      x = x < 0 ? x + Wd : (x >= Wd ? x - Wd : x);
      x = (x >= 0 && x < Wd) ? x : 0;  // far outside (a NaN direction): any texel
      float tw = lw * ((c & 1) != 0 ? ax : 1.0 - ax) * ((c >> 1) != 0 ? ay : 1.0 - ay);
      int at = base + 3 * (y * Wd + x);
      P += tw * vec3(littab[at], littab[at + 1], littab[at + 2]);
    }
  }
  return P;
}

// hybrid_ratio (lit_shading.hpp): clamp(s / s_1, 0, 1) per channel; the ratio of the channel sums
// where a channel's s_1 is <= 1e-6 of the largest, and 1 where that is not positive either.
vec3 hybrid_ratio(vec3 s, vec3 o) {
  vec3 a = abs(o);
  float big = a.x > a.y ? (a.x > a.z ? a.x : a.z) : (a.y > a.z ? a.y : a.z);
  float su = o.x + o.y + o.z, ss = s.x + s.y + s.z;
  float fallback = su > 0.0 ? clamp01(ss / su) : 1.0;
  float lim = 1e-6 * big;
  return vec3(o.x > lim && big > 0.0 ? clamp01(s.x / o.x) : fallback,
              o.y > lim && big > 0.0 ? clamp01(s.y / o.y) : fallback,
              o.z > lim && big > 0.0 ? clamp01(s.z / o.z) : fallback);
}

// V_j = clamp(v*·y(Q ω_j), 0, 1) (sh_visibility_at: v·y(Fᵀω) with v* = D(R) v), 0 for ω_j·n <= 0;
// shadows off: [ω_j·n > 0].
float sh_light_visibility(int j, vec3 nn, vec3 Q0, vec3 Q1, vec3 Q2) {
  vec3 w = C3(CL_DIR + 3 * j);
  float up = dot(nn, w);
  if ((flags & F_HEMISPHERE) != 0) return up > 0.0 ? 1.0 : 0.0;
  float y[16];
  sh_eval(vec3(dot(Q0, w), dot(Q1, w), dot(Q2, w)), y);
  float s = 0.0;
  for (int q = 0; q < 16; ++q) s += V[q] * y[q];
  return up > 0.0 ? clamp01(s) : 0.0;
}

// The lit terms after step 5: s the residual's SH shade (with the lights mode's SH back term),
// s1 = S(1) (hybrid), a = Q2.
vec3 add_lit_terms(uint id, vec3 nn, vec3 Q0, vec3 Q1, vec3 Q2, vec3 s1, vec3 s) {
  float tau = C[CL_TAU];  // 0 unless translucency
  if ((flags & F_HYBRID) != 0) {
    s = prefiltered(Q2) * hybrid_ratio(s, s1);   // P(Rᵀa) ⊙ clamp(S(v)/S(1), 0, 1)
    if (tau != 0.0) s += tau * prefiltered(-nn);  // translucency's back τ P(-n)
  }
  int L = Ci(CL_LIGHTS);
  float back = tau * 0.318309886;  // τ/π
  for (int j = 0; j < L; ++j) {
    float Vj = (flags & F_GIVEN_VIS) != 0 ? clamp01(lvis[id * uint(L) + uint(j)])
                                          : sh_light_visibility(j, nn, Q0, Q1, Q2);
    int p1 = Ci(CL_FIRST + j + 1);
    for (int p = Ci(CL_FIRST + j); p < p1; ++p) {
      vec3 w = C3(CL_PDIR + 3 * p), e = C3(CL_PPOW + 3 * p);
      float up = dot(nn, w), za = dot(Q2, w);  // ω·n, ω·a
      float f = up > 0.0 ? Vj * lit_rho(za) : 0.0;
      float b = back * (up < 0.0 ? -up : 0.0);
      s += (f + b) * e;  // V_j E ρ(ω·a) + τ E max(0, -ω·n)/π
    }
  }
  return s;
}
)GLSL";
}

}  // namespace zhskin::gl::detail
