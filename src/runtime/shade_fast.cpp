// The fast float shading (runtime_fast.hpp, docs/runtime.md): the engine's tables, step 1 fused
// into the block loop, and the frame entry points. Steps 2-5 of a block are shade_fast_block.cpp's.
#include <immintrin.h>

#include <algorithm>
#include <cmath>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "shade_fast_block.hpp"
#include "zhskin/error.hpp"
#include "zhskin/runtime_fast.hpp"
#include "zhskin/sh_axes.hpp"

namespace zhskin {
namespace {

using fast::kMaxParams;
using fast::ParamBlock;
using fast::W;

// Step 1's block layout (ShadeEngine's tables): block b's rows (its vertices' union of inputs)
// hold d × W floats each, grouped by parameter quads: for the group of parameters [q0, q0 + nq),
// nq = min(4, d - q0), every row's nq × W lanes follow each other, so the group's pass over the
// rows reads one contiguous span and keeps its 2·nq accumulators in registers.
std::size_t block_layout_index(std::size_t block_base, std::size_t rows, int d, std::size_t row, int q, int lane) {
  const int q0 = q / 4 * 4, nq = std::min(4, d - q0);
  return block_base + (std::size_t(q0) * rows + row * nq + std::size_t(q - q0)) * W + std::size_t(lane);
}

inline __m256 load8(const float* x) { return _mm256_loadu_ps(x); }
inline __m256 load8(const std::uint16_t* x) {
  return _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(x)));
}

// One pass of step 1 over a block's rows: P_c[q + t][lane] += ... for NQ parameters starting at q
// and KC characters c: P_c[q + t][lane] = Σ_r u_c[j_r] X[r][q + t][lane]. X points at row 0's
// parameter q, rows are `stride` values apart. 16 lanes as two AVX2 halves; the 2·NQ·KC
// accumulators stay in registers, each coefficient load serves KC characters.
template <int NQ, int KC, class T>
void synthesize_pass(const T* X, std::size_t stride, const std::uint16_t* inputs, std::size_t rows,
                     const float* const* u, ParamBlock* const* P, int q) {
  static_assert(W == 16, "two groups of 8 lanes");
  __m256 acc[KC][NQ][2];
  for (int c = 0; c < KC; ++c)
    for (int t = 0; t < NQ; ++t) acc[c][t][0] = acc[c][t][1] = _mm256_setzero_ps();
  for (std::size_t r = 0; r < rows; ++r) {
    const T* x = X + r * stride;
    __m256 xv[NQ][2];
    for (int t = 0; t < NQ; ++t) xv[t][0] = load8(x + t * W), xv[t][1] = load8(x + t * W + 8);
    for (int c = 0; c < KC; ++c) {
      const __m256 uj = _mm256_set1_ps(u[c][inputs[r]]);
      for (int t = 0; t < NQ; ++t) {
        acc[c][t][0] = _mm256_fmadd_ps(uj, xv[t][0], acc[c][t][0]);
        acc[c][t][1] = _mm256_fmadd_ps(uj, xv[t][1], acc[c][t][1]);
      }
    }
  }
  for (int c = 0; c < KC; ++c)
    for (int t = 0; t < NQ; ++t) {
      _mm256_storeu_ps(&P[c]->p[q + t][0], acc[c][t][0]);
      _mm256_storeu_ps(&P[c]->p[q + t][8], acc[c][t][1]);
    }
}

// Step 1 for one block and KC characters: params_p = Σ_{j ∈ J_p} u_j X_p[j] (model.hpp), from the
// block layout (X at the block's first row). One character: a pass per parameter group (8
// accumulators); several: a pass per parameter, every load shared by the KC characters.
template <int KC, class T>
void synthesize_block(const T* X, const std::uint16_t* inputs, std::size_t rows, int d, const float* const* u,
                      ParamBlock* const* P) {
  for (int q0 = 0; q0 < d; q0 += 4) {
    const int nq = std::min(4, d - q0);
    const T* group = X + std::size_t(q0) * rows * W;
    const std::size_t stride = std::size_t(nq) * W;
    if constexpr (KC == 1) {
      switch (nq) {
        case 4: synthesize_pass<4, 1>(group, stride, inputs, rows, u, P, q0); break;
        case 3: synthesize_pass<3, 1>(group, stride, inputs, rows, u, P, q0); break;
        case 2: synthesize_pass<2, 1>(group, stride, inputs, rows, u, P, q0); break;
        default: synthesize_pass<1, 1>(group, stride, inputs, rows, u, P, q0); break;
      }
    } else {
      for (int t = 0; t < nq; ++t) synthesize_pass<1, KC>(group + t * W, stride, inputs, rows, u, P, q0 + t);
    }
  }
}

// Characters per step-1 pass in a crowd (2·KC accumulators and 2 coefficient registers).
constexpr int kCrowdChunk = 6;

// Step 1 for kc <= kCrowdChunk characters (a crowd's chunk, or one character).
template <class T>
void synthesize_characters(int kc, const T* X, const std::uint16_t* inputs, std::size_t rows, int d,
                           const float* const* u, ParamBlock* const* P) {
  switch (kc) {
    case 1: return synthesize_block<1>(X, inputs, rows, d, u, P);
    case 2: return synthesize_block<2>(X, inputs, rows, d, u, P);
    case 3: return synthesize_block<3>(X, inputs, rows, d, u, P);
    case 4: return synthesize_block<4>(X, inputs, rows, d, u, P);
    case 5: return synthesize_block<5>(X, inputs, rows, d, u, P);
    default: return synthesize_block<6>(X, inputs, rows, d, u, P);
  }
}
static_assert(kCrowdChunk == 6, "synthesize_characters dispatches 1..6");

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

// One model row's d step-1 values as the engine stores them: SH rows in zonal form (fast::ShRows).
void stored_row(const PoseModel& m, std::size_t r, bool zonal, double* out) {
  const int d = m.params_per_vertex;
  double v[kMaxParams];
  for (int q = 0; q < d; ++q) v[q] = m.coefficients[r * d + q];
  if (zonal) fast::sh_rows_to_zonal(v, out);
  else std::copy_n(v, d, out);
}

}  // namespace

BlockRowLayout block_row_layout(const PoseModel& model, std::size_t block) {
  const std::size_t n = model.vertex_count(), blocks = (n + block - 1) / block;
  BlockRowLayout L;
  L.rows.assign(1, 0);
  L.row_of.resize(model.feature_index.size());
  std::vector<int> slot(model.input_count(), -1);
  std::vector<std::uint16_t> used;
  for (std::size_t b = 0; b < blocks; ++b) {
    const std::size_t p0 = b * block, p1 = std::min(n, p0 + block);
    used.clear();
    for (std::uint32_t r = model.feature_offsets[p0]; r < model.feature_offsets[p1]; ++r)
      used.push_back(model.feature_index[r]);
    std::sort(used.begin(), used.end());
    used.erase(std::unique(used.begin(), used.end()), used.end());
    const std::uint32_t row0 = L.rows.back();
    for (std::size_t k = 0; k < used.size(); ++k) slot[used[k]] = int(k);
    L.inputs.insert(L.inputs.end(), used.begin(), used.end());
    for (std::uint32_t r = model.feature_offsets[p0]; r < model.feature_offsets[p1]; ++r)
      L.row_of[r] = row0 + std::uint32_t(slot[model.feature_index[r]]);
    L.rows.push_back(std::uint32_t(L.inputs.size()));
  }
  return L;
}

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
    : model_(&validated(model)),
      n_(model.vertex_count()),
      skinner_(model.character),
      rest_pose_(rest_pose(model.character)),
      storage_(storage),
      zonal_rows_(model.target == ModelTarget::sh) {
  (void)sh_zonal_axes();  // build the tables once, outside the first frame
  const int d = model.params_per_vertex;
  BlockRowLayout layout = block_row_layout(model, W);
  block_rows_ = std::move(layout.rows);
  block_features_ = std::move(layout.inputs);
  std::vector<float> coeffs(block_features_.size() * d * W, 0.0f);
  double row[kMaxParams];
  for (std::size_t p = 0; p < n_; ++p) {
    const std::size_t b = p / W;
    const std::size_t rows = block_rows_[b + 1] - block_rows_[b], base = std::size_t(block_rows_[b]) * d * W;
    for (std::uint32_t r = model.feature_offsets[p]; r < model.feature_offsets[p + 1]; ++r) {
      stored_row(model, r, zonal_rows_, row);
      for (int q = 0; q < d; ++q)
        coeffs[block_layout_index(base, rows, d, layout.row_of[r] - block_rows_[b], q, int(p % W))] = float(row[q]);
    }
  }
  if (storage_ == CoefficientStorage::f16) {
    block_coeffs16_.resize(coeffs.size());
    for (std::size_t i = 0; i < coeffs.size(); ++i)
      block_coeffs16_[i] = static_cast<std::uint16_t>(_cvtss_sh(coeffs[i], _MM_FROUND_TO_NEAREST_INT));
  } else {
    block_coeffs_ = std::move(coeffs);
  }
}

void ShadeEngine::skin(const Pose& pose, SkinnedMesh& mesh, Threading threading) {
  global_matrices(model_->character, pose, globals_);  // into the engine's scratch: no allocation
  skinning_matrices(model_->character, globals_, skinning_);
  skinner_.skin(skinning_, mesh, threading);
}

void ShadeEngine::shade(const Pose& pose_in, std::span<const double> features, const FastShadeFrame& frame,
                        std::vector<Eigen::Vector3f>& rgb, Threading threading) {
  const Character& c = model_->character;
  const Pose& pose = pose_in.empty() ? rest_pose_ : pose_in;
  check_pose(c, pose, "shade");
  if (features.empty()) {
    pose_features_.resize(model_->feature_count());
    pose_features(c, model_->feature_spec, pose, pose_features_.data());
    features = pose_features_;
  }
  checked_inputs(*model_, features, inputs_);
  skin(pose, mesh_, threading);
  shade_skinned(mesh_, inputs_.inputs, frame, rgb, threading);
}

void ShadeEngine::shade_skinned(const SkinnedMesh& mesh, std::span<const float> inputs, const FastShadeFrame& frame,
                                std::vector<Eigen::Vector3f>& rgb, Threading threading) {
  if (mesh.count != n_) fail("", "shade: skinned mesh has the wrong vertex count");
  if (inputs.size() != model_->input_count()) fail("", "shade: step-1 inputs of the wrong length");
  shade_blocks(std::span<const SkinnedMesh>(&mesh, 1), inputs, frame, &rgb, threading);
}

void ShadeEngine::shade_blocks(std::span<const SkinnedMesh> meshes, std::span<const float> inputs_km,
                               const FastShadeFrame& frame, std::vector<Eigen::Vector3f>* rgb, Threading threading) {
  const fast::FrameConsts consts =
      fast::make_consts(*model_, frame, zonal_rows_ ? fast::ShRows::zonal : fast::ShRows::visibility);
  const std::size_t K = meshes.size(), F = model_->input_count(), blocks = (n_ + W - 1) / W;
  for (std::size_t k = 0; k < K; ++k) rgb[k].resize(n_);
  const int d = model_->params_per_vertex;
  // Blocks outer (threads), characters inner: a block's step-1 rows come from memory once per
  // frame and from cache for every further character of a crowd, kCrowdChunk characters a pass.
  for_blocks(blocks, threading, [&](std::size_t b) {
    const std::size_t base = b * W, r0 = block_rows_[b], rows = block_rows_[b + 1] - r0;
    const int count = int(std::min<std::size_t>(W, n_ - base));
    for (std::size_t k0 = 0; k0 < K; k0 += kCrowdChunk) {
      const int kc = int(std::min<std::size_t>(kCrowdChunk, K - k0));
      ParamBlock P[kCrowdChunk];
      ParamBlock* Pk[kCrowdChunk];
      const float* u[kCrowdChunk];
      for (int j = 0; j < kc; ++j) Pk[j] = &P[j], u[j] = inputs_km.data() + (k0 + j) * F;
      if (!consts.hemisphere) {
        if (storage_ == CoefficientStorage::f16)
          synthesize_characters(kc, block_coeffs16_.data() + r0 * d * W, block_features_.data() + r0, rows, d, u, Pk);
        else
          synthesize_characters(kc, block_coeffs_.data() + r0 * d * W, block_features_.data() + r0, rows, d, u, Pk);
      }
      for (int j = 0; j < kc; ++j) fast::shade_block(consts, meshes[k0 + j], base, count, P[j], rgb[k0 + j].data());
    }
  });
}

void ShadeEngine::shade_params(const SkinnedMesh& mesh, std::span<const float> params, const FastShadeFrame& frame,
                               std::vector<Eigen::Vector3f>& rgb, Threading threading) {
  if (mesh.count != n_) fail("", "shade: skinned mesh has the wrong vertex count");
  const int d = model_->params_per_vertex;
  if (params.size() != n_ * std::size_t(d)) fail("", "shade: lobe parameters of the wrong length");
  // The given parameters are in the model's own form (SH coefficients for SH targets).
  const fast::FrameConsts c = fast::make_consts(*model_, frame, fast::ShRows::visibility);
  rgb.resize(n_);
  const std::size_t blocks = (n_ + W - 1) / W;
  for_blocks(blocks, threading, [&](std::size_t b) {
    const std::size_t base = b * W;
    const int count = int(std::min<std::size_t>(W, n_ - base));
    ParamBlock P;
    if (!c.hemisphere) gather_block(params.data(), d, n_, base, P);
    fast::shade_block(c, mesh, base, count, P, rgb.data());
  });
}

}  // namespace zhskin
