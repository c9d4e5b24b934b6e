// Internals of the GPU shading path (zhskin/gl/gpu_shade.hpp): the per-frame constant block shared
// by the C++ side and the shaders, and the GLSL sources.
#pragma once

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

// Shader storage binding points.
inline constexpr int kBindPositions = 0, kBindNormals = 1, kBindTangents = 2, kBindBitangents = 3, kBindShades = 4,
                     kBindConsts = 5, kBindParams = 6, kBindCoefficients = 7, kBindFeatureOffsets = 8,
                     kBindFeatureIndex = 9, kBindFeatures = 10, kBindRest = 11, kBindBones = 12, kBindWeights = 13,
                     kBindMatrices = 14;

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
inline constexpr int kFlagView = 1, kFlagTranslucent = 2, kFlagHemisphere = 4, kFlagGpuSynthesis = 8;

// Validates the frame (Error for a null BRDF, non-finite lighting or eye: ShadeEngine's
// messages) and writes the kConstCount floats; returns the kFlag* bits of the BRDF mode.
int frame_constants(const PoseModel& model, const FastShadeFrame& frame, std::vector<float>& out);

std::string skinning_shader_source();
// The model's target, d, lobe count and encoding are compile-time constants of the shading
// program (unrolled loops, the parameters in registers).
std::string shading_shader_source(const PoseModel& model);

}  // namespace zhskin::gl::detail
