// Internals of the GPU shading path (zhskin/gl/gpu_shade.hpp): the per-frame constant block shared
// by the C++ side and the shaders, and the GLSL sources.
#pragma once

#include <cstddef>
#include <span>
#include <string>
#include <vector>

#include "zhskin/runtime/shade_fast.hpp"

namespace zhskin::gl::detail {

// Offsets (in floats) into the per-frame constant buffer (binding kBindConsts), from the CPU
// path's fast::FrameConsts (shade_fast.hpp): the |m| blocks of M (row-major), band-0 lighting, the zonal
// weights w^c_lk ([channel][axis]), the fixed axes u_k ([axis][xyz]), the translucency back
// coefficients ([channel][16]: τ b_l sqrt(4π/(2l+1)) (-1)^l L_i,c, dotted with y(n)), the eye,
// the unoccluded-hemisphere lobe g (shadows off), and Y_2(U)⁻¹, Y_3(U)⁻¹ (row-major: SH band ->
// zonal weights, for the rotation of SH-target visibility, sh_axes.hpp).
inline constexpr int kConstM0 = 0, kConstM1 = 16, kConstM2 = 25, kConstM3 = 29, kConstL0 = 30, kConstW1 = 33,
                     kConstW2 = 42, kConstW3 = 57, kConstU1 = 78, kConstU2 = 87, kConstU3 = 102, kConstBack = 123,
                     kConstEye = 171, kConstHemi = 174, kConstInv2 = 178, kConstInv3 = 203, kConstCount = 252;

// The lit modes' part of the same buffer (FastLitFrame, shade_fast.hpp; the CPU path's
// fast::LitConsts, src/runtime/shade_kernels.hpp), after kConstCount: ρ's α and (α+1)/(2π)
// (diffuse and translucency α = 1), τ (0 unless translucency), the light count and the prefilter
// level count (int bits), S(1)'s open_t[4] (t = √(4π) M e_0 at l(l+1)), rotationᵀ (world -> map,
// row-major), per level (width, height: int bits; weight; first float in the table buffer: int
// bits), light j's pieces [first[j], first[j+1]) (int bits, kMaxFastLights + 1), the lights'
// directions ω_j (world), the pieces' directions ω_jk and RGB energies E_jk.
inline constexpr int kLitAlpha = kConstCount, kLitNorm = kLitAlpha + 1, kLitTau = kLitAlpha + 2,
                     kLitLights = kLitAlpha + 3, kLitLevels = kLitAlpha + 4, kLitOpen = kLitAlpha + 5,
                     kLitToMap = kLitOpen + 4, kLitLevel = kLitToMap + 9, kLitFirst = kLitLevel + 8,
                     kLitDir = kLitFirst + kMaxFastLights + 1, kLitPieceDir = kLitDir + 3 * kMaxFastLights,
                     kLitPiecePow = kLitPieceDir + 3 * kMaxFastLightPieces,
                     kConstTotal = kLitPiecePow + 3 * kMaxFastLightPieces;

// Shader storage binding points.
inline constexpr int kBindPositions = 0, kBindNormals = 1, kBindTangents = 2, kBindBitangents = 3, kBindShades = 4,
                     kBindConsts = 5, kBindParams = 6, kBindCoefficients = 7, kBindFeatureOffsets = 8,
                     kBindFeatureIndex = 9, kBindFeatures = 10, kBindRest = 11, kBindBones = 12, kBindWeights = 13,
                     kBindMatrices = 14, kBindLitTables = 15, kBindLightVisibility = 16;

inline constexpr int kLocalSize = 64;  // invocations per work group (both passes)
// Step 1 on the GPU reads the coefficients in blocks of kSynthesisBlock consecutive vertices (a
// warp): block b uses the rows [block_rows[b], block_rows[b+1]) (the union of its vertices'
// features, feature block_features[row]); row r holds ceil(d/4) × kSynthesisBlock vec4s, groups
// of 4 parameters, lane-contiguous (zero for a lane whose vertex does not use that feature, and for
// the padding parameters). So a warp walks one row list in lockstep and every load is one
// contiguous 512-byte span (shade_fast.cpp's layout with 32 lanes of vec4).
// Invocations are laid out per character padded to whole blocks.
inline constexpr int kSynthesisBlock = 32;

// Shading-pass flags (uniform `flags`).
// kFlagLit: the lights or hybrid mode (the lit terms after step 5), kFlagHybrid: hybrid (S(1), the
// ratio and P), kFlagGivenVisibility: V_j from the light-visibility buffer (else the SH visibility).
inline constexpr int kFlagView = 1, kFlagTranslucent = 2, kFlagHemisphere = 4, kFlagGpuSynthesis = 8, kFlagLit = 16,
                     kFlagHybrid = 32, kFlagGivenVisibility = 64;

// What a lit frame reads besides the constants: the prefiltered residual's level(s) the frame
// mixes (their rgb tables; the table buffer offsets go into the constants once the engine has
// placed them, set_level_offsets), the source they come from (a chain's levels, or one table:
// what the engine uploads once and keeps), and the caller's light visibility (empty: SH).
struct LitTables {
  int levels = 0;
  const float* level_rgb[2] = {nullptr, nullptr};
  std::vector<std::span<const float>> source;  // the chain's levels, or the one table (hybrid)
  std::span<const float> visibility;           // characters × n × lights, or empty
};

// Validates the frame (Error for a null BRDF, non-finite lighting or eye: ShadeEngine's
// messages; for a lit frame the CPU path's make_lit_consts errors, with n vertices and
// `characters` characters) and writes the kConstTotal floats (the lit part zero unless lit);
// returns the kFlag* bits. tables: filled for a lit frame (source left as is when unchanged).
int frame_constants(const PoseModel& model, const FastShadeFrame& frame, std::size_t characters,
                    std::vector<float>& out, LitTables& tables);
// The lit part of frame_constants (gpu_shade_lit.cpp): the kLit* floats and kFlagLit | ...
int lit_constants(const FastShadeFrame& frame, std::size_t n, std::size_t characters, std::vector<float>& out,
                  LitTables& tables);
// Level l's first float in the table buffer (after the engine's upload).
void set_level_offset(std::vector<float>& out, int level, std::size_t offset);

std::string skinning_shader_source();
// The model's target, d, lobe count and encoding are compile-time constants of the shading
// program (unrolled loops, the parameters in registers).
std::string shading_shader_source(const PoseModel& model);
// The lit modes' GLSL functions (gpu_shade_lit.cpp), spliced into the shading pass
// before its main(): they read its buffers and V[] (v*, the step-3 visibility in the lobe frame).
std::string lit_shader_functions();
// The prelude's #defines of the kLit* offsets and lit flags.
std::string lit_shader_defines();

}  // namespace zhskin::gl::detail
