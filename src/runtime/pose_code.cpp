// The pose code g (pose_code.hpp, METHOD.md §4): evaluation and its file form.
#include "zhskin/pose_code.hpp"

#include <algorithm>
#include <cmath>

#include "zhskin/error.hpp"

namespace zhskin {
namespace {

bool finite(const std::vector<float>& v) {
  return std::all_of(v.begin(), v.end(), [](float x) { return std::isfinite(x); });
}

// y = W h + b for one layer (W row-major out × in), then tanh when `hidden`.
void apply_layer(const PoseCode::Layer& L, const float* h, float* y, bool hidden) {
  for (int o = 0; o < L.out; ++o) {
    const float* w = &L.weights[std::size_t(o) * L.in];
    float s = 0;
#pragma omp simd reduction(+ : s)
    for (int i = 0; i < L.in; ++i) s += w[i] * h[i];
    s += L.bias[o];
    y[o] = hidden ? std::tanh(s) : s;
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
  if (scratch.size() < scratch_size()) scratch.resize(scratch_size());
  const std::size_t half = (scratch.size() - centre_count()) / 2;
  float* a = scratch.data();
  float* b = a + half;
  for (int i = 0; i < inputs; ++i) a[i] = (x[i] - shift[i]) * scale[i];  // z
  if (kind == Kind::mlp) {
    for (std::size_t l = 0; l < layers.size(); ++l) {
      const bool hidden = l + 1 < layers.size();
      apply_layer(layers[l], a, hidden ? b : out, hidden);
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
