// The pose code g (pose_code.hpp, METHOD.md §4): evaluation and its file form.
#include "zhskin/runtime/pose_code.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "zhskin/runtime/error.hpp"

namespace zhskin {
namespace {

bool finite(const std::vector<float>& v) {
  return std::all_of(v.begin(), v.end(), [](float x) { return std::isfinite(x); });
}

// tanh in float to 2.5 ulp, branch-free so that a loop over a layer's outputs vectorises (glibc's
// tanhf is a scalar call, most of an MLP evaluation's time): odd Taylor series to x¹¹ for |x| < 0.3
// (truncation < 1e-9 relative), else 1 - 2/(e^{2|x|} + 1) with e^y = 2^k e^r, |r| <= ln2/2, by a
// degree-7 Taylor polynomial; |x| >= 9 gives ±(1 - 2^-24).
inline float tanh_float(float x) {
  // Branch- and compare-free (integer masks: -ftrapping-math keeps floating-point compares and
  // the selects they feed out of vectorised loops): |x| clamped to 9 by its bits (integer order
  // is float order for non-negative floats).
  const std::int32_t ix = std::bit_cast<std::int32_t>(x) & 0x7fffffff;
  const std::int32_t nine = std::bit_cast<std::int32_t>(9.0f);
  const std::int32_t small = -std::int32_t(ix < std::bit_cast<std::int32_t>(0.3f));  // all ones below 0.3
  const float ax = std::bit_cast<float>(ix < nine ? ix : nine);
  const float x2 = ax * ax;
  const float series =
      ax + ax * x2 *
               (-1.0f / 3 + x2 * (2.0f / 15 + x2 * (-17.0f / 315 + x2 * (62.0f / 2835 + x2 * (-1382.0f / 155925)))));
  const float y = 2 * ax;
  const float m = y * 1.44269504088896341f + 12582912.0f;  // 1.5·2^23: k = round(y log2 e) in its low bits
  const float k = m - 12582912.0f;
  const float r = (y - k * 0.693145751953125f) - k * 1.42860682030941723e-06f;
  const float p =
      1 + r * (1 + r * (0.5f + r * (1.0f / 6 + r * (1.0f / 24 + r * (1.0f / 120 + r * (1.0f / 720 + r * (1.0f / 5040)))))));
  const float two_k = std::bit_cast<float>((std::bit_cast<std::int32_t>(m) - 0x4B400000 + 127) << 23);
  const float big = 1 - 2 / (p * two_k + 1);
  const std::int32_t t = (std::bit_cast<std::int32_t>(series) & small) | (std::bit_cast<std::int32_t>(big) & ~small);
  return std::bit_cast<float>(t | (std::bit_cast<std::int32_t>(x) & std::int32_t(0x80000000u)));
}

// Layer products in blocks of R weight rows × C characters (GCC/Clang vector extensions, 8
// floats: AVX2 registers at the x86-64-v3 baseline). Every (row, character) value is one chain:
// lane-wise FMAs over the 8-input chunks in order, then the lanes summed in a fixed tree, then
// the tail inputs in order. Any R, C gives the same bits, so a character evaluated alone
// (R = 8, C = 1) gets exactly what it gets in a batch (R = 4, C = 2); each weight load serves C
// characters and each input load R rows.
using V8 = float __attribute__((vector_size(32)));
inline V8 load8(const float* p) {
  V8 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
inline float lane_sum(V8 v) {
  const float a0 = v[0] + v[4], a1 = v[1] + v[5], a2 = v[2] + v[6], a3 = v[3] + v[7];
  return (a0 + a2) + (a1 + a3);
}
template <int R, int C>
void dot_block(const float* w, std::size_t in, const float* const* h, float* const* y, int o) {
  V8 acc[R][C];
  for (int r = 0; r < R; ++r)
    for (int c = 0; c < C; ++c) acc[r][c] = V8{};
  std::size_t i = 0;
  for (; i + 8 <= in; i += 8) {
    V8 hv[C];
    for (int c = 0; c < C; ++c) hv[c] = load8(h[c] + i);
    for (int r = 0; r < R; ++r) {
      const V8 wv = load8(w + std::size_t(r) * in + i);
      for (int c = 0; c < C; ++c) acc[r][c] += wv * hv[c];
    }
  }
  for (int r = 0; r < R; ++r)
    for (int c = 0; c < C; ++c) {
      float s = lane_sum(acc[r][c]);
      for (std::size_t t = i; t < in; ++t) s += w[std::size_t(r) * in + t] * h[c][t];
      y[c][o + r] = s;
    }
}
// Rows [o, o + R) of W (row-major out × in) times the n characters' h: pairs of characters,
// then a single one, while the R rows (R·in floats) stay in L1.
template <int R>
[[gnu::noinline]] void dot_rows(const float* W, int o, std::size_t in, const float* const* h, float* const* y,
                                std::size_t n) {
  const float* w = W + std::size_t(o) * in;
  std::size_t c = 0;
  for (; c + 3 <= n; c += 3) dot_block<R, 3>(w, in, h + c, y + c, o);
  if (c + 2 == n) dot_block<R, 2>(w, in, h + c, y + c, o);
  else if (c < n) dot_block<R, 1>(w, in, h + c, y + c, o);
}
[[gnu::noinline]] void tanh_all(float* y, int n) {
#pragma omp simd
  for (int o = 0; o < n; ++o) y[o] = tanh_float(y[o]);
}

// y_c = W h_c + b for one layer (W row-major out × in) and the n characters c, then tanh when
// `hidden`: one character in blocks of 8 rows, a batch in blocks of 4 rows, each serving the
// characters two at a time (the same bits either way: dot_block).
void apply_layer(const PoseCode::Layer& L, const float* const* h, float* const* y, std::size_t n, bool hidden) {
  const std::size_t in = std::size_t(L.in);
  int o = 0;
  if (n == 1)
    for (; o + 8 <= L.out; o += 8) dot_rows<8>(L.weights.data(), o, in, h, y, n);
  for (; o + 4 <= L.out; o += 4) dot_rows<4>(L.weights.data(), o, in, h, y, n);
  for (; o < L.out; ++o) dot_rows<1>(L.weights.data(), o, in, h, y, n);
  for (std::size_t c = 0; c < n; ++c) {
    for (int q = 0; q < L.out; ++q) y[c][q] += L.bias[q];
    if (hidden) tanh_all(y[c], L.out);
  }
}

}  // namespace

void PoseCode::validate(const std::string& what) const {
  if (empty()) return;
  if (inputs < 0 || outputs < 0 || outputs > 4096) fail(what, "pose code sizes out of range");
  if (shift.size() != std::size_t(inputs) || scale.size() != std::size_t(inputs) ||
      out_scale.size() != std::size_t(outputs))
    fail(what, "pose code standardisation has the wrong size");
  if (!finite(shift) || !finite(scale) || !finite(out_scale)) fail(what, "pose code standardisation is not finite");
  if (kind == Kind::mlp) {
    if (layers.empty()) fail(what, "pose code MLP has no layers");
    int width = inputs;
    for (const Layer& L : layers) {
      if (L.in != width || L.out < 1 || L.out > 65536) fail(what, "pose code MLP layer sizes do not chain");
      if (L.weights.size() != std::size_t(L.in) * L.out || L.bias.size() != std::size_t(L.out))
        fail(what, "pose code MLP layer has the wrong number of weights");
      if (!finite(L.weights) || !finite(L.bias)) fail(what, "pose code MLP weights are not finite");
      width = L.out;
    }
    if (width != outputs) fail(what, "pose code MLP's last layer does not give K values");
  } else if (kind == Kind::kernel) {
    const std::size_t m = centre_count();
    if (m == 0 || centres.size() != m * inputs || alpha.size() != m * outputs)
      fail(what, "pose code kernel centres and weights disagree");
    if (!finite(centres) || !finite(alpha) || !(inv_two_width2 > 0) || !std::isfinite(inv_two_width2))
      fail(what, "pose code kernel is not finite");
  } else {
    fail(what, "unknown pose code kind");
  }
}

std::size_t PoseCode::scratch_size() const {
  std::size_t widest = std::size_t(inputs);
  for (const Layer& L : layers) widest = std::max(widest, std::size_t(L.out));
  return 2 * widest + centre_count();
}

void PoseCode::evaluate(const float* x, float* out, std::vector<float>& scratch) const {
  evaluate_batch(&x, &out, 1, scratch);
}

void PoseCode::evaluate_batch(const float* const* x, float* const* out, std::size_t n, std::vector<float>& scratch) const {
  if (kind != Kind::mlp || n == 1) {
    for (std::size_t c = 0; c < n; ++c) evaluate_one(x[c], out[c], scratch);
    return;
  }
  constexpr std::size_t kBatch = 8;  // characters per pass over the weights
  const std::size_t width = scratch_size() / 2;
  if (scratch.size() < 2 * kBatch * width) scratch.resize(2 * kBatch * width);
  for (std::size_t c0 = 0; c0 < n; c0 += kBatch) {
    const std::size_t m = std::min(kBatch, n - c0);
    float* a[kBatch];
    float* b[kBatch];
    for (std::size_t c = 0; c < m; ++c) {
      a[c] = scratch.data() + 2 * c * width, b[c] = a[c] + width;
      for (int i = 0; i < inputs; ++i) a[c][i] = (x[c0 + c][i] - shift[i]) * scale[i];  // z
    }
    for (std::size_t l = 0; l < layers.size(); ++l) {
      const bool hidden = l + 1 < layers.size();
      apply_layer(layers[l], a, hidden ? b : out + c0, m, hidden);
      std::swap(a, b);
    }
    for (std::size_t c = 0; c < m; ++c)
      for (int o = 0; o < outputs; ++o) out[c0 + c][o] *= out_scale[o];
  }
}

void PoseCode::evaluate_one(const float* x, float* out, std::vector<float>& scratch) const {
  if (scratch.size() < scratch_size()) scratch.resize(scratch_size());
  const std::size_t half = (scratch.size() - centre_count()) / 2;
  float* a = scratch.data();
  float* b = a + half;
  for (int i = 0; i < inputs; ++i) a[i] = (x[i] - shift[i]) * scale[i];  // z
  if (kind == Kind::mlp) {
    for (std::size_t l = 0; l < layers.size(); ++l) {
      const bool hidden = l + 1 < layers.size();
      float* y = hidden ? b : out;
      apply_layer(layers[l], &a, &y, 1, hidden);
      std::swap(a, b);
    }
  } else {
    const std::size_t m = centre_count();
    float* k = scratch.data() + 2 * half;
    for (std::size_t c = 0; c < m; ++c) {  // k_c = exp(-||z - c||² / (2 w²))
      const float* centre = &centres[c * inputs];
      float d2 = 0;
#pragma omp simd reduction(+ : d2)
      for (int i = 0; i < inputs; ++i) d2 += (a[i] - centre[i]) * (a[i] - centre[i]);
      k[c] = std::exp(-d2 * inv_two_width2);
    }
    for (int o = 0; o < outputs; ++o) out[o] = 0;
    for (std::size_t c = 0; c < m; ++c)
      for (int o = 0; o < outputs; ++o) out[o] += k[c] * alpha[c * outputs + o];
  }
  for (int o = 0; o < outputs; ++o) out[o] *= out_scale[o];
}

double PoseCode::multiply_adds() const {
  double n = inputs + outputs;
  for (const Layer& L : layers) n += double(L.in) * L.out;
  return n + double(centre_count()) * (inputs + outputs);
}

std::size_t PoseCode::parameter_count() const {
  std::size_t n = shift.size() + scale.size() + out_scale.size() + centres.size() + alpha.size();
  for (const Layer& L : layers) n += L.weights.size() + L.bias.size();
  return n;
}

void write_pose_code(BinaryWriter& w, const PoseCode& c) {
  w.put<std::int32_t>(c.outputs);
  if (c.empty()) return;
  w.put<std::int32_t>(static_cast<std::int32_t>(c.kind));
  w.put_vector(c.shift);
  w.put_vector(c.scale);
  w.put_vector(c.out_scale);
  w.put<std::uint32_t>(static_cast<std::uint32_t>(c.layers.size()));
  for (const PoseCode::Layer& L : c.layers) {
    w.put<std::int32_t>(L.in);
    w.put<std::int32_t>(L.out);
    w.put_vector(L.weights);
    w.put_vector(L.bias);
  }
  w.put_vector(c.centres);
  w.put_vector(c.alpha);
  w.put(c.inv_two_width2);
}

PoseCode read_pose_code(BinaryReader& r, int inputs) {
  PoseCode c;
  c.outputs = r.get<std::int32_t>();
  if (c.outputs < 0 || c.outputs > 4096) r.corrupt("pose code size out of range");
  if (c.empty()) return c;
  c.inputs = inputs;
  const auto kind = r.get<std::int32_t>();
  if (kind != 1 && kind != 2) r.corrupt("unknown pose code kind " + std::to_string(kind));
  c.kind = static_cast<PoseCode::Kind>(kind);
  c.shift = r.get_vector<float>(std::size_t(inputs));
  c.scale = r.get_vector<float>(std::size_t(inputs));
  c.out_scale = r.get_vector<float>(std::size_t(c.outputs));
  const auto n_layers = r.get<std::uint32_t>();
  if (n_layers > 64) r.corrupt("absurd pose code layer count");
  for (std::uint32_t l = 0; l < n_layers; ++l) {
    PoseCode::Layer L;
    L.in = r.get<std::int32_t>();
    L.out = r.get<std::int32_t>();
    if (L.in < 1 || L.out < 1 || L.in > 65536 || L.out > 65536) r.corrupt("pose code layer size out of range");
    L.weights = r.get_vector<float>(std::size_t(L.in) * std::size_t(L.out));
    L.bias = r.get_vector<float>(std::size_t(L.out));
    c.layers.push_back(std::move(L));
  }
  c.centres = r.get_vector<float>();
  c.alpha = r.get_vector<float>();
  c.inv_two_width2 = r.get<float>();
  try {
    c.validate("pose code");
  } catch (const Error& e) {
    r.corrupt(e.what());
  }
  return c;
}

}  // namespace zhskin
