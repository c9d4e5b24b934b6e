// Shading modes under a real environment map (issue 26; docs/lighting.md): the double
// REFERENCE of `sh`, `lights` and `hybrid`, on top of shade_reference.hpp's SH shading. Runtime: no
// Embree (light visibility from rays comes in as numbers, from light_shadows.hpp or anything
// else; without it, the SH visibility at the light's direction).
//
// Per vertex p with frame F = [t b n], lobe axis a (r for Phong and kernels about r, n for
// diffuse and translucency), SH visibility v (16 coefficients in F):
//   sh:     S(v, L̃)                                   today's shade, L̃ the map's order-4 SH
//   lights: S(v, L̃_res) + Σ_j V_j Σ_k E_jk ρ(ω_jk·a)
//   hybrid: P_ρ(a) · clamp(S(v, L̃_res) / S(1, L̃_res), 0, 1) + Σ_j V_j Σ_k E_jk ρ(ω_jk·a)
// S(v, L) the SH shade of shade_reference.hpp (shade_vertex_sh: ∫ρ ṽ L with the upper-hemisphere
// operator), S(1, L) the same with visibility ≡ 1 (v = √(4π) e_0: ∫ρ L̃, the issue's
// denominator), so that the ratio carries the horizon as well as the occluders: P has no
// horizon (a ratio against the unoccluded hemisphere instead measured 0.77 at Phong 32 on
// forest.exr, against 0.22: back-facing lobes kept P), L̃_res the residual's SH,
// light j with pieces (ω_jk, E_jk) (lights.hpp), V_j ∈ [0, 1] its visibility, ρ the kernel,
// evaluated exactly (0 where ω·n <= 0: the light is below the surface), P_ρ the residual
// prefiltered by ρ (prefilter.hpp). The ratio is per RGB channel; where a channel's
// unshadowed shade is <= 1e-6 of the largest, the ratio of the channel sums is used, and 1
// when that is not positive either (documented, docs/lighting.md §4).
// Translucency (§6): the front as diffuse (ρ = max(0, z)/π about n) as above, the back
// unshadowed: sh and lights modes τ (M_1 √(4π) e_0)·L_{-n} from the mode's SH lighting plus
// (lights) τ Σ E ρ_1(-ω·n); hybrid τ (P_1(-n) + Σ E ρ_1(-ω·n)).
// Light visibility V_j: given per vertex and light (a shadow ray, light_shadows.hpp), or else
// the SH visibility at the light's direction, V = clamp(Σ_i v_i y_i(Fᵀω_j), 0, 1) and 0 for
// ω_j·n <= 0 (sh_visibility_at).
// Clamping: only the ratio and that visibility; the shade itself is not clamped (shade_reference.hpp).
#pragma once

#include <span>
#include <string>
#include <vector>

#include "zhskin/runtime/lights.hpp"
#include "zhskin/runtime/prefilter.hpp"
#include "zhskin/runtime/shade_reference.hpp"
#include "zhskin/runtime/skinning.hpp"

namespace zhskin {

enum class LightingMode { sh, lights, hybrid };
const char* lighting_mode_name(LightingMode m);  // "sh", "lights", "hybrid"
// Throws Error("lighting mode 'X': expected sh, lights or hybrid").
LightingMode parse_lighting_mode(const std::string& name);

// A shading mode's kernel: the Brdf for the SH side and the same kernel as a function for the
// light terms and the prefilter. Translucency's front kernel is the diffuse one.
struct LitKernel {
  Brdf brdf;                // as for shade_reference (the SH side of sh and lights modes)
  Kernel1D rho;             // the front kernel ρ(z), z = cos θ to the lobe axis
  KernelDomain domain = KernelDomain::kHemisphere;
  std::string name;         // the key of its prefiltered residual (LitEnvironment::prefiltered)
  bool translucency() const { return brdf.mode == BrdfMode::kTranslucency; }
  Brdf front_brdf() const;  // brdf without translucency's back term (hybrid's ratio)
};
// Phong ("phong:α" with α printed by %g), diffuse and translucency ("diffuse") from the Brdf
// alone; a kernel Brdf needs its function: Error for BrdfMode::kKernel.
LitKernel lit_kernel(const Brdf& brdf);
// Any Brdf with its front kernel given as a function (for a table: [t](double z){ return t(z); }).
LitKernel lit_kernel(const Brdf& brdf, Kernel1D rho, KernelDomain domain, const std::string& name);

// Everything a map gives the three modes, built once per map (and kernel set), turned as a
// whole with the map.
struct LitEnvironment {
  ShLighting sh = ShLighting::Zero();           // the map's order-4 SH (mode sh), world frame
  ShLighting residual_sh = ShLighting::Zero();  // the residual's (lights, hybrid), world frame
  std::vector<EnvironmentLight> lights;         // world directions
  EnvironmentMap residual;                      // the residual map, map frame (for add_prefiltered)
  std::vector<PrefilteredEnvironment> prefiltered;  // the residual prefiltered per kernel, map frame
  Mat3 rotation = Mat3::Identity();             // world direction s is map direction rotationᵀ s

  // The prefiltered residual of this kernel; throws Error naming it when it was not built.
  const PrefilteredEnvironment& prefiltered_for(const LitKernel& kernel) const;
  // P_ρ at world direction a.
  Eigen::Vector3d prefiltered_at(const PrefilteredEnvironment& p, const Vec3& a) const;
};

// Extracts the lights (settings.lights of them; 0 gives the sh mode only a meaning) and
// projects the map and the residual. Errors as extract_lights.
LitEnvironment lit_environment(const EnvironmentMap& env, const LightExtractionSettings& settings = {});
// Adds the residual prefiltered by the kernel (no-op when one of that name is there).
void add_prefiltered(LitEnvironment& env, const LitKernel& kernel, const PrefilterSettings& settings = {});
// The environment turned by R (g(s) = L(Rᵀ s)): SH by D(R), lights by R, lookups by Rᵀ.
LitEnvironment rotate_lit_environment(const LitEnvironment& env, const Mat3& R);
// The same per frame without copying the maps: out's SH, lights and rotation become env's turned
// by R (out's residual and prefiltered tables are left as they are: the fast path reads the
// tables through FastLitFrame). Allocates nothing once out.lights has env's shape.
void rotate_lit_lighting(const LitEnvironment& env, const Mat3& R, LitEnvironment& out);

// ---- per vertex (the fast paths mirror these) ----------------------------------------------

// clamp(Σ_i v_i y_i(Fᵀω), 0, 1), and 0 for ω·n <= 0 (n = F's third column).
double sh_visibility_at(const ShVector& v, const Mat3& frame, const Vec3& omega);

// Σ_k E_k ρ(ω_k·a) over the light's pieces, pieces with ω_k·n <= 0 left out; RGB.
Eigen::Vector3d light_front(const EnvironmentLight& light, const LitKernel& kernel, const Vec3& axis, const Vec3& n);
// Translucency's back: τ Σ_k E_k max(0, -ω_k·n)/π (unshadowed); zero for other modes.
Eigen::Vector3d light_back(const EnvironmentLight& light, const LitKernel& kernel, const Vec3& n);

// The hybrid ratio per channel, clamped to [0, 1], with the fallbacks of the header comment.
Eigen::Vector3d hybrid_ratio(const Eigen::Vector3d& shadowed, const Eigen::Vector3d& unshadowed);

// The lobe axis of a vertex: r = 2(n·ω_o)n - ω_o, ω_o = normalize(eye - p) (about r), or n.
// Throws Error for eye == position in the view-dependent case.
Vec3 lit_axis(const Brdf& brdf, const Vec3& n, const Vec3& position, const Vec3& eye);

// ---- whole mesh ------------------------------------------------------------------------------

// Every vertex's RGB shade in `mode` (not clamped). vis: vertex_count × 16 SH visibility in the
// vertex frames (PoseModel::synthesize_sh's layout); empty = shadows off (the unoccluded
// hemisphere, and V_j = [ω_j·n > 0]). light_visibility: vertex_count × lights values in [0, 1]
// (vertex after vertex), or empty for the SH visibility at each light's direction. hybrid needs
// add_prefiltered(env, kernel) first (and for translucency, diffuse's, which is the same key).
// Throws Error for inconsistent sizes, a missing prefiltered residual, and shade_sh_mesh_reference's errors.
std::vector<Eigen::Vector3f> shade_lit_mesh(const SkinnedMesh& mesh, std::span<const float> vis,
                                            const LitEnvironment& env, const Vec3& eye, const LitKernel& kernel,
                                            LightingMode mode, std::span<const float> light_visibility = {});

// The same from a model and a pose (as shade_reference: skin, synthesize_sh, then the above;
// input.lighting and input.brdf are not used, input.shadows is).
std::vector<Eigen::Vector3f> shade_lit_reference(const ShadeInput& input, const LitEnvironment& env,
                                                 const LitKernel& kernel, LightingMode mode,
                                                 std::span<const float> light_visibility = {});

}  // namespace zhskin
