// GLSL 4.50 compute shaders of the GPU shading path (gpu_shade_detail.hpp): the skinning pass
// (METHOD.md §5 step 0) and the shading pass (steps 1-5, §6), line for line the CPU fast path's
// formulas (skinning.cpp's skin_block, shade_fast.cpp's shade_block), one invocation per
// (character, vertex). The shared prelude defines the bindings, the constant-block offsets and the
// SH / ZH constants from the C++ side, so both sides use one set of numbers.
#include <cstdio>
#include <string>

#include "gpu_shade_detail.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/zh.hpp"

namespace zhskin::gl::detail {
namespace {

std::string define(const char* name, int value) { return std::string("#define ") + name + " " + std::to_string(value) + "\n"; }
std::string define(const char* name, double value) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "#define %s %.9e\n", name, value);
  return buf;
}

std::string prelude() {
  std::string s = "#version 450 core\n";
  s += define("LOCAL_SIZE", kLocalSize);
  s += define("SYNTH_BLOCK", kSynthesisBlock);
  s += define("B_POS", kBindPositions) + define("B_NRM", kBindNormals) + define("B_TAN", kBindTangents) +
       define("B_BIT", kBindBitangents) + define("B_SHADE", kBindShades) + define("B_CONSTS", kBindConsts) +
       define("B_PARAMS", kBindParams) + define("B_COEFF", kBindCoefficients) +
       define("B_FOFF", kBindFeatureOffsets) + define("B_FIDX", kBindFeatureIndex) +
       define("B_FEAT", kBindFeatures) + define("B_REST", kBindRest) + define("B_BONES", kBindBones) +
       define("B_WEIGHTS", kBindWeights) + define("B_MATS", kBindMatrices);
  s += define("C_M0", kConstM0) + define("C_M1", kConstM1) + define("C_M2", kConstM2) + define("C_M3", kConstM3) +
       define("C_L0", kConstL0) + define("C_W1", kConstW1) + define("C_W2", kConstW2) + define("C_W3", kConstW3) +
       define("C_U1", kConstU1) + define("C_U2", kConstU2) + define("C_U3", kConstU3) +
       define("C_BACK", kConstBack) + define("C_EYE", kConstEye) + define("C_HEMI", kConstHemi) +
       define("C_INV2", kConstInv2) + define("C_INV3", kConstInv3);
  s += define("F_VIEW", kFlagView) + define("F_TRANSLUCENT", kFlagTranslucent) +
       define("F_HEMISPHERE", kFlagHemisphere) + define("F_GPU_SYNTHESIS", kFlagGpuSynthesis);
  s += define("ENC_HEMISPHERE_XY", int(ZhAxisEncoding::kHemisphereXY)) +
       define("ENC_UNIT_XYZ", int(ZhAxisEncoding::kUnitXYZ)) +
       define("ENC_BAND1_VECTOR", int(ZhAxisEncoding::kBand1Vector));
  s += lit_shader_defines();
  // sqrt(4π/(2l+1)) (zh.hpp, paper eq. 1)
  s += define("ZF0", kZhBandFactor[0]) + define("ZF1", kZhBandFactor[1]) + define("ZF2", kZhBandFactor[2]) +
       define("ZF3", kZhBandFactor[3]);
  // SH normalisation constants (sh.hpp's sh_eval_unit).
  s += define("Y0", 0.28209479177387814) + define("Y1", 0.48860251190291992) + define("Y4", 1.0925484305920792) +
       define("Y6", 0.31539156525252005) + define("Y8", 0.54627421529603959) + define("Y9", 0.59004358992664352) +
       define("Y10", 2.8906114426405538) + define("Y11", 0.45704579946446572) + define("Y12", 0.3731763325901154) +
       define("Y14", 1.4453057213202769);
  s += R"GLSL(
layout(local_size_x = LOCAL_SIZE) in;
// The flat invocation index over a 2D dispatch (grids wider than 65535 groups wrap into y).
uint invocation() { return gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * LOCAL_SIZE; }

// The 16 real SH basis functions at a unit direction (sh.hpp's sh_eval_unit, Condon-Shortley
// phase): the shaders' one copy of the polynomials.
void sh_eval(vec3 d, out float y[16]) {
  float x = d.x, yy = d.y, z = d.z;
  float x2 = x * x, y2 = yy * yy, z2 = z * z;
  y[0] = Y0;
  y[1] = -Y1 * yy;
  y[2] = Y1 * z;
  y[3] = -Y1 * x;
  y[4] = Y4 * x * yy;
  y[5] = -Y4 * yy * z;
  y[6] = Y6 * (3.0 * z2 - 1.0);
  y[7] = -Y4 * x * z;
  y[8] = Y8 * (x2 - y2);
  y[9] = -Y9 * yy * (3.0 * x2 - y2);
  y[10] = Y10 * x * yy * z;
  y[11] = -Y11 * yy * (5.0 * z2 - 1.0);
  y[12] = Y12 * z * (5.0 * z2 - 3.0);
  y[13] = -Y11 * x * (5.0 * z2 - 1.0);
  y[14] = Y14 * z * (x2 - y2);
  y[15] = -Y9 * x * (x2 - 3.0 * y2);
}
)GLSL";
  return s;
}

}  // namespace

std::string skinning_shader_source() {
  return prelude() + R"GLSL(
// Step 0: linear blend skinning (character.hpp): M = Σ_k w_k S_k, p' = M p,
// n' = sign(det A) cof(A) n / |.|, t' = A t - (A t · n') n' normalised, b' = n' × t'.
layout(std430, binding = B_POS) writeonly buffer Positions { vec4 positions[]; };
layout(std430, binding = B_NRM) writeonly buffer Normals { vec4 normals[]; };
layout(std430, binding = B_TAN) writeonly buffer Tangents { vec4 tangents[]; };
layout(std430, binding = B_BIT) writeonly buffer Bitangents { vec4 bitangents[]; };
layout(std430, binding = B_REST) readonly buffer Rest { vec4 rest[]; };          // 3 per vertex: p, n, t
layout(std430, binding = B_BONES) readonly buffer Bones { uint bones[]; };       // influences per vertex
layout(std430, binding = B_WEIGHTS) readonly buffer Weights { float weights[]; };
layout(std430, binding = B_MATS) readonly buffer Mats { vec4 mats[]; };          // 3 rows per (character, bone)

uniform uint n_vertices;
uniform uint n_padded;  // vertices per character rounded up to whole SYNTH_BLOCKs
uniform uint n_characters;
uniform uint n_influences;
uniform uint n_bones;

// Duff et al. 2017 (sh.hpp's frame_from_z): columns t, b of the frame whose z is n.
void frame_from_z(vec3 n, out vec3 t, out vec3 b) {
  float sgn = n.z >= 0.0 ? 1.0 : -1.0;
  float a = -1.0 / (sgn + n.z);
  float c = n.x * n.y * a;
  t = vec3(1.0 + sgn * n.x * n.x * a, sgn * c, -sgn * n.x);
  b = vec3(c, sgn + n.y * n.y * a, -n.y);
}

void main() {
  uint slot = invocation();
  uint ch = slot / n_padded, v = slot - ch * n_padded;
  if (ch >= n_characters || v >= n_vertices) return;
  uint id = ch * n_vertices + v;
  vec4 r0 = vec4(0.0), r1 = vec4(0.0), r2 = vec4(0.0);  // rows of the blended 3x4 M
  for (uint q = 0u; q < n_influences; ++q) {
    uint slot = v * n_influences + q;
    float w = weights[slot];
    uint m = (ch * n_bones + bones[slot]) * 3u;
    r0 += w * mats[m], r1 += w * mats[m + 1u], r2 += w * mats[m + 2u];
  }
  vec3 p0 = rest[3u * v].xyz, n0 = rest[3u * v + 1u].xyz, t0 = rest[3u * v + 2u].xyz;
  vec3 a0 = vec3(r0.x, r1.x, r2.x), a1 = vec3(r0.y, r1.y, r2.y), a2 = vec3(r0.z, r1.z, r2.z);  // columns of A
  vec3 p = a0 * p0.x + a1 * p0.y + a2 * p0.z + vec3(r0.w, r1.w, r2.w);
  vec3 c0 = cross(a1, a2), c1 = cross(a2, a0), c2 = cross(a0, a1);  // cof(A) = det(A) A⁻ᵀ, columns
  float det = dot(a0, c0);
  vec3 qn = c0 * n0.x + c1 * n0.y + c2 * n0.z;
  vec3 n = qn * ((det < 0.0 ? -1.0 : 1.0) * inversesqrt(max(dot(qn, qn), 1e-30)));
  vec3 u = a0 * t0.x + a1 * t0.y + a2 * t0.z;
  u -= dot(u, n) * n;
  vec3 t = u * inversesqrt(max(dot(u, u), 1e-30));
  vec3 b = cross(n, t);
  // A blend that collapses the tangent plane leaves n' or t' undefined: n' = A n_rest (else
  // n_rest), t and b from its Frisvad basis (the CPU Skinner's repair).
  bool n_zero = dot(n, n) < 0.5, t_zero = dot(t, t) < 0.5;
  if (n_zero || t_zero) {
    vec3 nn = n;
    if (n_zero) {
      nn = a0 * n0.x + a1 * n0.y + a2 * n0.z;
      if (!(length(nn) > 1e-12)) nn = n0;
    }
    n = normalize(nn);
    frame_from_z(n, t, b);
  }
  positions[id] = vec4(p, 1.0);
  normals[id] = vec4(n, 0.0);
  tangents[id] = vec4(t, 0.0);
  bitangents[id] = vec4(b, 0.0);
}
)GLSL";
}

std::string shading_shader_source(const PoseModel& model) {
  return prelude() + define("D", model.params_per_vertex) + define("LOBES", model.lobes) +
         define("ENCODING", int(model.encoding)) + define("TARGET_SH", model.target == ModelTarget::sh ? 1 : 0) +
         R"GLSL(
// Steps 1-5 and §6 per (character, vertex), as shade_fast.cpp's shade_block.
layout(std430, binding = B_POS) readonly buffer Positions { vec4 positions[]; };
layout(std430, binding = B_NRM) readonly buffer Normals { vec4 normals[]; };
layout(std430, binding = B_TAN) readonly buffer Tangents { vec4 tangents[]; };
layout(std430, binding = B_BIT) readonly buffer Bitangents { vec4 bitangents[]; };
layout(std430, binding = B_SHADE) writeonly buffer Shades { vec4 shades[]; };
layout(std430, binding = B_CONSTS) readonly buffer Consts { float C[]; };
layout(std430, binding = B_PARAMS) readonly buffer Params { float params[]; };   // CPU synthesis
layout(std430, binding = B_COEFF) readonly buffer Coeffs { vec4 coeffs[]; };     // GPU synthesis: block rows
layout(std430, binding = B_FOFF) readonly buffer FOff { uint block_rows[]; };
layout(std430, binding = B_FIDX) readonly buffer FIdx { uint block_features[]; };
layout(std430, binding = B_FEAT) readonly buffer Feat { float features[]; };     // F per character

uniform uint n_vertices;
uniform uint n_characters;
uniform uint n_padded;  // vertices per character rounded up to whole SYNTH_BLOCKs
uniform uint n_features;
uniform int flags;
// D (parameters per vertex), LOBES (c), ENCODING (ZhAxisEncoding) and TARGET_SH (1: the model
// predicts the 16 SH coefficients of the visibility, LOBES = 0) are #defined.

#define D4 ((D + 3) / 4)
float P[4 * D4];  // lobe parameters of this vertex (padded to whole vec4s)
float V[16];   // v*
float T[16];   // t = M v*

void add_lobe(vec3 a, vec4 g) {  // step 3: v*_i += sqrt(4π/(2l+1)) g_l y_i(a), paper eq. 1
  float y[16];
  sh_eval(a, y);
  vec4 h = vec4(ZF0, ZF1, ZF2, ZF3) * g;
  V[0] += h.x * y[0];
  for (int i = 1; i < 4; ++i) V[i] += h.y * y[i];
  for (int i = 4; i < 9; ++i) V[i] += h.z * y[i];
  for (int i = 9; i < 16; ++i) V[i] += h.w * y[i];
}

vec3 axis_u(int base, int k) { return vec3(C[base + 3 * k], C[base + 3 * k + 1], C[base + 3 * k + 2]); }

// v*_l += Σ_k w_lk y_l(R u_k) with w_l = Y_l(U)⁻¹ v_l, for band l of SH-target visibility P: its
// n = 2l+1 coefficients from i0, its axes at C[axes], Y_l(U)⁻¹ (row-major) at C[inv].
void add_rotated_band(int n, int i0, int axes, int inv, vec3 R0, vec3 R1, vec3 R2) {
  float y[16];
  for (int k = 0; k < n; ++k) {
    float w = 0.0;
    for (int m = 0; m < n; ++m) w += C[inv + n * k + m] * P[i0 + m];
    vec3 u = axis_u(axes, k);
    sh_eval(vec3(dot(R0, u), dot(R1, u), dot(R2, u)), y);
    for (int i = i0; i < i0 + n; ++i) V[i] += w * y[i];
  }
}

// Step 3 of SH targets with a rotation R (rows R0 R1 R2), v* = D(R) v from P = v by the fixed
// zonal axes (METHOD.md §4 last bullet): band 0 is invariant; band 1 is the linear function
// c a·s with a = (-v_3, -v_1, v_2), so a* = R a; bands 2 and 3 by add_rotated_band.
// Step 5 for band l (n = 2l+1 axes, coefficients i0 .. i0+n-1): s += Σ_k (Σ_i T_i y_i(Q u_k)) w_k
// per channel (weights at cw + n·channel + k), and hybrid's S(1) term, open_t at y[open_i].
void add_band_lighting(int n, int i0, int cu, int cw, vec3 Q0, vec3 Q1, vec3 Q2, bool hybrid, float open_t,
                       int open_i, inout vec3 s, inout vec3 s1) {
  float y[16];
  for (int k = 0; k < n; ++k) {
    vec3 u = axis_u(cu, k);
    sh_eval(vec3(dot(Q0, u), dot(Q1, u), dot(Q2, u)), y);
    float dt = 0.0;
    for (int i = i0; i < i0 + n; ++i) dt += T[i] * y[i];
    vec3 w = vec3(C[cw + k], C[cw + n + k], C[cw + 2 * n + k]);
    s += dt * w;
    if (hybrid) s1 += (open_t * y[open_i]) * w;
  }
}

void rotate_sh_visibility(vec3 R0, vec3 R1, vec3 R2) {
  V[0] = P[0];
  vec3 a = vec3(-P[3], -P[1], P[2]);
  vec3 ra = vec3(dot(R0, a), dot(R1, a), dot(R2, a));
  V[1] = -ra.y, V[2] = ra.z, V[3] = -ra.x;
  for (int i = 4; i < 16; ++i) V[i] = 0.0;
  add_rotated_band(5, 4, C_U2, C_INV2, R0, R1, R2);
  add_rotated_band(7, 9, C_U3, C_INV3, R0, R1, R2);
}
)GLSL" + lit_shader_functions() + R"GLSL(
void main() {
  uint slot = invocation();
  uint ch = slot / n_padded, v = slot - ch * n_padded;
  if (ch >= n_characters || v >= n_vertices) return;
  uint id = ch * n_vertices + v;
  vec3 p = positions[id].xyz, tt = tangents[id].xyz, bb = bitangents[id].xyz, nn = normals[id].xyz;
  bool hemisphere = (flags & F_HEMISPHERE) != 0;

  // Step 1: params_p = Σ_{j ∈ J_p} f_j X_p[j] (on the GPU), or the uploaded CPU result.
  if (!hemisphere) {
    if ((flags & F_GPU_SYNTHESIS) != 0) {
      vec4 acc[D4];
      for (int q = 0; q < D4; ++q) acc[q] = vec4(0.0);
      uint fbase = ch * n_features, b = v / SYNTH_BLOCK, lane = v - b * SYNTH_BLOCK;
      for (uint r = block_rows[b]; r < block_rows[b + 1u]; ++r) {
        float fj = features[fbase + block_features[r]];
        uint x = r * uint(D4 * SYNTH_BLOCK) + lane;
        for (int q = 0; q < D4; ++q) acc[q] += fj * coeffs[x + uint(q * SYNTH_BLOCK)];
      }
      for (int q = 0; q < D4; ++q) P[4 * q] = acc[q].x, P[4 * q + 1] = acc[q].y, P[4 * q + 2] = acc[q].z, P[4 * q + 3] = acc[q].w;
    } else {
      uint x = id * uint(D);
      for (int q = 0; q < D; ++q) P[q] = params[x + uint(q)];
    }
  }

  // Step 2: R (rows R0 R1 R2): R_r for the view-dependent modes (minimal rotation taking
  // u = Fᵀ r to +z; for u_z < 0 a half turn about x first), else I. Q = R Fᵀ.
  vec3 R0 = vec3(1, 0, 0), R1 = vec3(0, 1, 0), R2 = vec3(0, 0, 1);
  if ((flags & F_VIEW) != 0) {
    vec3 wo = normalize(vec3(C[C_EYE], C[C_EYE + 1], C[C_EYE + 2]) - p);  // ω_o
    vec3 r = 2.0 * dot(nn, wo) * nn - wo;
    vec3 u = normalize(vec3(dot(tt, r), dot(bb, r), dot(nn, r)));
    float s = u.z < 0.0 ? -1.0 : 1.0;
    float vy = s * u.y, vz = s * u.z;
    float k = 1.0 / (1.0 + vz);
    R0 = vec3(1.0 - u.x * u.x * k, -s * u.x * vy * k, -s * u.x);
    R1 = vec3(-u.x * vy * k, s * (1.0 - vy * vy * k), -s * vy);
    R2 = vec3(u.x, s * vy, s * vz);
  }

  // Step 3: v* = Σ_x zh_to_sh(R a_x, g^x) (decoding zh.hpp's flat encodings), or for SH targets
  // v* = v (R = I) or D(R) v.
  for (int i = 0; i < 16; ++i) V[i] = 0.0;
  if (hemisphere) {
    add_lobe(vec3(dot(R0, vec3(0, 0, 1)), dot(R1, vec3(0, 0, 1)), dot(R2, vec3(0, 0, 1))),
             vec4(C[C_HEMI], C[C_HEMI + 1], C[C_HEMI + 2], C[C_HEMI + 3]));
  } else {
#if TARGET_SH
    if ((flags & F_VIEW) != 0) rotate_sh_visibility(R0, R1, R2);
    else for (int i = 0; i < 16; ++i) V[i] = P[i];
#else
    int off = 0;
    for (int x = 0; x < LOBES; ++x) {
      vec3 a;
      vec4 g;
#if ENCODING == ENC_HEMISPHERE_XY  // [a_x a_y (g0) g1 g2 g3]
        float ax = P[off], ay = P[off + 1], az = 0.0;
        float r2 = ax * ax + ay * ay;
        if (r2 > 1.0) {
          float sc = inversesqrt(r2);
          ax *= sc, ay *= sc;
        } else {
          az = sqrt(1.0 - r2);
        }
        a = vec3(ax, ay, az) * inversesqrt(ax * ax + ay * ay + az * az);
        int gb = off + 2;
        if (x == 0) {
          g = vec4(P[gb], P[gb + 1], P[gb + 2], P[gb + 3]);
          off += 6;
        } else {
          g = vec4(0.0, P[gb], P[gb + 1], P[gb + 2]);
          off += 5;
        }
#else  // kUnitXYZ [a (g0) g1 g2 g3] normalised, kBand1Vector [w (g0) g2 g3'], a = w/|w|, g1 = |w|
        vec3 w = vec3(P[off], P[off + 1], P[off + 2]);
        float nrm = length(w);
        bool ok = nrm > 0.0 && !isinf(nrm);
        a = ok ? w / nrm : vec3(0.0, 0.0, 1.0);
        g.y = nrm;
        int k = off + 3;
        g.x = 0.0;
        if (x == 0) g.x = P[k++];
#if ENCODING == ENC_UNIT_XYZ
        g.y = P[k++];
#endif
        g.z = P[k], g.w = P[k + 1];
        off = k + 2;
#endif
      add_lobe(vec3(dot(R0, a), dot(R1, a), dot(R2, a)), g);
    }
#endif
  }

  // Step 4: t = M v*, one symmetric block per |m| (+m and -m share it).
  const int g0i[4] = int[4](0, 2, 6, 12);
  const int p1[3] = int[3](3, 7, 13), n1[3] = int[3](1, 5, 11);
  const int p2[2] = int[2](8, 14), n2[2] = int[2](4, 10);
  for (int a = 0; a < 4; ++a) {
    float s = 0.0;
    for (int b = 0; b < 4; ++b) s += C[C_M0 + 4 * a + b] * V[g0i[b]];
    T[g0i[a]] = s;
  }
  for (int a = 0; a < 3; ++a) {
    float sp = 0.0, sn = 0.0;
    for (int b = 0; b < 3; ++b) sp += C[C_M1 + 3 * a + b] * V[p1[b]], sn += C[C_M1 + 3 * a + b] * V[n1[b]];
    T[p1[a]] = sp, T[n1[a]] = sn;
  }
  for (int a = 0; a < 2; ++a) {
    float sp = 0.0, sn = 0.0;
    for (int b = 0; b < 2; ++b) sp += C[C_M2 + 2 * a + b] * V[p2[b]], sn += C[C_M2 + 2 * a + b] * V[n2[b]];
    T[p2[a]] = sp, T[n2[a]] = sn;
  }
  T[15] = C[C_M3] * V[15];
  T[9] = C[C_M3] * V[9];

  // Step 5: shade_c = t0 L0_c + Σ_l Σ_k w^c_lk (t_l · y_l(Q u_k)), Q = R Fᵀ (rows Q0 Q1 Q2).
  vec3 Q0 = R0.x * tt + R0.y * bb + R0.z * nn;
  vec3 Q1 = R1.x * tt + R1.y * bb + R1.z * nn;
  vec3 Q2 = R2.x * tt + R2.y * bb + R2.z * nn;
  // hybrid: S(1) on the same axes, t = open_t zonal (non-zero at l(l+1) only: one product per axis).
  bool hybrid = (flags & F_HYBRID) != 0;
  vec4 ot = hybrid ? vec4(C[CL_OPEN], C[CL_OPEN + 1], C[CL_OPEN + 2], C[CL_OPEN + 3]) : vec4(0.0);
  vec3 L0 = vec3(C[C_L0], C[C_L0 + 1], C[C_L0 + 2]);
  vec3 s = T[0] * L0, s1 = ot.x * L0;
  add_band_lighting(3, 1, C_U1, C_W1, Q0, Q1, Q2, hybrid, ot.y, 2, s, s1);
  add_band_lighting(5, 4, C_U2, C_W2, Q0, Q1, Q2, hybrid, ot.z, 6, s, s1);
  add_band_lighting(7, 9, C_U3, C_W3, Q0, Q1, Q2, hybrid, ot.w, 12, s, s1);
  float y[16];

  // §6: the unshadowed zonal back lobe about -n, y(-n) folded into the constants' parity.
  if ((flags & F_TRANSLUCENT) != 0) {
    sh_eval(nn, y);
    for (int q = 0; q < 16; ++q) s += y[q] * vec3(C[C_BACK + q], C[C_BACK + 16 + q], C[C_BACK + 32 + q]);
  }
  // The lit modes (lights, hybrid): docs/lighting.md §8, gpu_shade_lit.cpp.
  if ((flags & F_LIT) != 0) s = add_lit_terms(id, nn, Q0, Q1, Q2, s1, s);
  shades[id] = vec4(s, 1.0);
}
)GLSL";
}

}  // namespace zhskin::gl::detail
