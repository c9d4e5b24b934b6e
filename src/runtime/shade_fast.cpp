// The fast float shading (shade_fast.hpp, docs/runtime.md): the tables built once per model,
// storage and ISA, the frame entry points and the fixed split over threads. The per-ISA kernels of
// steps 0-5 are kernels/shade_kernels.cpp.
#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <exception>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>
#include <tbb/partitioner.h>

#include "crowd_tiles.hpp"
#include "shade_kernels.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/sh_axes.hpp"
#include "zhskin/runtime/threads.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin {

namespace fast {

const Kernels& kernels(Isa isa) {
  switch (isa) {
    case Isa::scalar: return kernels_scalar();
    case Isa::avx2: return kernels_avx2();
    case Isa::avx512:
#ifdef ZHSKIN_HAVE_AVX512_KERNELS
      return kernels_avx512();
#else
      break;
#endif
    case Isa::amx:
#ifdef ZHSKIN_HAVE_AMX_KERNELS
      return kernels_amx();
#else
      break;
#endif
  }
  fail(std::string("shade: no kernels for ISA ") + isa_name(isa) + " in this build");
}

std::size_t block_range_count(std::size_t blocks, Threading threading) {
  return threading == Threading::parallel ? ranges_for(blocks, 2) : 1;  // at least two blocks per range
}

void for_block_ranges(std::size_t blocks, Threading threading,
                      void (*body)(const void*, std::size_t, std::size_t, std::size_t), const void* ctx) {
  const std::size_t T = block_range_count(blocks, threading);
  if (T == 1) return body(ctx, 0, 0, blocks);
  // A fixed split: T equal ranges, one task each, spread over the arena's threads by the static
  // partitioner (no stealing of sub-ranges, no allocation beyond oneTBB's own task pool).
  tbb::parallel_for(
      tbb::blocked_range<std::size_t>(0, T, 1),
      [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t t = r.begin(); t != r.end(); ++t) body(ctx, t, blocks * t / T, blocks * (t + 1) / T);
      },
      tbb::static_partitioner());
}

}  // namespace fast

namespace {

using fast::kMaxParams;
using fast::W;

const PoseModel& validated(const PoseModel& m) {
  m.validate("model");
  if (m.params_per_vertex > kMaxParams) fail("model: too many parameters per vertex");
  if (m.vertex_count() == 0) fail("model: no vertices");
  return m;
}

// One model row's d step-1 values as the engine stores them: SH rows in zonal form (fast::ShRows).
void stored_row(const PoseModel& m, std::size_t r, bool zonal, double* out) {
  const int d = m.params_per_vertex;
  double v[kMaxParams];
  for (int q = 0; q < d; ++q) v[q] = m.coefficients[r * d + q];
  if (zonal) sh_row_to_zonal(v, out);  // sh_axes.hpp
  else std::copy_n(v, d, out);
}

Isa chosen_isa(const ShadeOptions& o) {
  if (!o.isa) return default_isa();
  if (!isa_supported(*o.isa))
    fail(std::string("shade: ISA ") + isa_name(*o.isa) +
                 (isa_compiled(*o.isa) ? " is not supported by this CPU" : " is not compiled into this build"));
  return *o.isa;
}

const fast::Kernels& kernels_of(const void* k) { return *static_cast<const fast::Kernels*>(k); }

}  // namespace


namespace {

// The features checked (length, finite), as float, clamped into the training range.
void checked_features(const PoseModel& model, std::span<const double> features, float* out) {
  if (features.size() != model.feature_count())
    fail("shade: feature vector has " + std::to_string(features.size()) + " values, the model expects " +
                 std::to_string(model.feature_count()));
  for (std::size_t j = 0; j < features.size(); ++j) {
    if (!std::isfinite(features[j])) fail("shade: feature " + std::to_string(j) + " is not finite");
    out[j] = float(features[j]);
  }
  model.clamp_features(out);  // into the training range, once
}

// checked_inputs; two_cores: a pose code's MLP layers in two halves on the frame's threads
// (PoseCode::evaluate_halves, the same bits): one character's frame on several threads, where the
// block loop of the last frame has pushed the weights out of both cores' caches.
const std::vector<float>& inputs_of(const PoseModel& model, std::span<const double> features, InputScratch& s,
                                    bool two_cores) {
  s.features.resize(model.feature_count());
  checked_features(model, features, s.features.data());
  s.inputs.resize(model.input_count());
  if (two_cores && model.is_pose_code()) {
    model.code.evaluate_halves(s.features.data(), s.inputs.data(), s.code,
                               [](const auto& first, const auto& second) { tbb::parallel_invoke(first, second); });
    s.inputs[model.code.outputs] = 1.0f;  // the constant input, as PoseModel::inputs sets it
  } else {
    model.inputs(s.features.data(), s.inputs.data(), s.code);
  }
  return s.inputs;
}

}  // namespace

const std::vector<float>& checked_inputs(const PoseModel& model, std::span<const double> features, InputScratch& s) {
  return inputs_of(model, features, s, false);
}

// The int8 step-1 tables (CoefficientStorage::i8): values in the row layout, a scale per block row.
struct I8Tables {
  fast::AlignedVector<std::int8_t> values;
  std::vector<float> scales;
};

ShadeTables::ShadeTables(const PoseModel& model, ShadeOptions options)
    : model_(&validated(model)),
      n_(model.vertex_count()),
      skin_(std::make_unique<fast::SkinBlocks>(fast::make_skin_blocks(model.character))),
      rest_pose_(rest_pose(model.character)),
      storage_(options.storage.value_or(model.storage)),
      isa_(chosen_isa(options)),
      kernels_(&fast::kernels(isa_)),
      zonal_rows_(model.target == ModelTarget::sh) {
  (void)sh_zonal_axes();  // build the tables once, outside the first frame
  if (model.feature_spec.encoding == FeatureEncoding::geometric)
    geometric_ = std::make_unique<GeometricBind>(geometric_bind(model.character, model.feature_spec));
  (void)fast::zonal_tables();
  const int d = model.params_per_vertex, group = kernels_of(kernels_).group;
  BlockRowLayout layout = block_row_layout(model, W);
  std::vector<float> i8_scales;  // per block row (int8 tables only)
  if (storage_ == CoefficientStorage::i8) i8_scales = model.i8_scales(layout);
  block_rows_ = std::move(layout.rows);
  block_inputs_ = std::move(layout.inputs);
  for (std::size_t b = 0; b + 1 < block_rows_.size(); ++b)
    max_block_rows_ = std::max<std::size_t>(max_block_rows_, block_rows_[b + 1] - block_rows_[b]);
  const std::size_t values = block_inputs_.size() * d * W;
  auto coeffs = std::make_shared<fast::AlignedVector<float>>(values, 0.0f);
  double row[kMaxParams];
  for (std::size_t p = 0; p < n_; ++p) {
    const std::size_t b = p / W;
    const std::size_t rows = block_rows_[b + 1] - block_rows_[b], base = std::size_t(block_rows_[b]) * d * W;
    for (std::uint32_t r = model.feature_offsets[p]; r < model.feature_offsets[p + 1]; ++r) {
      stored_row(model, r, zonal_rows_, row);
      for (int q = 0; q < d; ++q)
        (*coeffs)[fast::row_layout_index(base, rows, d, group, layout.row_of[r] - block_rows_[b], q, int(p % W))] =
            float(row[q]);
    }
  }
  rows_ = std::make_unique<fast::RowTables>();
  rows_->rows = block_rows_.data();
  rows_->inputs = block_inputs_.data();
  rows_->d = d;
  rows_->group = group;
  if (storage_ == CoefficientStorage::i8) {  // int8 values and a scale per block row
    static_assert(std::size_t(W) == kI8Block, "the i8 scales are per block of the engine's lanes");
    auto q8 = std::make_shared<I8Tables>();
    q8->values.assign(values, 0);
    q8->scales = std::move(i8_scales);
    std::int8_t q[kMaxParams];
    for (std::size_t p = 0; p < n_; ++p) {
      const std::size_t b = p / W;
      const std::size_t rows = block_rows_[b + 1] - block_rows_[b], base = std::size_t(block_rows_[b]) * d * W;
      for (std::uint32_t r = model.feature_offsets[p]; r < model.feature_offsets[p + 1]; ++r) {
        model.i8_row(r, q8->scales[layout.row_of[r]], q);
        for (int k = 0; k < d; ++k)
          q8->values[fast::row_layout_index(base, rows, d, group, layout.row_of[r] - block_rows_[b], k, int(p % W))] = q[k];
      }
    }
    rows_->i8 = q8->values.data();
    rows_->scales = q8->scales.data();
    coeffs_ = std::move(q8);
  } else if (storage_ == CoefficientStorage::f16) {
    auto halves = std::make_shared<fast::AlignedVector<std::uint16_t>>(values);
    for (std::size_t i = 0; i < values; ++i)
      (*halves)[i] = static_cast<std::uint16_t>(_cvtss_sh((*coeffs)[i], _MM_FROUND_TO_NEAREST_INT));
    rows_->f16 = halves->data();
    coeffs_ = std::move(halves);
  } else {
    rows_->f32 = coeffs->data();
    coeffs_ = std::move(coeffs);
  }
}

ShadeTables::~ShadeTables() = default;

ShadeEngine::ShadeEngine(std::shared_ptr<const ShadeTables> tables) : tables_(std::move(tables)) {
  if (!tables_) fail("shade: no tables");
}

void ShadeTables::prepare_character(ShadeScratch& s, const Pose& pose_in, std::span<const double> features, float* u,
                                    float* mats, std::size_t crowd_index, float* clamped, Threading threading) const {
  const Character& c = model_->character;
  const Pose& pose = pose_in.empty() ? rest_pose_ : pose_in;
  bool ok = pose.size() == c.joints.size();
  for (std::size_t j = 0; ok && j < pose.size(); ++j)
    ok = pose[j].translation.allFinite() && pose[j].rotation.coeffs().allFinite() && pose[j].scale.allFinite();
  if (!ok)  // the message (an allocation) only for a bad pose
    check_pose(c, pose, crowd_index == SIZE_MAX ? "shade" : "shade: crowd pose " + std::to_string(crowd_index));
  global_matrices(c, pose, s.globals);  // into the caller's scratch: no allocation
  if (features.empty()) {
    s.pose_features.resize(model_->feature_count());
    if (geometric_ != nullptr) geometric_features(*geometric_, model_->feature_spec, s.globals, s.pose_features.data());
    else pose_features(c, model_->feature_spec, pose, s.pose_features.data());
    features = s.pose_features;
  }
  if (clamped != nullptr) {
    checked_features(*model_, features, clamped);
  } else {
    const bool two_cores = fast::block_range_count((n_ + W - 1) / W, threading) > 1;
    const std::vector<float>& in = inputs_of(*model_, features, s.inputs, two_cores);  // clamped once
    std::copy(in.begin(), in.end(), u);
  }
  skinning_matrices(c, s.globals, s.skinning);
  fast::pack_bone_matrices(s.skinning, mats);
}

void ShadeTables::shade(ShadeScratch& s, const Pose& pose, std::span<const double> features,
                        const FastShadeFrame& frame, std::vector<Eigen::Vector3f>& rgb, Threading threading) const {
  const std::size_t bones = model_->character.bones.size(), F = model_->input_count();
  s.mats.resize(bones * 12);
  s.crowd_inputs.resize(F);
  prepare_character(s, pose, features, s.crowd_inputs.data(), s.mats.data(), SIZE_MAX, nullptr, threading);
  rgb.resize(n_);
  s.jobs.assign(1, fast::CharacterJob{.mats = s.mats.data(), .inputs = s.crowd_inputs.data(),
                                      .rgb = reinterpret_cast<float*>(rgb.data())});
  run_blocks(s.jobs, frame, threading);
}

void ShadeTables::shade_skinned(const SkinnedMesh& mesh, std::span<const float> inputs, const FastShadeFrame& frame,
                                std::vector<Eigen::Vector3f>& rgb, Threading threading) const {
  if (mesh.count != n_) fail("shade: skinned mesh has the wrong vertex count");
  if (inputs.size() != model_->input_count()) fail("shade: step-1 inputs of the wrong length");
  rgb.resize(n_);
  const fast::CharacterJob job{.mesh = &mesh, .inputs = inputs.data(), .rgb = reinterpret_cast<float*>(rgb.data())};
  run_blocks(std::span<const fast::CharacterJob>(&job, 1), frame, threading);
}

void ShadeTables::shade_params(const SkinnedMesh& mesh, std::span<const float> params, const FastShadeFrame& frame,
                               std::vector<Eigen::Vector3f>& rgb, Threading threading) const {
  if (mesh.count != n_) fail("shade: skinned mesh has the wrong vertex count");
  if (params.size() != n_ * std::size_t(model_->params_per_vertex)) fail("shade: lobe parameters of the wrong length");
  rgb.resize(n_);
  const fast::CharacterJob job{.mesh = &mesh, .params = params.data(), .rgb = reinterpret_cast<float*>(rgb.data())};
  run_blocks(std::span<const fast::CharacterJob>(&job, 1), frame, threading);
}

void ShadeTables::shade_crowd(ShadeScratch& s, std::span<const Pose> poses, std::span<const std::vector<double>> features,
                              const FastShadeFrame& frame, std::vector<std::vector<Eigen::Vector3f>>& rgb,
                              Threading threading) const {
  const std::size_t K = poses.size();
  if (K == 0) fail("shade: empty crowd");
  if (!features.empty() && features.size() != K)
    fail("shade: crowd of " + std::to_string(K) + " poses with " + std::to_string(features.size()) +
                 " feature vectors");
  const std::size_t bones = model_->character.bones.size(), F = model_->input_count();
  s.crowd_inputs.resize(K * F);
  s.mats.resize(K * bones * 12);
  rgb.resize(K);
  s.jobs.resize(K);
  for (std::size_t k = 0; k < K; ++k) {
    rgb[k].resize(n_);
    s.jobs[k] = fast::CharacterJob{.mats = s.mats.data() + k * bones * 12, .inputs = s.crowd_inputs.data() + k * F,
                                   .rgb = reinterpret_cast<float*>(rgb[k].data())};
  }
  // The characters' features, pose code and bone matrices on the frame's threads (a pose-code
  // MLP is ~12 us per character: serial, a fifth of a 2-thread crowd frame), T equal ranges, each
  // with its own workspace; the first bad character's error is the one reported, as when serial.
  // At least two characters per range, at most 64 ranges.
  const std::size_t T = threading == Threading::parallel ? std::min<std::size_t>(ranges_for(K, 2), 64) : 1;
  if (s.helpers.size() < T - 1) s.helpers.resize(T - 1);
  // A pose code runs in batches of characters (PoseCode::evaluate_batch: bit for bit shade()'s).
  const std::size_t X = model_->feature_count();
  const bool code = model_->is_pose_code();
  if (code) s.crowd_features.resize(K * X);
  const auto prepare_range = [&](std::size_t t) {
    ShadeScratch& w = t == 0 ? s : s.helpers[t - 1];
    const std::size_t k0 = K * t / T, k1 = K * (t + 1) / T;
    for (std::size_t k = k0; k < k1; ++k) {
      const std::span<const double> x = features.empty() ? std::span<const double>() : std::span<const double>(features[k]);
      prepare_character(w, poses[k], x, s.crowd_inputs.data() + k * F, s.mats.data() + k * bones * 12, k,
                        code ? s.crowd_features.data() + k * X : nullptr);
    }
    if (!code) return;
    constexpr std::size_t kBatch = 32;
    for (std::size_t b = k0; b < k1; b += kBatch) {
      const std::size_t m = std::min(kBatch, k1 - b);
      const float* xs[kBatch];
      float* us[kBatch];
      for (std::size_t c = 0; c < m; ++c) xs[c] = s.crowd_features.data() + (b + c) * X, us[c] = s.crowd_inputs.data() + (b + c) * F;
      model_->code.evaluate_batch(xs, us, m, w.inputs.code, isa_);
      for (std::size_t c = 0; c < m; ++c) us[c][F - 1] = 1.0f;  // the constant input (PoseModel::inputs)
    }
  };
  if (T == 1) {
    prepare_range(0);
  } else {
    std::exception_ptr error[64];
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, T, 1),
        [&](const tbb::blocked_range<std::size_t>& r) {
          for (std::size_t t = r.begin(); t != r.end(); ++t) {
            try {
              prepare_range(t);
            } catch (...) {
              error[t] = std::current_exception();
            }
          }
        },
        tbb::static_partitioner());
    for (std::size_t t = 0; t < T; ++t)
      if (error[t]) std::rethrow_exception(error[t]);
  }
  s.crowd_inputs_t.resize(F * K);  // [j][k], for step 1's row weights (run_blocks)
  for (std::size_t k = 0; k < K; ++k)
    for (std::size_t j = 0; j < F; ++j) s.crowd_inputs_t[j * K + k] = s.crowd_inputs[k * F + j];
  run_blocks(s.jobs, frame, threading, &s);
}

void ShadeTables::run_blocks(std::span<const fast::CharacterJob> jobs, const FastShadeFrame& frame,
                             Threading threading, ShadeScratch* crowd) const {
  const bool given_params = jobs[0].params != nullptr;
  // The lit modes (FastLitFrame): the residual's SH through steps 2-5, the lit terms after step 5
  // (sh: the map's SH, nothing else). Built on the stack: nothing allocated.
  FastShadeFrame f = frame;
  fast::LitConsts lit;
  const fast::LitConsts* litp = nullptr;
  if (frame.lit != nullptr) {
    if (frame.lit->env == nullptr) fail("fast lit shading: no lit environment");
    if (frame.lit->mode == LightingMode::sh) {
      f.lighting = frame.lit->env->sh;
    } else {
      lit = fast::make_lit_consts(frame, n_, jobs.size());
      f.lighting = frame.lit->env->residual_sh;
      litp = &lit;
    }
  }
  // Given parameters are in the model's own form (SH coefficients for SH targets).
  fast::FrameConsts consts =
      fast::make_consts(*model_, f, zonal_rows_ && !given_params ? fast::ShRows::zonal : fast::ShRows::visibility);
  if (litp != nullptr && lit.hybrid) consts.translucent = false;  // hybrid's back is τ P(-n)
  fast::BlockJob job;
  job.c = &consts;
  job.z = &fast::zonal_tables();
  job.skin = skin_.get();
  job.rows = *rows_;
  job.n = n_;
  job.chars = jobs.data();
  job.K = jobs.size();
  job.lit = litp;
  const fast::Kernels& k = kernels_of(kernels_);
  const std::size_t blocks = (n_ + W - 1) / W;
  // A crowd's step 1 (K > 1 characters with inputs): per range a workspace for a block's rows as
  // float and its row weights, from the inputs transposed (shade_kernels.hpp).
  float* work = nullptr;
  std::size_t work_floats = 0;
  if (jobs.size() > 1 && jobs[0].inputs != nullptr) {
    if (crowd == nullptr || crowd->crowd_inputs_t.size() != jobs.size() * model_->input_count())
      fail(ErrorKind::internal, "shade", "a crowd without its transposed inputs");
    job.inputs_t = crowd->crowd_inputs_t.data();
    job.inputs_kj = crowd->crowd_inputs.data();
    job.F = model_->input_count();
    job.tiles = k.isa == Isa::amx;
    const std::size_t d = std::size_t(model_->params_per_vertex), K = jobs.size();
    work_floats = max_block_rows_ * (d * W + K);
    if (k.isa == Isa::amx)  // the tile operands (crowd_tiles.hpp), as 32-bit pairs
      work_floats = std::max(work_floats, fast::tiles::padded(max_block_rows_) * (d * W + fast::tiles::padded(K)));
    work_floats = (work_floats + W - 1) / W * W;
    const std::size_t need = fast::block_range_count(blocks, threading) * work_floats + W;
    if (crowd->crowd_rows.size() < need) crowd->crowd_rows.resize(need);
    work = crowd->crowd_rows.data();
    work += (W - (reinterpret_cast<std::uintptr_t>(work) / sizeof(float)) % W) % W;  // 64-byte aligned
  }
  fast::for_block_ranges(blocks, threading, [&](std::size_t t, std::size_t b0, std::size_t b1) {
    k.shade_blocks(job, work != nullptr ? work + t * work_floats : nullptr, b0, b1);
  });
}

}  // namespace zhskin
