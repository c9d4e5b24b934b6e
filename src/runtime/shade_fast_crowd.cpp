// Step 1 alone for crowds as one matrix-matrix product (ShadeTables::synthesize_crowd, the GPU
// engine's Synthesis::cpu): per vertex params_p[q][k] = Σ_r X_p[r][q] f_k[j_r], register-tiled with
// AVX2 FMAs (4 parameters × 16 characters per tile), every coefficient row read once for all K
// characters. Plus the flop and byte model of the bench.
#include <immintrin.h>

#include <algorithm>
#include <cstring>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "shade_kernels.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/skinning.hpp"

namespace zhskin {
namespace {

constexpr int kTileK = 16;  // characters per tile (two 8-float vectors)

// acc[q][k] for NQ parameters starting at q0 and characters [k0, k0+16) of vertex p.
template <int NQ>
void tile(const float* X, int d, std::uint32_t r0, std::uint32_t r1, const std::uint16_t* idx, const float* FT,
          std::size_t Kp, std::size_t k0, int q0, float* acc /* d × Kp */) {
  __m256 a[NQ][2];
  for (int q = 0; q < NQ; ++q) a[q][0] = a[q][1] = _mm256_setzero_ps();
  for (std::uint32_t r = r0; r < r1; ++r) {
    const float* f = FT + std::size_t(idx[r]) * Kp + k0;
    const __m256 f0 = _mm256_loadu_ps(f), f1 = _mm256_loadu_ps(f + 8);
    const float* x = X + std::size_t(r) * d + q0;
    for (int q = 0; q < NQ; ++q) {
      const __m256 xb = _mm256_broadcast_ss(x + q);
      a[q][0] = _mm256_fmadd_ps(xb, f0, a[q][0]);
      a[q][1] = _mm256_fmadd_ps(xb, f1, a[q][1]);
    }
  }
  for (int q = 0; q < NQ; ++q) {
    _mm256_storeu_ps(acc + std::size_t(q0 + q) * Kp + k0, a[q][0]);
    _mm256_storeu_ps(acc + std::size_t(q0 + q) * Kp + k0 + 8, a[q][1]);
  }
}

}  // namespace

void ShadeTables::synthesize_crowd(std::span<const float> inputs_km, std::size_t K, std::vector<float>& params_kp,
                                   Threading threading) const {
  const std::size_t F = model_->input_count();
  const int d = model_->params_per_vertex;
  if (K == 0 || inputs_km.size() != K * F) fail("shade: crowd inputs of the wrong size");
  // Inputs transposed and padded: FT[j][k], K padded to a multiple of the tile.
  const std::size_t Kp = (K + kTileK - 1) / kTileK * kTileK;
  std::vector<float> FT(F * Kp, 0.0f);
  for (std::size_t k = 0; k < K; ++k)
    for (std::size_t j = 0; j < F; ++j) FT[j * Kp + k] = inputs_km[k * F + j];
  params_kp.resize(K * n_ * d);
  const float* X = model_->coefficients.data();
  const std::uint16_t* idx = model_->feature_index.data();
  const std::uint32_t* offs = model_->feature_offsets.data();
  auto body = [&](std::size_t p0, std::size_t p1) {
    std::vector<float> acc(std::size_t(d) * Kp);
    for (std::size_t p = p0; p < p1; ++p) {
      const std::uint32_t r0 = offs[p], r1 = offs[p + 1];
      for (std::size_t k0 = 0; k0 < Kp; k0 += kTileK) {
        int q0 = 0;
        for (; q0 + 4 <= d; q0 += 4) tile<4>(X, d, r0, r1, idx, FT.data(), Kp, k0, q0, acc.data());
        switch (d - q0) {
          case 3: tile<3>(X, d, r0, r1, idx, FT.data(), Kp, k0, q0, acc.data()); break;
          case 2: tile<2>(X, d, r0, r1, idx, FT.data(), Kp, k0, q0, acc.data()); break;
          case 1: tile<1>(X, d, r0, r1, idx, FT.data(), Kp, k0, q0, acc.data()); break;
          default: break;
        }
      }
      for (std::size_t k = 0; k < K; ++k) {
        float* out = &params_kp[(k * n_ + p) * d];
        for (int q = 0; q < d; ++q) out[q] = acc[std::size_t(q) * Kp + k];
      }
    }
  };
  if (threading == Threading::serial) {
    body(0, n_);
  } else {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n_, 32),
                      [&](const tbb::blocked_range<std::size_t>& r) { body(r.begin(), r.end()); });
  }
}

double synthesis_flops(const PoseModel& model) {
  return 2.0 * double(model.feature_index.size()) * double(model.params_per_vertex) + 2.0 * model.code.multiply_adds();
}

double shading_flops_per_vertex(const PoseModel& model, const Brdf& brdf, bool shadows) {
  // Hand counts of shade_fast_block.cpp (multiply-add = 2).
  const bool view = brdf.view_dependent();
  const bool zyz = view && shadows && model.target == ModelTarget::sh;  // SH: R = Y(-θ) Z(-φ)
  const double reflection_frame = view ? 70.0 + (zyz ? 15.0 : 0.0) : 0.0;  // ω_o, r, u = Fᵀr, R (+ angles)
  const double lobe = 12 + 18 + 30 + 32;                              // decode, R a, y(a), v* += h y
  const double zonal_to_sh = 2 * (25 + 49);                           // v_l = Y_l(U) w_l
  const double z_rotation = 10 + 6 * 6, x90 = 6 + 18;                 // cos/sin mα, 6 pairs; X bands 2, 3
  double visibility;                                                  // step 3
  if (!shadows) visibility = lobe;                                    // the hemisphere lobe
  else if (model.target == ModelTarget::lobes) visibility = model.lobes * lobe;
  else if (view) visibility = zonal_to_sh + 2 * z_rotation + 2 * x90;  // D(R) = Xᵀ Z(-θ) X Z(-φ)
  else visibility = zonal_to_sh;
  const double op = 2 * 44, q = 54;                                   // step 4; Q = R Fᵀ
  const double light = 6 + 3 * (18 + 8 + 6) + 5 * (18 + 22 + 6) + 7 * (18 + 40 + 6);  // step 5, 15 axes
  const double back = brdf.mode == BrdfMode::kTranslucency ? 30 + 96 : 0;              // §6: y(n), 3 dots
  return reflection_frame + visibility + op + q + light + back;
}

double ShadeTables::model_bytes_per_frame() const {
  // Per block row: d × lanes values (4, 2 or 1 bytes; i8 adds its float scale) and its input
  // index; per block its row range.
  const double value = storage_ == CoefficientStorage::f16 ? 2 : storage_ == CoefficientStorage::i8 ? 1 : 4;
  const double scales = storage_ == CoefficientStorage::i8 ? 4.0 : 0.0;
  return double(block_inputs_.size()) * (model_->params_per_vertex * kShadeLanes * value + scales + 2) +
         double(block_rows_.size()) * 4;
}

double ShadeTables::character_bytes_per_frame() const {
  // Step 0 runs inside the block loop: the skinning tables are read (rest attributes, bone rows
  // and lane weights) and the shades written; no skinned mesh goes through memory.
  const fast::SkinBlocks& s = *skin_;
  const double skin = double(s.rest.size() + s.weight.size() + s.bone.size() + s.bone_rows.size()) * 4;
  return skin + double(n_) * 12;
}

double ShadeEngine::crowd_bytes_per_frame(std::size_t K) const {
  // shade_crowd reads each block's step-1 rows and skinning tables once for all K characters.
  const ShadeTables& t = *tables_;
  return t.model_bytes_per_frame() + t.character_bytes_per_frame() + double(K - 1) * double(t.vertex_count()) * 12;
}

}  // namespace zhskin
