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

// How the coefficients are stored in the model file: float32, or IEEE float16 (half the
// bytes; every coefficient rounded to the nearest half, about 5e-4 relative; the shading
// tests bound the effect at 1e-3). In memory they are floats either way: with f16 storage they
// are exactly the stored halves, so an engine reading them as float16 loses nothing more.
enum class CoefficientStorage : std::int32_t { f32 = 0, f16 = 1 };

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
  // Rounds every coefficient to the storage's precision (f16: the nearest half).
  void round_coefficients_to_storage();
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
inline constexpr std::uint32_t kModelVersion = 4;
void save_model(const std::string& path, const PoseModel& model);  // atomic
PoseModel load_model(const std::string& path);                     // fully validated
std::uint64_t model_file_bytes(const std::string& path);

}  // namespace zhskin
