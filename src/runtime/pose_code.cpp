// The pose code g (pose_code.hpp, METHOD.md §4): evaluation and its file form.
#include "zhskin/runtime/pose_code.hpp"

#include <immintrin.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "pose_code_kernels.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/isa.hpp"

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

// Layer products y = W h (METHOD.md §4), W in the layer's in-major form (weights[i·out + o]). Every
// (row, character) value is one chain of FMAs over the inputs in order, starting from zero, so a
// character alone (its outputs across the register lanes, layer_one) and in a batch (characters
// across the lanes, layer_batch_avx2 here and pose_code_kernels.hpp in AVX-512 registers) gets
// the same bits; explicit FMAs everywhere (what a compiler contracts differs between contexts).

// One character: outputs [o, o + 8V), V registers of 8.
template <int V>
void outputs_one(const float* WT, int in, int out, int o, const float* h, float* y) {
  __m256 acc[V];
  for (int v = 0; v < V; ++v) acc[v] = _mm256_setzero_ps();
  for (int i = 0; i < in; ++i) {
    const __m256 hb = _mm256_set1_ps(h[i]);
    const float* w = WT + std::size_t(i) * std::size_t(out) + std::size_t(o);
    for (int v = 0; v < V; ++v) acc[v] = _mm256_fmadd_ps(_mm256_loadu_ps(w + 8 * v), hb, acc[v]);
  }
  for (int v = 0; v < V; ++v) _mm256_storeu_ps(y + o + 8 * v, acc[v]);
}
// Outputs [o0, o1) of the layer (out in all).
void layer_one(const float* WT, int in, int out, const float* h, float* y, int o0, int o1) {
  int o = o0;
  for (; o + 64 <= o1; o += 64) outputs_one<8>(WT, in, out, o, h, y);
  for (; o + 8 <= o1; o += 8) outputs_one<1>(WT, in, out, o, h, y);
  for (; o < o1; ++o) {
    float s = 0;
    for (int i = 0; i < in; ++i) s = __builtin_fmaf(WT[std::size_t(i) * std::size_t(out) + std::size_t(o)], h[i], s);
    y[o] = s;
  }
}

// A batch of 16 characters in AVX2 registers (h [in][16], y [out][16]): R rows from o.
constexpr std::size_t kBatchAvx2 = 16;
template <int R>
void rows_batch(const float* WT, int in, int out, int o, const float* h, float* y) {
  __m256 acc[R][2];
  for (int r = 0; r < R; ++r) acc[r][0] = acc[r][1] = _mm256_setzero_ps();
  for (int i = 0; i < in; ++i) {
    const __m256 h0 = _mm256_load_ps(h + std::size_t(i) * kBatchAvx2), h1 = _mm256_load_ps(h + std::size_t(i) * kBatchAvx2 + 8);
    const float* w = WT + std::size_t(i) * std::size_t(out) + std::size_t(o);
    for (int r = 0; r < R; ++r) {
      const __m256 wb = _mm256_set1_ps(w[r]);
      acc[r][0] = _mm256_fmadd_ps(wb, h0, acc[r][0]);
      acc[r][1] = _mm256_fmadd_ps(wb, h1, acc[r][1]);
    }
  }
  for (int r = 0; r < R; ++r) {
    _mm256_store_ps(y + std::size_t(o + r) * kBatchAvx2, acc[r][0]);
    _mm256_store_ps(y + std::size_t(o + r) * kBatchAvx2 + 8, acc[r][1]);
  }
}
void layer_batch_avx2(const float* WT, int in, int out, const float* h, float* y) {
  int o = 0;
  for (; o + 6 <= out; o += 6) rows_batch<6>(WT, in, out, o, h, y);
  for (; o < out; ++o) rows_batch<1>(WT, in, out, o, h, y);
}

[[gnu::noinline]] void tanh_all(float* y, std::size_t n) {
#pragma omp simd
  for (std::size_t o = 0; o < n; ++o) y[o] = tanh_float(y[o]);
}

// evaluate_batch for an MLP, B characters at a time in `layer`'s registers (activations
// [unit][character], 64-byte aligned); bias, tanh and out_scale as evaluate_one applies them.
void mlp_batch(const PoseCode& g, const float* const* x, float* const* out, std::size_t n, std::vector<float>& scratch,
               std::size_t B, void (*layer)(const float* WT, int in, int out, const float* h, float* y)) {
  std::size_t widest = std::size_t(g.inputs);
  for (const PoseCode::Layer& L : g.layers) widest = std::max(widest, std::size_t(L.out));
  if (scratch.size() < 2 * widest * B + 16) scratch.resize(2 * widest * B + 16);
  float* a = scratch.data() + (16 - reinterpret_cast<std::uintptr_t>(scratch.data()) / sizeof(float) % 16) % 16;
  float* b = a + widest * B;
  for (std::size_t c0 = 0; c0 < n; c0 += B) {
    const std::size_t m = std::min(B, n - c0);
    std::fill(a, a + std::size_t(g.inputs) * B, 0.0f);
    for (std::size_t c = 0; c < m; ++c)
      for (int i = 0; i < g.inputs; ++i) a[i * B + c] = (x[c0 + c][i] - g.shift[i]) * g.scale[i];  // z
    float* h = a;
    float* y = b;
    for (std::size_t l = 0; l < g.layers.size(); ++l) {
      const PoseCode::Layer& L = g.layers[l];
      layer(L.weights.data(), L.in, L.out, h, y);
      for (int q = 0; q < L.out; ++q)
        for (std::size_t c = 0; c < B; ++c) y[q * B + c] += L.bias[q];
      if (l + 1 < g.layers.size()) {
        tanh_all(y, std::size_t(L.out) * B);
      } else {
        for (std::size_t c = 0; c < m; ++c)
          for (int q = 0; q < L.out; ++q) out[c0 + c][q] = y[q * B + c] * g.out_scale[q];
      }
      std::swap(h, y);
    }
  }
}

// The file stores W row-major (out × in), memory in-major.
std::vector<float> transposed(const std::vector<float>& m, std::size_t rows, std::size_t cols) {
  std::vector<float> t(m.size());
  for (std::size_t r = 0; r < rows; ++r)
    for (std::size_t c = 0; c < cols; ++c) t[c * rows + r] = m[r * cols + c];
  return t;
}

}  // namespace

void PoseCode::validate(const std::string& what) const {
  if (empty()) return;
  if (inputs < 0 || outputs < 0 || outputs > 4096) fail(ErrorKind::bad_argument, what, "pose code sizes out of range");
  if (shift.size() != std::size_t(inputs) || scale.size() != std::size_t(inputs) ||
      out_scale.size() != std::size_t(outputs))
    fail(ErrorKind::bad_argument, what, "pose code standardisation has the wrong size");
  if (!finite(shift) || !finite(scale) || !finite(out_scale)) fail(ErrorKind::bad_argument, what, "pose code standardisation is not finite");
  if (kind == Kind::mlp) {
    if (layers.empty()) fail(ErrorKind::bad_argument, what, "pose code MLP has no layers");
    int width = inputs;
    for (const Layer& L : layers) {
      if (L.in != width || L.out < 1 || L.out > 65536) fail(ErrorKind::bad_argument, what, "pose code MLP layer sizes do not chain");
      if (L.weights.size() != std::size_t(L.in) * L.out || L.bias.size() != std::size_t(L.out))
        fail(ErrorKind::bad_argument, what, "pose code MLP layer has the wrong number of weights");
      if (!finite(L.weights) || !finite(L.bias)) fail(ErrorKind::bad_argument, what, "pose code MLP weights are not finite");
      width = L.out;
    }
    if (width != outputs) fail(ErrorKind::bad_argument, what, "pose code MLP's last layer does not give K values");
  } else if (kind == Kind::kernel) {
    const std::size_t m = centre_count();
    if (m == 0 || centres.size() != m * inputs || alpha.size() != m * outputs)
      fail(ErrorKind::bad_argument, what, "pose code kernel centres and weights disagree");
    if (!finite(centres) || !finite(alpha) || !(inv_two_width2 > 0) || !std::isfinite(inv_two_width2))
      fail(ErrorKind::bad_argument, what, "pose code kernel is not finite");
  } else {
    fail(ErrorKind::bad_argument, what, "unknown pose code kind");
  }
}

std::size_t PoseCode::scratch_size() const {
  std::size_t widest = std::size_t(inputs);
  for (const Layer& L : layers) widest = std::max(widest, std::size_t(L.out));
  return 2 * widest + centre_count();
}

void PoseCode::evaluate(const float* x, float* out, std::vector<float>& scratch) const {
  evaluate_one(x, out, scratch);
}

void PoseCode::evaluate_batch(const float* const* x, float* const* out, std::size_t n, std::vector<float>& scratch,
                              Isa isa) const {
  if (kind != Kind::mlp || n == 1) {
    for (std::size_t c = 0; c < n; ++c) evaluate_one(x[c], out[c], scratch);
    return;
  }
#if ZHSKIN_HAVE_AVX512_KERNELS
  if (n > kBatchAvx2 && (isa == Isa::avx512 || isa == Isa::amx) && isa_supported(Isa::avx512))  // (fewer would leave most of 32 lanes empty)
    return mlp_batch(*this, x, out, n, scratch, mlp::kBatchLanes, &mlp::layer_batch_avx512);
#endif
  mlp_batch(*this, x, out, n, scratch, kBatchAvx2, &layer_batch_avx2);
}

void PoseCode::standardise(const float* x, float* z) const {
  for (int i = 0; i < inputs; ++i) z[i] = (x[i] - shift[i]) * scale[i];
}

void PoseCode::layer_outputs(std::size_t l, const float* h, float* y, int o0, int o1) const {
  const Layer& L = layers[l];
  layer_one(L.weights.data(), L.in, L.out, h, y, o0, o1);
  for (int q = o0; q < o1; ++q) y[q] += L.bias[q];
  if (l + 1 < layers.size()) tanh_all(y + o0, std::size_t(o1 - o0));
}

void PoseCode::scale_outputs(float* y) const {
  for (int o = 0; o < outputs; ++o) y[o] *= out_scale[o];
}

void PoseCode::evaluate_one(const float* x, float* out, std::vector<float>& scratch) const {
  if (scratch.size() < scratch_size()) scratch.resize(scratch_size());
  const std::size_t half = (scratch.size() - centre_count()) / 2;
  float* a = scratch.data();
  float* b = a + half;
  standardise(x, a);
  if (kind == Kind::mlp) {
    for (std::size_t l = 0; l < layers.size(); ++l) {
      float* y = l + 1 < layers.size() ? b : out;
      layer_outputs(l, a, y, 0, layers[l].out);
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
  scale_outputs(out);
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
    w.put_vector(transposed(L.weights, std::size_t(L.in), std::size_t(L.out)));  // out × in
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
    L.weights = transposed(r.get_vector<float>(std::size_t(L.in) * std::size_t(L.out)), std::size_t(L.out),
                           std::size_t(L.in));  // the file's out × in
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
