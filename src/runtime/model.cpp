// The pose model: synthesis (METHOD.md §5 step 1) and the model file.
#include "zhskin/runtime/model.hpp"

#include "zhskin/runtime/sh_axes.hpp"

#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin {

const char* model_target_name(ModelTarget t) { return t == ModelTarget::sh ? "sh" : "lobes"; }

const char* PoseModel::kind_name() const { return is_pose_code() ? "pose-code" : "linear"; }

void PoseModel::validate(const std::string& what) const {
  character.validate(what + ": character");
  const std::size_t nv = vertex_count(), nf = feature_count(), nu = input_count();
  if (target == ModelTarget::sh) {
    if (params_per_vertex != kShCoeffs) fail(ErrorKind::bad_argument, what, "an SH model has 16 parameters per vertex");
  } else {
    if (target != ModelTarget::lobes) fail(ErrorKind::bad_argument, what, "unknown model target");
    if (lobes < 1 || lobes > kZhMaxLobes) fail(ErrorKind::bad_argument, what, "lobe count " + std::to_string(lobes) + " is not 1..3");
    if (params_per_vertex != zh_param_count(lobes, encoding)) fail(ErrorKind::bad_argument, what, "parameter count disagrees with lobes");
  }
  if (is_pose_code()) {
    code.validate(what);
    if (std::size_t(code.inputs) + 1 != nf) fail(ErrorKind::bad_argument, what, "the pose code's inputs disagree with the pose features");
  }
  for (int j : feature_spec.joints)
    if (j < 0 || std::size_t(j) >= character.joints.size()) fail(ErrorKind::bad_argument, what, "feature joint out of range");
  if (feature_offsets.size() != nv + 1 || feature_offsets[0] != 0) fail(ErrorKind::bad_argument, what, "feature offsets have the wrong size");
  for (std::size_t p = 0; p < nv; ++p)
    if (feature_offsets[p + 1] < feature_offsets[p]) fail(ErrorKind::bad_argument, what, "feature offsets are not ascending");
  if (feature_index.size() != feature_offsets[nv]) fail(ErrorKind::bad_argument, what, "feature index count disagrees with offsets");
  for (auto j : feature_index)
    if (j >= nu) fail(ErrorKind::bad_argument, what, "input index out of range");
  if (coefficients.size() != std::size_t(feature_offsets[nv]) * params_per_vertex)
    fail(ErrorKind::bad_argument, what, "coefficient count disagrees with offsets");
  for (float c : coefficients)
    if (!std::isfinite(c)) fail(ErrorKind::bad_argument, what, "non-finite coefficient");
  if (storage == CoefficientStorage::i8) {
    if (coefficient_scales.size() != block_row_layout(*this, kI8Block).inputs.size())
      fail(ErrorKind::bad_argument, what, "i8 coefficient scales disagree with the vertex blocks' inputs");
    for (float c : coefficient_scales)
      if (!std::isfinite(c) || c < 0) fail(ErrorKind::bad_argument, what, "i8 coefficient scale negative or not finite");
  } else if (!coefficient_scales.empty()) {
    fail(ErrorKind::bad_argument, what, "coefficient scales without i8 storage");
  }
  if (feature_lo.size() != feature_hi.size() || (!feature_lo.empty() && feature_lo.size() != nf))
    fail(ErrorKind::bad_argument, what, "feature range has the wrong size");
  for (std::size_t j = 0; j < feature_lo.size(); ++j)
    if (!(feature_lo[j] <= feature_hi[j]) || !std::isfinite(feature_lo[j]) || !std::isfinite(feature_hi[j]))
      fail(ErrorKind::bad_argument, what, "feature range " + std::to_string(j) + " is empty or not finite");
}

namespace {

std::uint16_t to_half(float v) { return static_cast<std::uint16_t>(_cvtss_sh(v, _MM_FROUND_TO_NEAREST_INT)); }
float from_half(std::uint16_t h) { return _cvtsh_ss(h); }

constexpr int kMaxRowParams = 3 * 7;  // d <= 21

// The fast path's form of a coefficient row (sh_axes.hpp) and back: SH targets as zonal rows.
void to_fast_form(const PoseModel& m, const double* v, double* z) {
  if (m.target == ModelTarget::sh) sh_row_to_zonal(v, z);
  else std::copy_n(v, m.params_per_vertex, z);
}
void from_fast_form(const PoseModel& m, const double* z, double* v) {
  if (m.target == ModelTarget::sh) zonal_row_to_sh(z, v);
  else std::copy_n(z, m.params_per_vertex, v);
}

// Coefficient row r in the fast path's form.
void fast_form_row(const PoseModel& m, std::size_t r, double* z) {
  double v[kMaxRowParams];
  for (int k = 0; k < m.params_per_vertex; ++k) v[k] = m.coefficients[r * m.params_per_vertex + k];
  to_fast_form(m, v, z);
}

// Row r's coefficients from its int8 values and scale: the SH (or parameters) of q·s.
void dequantize_row(PoseModel& m, std::size_t r, const std::int8_t* q, float s) {
  const int d = m.params_per_vertex;
  double z[kMaxRowParams], v[kMaxRowParams];
  for (int k = 0; k < d; ++k) z[k] = double(q[k]) * double(s);
  from_fast_form(m, z, v);
  for (int k = 0; k < d; ++k) m.coefficients[r * d + k] = float(v[k]);
}

}  // namespace

const char* coefficient_storage_name(CoefficientStorage s) {
  switch (s) {
    case CoefficientStorage::f32: return "f32";
    case CoefficientStorage::f16: return "f16";
    case CoefficientStorage::i8: return "i8";
  }
  return "?";
}

CoefficientStorage parse_coefficient_storage(const std::string& name) {
  for (CoefficientStorage s : {CoefficientStorage::f32, CoefficientStorage::f16, CoefficientStorage::i8})
    if (name == coefficient_storage_name(s)) return s;
  fail("coefficient storage '" + name + "': expected f32, f16 or i8");
}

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

namespace {

// The scales i8 storage chooses: max |value| / 127 over each block row, in the fast path's form.
std::vector<float> chosen_i8_scales(const PoseModel& model, const BlockRowLayout& L) {
  const int d = model.params_per_vertex;
  std::vector<double> m(L.inputs.size(), 0.0);
  for (std::size_t r = 0; r < L.row_of.size(); ++r) {
    double z[kMaxRowParams];
    fast_form_row(model, r, z);
    for (int k = 0; k < d; ++k) m[L.row_of[r]] = std::max(m[L.row_of[r]], std::abs(z[k]));
  }
  std::vector<float> s(m.size());
  for (std::size_t i = 0; i < m.size(); ++i) s[i] = float(m[i] / 127.0);
  return s;
}

}  // namespace

std::vector<float> PoseModel::i8_scales(const BlockRowLayout& L) const {
  return storage == CoefficientStorage::i8 ? coefficient_scales : chosen_i8_scales(*this, L);
}

void PoseModel::i8_row(std::size_t r, float s, std::int8_t* q) const {
  double z[kMaxRowParams];
  fast_form_row(*this, r, z);
  for (int k = 0; k < params_per_vertex; ++k) q[k] = s > 0 ? std::int8_t(std::clamp(std::lround(z[k] / s), -127l, 127l)) : 0;
}

void PoseModel::round_coefficients_to_storage() {
  if (storage == CoefficientStorage::f16)
    for (float& c : coefficients) c = from_half(to_half(c));
  if (storage != CoefficientStorage::i8) {
    coefficient_scales.clear();
    return;
  }
  const BlockRowLayout L = block_row_layout(*this, kI8Block);
  coefficient_scales = chosen_i8_scales(*this, L);
  std::int8_t q[kMaxRowParams];
  for (std::size_t r = 0; r < L.row_of.size(); ++r) {
    const float s = coefficient_scales[L.row_of[r]];
    i8_row(r, s, q);
    dequantize_row(*this, r, q, s);
  }
}

void PoseModel::clamp_features(float* f) const {
  for (std::size_t j = 0; j < feature_lo.size(); ++j) f[j] = std::clamp(f[j], feature_lo[j], feature_hi[j]);
}

void PoseModel::inputs(const float* x, float* u, std::vector<float>& scratch) const {
  if (!is_pose_code()) {
    std::copy_n(x, feature_count(), u);
    return;
  }
  code.evaluate(x, u, scratch);  // g(x), then the constant input
  u[code.outputs] = 1.0f;
}

void PoseModel::synthesize_unchecked(const float* f, float* params) const {
  const int d = params_per_vertex;
  const std::size_t nv = vertex_count();
  for (std::size_t p = 0; p < nv; ++p) {
    float acc[3 * 7] = {};
    const std::uint32_t b = feature_offsets[p], e = feature_offsets[p + 1];
    for (std::uint32_t r = b; r < e; ++r) {
      const float fj = f[feature_index[r]];
      const float* x = &coefficients[std::size_t(r) * d];
      for (int k = 0; k < d; ++k) acc[k] += fj * x[k];
    }
    std::memcpy(params + p * d, acc, sizeof(float) * d);
  }
}

void PoseModel::synthesize(const std::vector<double>& features, std::vector<float>& params) const {
  if (features.size() != feature_count())
    throw Error("model: feature vector has " + std::to_string(features.size()) + " values, the model expects " +
                std::to_string(feature_count()));
  std::vector<float> f(features.size());
  for (std::size_t j = 0; j < f.size(); ++j) {
    if (!std::isfinite(features[j])) throw Error("model: feature " + std::to_string(j) + " is not finite");
    f[j] = float(features[j]);
  }
  clamp_features(f.data());
  std::vector<float> u(input_count()), scratch;
  inputs(f.data(), u.data(), scratch);
  params.resize(vertex_count() * params_per_vertex);
  synthesize_unchecked(u.data(), params.data());
}

void PoseModel::synthesize_lobes(const std::vector<double>& features, std::vector<ZhLobeF>& lobes_out) const {
  if (target != ModelTarget::lobes) fail("model: an SH model has no lobes");
  std::vector<float> params;
  synthesize(features, params);
  lobes_out.resize(vertex_count() * lobes);
  for (std::size_t p = 0; p < vertex_count(); ++p)
    zh_decode(&params[p * params_per_vertex], lobes, encoding, &lobes_out[p * lobes]);
}

void PoseModel::synthesize_sh(const std::vector<double>& features, std::vector<float>& sh) const {
  if (target == ModelTarget::sh) return synthesize(features, sh);
  std::vector<ZhLobeF> l;
  synthesize_lobes(features, l);
  sh.resize(vertex_count() * kShCoeffs);
  for (std::size_t p = 0; p < vertex_count(); ++p) zh_to_sh(&l[p * lobes], lobes, &sh[p * kShCoeffs]);
}

std::uint64_t save_model(const std::string& path, const PoseModel& m) {
  m.validate(path);
  BinaryWriter w;
  w.put_header(kModelMagic, kModelVersion);
  write_character(w, m.character);
  std::vector<std::int32_t> joints(m.feature_spec.joints.begin(), m.feature_spec.joints.end());
  w.put_vector(joints);
  w.put<std::int32_t>(static_cast<std::int32_t>(m.feature_spec.encoding));
  w.put<std::int32_t>(m.lobes);
  w.put<std::int32_t>(static_cast<std::int32_t>(m.encoding));
  w.put<std::int32_t>(m.params_per_vertex);
  w.put_vector(m.feature_offsets);
  w.put_vector(m.feature_index);
  w.put<std::int32_t>(static_cast<std::int32_t>(m.storage));  // version 4
  if (m.storage == CoefficientStorage::f16) {  // version 4: the halves in place of the floats
    std::vector<std::uint16_t> halves(m.coefficients.size());
    for (std::size_t i = 0; i < halves.size(); ++i) halves[i] = to_half(m.coefficients[i]);
    w.put_vector(halves);
  } else if (m.storage == CoefficientStorage::i8) {  // version 5: int8 values, a scale per row
    const std::size_t d = std::size_t(m.params_per_vertex);
    const BlockRowLayout L = block_row_layout(m, kI8Block);
    std::vector<std::int8_t> q(m.coefficients.size());
    for (std::size_t r = 0; r < L.row_of.size(); ++r) m.i8_row(r, m.coefficient_scales[L.row_of[r]], &q[r * d]);
    w.put_vector(q);
    w.put_vector(m.coefficient_scales);
  } else {
    w.put_vector(m.coefficients);
  }
  w.put_string(m.holdout);
  w.put_vector(m.heldout_frames);
  w.put_vector(m.training_frames);
  w.put(m.ridge);
  w.put_string(m.joint_subsets);
  w.put(m.fit_seconds);
  w.put_vector(m.feature_lo);  // version 2
  w.put_vector(m.feature_hi);
  w.put<std::int32_t>(static_cast<std::int32_t>(m.target));  // version 4
  write_pose_code(w, m.code);
  return write_checksummed_file_atomic(path, w);
}

PoseModel load_model(const std::string& path) {
  const std::vector<std::uint8_t> bytes =
      read_checksummed_file(path, kModelMagic, "zhskin model file", 1, kModelVersion);
  std::uint32_t version = 0;
  std::memcpy(&version, bytes.data() + 8, 4);
  BinaryReader b = open_checksummed_body(bytes, path);
  PoseModel m;
  m.character = read_character(b);
  for (auto j : b.get_vector<std::int32_t>(m.character.joints.size())) m.feature_spec.joints.push_back(j);
  const auto fenc = b.get<std::int32_t>();
  if (fenc < 0 || fenc > (version >= 3 ? 3 : 2)) b.corrupt("unknown feature encoding");  // geometric: v3
  m.feature_spec.encoding = static_cast<FeatureEncoding>(fenc);
  m.lobes = b.get<std::int32_t>();
  const auto enc = b.get<std::int32_t>();
  if (enc < 0 || enc > 2) b.corrupt("unknown lobe encoding");
  m.encoding = static_cast<ZhAxisEncoding>(enc);
  m.params_per_vertex = b.get<std::int32_t>();
  if (m.lobes < 0 || m.lobes > kZhMaxLobes || (version < 4 && m.lobes < 1)) b.corrupt("lobe count is not 1..3");
  m.feature_offsets = b.get_vector<std::uint32_t>(m.character.vertex_count() + 1);
  m.feature_index = b.get_vector<std::uint16_t>();
  if (version >= 4) {
    const auto storage = b.get<std::int32_t>();
    if (storage < 0 || storage > (version >= 5 ? 2 : 1)) b.corrupt("unknown coefficient storage " + std::to_string(storage));
    m.storage = static_cast<CoefficientStorage>(storage);
  }
  std::vector<std::int8_t> quantized;  // i8: made floats once the target is known
  if (m.storage == CoefficientStorage::f16) {
    const std::vector<std::uint16_t> halves = b.get_vector<std::uint16_t>();
    m.coefficients.resize(halves.size());
    for (std::size_t i = 0; i < halves.size(); ++i) m.coefficients[i] = from_half(halves[i]);
  } else if (m.storage == CoefficientStorage::i8) {
    quantized = b.get_vector<std::int8_t>();
    m.coefficient_scales = b.get_vector<float>();
    for (const std::int8_t q : quantized)
      if (q < -127) b.corrupt("i8 coefficient out of range");
    m.coefficients.assign(quantized.size(), 0.0f);  // made from q and s once validate has checked the sizes
  } else {
    m.coefficients = b.get_vector<float>();
  }
  m.holdout = b.get_string(4096);
  m.heldout_frames = b.get_vector<std::uint32_t>();
  m.training_frames = b.get_vector<std::uint32_t>();
  m.ridge = b.get<double>();
  m.joint_subsets = b.get_string(4096);
  m.fit_seconds = b.get<double>();
  if (version >= 2) {
    m.feature_lo = b.get_vector<float>(m.feature_spec.size());
    m.feature_hi = b.get_vector<float>(m.feature_spec.size());
  }
  if (version >= 4) {
    const auto target = b.get<std::int32_t>();
    if (target != 0 && target != 1) b.corrupt("unknown model target " + std::to_string(target));
    m.target = static_cast<ModelTarget>(target);
    m.code = read_pose_code(b, int(m.feature_spec.size()) - 1);
  }
  if (b.remaining() != 0) b.corrupt("trailing bytes");
  try {
    m.validate("model");
  } catch (const Error& e) {
    b.corrupt(e.what());
  }
  if (m.storage == CoefficientStorage::i8) {  // sizes, offsets, indices and scales validated above
    const std::size_t d = std::size_t(m.params_per_vertex);
    const BlockRowLayout L = block_row_layout(m, kI8Block);
    for (std::size_t r = 0; r < L.row_of.size(); ++r)
      dequantize_row(m, r, &quantized[r * d], m.coefficient_scales[L.row_of[r]]);
  }
  return m;
}

std::uint64_t model_file_bytes(const std::string& path) {
  std::error_code ec;
  const auto n = std::filesystem::file_size(path, ec);
  if (ec) fail(ErrorKind::io, path, "cannot stat: " + ec.message());
  return n;
}

}  // namespace zhskin
