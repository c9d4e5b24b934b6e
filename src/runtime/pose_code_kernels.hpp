// Internal: the pose code's MLP layer for 32 characters at once in AVX-512 registers
// (kernels/pose_code_kernels.cpp, built with -march=x86-64-v4 where the compiler can);
// PoseCode::evaluate_batch calls it when the shading runs AVX-512.
#pragma once

#include <cstddef>

namespace zhskin::mlp {

inline constexpr std::size_t kBatchLanes = 32;  // characters per call

// y = W h for 32 characters: W in-major (WT[i·out + o], PoseCode::Layer::weights); h [in][32]
// and y [out][32], 64-byte aligned. Each (row, character) is the sum pose_code.cpp gives that
// character alone.
void layer_batch_avx512(const float* WT, int in, int out, const float* h, float* y);

}  // namespace zhskin::mlp
