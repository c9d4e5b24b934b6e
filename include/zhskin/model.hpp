// The pose -> lobes linear model (METHOD.md §4) and its file (docs/formats.md, "Model
// file"). Runtime: no assimp, no Embree.
//
// Per vertex p, the d = zh_param_count(c) lobe parameters (zh.hpp's flat encoding) are a
// linear function of the pose features f (moving joints' local rotations, then a
// constant 1):   params_p = Σ_{j ∈ J_p} f_j X_p[j]   (the paper's A X_d = B_d).
// J_p is the set of features vertex p uses: every feature for the paper's global model,
// or the features of the joints that can move p or its likely occluders (a per-vertex
// subset; the constant is always in). Storage is CSR over vertices: O(Σ_p |J_p| d).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "zhskin/character.hpp"
#include "zhskin/zh.hpp"

namespace zhskin {

struct PoseModel {
  Character character;
  PoseFeatureSpec feature_spec;
  int lobes = 2;                                        // c
  ZhAxisEncoding encoding = ZhAxisEncoding::kHemisphereXY;
  int params_per_vertex = 0;                            // d = zh_param_count(lobes, encoding)

  // CSR over vertices: vertex p uses features feature_index[feature_offsets[p] ..
  // feature_offsets[p+1]), and coefficient row r of p (r-th used feature) holds d floats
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
  std::size_t feature_count() const { return feature_spec.size(); }
  // Throws Error naming the first inconsistency.
  void validate(const std::string& what = "model") const;

  // Step 1 of METHOD.md §5: params (vertex_count × d floats) for one feature vector.
  // Throws Error for a wrong length or a non-finite feature.
  void synthesize(const std::vector<double>& features, std::vector<float>& params) const;
  // Unchecked fast path: features has feature_count() values (already clamped).
  void synthesize_unchecked(const float* features, float* params) const;
  // Clamps feature_count() values into [feature_lo, feature_hi] (no-op without a range).
  void clamp_features(float* features) const;
  // Lobes of every vertex (vertex_count × lobes, unit axes) for one feature vector.
  void synthesize_lobes(const std::vector<double>& features, std::vector<ZhLobeF>& lobes) const;
};

inline constexpr char kModelMagic[9] = "ZHSKMODL";
// Version 2 adds the feature range; version 1 files are read without one (no clamp).
// Version 3 (same layout) admits the geometric feature encoding.
inline constexpr std::uint32_t kModelVersion = 3;
void save_model(const std::string& path, const PoseModel& model);  // atomic
PoseModel load_model(const std::string& path);                     // fully validated
std::uint64_t model_file_bytes(const std::string& path);

}  // namespace zhskin
