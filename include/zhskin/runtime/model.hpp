// The pose model (METHOD.md §4) and its file (docs/formats.md, "Model file"). Runtime: no
// assimp, no Embree.
//
// Per vertex p, the d target parameters are a linear function of the step-1 inputs u:
//   params_p = Σ_{j ∈ J_p} u_j X_p[j]   (the paper's A X_d = B_d).
// The paper's linear model: u = x, the clamped pose features (moving joints' local rotations,
// then a constant 1). The pose code model: u = [g(x); 1], g a small nonlinear map
// (pose_code.hpp) and X_p the K basis rows and the mean of vertex p ("mean + U·g(x)").
// The targets are the zh.hpp lobe parameters (d = zh_param_count(c)), or the 16 SH
// coefficients of the visibility itself (d = 16, shaded through fixed zonal axes).
// J_p is the set of inputs vertex p uses: every input for a global model, or a per-vertex
// subset (the constant is always in). Storage is CSR over vertices: O(Σ_p |J_p| d).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/pose_code.hpp"
#include "zhskin/runtime/zh.hpp"

namespace zhskin {

// What the model predicts per vertex.
enum class ModelTarget : std::int32_t {
  lobes = 0,  // c ZH lobes (the paper): zh.hpp's flat parameters
  sh = 1,     // the 16 SH coefficients of the visibility in the vertex frame
};
const char* model_target_name(ModelTarget t);

// How the coefficients are stored in the model file and read by the fast CPU path:
//   f32: float32;
//   f16: IEEE float16 (half the bytes; every coefficient rounded to the nearest half, about
//        5e-4 relative; the shading tests bound the effect at 1e-3);
//   i8:  int8 with one float scale per block of kI8Block = 16 consecutive vertices and input,
//        x = q·s, s = max|x|/127 over those rows' d values each, in the form the fast path reads
//        (zonal weights for SH targets, sh_axes.hpp; the parameters for lobe targets): about one
//        byte a value, the error at most s/2 (docs/runtime.md measures its effect).
// In memory they are floats either way and exactly what the file holds (for i8, the SH of
// q·s), so an engine reading the stored form loses nothing more.
enum class CoefficientStorage : std::int32_t { f32 = 0, f16 = 1, i8 = 2 };
const char* coefficient_storage_name(CoefficientStorage s);  // "f32", "f16", "i8"
// Throws Error("coefficient storage 'X': expected f32, f16 or i8").
CoefficientStorage parse_coefficient_storage(const std::string& name);

inline constexpr std::size_t kI8Block = 16;  // vertices sharing an i8 scale per input (= kShadeLanes)

struct PoseModel;
// Step 1's rows re-laid per block of `block` consecutive vertices (the CPU and GPU engines'
// coefficient tables): block b uses the inputs inputs[rows[b] .. rows[b+1]) (the sorted union of
// its vertices' J_p; all inputs for a global model), and model row r (CSR, model.hpp) is block
// row row_of[r] (an index into inputs).
struct BlockRowLayout {
  std::vector<std::uint32_t> rows;    // blocks + 1
  std::vector<std::uint16_t> inputs;  // per block row: the input index j
  std::vector<std::uint32_t> row_of;  // per model row
};
BlockRowLayout block_row_layout(const PoseModel& model, std::size_t block);

struct PoseModel {
  Character character;
  PoseFeatureSpec feature_spec;                         // x
  ModelTarget target = ModelTarget::lobes;
  int lobes = 2;                                        // c (lobe targets; 0 for SH targets)
  ZhAxisEncoding encoding = ZhAxisEncoding::kHemisphereXY;
  int params_per_vertex = 0;                            // d = zh_param_count(lobes, encoding), or 16
  PoseCode code;                                        // empty: u = x (the paper's linear model)
  CoefficientStorage storage = CoefficientStorage::f32;

  // CSR over vertices: vertex p uses inputs feature_index[feature_offsets[p] ..
  // feature_offsets[p+1]), and coefficient row r of p (r-th used input) holds d floats
  // at coefficients[(feature_offsets[p] + r) * d].
  std::vector<std::uint32_t> feature_offsets;  // vertices + 1
  std::vector<std::uint16_t> feature_index;
  std::vector<float> coefficients;
  // i8 storage: one scale per block row of block_row_layout(*this, kI8Block), i.e. per block of
  // 16 consecutive vertices and input used in it (empty otherwise).
  std::vector<float> coefficient_scales;

  // The range of each feature over the training poses (feature_count() each, or both empty:
  // no clamp). Features are clamped into it before synthesis: a linear model extrapolated
  // far outside its training poses predicts nonsense (docs/generalisation.md measures it).
  std::vector<float> feature_lo, feature_hi;

  // Provenance (informational; written to the file).
  std::string holdout;                     // the hold-out spec used in the fit
  std::vector<std::uint32_t> heldout_frames;  // bake frame indices never used in the fit
  std::vector<std::uint32_t> training_frames;
  double ridge = 0;                        // ridge weight chosen by cross-validation
  std::string joint_subsets = "global";    // how J_p was chosen
  double fit_seconds = 0;

  std::size_t vertex_count() const { return character.vertex_count(); }
  std::size_t feature_count() const { return feature_spec.size(); }  // pose features x
  std::size_t input_count() const { return code.empty() ? feature_count() : std::size_t(code.outputs) + 1; }  // u
  bool is_pose_code() const { return !code.empty(); }
  const char* kind_name() const;  // "linear" or "pose-code"
  // Throws Error naming the first inconsistency.
  void validate(const std::string& what = "model") const;

  // Step 1 of METHOD.md §5: params (vertex_count × d floats) for one feature vector.
  // Throws Error for a wrong length or a non-finite feature.
  void synthesize(const std::vector<double>& features, std::vector<float>& params) const;
  // Rounds every coefficient to the storage's precision (f16: the nearest half; i8: the row's
  // int8 grid, setting coefficient_scales).
  void round_coefficients_to_storage();
  // int8 form (CoefficientStorage::i8) for a layout L = block_row_layout(*this, kI8Block): the
  // scale of every block row (the stored ones with i8 storage, else those it would choose:
  // max |value| / 127 over the block row's rows in the fast path's form), and row r in the fast
  // path's form (zonal weights for SH targets, sh_axes.hpp) as d values q = round(value / s).
  std::vector<float> i8_scales(const struct BlockRowLayout& L) const;
  void i8_row(std::size_t r, float s, std::int8_t* q) const;
  // Clamps feature_count() values into [feature_lo, feature_hi] (no-op without a range).
  void clamp_features(float* features) const;
  // The step-1 inputs u (input_count() values) of clamped features x: x itself, or [g(x); 1].
  // scratch is the caller's (pose_code.hpp).
  void inputs(const float* clamped_features, float* u, std::vector<float>& scratch) const;
  // Unchecked fast path: params from the inputs u (input_count() values).
  void synthesize_unchecked(const float* inputs, float* params) const;
  // Lobes of every vertex (vertex_count × lobes, unit axes) for one feature vector (lobe
  // targets; throws Error for an SH model).
  void synthesize_lobes(const std::vector<double>& features, std::vector<ZhLobeF>& lobes) const;
  // The visibility SH of every vertex (vertex_count × 16) for one feature vector, either target.
  void synthesize_sh(const std::vector<double>& features, std::vector<float>& sh) const;
};

inline constexpr char kModelMagic[9] = "ZHSKMODL";
// Version 2 adds the feature range; version 1 files are read without one (no clamp).
// Version 3 (same layout) admits the geometric feature encoding.
// Version 4 adds the target (lobes or SH), the pose code and the coefficient storage.
// Version 5 admits the i8 storage (int8 values, a float scale per block of 16 vertices and input).
inline constexpr std::uint32_t kModelVersion = 5;
// Writes the model (zhskin/runtime/output_file.hpp) and returns its size in bytes (the size of
// the file, also when it was written through to a device or a FIFO).
std::uint64_t save_model(const std::string& path, const PoseModel& model);
PoseModel load_model(const std::string& path);                     // fully validated
std::uint64_t model_file_bytes(const std::string& path);

}  // namespace zhskin
