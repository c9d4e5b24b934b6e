// The fast single-precision CPU shading (METHOD.md §5 steps 0-5 and §6): the same shade as
// runtime.hpp's scalar reference (shade_reference), to float rounding, in structure-of-arrays
// blocks of kShadeLanes vertices vectorised by the compiler (AVX2 with -march=x86-64-v3) and
// threaded with oneTBB over blocks. docs/runtime.md states the method and the measured figures.
//
// Per vertex (F = [t b n], Q = R Fᵀ the world -> lobe-frame rotation of runtime.hpp):
//   step 1  params = Σ_{j ∈ J_p} f_j X_p[j]  (fused into the block loop: CSR rows of the model)
//   step 2  R = R_r (Phong, kernel about r: minimal rotation taking Fᵀr to +z; for (Fᵀr)_z < 0
//           a half turn about x first) or I (diffuse, translucency, kernel about n)
//   step 3  v*_i = Σ_x sqrt(4π/(2l+1)) g^x_l y_i(R a_x)          (zh.hpp, paper eq. 1)
//   step 4  t = M v*                                              (44 FMAs, brdf.hpp blocks)
//   step 5  shade_c = t · D(Q) L_c, computed WITHOUT building D(Q): per band l the lighting is
//           written once per frame as 2l+1 "zonal" pieces, L_l,c = Σ_k w^c_lk y_l(u_k) with fixed
//           well-conditioned axes u_k (w = Y_l(U)⁻¹ L_l, exact), and D_l(Q) y_l(u_k) = y_l(Q u_k),
//           so  t_l · D_l(Q) L_l,c = Σ_k w^c_lk (t_l · y_l(Q u_k)):  3 + 5 + 7 = 15 rotated axes
//           per vertex, one band evaluation and dot each, shared by the three colour channels.
//   §6      back_c = τ Σ_l b_l sqrt(4π/(2l+1)) Σ_m y_lm(-n) L_lm,c  (b = brdf.back, zonal about z):
//           the zonal back lobe needs no rotation at all, only y(-n).
// Nothing is clamped (as the reference).
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <span>
#include <vector>

#include "zhskin/character.hpp"
#include "zhskin/lighting.hpp"
#include "zhskin/model.hpp"
#include "zhskin/runtime.hpp"

namespace zhskin {

inline constexpr int kShadeLanes = 16;  // vertices per SIMD block

// Step 1's inputs from double pose features: the length and finiteness checked, the features
// clamped into the training range once, then u = PoseModel::inputs (the features, or [g(x); 1]).
// The scratch is the caller's: nothing is allocated once it has grown.
struct InputScratch {
  std::vector<float> features, inputs, code;
};
const std::vector<float>& checked_inputs(const PoseModel& model, std::span<const double> features, InputScratch& s);

// What changes per frame besides the pose.
struct FastShadeFrame {
  ShLighting lighting = ShLighting::Zero();  // world frame
  Vec3 eye = Vec3(0, 0, 5);                  // local viewer (view-dependent modes)
  const Brdf* brdf = nullptr;                // required
  bool shadows = true;                       // false: the unoccluded hemisphere about n
};

// Precomputes from a PoseModel (kept by pointer: it must outlive the engine, unchanged) the
// skinner, the BRDF-independent tables and per-frame workspaces. shade() allocates nothing
// once warmed up (same vertex count). Not thread-safe for concurrent calls on one engine
// (it owns its workspaces); use one engine per thread, or the parallel mode.
// Step 1 reads the coefficients as float32 or float16 (CoefficientStorage, model.hpp; F16C
// in the block loop): half the bytes per frame (docs/runtime.md has the measured effect).

class ShadeEngine {
 public:
  // Validates the model (Error naming the problem).
  explicit ShadeEngine(const PoseModel& model, CoefficientStorage storage = CoefficientStorage::f32);
  CoefficientStorage storage() const { return storage_; }

  std::size_t vertex_count() const { return n_; }
  std::size_t feature_count() const { return model_->feature_count(); }
  const PoseModel& model() const { return *model_; }

  // Steps 0-5 for one pose: skin, synthesize, shade. features empty = pose_features(pose).
  // rgb is resized to vertex_count() (welded vertex order). Throws Error for a pose with the
  // wrong joint count or non-finite values, features of the wrong length or non-finite,
  // non-finite lighting or eye, a null brdf. (An eye exactly on a vertex gives NaN there.)
  void shade(const Pose& pose, std::span<const double> features, const FastShadeFrame& frame,
             std::vector<Eigen::Vector3f>& rgb, Threading threading = Threading::parallel);

  // Steps 1-5 on an already skinned mesh (mesh.count == vertex_count()) with the step-1 inputs
  // u (input_count() values: checked_inputs, PoseModel::inputs; unchecked beyond the length).
  void shade_skinned(const SkinnedMesh& mesh, std::span<const float> inputs, const FastShadeFrame& frame,
                     std::vector<Eigen::Vector3f>& rgb, Threading threading = Threading::parallel);

  // Steps 2-5 from given lobe parameters (vertex_count() × d floats, PoseModel::synthesize's
  // layout), for tests and for engines that synthesize elsewhere.
  void shade_params(const SkinnedMesh& mesh, std::span<const float> params, const FastShadeFrame& frame,
                    std::vector<Eigen::Vector3f>& rgb, Threading threading = Threading::parallel);

  // A crowd of K characters of this model in K poses: step 0 per character, step 1 as one
  // matrix-matrix product (every coefficient row read once for all K feature vectors), steps
  // 2-5 per character. rgb[k] is character k's shade. poses.size() = K >= 1; features empty or
  // K vectors (empty entries = pose_features). Same errors as shade().
  void shade_crowd(std::span<const Pose> poses, std::span<const std::vector<double>> features,
                   const FastShadeFrame& frame, std::vector<std::vector<Eigen::Vector3f>>& rgb,
                   Threading threading = Threading::parallel);

  // Step 1 alone for K input vectors (inputs_km: K × input_count() floats from checked_inputs,
  // character after character) into params_kp (K × vertex_count() × d floats). The crowd's mat-mat.
  void synthesize_crowd(std::span<const float> inputs_km, std::size_t K, std::vector<float>& params_kp,
                        Threading threading = Threading::parallel) const;

  // Floating-point work per frame (counted multiply-adds as 2), for the bench: step 1 per
  // character and steps 2-5 per vertex for this BRDF.
  double synthesis_flops() const;
  double shading_flops_per_vertex(const Brdf& brdf, bool shadows = true) const;
  // Model coefficient bytes read per frame (step 1) plus skinned-mesh and output traffic.
  double bytes_per_frame() const;

 private:
  const PoseModel* model_;
  std::size_t n_ = 0;
  Skinner skinner_;
  SkinnedMesh mesh_;
  std::vector<double> pose_features_;
  InputScratch inputs_;
  std::vector<float> params_;
  // Step 1 coefficients re-laid once for the block loop: block b uses the rows
  // [block_rows_[b], block_rows_[b+1]) (the union of its vertices' features, feature
  // block_features_[row]); row r holds d × kShadeLanes floats, lane-contiguous (zero for a lane
  // whose vertex does not use that feature).
  std::vector<std::uint32_t> block_rows_;
  std::vector<std::uint16_t> block_features_;
  std::vector<float> block_coeffs_;
  CoefficientStorage storage_ = CoefficientStorage::f32;
  std::vector<std::uint16_t> block_coeffs16_;  // the same, as float16 (storage_ == f16)
  std::vector<SkinnedMesh> crowd_meshes_;
  std::vector<float> crowd_inputs_;
};


}  // namespace zhskin
