// The pose code g of METHOD.md §4 (runtime; no dependency beyond the standard library):
// a small nonlinear map from the clamped pose features x to K code values, evaluated once
// per character and frame. The model's step 1 is then the paper's mat-vec with the inputs
// u = [g(x); 1] in place of x (model.hpp), so every shading path keeps its structure.
//
//   z = (x - shift) ∘ scale                                  standardised features
//   mlp:    h_0 = z,  h_{i+1} = tanh(W_i h_i + b_i) (hidden layers),  y = W_L h_L + b_L
//   kernel: y = Σ_m α_m exp(-||z - c_m||² / (2 w²))           kernel ridge on M centres c_m
//   g = y ∘ out_scale
// Training is offline (pose_code_fit.hpp). Evaluation is in float, in a fixed order: every
// shading path (CPU, crowd, GPU, reference) calls this one function, so they see the same code.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/isa.hpp"

namespace zhskin {

struct PoseCode {
  enum class Kind : std::int32_t { mlp = 1, kernel = 2 };
  struct Layer {
    int in = 0, out = 0;
    std::vector<float> weights;  // in-major: weights[i·out + o] = W[o][i] (the file stores W row-major)
    std::vector<float> bias;     // out
  };

  Kind kind = Kind::mlp;
  int inputs = 0;   // pose features, without the model's constant feature
  int outputs = 0;  // K: 0 for "no code" (the paper's linear model)
  std::vector<float> shift, scale;  // inputs each
  std::vector<Layer> layers;        // mlp: tanh after every layer but the last
  std::vector<float> centres;       // kernel: M × inputs, standardised
  std::vector<float> alpha;         // kernel: M × outputs
  float inv_two_width2 = 0;         // kernel: 1 / (2 w²)
  std::vector<float> out_scale;     // outputs

  bool empty() const { return outputs == 0; }
  std::size_t centre_count() const { return inputs > 0 ? centres.size() / std::size_t(inputs) : 0; }
  // Throws Error("<what>: ...") naming the first inconsistency or non-finite value.
  void validate(const std::string& what = "pose code") const;
  // g(x): x has `inputs` values (clamped pose features), out gets `outputs`. scratch is the
  // caller's (grown on the first call, then reused: no allocation per frame).
  void evaluate(const float* x, float* out, std::vector<float>& scratch) const;
  // g(x_c) for n characters: out[c] gets exactly (bit for bit) what evaluate(x[c]) gives; an MLP
  // runs its characters across the register lanes (no sum crosses lanes).
  // isa: the registers an MLP batch may use (avx512: 32 characters across AVX-512 lanes where the
  // build has them, else 16 across AVX2 ones); the same bits either way.
  void evaluate_batch(const float* const* x, float* const* out, std::size_t n, std::vector<float>& scratch,
                      Isa isa = default_isa()) const;
  // evaluate with each MLP layer's outputs in two halves handed to run_both(first, second), e.g.
  // to tbb::parallel_invoke (ShadeTables: one character on two threads, each core reading half of
  // a layer's weights). Every output is its own chain, so the bits are evaluate's. A kernel code
  // runs evaluate.
  template <class RunBoth>
  void evaluate_halves(const float* x, float* out, std::vector<float>& scratch, RunBoth&& run_both) const;
  // evaluate's steps: z = (x - shift) ∘ scale; layer l's outputs [o0, o1) from h (W_l h + b_l,
  // tanh for hidden layers); g = y ∘ out_scale.
  void standardise(const float* x, float* z) const;
  void layer_outputs(std::size_t l, const float* h, float* y, int o0, int o1) const;
  void scale_outputs(float* y) const;
  std::size_t scratch_size() const;
  double multiply_adds() const;  // per evaluation
  std::size_t parameter_count() const;
  const char* kind_name() const { return kind == Kind::mlp ? "mlp" : "kernel"; }

 private:
  void evaluate_one(const float* x, float* out, std::vector<float>& scratch) const;
};

template <class RunBoth>
void PoseCode::evaluate_halves(const float* x, float* out, std::vector<float>& scratch, RunBoth&& run_both) const {
  if (kind != Kind::mlp) return evaluate(x, out, scratch);
  if (scratch.size() < scratch_size()) scratch.resize(scratch_size());
  float* a = scratch.data();
  float* b = a + (scratch.size() - centre_count()) / 2;
  standardise(x, a);
  for (std::size_t l = 0; l < layers.size(); ++l) {
    float* y = l + 1 < layers.size() ? b : out;
    const int n = layers[l].out, mid = n / 16 * 8;  // a multiple of 8: whole registers on both sides
    run_both([&] { layer_outputs(l, a, y, 0, mid); }, [&] { layer_outputs(l, a, y, mid, n); });
    std::swap(a, b);
  }
  scale_outputs(out);
}

// Embeddable form for the model file (docs/formats.md, "Model file", version 4).
void write_pose_code(BinaryWriter& w, const PoseCode& code);
PoseCode read_pose_code(BinaryReader& r, int inputs);  // validates; corrupt() on bad data

}  // namespace zhskin
