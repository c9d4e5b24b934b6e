// The fast single-precision CPU shading (METHOD.md §5 steps 0-5 and §6): the same shade as
// shade_reference.hpp's scalar reference (shade_reference), to float rounding, in structure-of-arrays
// blocks of kShadeLanes vertices, compiled once per ISA (scalar, AVX2, AVX-512) and dispatched at run
// time (isa.hpp), threaded with oneTBB over a fixed split of the blocks. docs/runtime.md states the
// method and the measured figures.
//
// Per vertex (F = [t b n], Q = R Fᵀ the world -> lobe-frame rotation of shade_reference.hpp):
//   step 1  params = Σ_{j ∈ J_p} u_j X_p[j] over the step-1 inputs u (the clamped features x, or
//           [g(x); 1] for a pose-code model; fused into the block loop: the model's rows re-laid)
//   step 2  R = R_r (Phong, kernel about r: minimal rotation taking Fᵀr to +z; for (Fᵀr)_z < 0
//           a half turn about x first; SH targets: R = Y(-θ) Z(-φ) for Fᵀr at (θ, φ), the same up
//           to a twist about z that the shade does not see) or I (diffuse, translucency, about n)
//   step 3  lobe targets: v*_i = Σ_x sqrt(4π/(2l+1)) g^x_l y_i(R a_x)   (zh.hpp, paper eq. 1)
//           SH targets (METHOD.md §4 last bullet): the engine stores an SH model's rows as
//           (v_0, v_1, w_2, w_3), w_l = Y_l(U)⁻¹ v_l the weights of the fixed zonal axes of
//           sh_axes.hpp; v_l = Y_l(U) w_l, then R = I: v* = v; else v* = D(R) v in ZYZ form,
//           Xᵀ D(Z(-θ)) X D(Z(-φ)) v with X = D(X(90°)) (docs/runtime.md, "What a frame does").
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
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/isa.hpp"
#include "zhskin/runtime/lighting.hpp"
#include "zhskin/runtime/lit_shading.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/shade_reference.hpp"

namespace zhskin {

inline constexpr int kShadeLanes = 16;  // vertices per SIMD block

// Step 1's inputs from double pose features: the length and finiteness checked, the features
// clamped into the training range once, then u = PoseModel::inputs (the features, or [g(x); 1]).
// The scratch is the caller's: nothing is allocated once it has grown.
struct InputScratch {
  std::vector<float> features, inputs, code;
};
const std::vector<float>& checked_inputs(const PoseModel& model, std::span<const double> features, InputScratch& s);


// Floating-point work of steps 2-5 per vertex (counted multiply-adds as 2; hand counts of
// shade_fast_block.cpp, which the GPU shader mirrors) for a model's target and a BRDF.
double shading_flops_per_vertex(const PoseModel& model, const Brdf& brdf, bool shadows = true);
// Floating-point work of step 1 per character: the mat-vec over every model row, plus the pose
// code g(x) (pose_code.hpp) when the model has one.
double synthesis_flops(const PoseModel& model);

// The shading modes of lit_shading.hpp in the fast path (docs/lighting.md §8): the same math as
// shade_lit_mesh, in float, per vertex on top of steps 0-5 (a = r or n, v* the step-3 visibility
// in the lobe frame, Q = R Fᵀ, so that a = Qᵀ e_z and v·y(Fᵀω) = v*·y(Qω)):
//   lights: S(v, L̃_res) + Σ_j V_j Σ_k E_jk ρ(ω_jk·a)
//   hybrid: P(Rᵀa) ⊙ clamp(S(v, L̃_res) / S(1, L̃_res), 0, 1) + Σ_j V_j Σ_k E_jk ρ(ω_jk·a)
// S(1) from the step-5 axes the vertex already evaluates (t = √(4π) M e_0 is zonal: 4 values);
// ρ exact (Phong (α+1)/(2π) z^α by a polynomial log2/exp2, diffuse and translucency's front
// z/π, i.e. Phong α = 1); V_j the caller's value clamped to [0, 1], or clamp(v*·y(Qω_j), 0, 1)
// (0 for ω_j·n <= 0; with shadows off [ω_j·n > 0]); P looked up bilinearly in the equirect
// table(s) as PrefilteredEnvironment::lookup, at Rᵀa (R = LitEnvironment::rotation).
// Translucency: hybrid + τ (P(-n) + Σ E max(0, -ω·n)/π), lights + the SH back term of the
// residual + τ Σ E max(0, -ω·n)/π. Kernel BRDFs are not supported here (Error).
struct FastLitFrame {
  LightingMode mode = LightingMode::hybrid;  // sh: the plain path with env->sh as the lighting
  const LitEnvironment* env = nullptr;       // required: residual SH, lights, rotation (world frame)
  // hybrid: the residual prefiltered for the BRDF, one of the two: a Phong chain (the two levels
  // bracketing α mixed in log(α+1) as PhongPrefilterChain::lookup; diffuse and translucency at
  // α = 1), or the kernel's own table (LitEnvironment::prefiltered_for). Built from env->residual.
  const PhongPrefilterChain* chain = nullptr;
  const PrefilteredEnvironment* prefiltered = nullptr;
  // vertex_count × lights values (vertex after vertex; a crowd: character after character), used
  // clamped to [0, 1] (e.g. LightShadows::trace); empty: the SH visibility at each light.
  std::span<const float> light_visibility = {};
};

// At most this many lights, and pieces over all lights, per frame in the fast lit modes.
inline constexpr int kMaxFastLights = 8;
inline constexpr int kMaxFastLightPieces = 128;

// What changes per frame besides the pose.
struct FastShadeFrame {
  ShLighting lighting = ShLighting::Zero();  // world frame (ignored when lit is set: env's SH)
  Vec3 eye = Vec3(0, 0, 5);                  // local viewer (view-dependent modes)
  const Brdf* brdf = nullptr;                // required
  bool shadows = true;                       // false: the unoccluded hemisphere about n
  const FastLitFrame* lit = nullptr;         // the lit modes (above); null: today's SH shading
};

// The per-frame constants of steps 2-5 (float), shared by the CPU block loop
// (src/runtime/shade_fast_block.cpp) and the GPU engine's constant buffer (gpu_shade.hpp).
namespace fast {

// What the step-1 rows of an SH-target model hold, per vertex (16 values either way):
//   visibility: the SH coefficients v (band 0..3), as the model stores them;
//   zonal:      v_0, v_1..v_3, then the zonal weights w_2 = Y_2(U)⁻¹ v_2 and w_3 = Y_3(U)⁻¹ v_3 of the
//               fixed axes (sh_axes.hpp): what the rotation of step 3 consumes.
// Both are linear in v, so a model's coefficient rows can be converted once (sh_rows_to_zonal).
enum class ShRows { visibility, zonal };

// Per-frame constants (float), built once per frame from the BRDF, lighting and eye.
struct FrameConsts {
  bool view = false, translucent = false, hemisphere = false;
  bool sh_target = false;  // the model predicts SH visibility (else ZH lobes)
  ShRows sh_rows = ShRows::visibility;
  float eye[3];
  // M blocks (brdf.hpp): |m| = 0 over l = 0..3, 1 over 1..3, 2 over 2..3, 3.
  float m0[4][4], m1[3][3], m2[2][2], m3;
  float L0[3];      // band 0 of the lighting: rotation invariant
  float w1[3][3];   // lighting zonal weights w^c_lk: [channel][axis]
  float w2[3][5];
  float w3[3][7];
  float back[3][16];  // translucency: τ b_l sqrt(4π/(2l+1)) (-1)^l L_i,c, dotted with y(n)
  float hemisphere_g[4];  // shadows off: the unoccluded hemisphere's zonal coefficients (shade_reference.hpp)
  int lobes = 2, d = 11;
  ZhAxisEncoding encoding = ZhAxisEncoding::kHemisphereXY;
};

// Validates the frame (Error for a null BRDF, non-finite lighting or eye) and builds its constants.
FrameConsts make_consts(const PoseModel& model, const FastShadeFrame& frame, ShRows sh_rows = ShRows::visibility);

}  // namespace fast

namespace fast {
struct RowTables;
struct SkinBlocks;
// One character of a frame, as the kernels take it (src/runtime/shade_kernels.hpp): its vertices
// skinned in the block loop from `mats` (bones × 12 floats, 3x4 row-major) or read from `mesh`; its
// step-1 inputs u, or given parameters (n × d, the model's form); its shades (n × 3 floats).
struct CharacterJob {
  const float* mats = nullptr;
  const SkinnedMesh* mesh = nullptr;
  const float* inputs = nullptr;
  const float* params = nullptr;
  float* rgb = nullptr;
};
}  // namespace fast

// The caller-owned per-call workspaces of ShadeTables' frame functions: skinning matrices, pose
// features, step-1 inputs, a crowd's inputs and bone matrices. Grown on first use, then reused: a
// frame allocates nothing once warmed up (same crowd size). One per thread; any number can share
// one ShadeTables.
struct ShadeScratch {
  std::vector<Mat4> globals, skinning;
  std::vector<double> pose_features;
  InputScratch inputs;
  std::vector<float> mats;    // K × bones × 12: float 3x4 bone matrices per character
  std::vector<float> crowd_inputs;  // K × input_count()
  std::vector<float> crowd_inputs_t;  // input_count() × K: crowd_inputs transposed
  std::vector<float> crowd_features;  // K × feature_count(): clamped, the pose code's input
  std::vector<fast::CharacterJob> jobs;
  std::vector<float> crowd_rows;  // shade_crowd: per thread a block's step-1 rows as float and row weights (or tile operands)
  std::vector<ShadeScratch> helpers;  // shade_crowd: the workspaces of the further threads preparing characters
};

// Options of ShadeTables / ShadeEngine. Unset: as the model file stores the coefficients, and
// default_isa() (the best this CPU runs, or ZHSKIN_ISA).
struct ShadeOptions {
  std::optional<CoefficientStorage> storage;
  std::optional<Isa> isa;
};

// The immutable, model-sized part of the fast shading, built once per model, storage and ISA and
// shared (const, e.g. through std::shared_ptr) by any number of threads and engines: the skinner's
// block tables, step 1's coefficients re-laid for the block loop, the chosen ISA's kernels. Every
// frame function is const and takes the caller's ShadeScratch; concurrent calls with distinct
// scratches are safe. Keeps the PoseModel by pointer: it must outlive the tables, unchanged.
// Step 1 reads the coefficients as float32, float16 or int8 (CoefficientStorage, model.hpp): a
// half or about a quarter of the bytes per frame (docs/runtime.md has the measured effect).
class ShadeTables {
 public:
  // Validates the model (Error naming the problem); Error for an ISA this CPU cannot run.
  explicit ShadeTables(const PoseModel& model, ShadeOptions options = {});
  ~ShadeTables();
  ShadeTables(const ShadeTables&) = delete;
  ShadeTables& operator=(const ShadeTables&) = delete;

  CoefficientStorage storage() const { return storage_; }
  Isa isa() const { return isa_; }
  std::size_t vertex_count() const { return n_; }
  std::size_t feature_count() const { return model_->feature_count(); }
  const PoseModel& model() const { return *model_; }

  // ShadeEngine's frame functions (below) with the caller's scratch.
  void shade(ShadeScratch& s, const Pose& pose, std::span<const double> features, const FastShadeFrame& frame,
             std::vector<Eigen::Vector3f>& rgb, Threading threading = Threading::parallel) const;
  void shade_skinned(const SkinnedMesh& mesh, std::span<const float> inputs, const FastShadeFrame& frame,
                     std::vector<Eigen::Vector3f>& rgb, Threading threading = Threading::parallel) const;
  void shade_params(const SkinnedMesh& mesh, std::span<const float> params, const FastShadeFrame& frame,
                    std::vector<Eigen::Vector3f>& rgb, Threading threading = Threading::parallel) const;
  void shade_crowd(ShadeScratch& s, std::span<const Pose> poses, std::span<const std::vector<double>> features,
                   const FastShadeFrame& frame, std::vector<std::vector<Eigen::Vector3f>>& rgb,
                   Threading threading = Threading::parallel) const;
  void synthesize_crowd(std::span<const float> inputs_km, std::size_t K, std::vector<float>& params_kp,
                        Threading threading = Threading::parallel) const;

  double model_bytes_per_frame() const;
  double character_bytes_per_frame() const;

 private:
  // Steps 0 (fused per block, or from given meshes) to 5 for the jobs in s.jobs.
  // crowd: a crowd's scratch (crowd_inputs_t, crowd_rows), or null.
  void run_blocks(std::span<const fast::CharacterJob> jobs, const FastShadeFrame& frame, Threading threading,
                  ShadeScratch* crowd = nullptr) const;
  // Checks a pose (crowd_index names it in errors; SIZE_MAX: a single character), then its features
  // (or pose_features) into u and its bone matrices into mats.
  // clamped non-null: the clamped features go there and u is left to the caller (a crowd's batch).
  // threading: a single character's (parallel: its pose code's MLP on the frame's threads).
  void prepare_character(ShadeScratch& s, const Pose& pose, std::span<const double> features, float* u, float* mats,
                         std::size_t crowd_index, float* clamped = nullptr,
                         Threading threading = Threading::serial) const;

  const PoseModel* model_;
  std::size_t n_ = 0;
  std::unique_ptr<fast::SkinBlocks> skin_;  // step 0, fused into the block loop
  Pose rest_pose_;  // for an empty pose
  std::unique_ptr<GeometricBind> geometric_;  // geometric features: their bind part, once
  CoefficientStorage storage_ = CoefficientStorage::f32;
  Isa isa_ = Isa::avx2;
  const void* kernels_ = nullptr;  // fast::Kernels of isa_
  // Step 1 coefficients re-laid once for the block loop (block_row_layout with kShadeLanes, grouped
  // by the ISA's parameter group): block b uses the rows [block_rows_[b], block_rows_[b+1]) (input
  // block_inputs_[row]); each row holds d × kShadeLanes values, lane-contiguous (zero for a lane
  // whose vertex does not use that input). SH targets: rows stored as (v_0, v_1, w_2, w_3), the
  // zonal weights that step 3's rotation consumes (ShRows::zonal).
  std::vector<std::uint32_t> block_rows_;
  std::vector<std::uint16_t> block_inputs_;
  std::size_t max_block_rows_ = 0;
  std::unique_ptr<fast::RowTables> rows_;
  std::shared_ptr<void> coeffs_;  // aligned float or half storage behind rows_
  bool zonal_rows_ = false;
};

// One ShadeTables (shared or its own) and one ShadeScratch: the convenient single-caller engine.
// shade() allocates nothing once warmed up (same vertex count; tests/runtime/shade_alloc_test.cpp).
// Not thread-safe for concurrent calls on one engine (it owns its scratch); use one engine per
// thread (they can share tables), or the parallel mode.
class ShadeEngine {
 public:
  // Validates the model (Error naming the problem). Coefficients as the model file stores them
  // (an f16 model's coefficients are exact halves), the best ISA of this CPU (or ZHSKIN_ISA).
  explicit ShadeEngine(const PoseModel& model) : ShadeEngine(model, ShadeOptions{}) {}
  ShadeEngine(const PoseModel& model, CoefficientStorage storage) : ShadeEngine(model, ShadeOptions{storage, {}}) {}
  ShadeEngine(const PoseModel& model, ShadeOptions options)
      : tables_(std::make_shared<const ShadeTables>(model, options)) {}
  // Shares tables built elsewhere (e.g. one per model for many threads or engines).
  explicit ShadeEngine(std::shared_ptr<const ShadeTables> tables);

  const std::shared_ptr<const ShadeTables>& tables() const { return tables_; }
  CoefficientStorage storage() const { return tables_->storage(); }
  Isa isa() const { return tables_->isa(); }  // the ISA whose kernels run
  std::size_t vertex_count() const { return tables_->vertex_count(); }
  std::size_t feature_count() const { return tables_->feature_count(); }
  const PoseModel& model() const { return tables_->model(); }

  // Steps 0-5 for one pose: skin, synthesize, shade. features empty = pose_features(pose).
  // rgb is resized to vertex_count() (welded vertex order). Throws Error for a pose with the
  // wrong joint count or non-finite values, features of the wrong length or non-finite,
  // non-finite lighting or eye, a null brdf. (An eye exactly on a vertex gives NaN there.)
  void shade(const Pose& pose, std::span<const double> features, const FastShadeFrame& frame,
             std::vector<Eigen::Vector3f>& rgb, Threading threading = Threading::parallel) {
    tables_->shade(scratch_, pose, features, frame, rgb, threading);
  }

  // Steps 1-5 on an already skinned mesh (mesh.count == vertex_count()) with the step-1 inputs
  // u (input_count() values: checked_inputs, PoseModel::inputs; unchecked beyond the length).
  void shade_skinned(const SkinnedMesh& mesh, std::span<const float> inputs, const FastShadeFrame& frame,
                     std::vector<Eigen::Vector3f>& rgb, Threading threading = Threading::parallel) {
    tables_->shade_skinned(mesh, inputs, frame, rgb, threading);
  }

  // Steps 2-5 from given lobe parameters (vertex_count() × d floats, PoseModel::synthesize's
  // layout), for tests and for engines that synthesize elsewhere.
  void shade_params(const SkinnedMesh& mesh, std::span<const float> params, const FastShadeFrame& frame,
                    std::vector<Eigen::Vector3f>& rgb, Threading threading = Threading::parallel) {
    tables_->shade_params(mesh, params, frame, rgb, threading);
  }

  // A crowd of K characters of this model in K poses: per vertex block steps 0-5 for every
  // character, the block's coefficient rows read from memory once and shared from registers and
  // cache by several characters at a time (the same sums as shade(): character k's shade equals
  // shade() of pose k bit for bit; with Isa::amx, int8 rows and K >= 16, step 1 runs on AMX tiles
  // and equals shade() to about 1e-5). rgb[k] is character k's shade. poses.size() = K >= 1; features
  // empty or K vectors (empty entries = pose_features). Same errors as shade().
  void shade_crowd(std::span<const Pose> poses, std::span<const std::vector<double>> features,
                   const FastShadeFrame& frame, std::vector<std::vector<Eigen::Vector3f>>& rgb,
                   Threading threading = Threading::parallel) {
    tables_->shade_crowd(scratch_, poses, features, frame, rgb, threading);
  }

  // Step 1 alone for K input vectors (inputs_km: K × input_count() floats from checked_inputs,
  // character after character) into params_kp (K × vertex_count() × d floats, the model's own
  // form: SH coefficients for SH targets), one matrix-matrix product over the model's CSR rows
  // (the GPU engine's step 1 with Synthesis::cpu).
  void synthesize_crowd(std::span<const float> inputs_km, std::size_t K, std::vector<float>& params_kp,
                        Threading threading = Threading::parallel) const {
    tables_->synthesize_crowd(inputs_km, K, params_kp, threading);
  }

  // Floating-point work per frame (counted multiply-adds as 2), for the bench: step 1 per
  // character and steps 2-5 per vertex for this BRDF (the free functions above).
  double synthesis_flops() const { return zhskin::synthesis_flops(model()); }
  double shading_flops_per_vertex(const Brdf& brdf, bool shadows = true) const {
    return zhskin::shading_flops_per_vertex(model(), brdf, shadows);
  }
  // Bytes moved per frame of shade(): step 1's coefficient tables as stored (float32 or float16)
  // plus the per-character traffic (rest mesh and skinning tables read, shades written).
  double bytes_per_frame() const { return model_bytes_per_frame() + character_bytes_per_frame(); }
  double model_bytes_per_frame() const { return tables_->model_bytes_per_frame(); }
  double character_bytes_per_frame() const { return tables_->character_bytes_per_frame(); }
  // Bytes moved per frame of shade_crowd() for K characters: step 1's tables read once (each
  // block's rows serve every character from cache), and per character the shades.
  double crowd_bytes_per_frame(std::size_t K) const;

 private:
  std::shared_ptr<const ShadeTables> tables_;
  ShadeScratch scratch_;
};

}  // namespace zhskin
