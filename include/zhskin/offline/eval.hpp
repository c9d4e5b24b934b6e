// Evaluation (offline, METHOD.md §5-§7): ray-traced ground-truth shading with fresh rays,
// the comparison methods, and the measures of `zhskin eval` (docs/results.md, docs/formats.md
// "Eval JSON").
//
// Ground truth at a posed mesh, per vertex p and kernel (METHOD.md §5, §6):
//   shade(p) = ∫ L(s) V_p(s) ρ(s·axis) ds,   axis = r (local viewer) or n,
// V_p from fresh rays (Embree, 16-ray packets) from p + offset·n, V = 0 for s·n <= 0.
// Directions are importance-sampled from the kernel about its axis: Phong exactly
// (cos θ = u^{1/(α+1)}, weight ∫ρ = 1), any other hemisphere kernel ρ(z) by inverting a
// tabulated CDF in z (1024 bins, weight ρ(z)·2π / q(z), unbiased). The N (u1, u2) of a
// vertex are a Fibonacci lattice with a per-vertex, per-kernel, per-seed random shift
// (Cranley-Patterson): fresh, stratified, independent across vertices.
// Translucency (§6): the front (1/π)∫ L V max(0, s·n) ds as Phong α = 1 about n; the back
// τ (1/π)∫ L max(0, -s·n) ds with the same sampling about -n and no rays.
// Lighting: (a) the order-4 SH projection L̃(s) = Σ L_i y_i(s), kernel samples only, and/or
// (b) the full map (sample_environment, bilinear): N kernel samples and N more drawn from the
// map (texels ∝ 3x3-max luminance × solid angle, uniform in solid angle inside a texel),
// combined by multiple importance sampling (balance heuristic), so a small bright sun does
// not make the truth noisy.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/brdf.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/offline/measures.hpp"
#include "zhskin/runtime/lighting.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/software_render.hpp"
#include "zhskin/runtime/shade_reference.hpp"

namespace zhskin {

class RayScene;

// ---- ground truth ------------------------------------------------------------------------

struct TruthKernel {
  std::string name;                       // e.g. "phong_8", "exp_16", "translucency"
  BrdfAxis axis = BrdfAxis::kReflection;  // lobe axis r or n
  double phong_alpha = 1;                 // >= 0: normalised Phong (α+1)/(2π) max(0,z)^α
  Kernel1D rho;                           // set: this hemisphere kernel ρ(z) instead (as given)
  bool translucency = false;              // §6 (axis n, front Phong 1 shadowed, back unshadowed)
  double tau = 0.5;
};
TruthKernel phong_truth(double alpha, BrdfAxis axis = BrdfAxis::kReflection);
TruthKernel kernel_truth(const std::string& name, Kernel1D rho, BrdfAxis axis = BrdfAxis::kReflection);
TruthKernel translucency_truth(double tau = 0.5);

struct TruthSettings {
  int rays = 256;          // directions per vertex and kernel (>= 16)
  float offset = 1e-4f;    // ray origin offset along n (world units)
  std::uint64_t seed = 1;  // mixes into every vertex's lattice shift ("fresh rays": change it)
};

// RGB ground truth of every vertex for each kernel: [kernel][vertex]; a lighting not
// given leaves its vectors empty. *_var: the estimator's variance per vertex (sample
// variance / N, an upper bound for the stratified estimate).
struct TruthFrame {
  std::vector<std::vector<Eigen::Vector3f>> sh, env, sh_var, env_var;
};

// mesh: the skinned pose (world space); scene: built on it; eye: the local viewer (world).
// Throws Error for rays < 16, no lighting, or an eye on a vertex of a view-dependent kernel.
TruthFrame ground_truth(const SkinnedMesh& mesh, const RayScene& scene, const Vec3& eye,
                        std::span<const TruthKernel> kernels, const ShLighting* sh, const EnvironmentMap* env,
                        const TruthSettings& settings);

// ---- SH-visibility shading (the methods' side) ---------------------------------------------

// How a method's 16 coefficients are shaded.
struct ShShadeOp {
  BrdfOperator op = phong_operator(1.0);  // M about the axis
  BrdfAxis axis = BrdfAxis::kNormal;
  bool translucency = false;
  double tau = 0.5;
  bool cosine_weighted = false;  // v is v^cos (about n): front = (1/π) v^cos · D(Fᵀ) L (diffuse only)
};
// METHOD.md §5 steps 2-5 with an SH visibility v (frame F) instead of lobes: v* = D(R_r) v,
// t = M v*, shade = t · D(R_r Fᵀ) L (+ §6 back term). Every vertex: vis is vertices × 16.
// The runtime's shade_sh_mesh_reference (shade_reference.hpp) with op's operator: one implementation.
std::vector<Eigen::Vector3f> shade_sh_mesh(const SkinnedMesh& mesh, const float* vis, const ShLighting& lighting,
                                           const Vec3& eye, const ShShadeOp& op);

// ---- the evaluation ------------------------------------------------------------------------

// The six shading kernels of the evaluation, in JSON order.
inline constexpr const char* kEvalKernelNames[6] = {"phong_1", "phong_8", "phong_32", "phong_128", "exp_16",
                                                    "translucency"};

struct EvalSettings {
  int rays = 256;              // ground-truth directions per vertex and kernel
  int shading_frames = 6;      // at most this many held-out frames (evenly spread) get ground truth
  double tau = 0.5;
  std::uint64_t seed = 7;
  bool progress = false;
};
// A fingerprint of every field that decides an evaluation (all but `progress`).
std::uint64_t fingerprint(const EvalSettings& settings);

struct MethodEval {
  std::string name;
  ErrorStats visibility;                   // vs the bake's SH (cos_sh_linear: vs v^cos)
  double variance_share = 0, variance_share_total = 0;
  std::vector<std::optional<ErrorStats>> shading_sh, shading_env;  // per kernel (kEvalKernelNames)
  std::vector<double> frame_visibility_error;  // per held-out frame
};

struct EvalReport {
  std::string character, holdout, model_kind;
  double model_mb = 0, fit_seconds = 0, seconds = 0, truth_seconds = 0;
  std::size_t vertices = 0;
  std::vector<std::uint32_t> training, heldout, shading_frames;
  Camera camera;
  int rays = 0;
  std::vector<MethodEval> methods;
  // Per kernel: relative RMS noise of one ground-truth run, sqrt(Σ||a-b||²/2 / Σ||a||²) from a
  // second run with fresh rays (another seed) at the first shading frame.
  std::vector<double> truth_noise_sh, truth_noise_env;
  // Figure 3, per bake frame (all frames): plain fit, cosine-weighted fit, π M_1 v̂ vs v^cos.
  std::vector<double> fig3_plain, fig3_cos, fig3_convolved;
  std::vector<bool> frame_heldout;
  std::vector<double> fit_seconds_of;  // zh1, zh2 refit times (informational)
};

// What evaluate() takes: the bake's clip frames (synthetic poses dropped: the comparison
// models train on the clip frames) and, for a perturb:S hold-out, its perturbed poses.
Bake evaluation_view(const Bake& bake, const std::string& holdout, bool progress = false);

// Measures every method on the held-out frames of the model's hold-out: "model" (the evaluated
// model file, whatever its kind), the comparison methods fitted here on the same clip training
// frames: paper_linear (the paper's global linear 2-lobe model, axis-angle features), zh1 and
// zh3 (1 and 3 lobes), sh_linear and cos_sh_linear (linear models of the 16 plain or
// cosine-weighted SH), mean, unshadowed, zh2_fullsphere; then two oracles that see the held-out
// frames: oracle_baked_sh (the bake's SH) and oracle_zh2_lobe_fit (per-frame 2-lobe fits).
// A lobe model's variance share is against its own per-frame lobe fits, an SH model's against
// the baked SH. Throws Error when the model and bake are of different characters (or joints or
// hold-out frames), the bake holds synthetic poses (pass evaluation_view), or the model's
// hold-out leaves no held-out frames.
EvalReport evaluate(const PoseModel& model, double model_mb, const Bake& bake, const EnvironmentMap& env,
                    const EvalSettings& settings);

// The JSON document (docs/formats.md, "Eval JSON"), pretty-printed.
std::string eval_json(const EvalReport& report);
// A Markdown table of the errors (one row per method).
std::string eval_table(const EvalReport& report);
// PNG plots fig3_<character>.png and fig5_<character>.png in dir by gnuplot (popen).
// Throws Error when gnuplot is not installed or fails. Returns the files written.
std::vector<std::string> write_eval_plots(const EvalReport& report, const std::string& dir);

}  // namespace zhskin
