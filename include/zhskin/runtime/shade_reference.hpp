// Runtime shading (METHOD.md §5 steps 0-5 and §6): the scalar double-precision REFERENCE.
// "Correct first": a fast path must agree with shade_reference / shade_vertex; docs/shading.md
// states the per-vertex pipeline, the frames and the conventions.
//
// Per vertex p with frame F = [t b n] (columns, world space) and lobes in F:
//   Phong (axis r):  ω_o = normalize(eye - p), r = 2(n·ω_o)n - ω_o, R_r = rotation taking
//                    Fᵀr to +z, Q = R_r Fᵀ (world -> lobe frame), a*_x = R_r a_x,
//                    v* = Σ_x zh_to_sh(a*_x, g^x), t = M_α v*, L* = D(Q) L_world,
//                    shade_c = t · L*_c.
//   Diffuse (axis n): the same with Q = Fᵀ and M_1 (no view dependence).
//   Translucency (§6): front (M_1 v)·L_n + τ (M_1 √(4π) e_0)·L_{-n}; L_n = D(Fᵀ) L_world,
//                    L_{-n} = D(diag(1,-1,-1) Fᵀ) L_world (z = -n). Shadows modulate the front.
//   Kernel:          any 1D-kernel operator M_ρ, about r (as Phong) or n (as diffuse).
// What it computes exactly, for band-limited (order-4) visibility h̃ and lighting L̃:
//   shade = ∫ ρ(s·axis) h̃(Fᵀ s) L̃(s) ds        (METHOD.md §5, "What steps 1-5 approximate").
// Clamping: no intermediate SH is ever clamped, and the returned shade is NOT clamped
// either (SH lighting rings and may go negative; a renderer clamps for display).
#pragma once

#include <Eigen/Core>
#include <span>
#include <string>
#include <vector>

#include "zhskin/runtime/brdf.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/lighting.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/software_render.hpp"
#include "zhskin/runtime/sh.hpp"
#include "zhskin/runtime/zh.hpp"

namespace zhskin {

// ---- shading modes --------------------------------------------------------------------

enum class BrdfMode {
  kPhong,         // normalised Phong ρ = (α+1)/(2π) max(0, s·r)^α, local viewer
  kDiffuse,       // Phong α = 1 about n: max(0, s·n)/π, no view dependence
  kTranslucency,  // §6: shadowed diffuse front + τ · unshadowed diffuse back
  kKernel,        // an arbitrary 1D kernel operator, about r or about n
};

// The lobe axis: the reflection vector r (view dependent) or the normal n.
enum class BrdfAxis { kReflection, kNormal };

inline constexpr double kDefaultTranslucency = 0.5;  // τ of §6

// A shading mode with its operator built once. Make one with the factories below or
// parse_brdf; the fields are read-only in spirit (the shaders trust op and back).
struct Brdf {
  BrdfMode mode = BrdfMode::kDiffuse;
  BrdfAxis axis = BrdfAxis::kNormal;
  double alpha = 1.0;                // Phong exponent (kPhong); 1 for kDiffuse / kTranslucency
  double tau = kDefaultTranslucency;  // translucency weight (kTranslucency only)
  BrdfOperator op = phong_operator(1.0);  // M about the axis (M_α, M_1 or M_ρ)
  ShVector back = ShVector::Zero();  // kTranslucency: M_1 √(4π) e_0 (unshadowed diffuse lobe about
                                     // the back axis), tabulated once; zero otherwise
  double kernel_integral = 1.0;      // ∫ρ ds of the kernel (1 for Phong and diffuse; informational)
  std::string spec = "diffuse";      // canonical text form (parse_brdf(spec) rebuilds it)

  bool view_dependent() const { return axis == BrdfAxis::kReflection; }
};

// Throws Error for α < 0 or non-finite α.
Brdf phong_brdf(double alpha);
Brdf diffuse_brdf();
// Throws Error for τ outside [0, 1] or non-finite.
Brdf translucency_brdf(double tau = kDefaultTranslucency);
// An arbitrary 1D-kernel operator (e.g. kernel_operator(ρ, domain)), used as given (no
// normalisation). `name` goes into spec as "kernel:<name>[:normal]".
Brdf kernel_brdf(const BrdfOperator& op, BrdfAxis axis, const std::string& name = "custom",
                 double kernel_integral = 1.0);
// A tabulated kernel (brdf.hpp's KernelTable), validated, its linear interpolant used as
// given (not normalised: a table whose ∫ρ ds != 1 scales the shade; kernel_integral says).
Brdf kernel_brdf(const KernelTable& table, BrdfAxis axis, const std::string& name);

// The text syntax shared by the CLI commands:
//   "phong:ALPHA"          normalised Phong about r, ALPHA >= 0 (a real number)
//   "diffuse"              clamped cosine / π about n
//   "translucency[:TAU]"   §6, TAU in [0, 1] (default 0.5)
//   "kernel:FILE[:normal]" the kernel table FILE (docs/brdf.md format) about r, or about n
//                          with ":normal" (":reflection" is accepted and is the default)
// Throws Error("brdf 'SPEC': problem") for an unknown mode, a missing or malformed number,
// α < 0 or non-finite, τ outside [0, 1]; kernel file errors name the file (and line).
Brdf parse_brdf(const std::string& spec);
// One line listing the forms above, for --help texts.
const char* brdf_syntax();

// ---- the per-vertex primitive -----------------------------------------------------------

// The unoccluded hemisphere about n (frame z), for shading with shadows off: the SH
// projection of the indicator of s_z > 0, v_0 = √π, v_2 = √(3π)/2, v_12 = -√(7π)/8, all
// other coefficients 0. As one ZH lobe: axis +z, g = (√π, √(3π)/2, 0, -√(7π)/8).
ZhLobe unoccluded_hemisphere_lobe();
ShVector unoccluded_hemisphere_sh();

// Everything a shaded vertex went through (double precision), for tests and tools.
struct VertexShade {
  Eigen::Vector3d rgb = Eigen::Vector3d::Zero();  // the shade (front + back), not clamped
  Eigen::Vector3d front = Eigen::Vector3d::Zero();  // t · L* (everything but the back term)
  Eigen::Vector3d back = Eigen::Vector3d::Zero();   // translucency τ·(M_1 √(4π) e_0)·L_{-n}; else 0
  Mat3 to_lobe_frame = Mat3::Identity();  // Q: world -> lobe frame (Q·axis = +z)
  Vec3 axis = Vec3::UnitZ();              // the lobe axis in world space (r or n)
  ShVector v = ShVector::Zero();          // visibility v* in the lobe frame
  ShVector t = ShVector::Zero();          // transfer t = M v*
  ShLighting lighting = ShLighting::Zero();  // L* = D(Q) L_world
};

// Shades one vertex. frame: F = [t b n] (columns, world space), orthonormal and right-handed
// to 1e-3 (re-orthonormalised here in double: n normalised, t Gram-Schmidt, b = n × t);
// position p and eye (world) are used by view-dependent modes only; lobes in frame F (any
// number, axes normalised; none = zero visibility); lighting: RGB SH in world space.
// twist: an extra rotation by that angle (radians) about the lobe axis composed with R_r
// (for tests: the shade does not depend on it, §5 step 2).
// Throws Error for a non-finite input, a frame that is not orthonormal, a zero or non-finite
// lobe axis, or (view-dependent modes) eye == position.
VertexShade shade_vertex_detail(const Mat3& frame, const Vec3& position, const Vec3& eye,
                                std::span<const ZhLobe> lobes, const ShLighting& lighting, const Brdf& brdf,
                                double twist = 0.0);
Eigen::Vector3d shade_vertex(const Mat3& frame, const Vec3& position, const Vec3& eye,
                             std::span<const ZhLobe> lobes, const ShLighting& lighting, const Brdf& brdf,
                             double twist = 0.0);

// The same for a visibility given as 16 SH coefficients v in frame F (an SH-target model's
// prediction, or a baked visibility): step 2 as above, then v* = D(R) v by the exact SH rotation
// of sh.hpp (sh_rotation), t = M v*, shade = t · D(Q) L (+ the §6 back term). Throws Error as
// above, and for a non-finite v.
VertexShade shade_vertex_sh_detail(const Mat3& frame, const Vec3& position, const Vec3& eye, const ShVector& v,
                                   const ShLighting& lighting, const Brdf& brdf, double twist = 0.0);
Eigen::Vector3d shade_vertex_sh(const Mat3& frame, const Vec3& position, const Vec3& eye, const ShVector& v,
                                const ShLighting& lighting, const Brdf& brdf, double twist = 0.0);

// ---- whole mesh ----------------------------------------------------------------------

struct ShadeInput {
  const PoseModel* model = nullptr;
  Pose pose;                      // one local transform per joint; empty = rest_pose
  std::vector<double> features;   // empty = pose_features(model->character, model->feature_spec, pose);
                                  // given: used for step 1 as is (the pose still drives skinning)
  ShLighting lighting = ShLighting::Zero();  // world frame
  Camera camera;                  // camera.eye is the local viewer
  Brdf brdf;
  bool shadows = true;            // false: the unoccluded hemisphere instead of the lobes
};

// Every vertex's RGB shade (not clamped), steps 0-5 of METHOD.md §5: skin for the pose
// (Skinner, frames F = [t b n] in world space), step 1 (lobe targets: model->synthesize_lobes,
// then shade_vertex; SH targets: model->synthesize_sh, then shade_vertex_sh) per vertex in
// double. Parallel over vertices (oneTBB), deterministic.
// Throws Error for a null or invalid model, a pose with the wrong joint count or a
// non-finite value, features of the wrong length or non-finite, non-finite lighting or eye,
// or an eye on a vertex (view-dependent modes).
std::vector<Eigen::Vector3f> shade_reference(const ShadeInput& input);

// What shade_reference does before step 1 (shared with lit_shading.hpp): checks the model and the
// pose, skins the mesh for the pose (step 0) and gives step 1's features (input.features, or the
// pose's). Throws Error as shade_reference.
struct ShadeSetup {
  SkinnedMesh mesh;
  std::vector<double> features;
};
ShadeSetup prepare_shade(const ShadeInput& input);

// Steps 2-5 on an already skinned mesh and synthesized lobes (lobes_per_vertex lobes per
// vertex, vertex after vertex, as PoseModel::synthesize_lobes writes them); with shadows
// off the lobes are ignored (may be empty). Same errors as above.
std::vector<Eigen::Vector3f> shade_mesh_reference(const SkinnedMesh& mesh, std::span<const ZhLobeF> lobes,
                                                  int lobes_per_vertex, const ShLighting& lighting,
                                                  const Vec3& eye, const Brdf& brdf, bool shadows = true);

// Steps 2-5 on an already skinned mesh with an SH visibility per vertex (vertex_count × 16 floats
// in the vertex frames, PoseModel::synthesize_sh's layout): shade_vertex_sh per vertex. With
// shadows off the visibility is the unoccluded hemisphere and sh is ignored (may be empty). The
// one implementation of this math: eval's SH baselines (eval.hpp, shade_sh_mesh) call it too.
// Same errors as above (a vertex's error names it).
std::vector<Eigen::Vector3f> shade_sh_mesh_reference(const SkinnedMesh& mesh, std::span<const float> sh,
                                                     const ShLighting& lighting, const Vec3& eye, const Brdf& brdf,
                                                     bool shadows = true);

}  // namespace zhskin
