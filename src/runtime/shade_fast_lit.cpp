// The lit modes' per-frame constants of the fast CPU shading (FastLitFrame, shade_fast.hpp;
// docs/lighting.md §8): validated once per frame, nothing allocated (errors aside). The lanes that
// use them are kernels/shade_lit_lanes.inl.
#include <algorithm>
#include <cmath>

#include "shade_kernels.hpp"
#include "zhskin/runtime/error.hpp"

namespace zhskin::fast {
namespace {

constexpr double kPi = 3.14159265358979323846;

void check_level(const PrefilteredEnvironment& p) {
  const EnvironmentMap& m = p.map;
  if (m.width < 2 || m.height < 1 || m.rgb.size() != std::size_t(m.width) * m.height * 3)
    fail("fast lit shading: prefiltered residual '" + p.name + "' has an inconsistent map");
}

LitLevel level_of(const PrefilteredEnvironment& p, double weight) {
  check_level(p);
  return LitLevel{p.map.rgb.data(), p.map.width, p.map.height, float(weight)};
}

// P's levels: the kernel's own table, or the chain's two levels bracketing α (weights as
// PhongPrefilterChain::lookup: linear in log(α+1), one level outside the chain or on a level).
void prefilter_levels(const FastLitFrame& lit, double alpha, LitConsts& k) {
  if ((lit.chain != nullptr) == (lit.prefiltered != nullptr))
    fail("fast lit shading: hybrid needs the prefiltered residual, as a chain or as one table (exactly one)");
  if (lit.prefiltered != nullptr) {
    k.levels = 1, k.level[0] = level_of(*lit.prefiltered, 1.0);
    return;
  }
  const PhongPrefilterChain& c = *lit.chain;
  if (c.alphas.empty() || c.alphas.size() != c.levels.size())
    fail("fast lit shading: the prefilter chain has " + std::to_string(c.levels.size()) + " levels for " +
                 std::to_string(c.alphas.size()) + " exponents");
  if (alpha <= c.alphas.front()) {
    k.levels = 1, k.level[0] = level_of(c.levels.front(), 1.0);
    return;
  }
  if (alpha >= c.alphas.back()) {
    k.levels = 1, k.level[0] = level_of(c.levels.back(), 1.0);
    return;
  }
  const std::size_t hi = std::size_t(std::upper_bound(c.alphas.begin(), c.alphas.end(), alpha) - c.alphas.begin());
  const std::size_t lo = hi - 1;
  const double a = std::log1p(c.alphas[lo]), b = std::log1p(c.alphas[hi]);
  const double f = double(float((std::log1p(alpha) - a) / (b - a)));  // the chain's float weight
  k.levels = 0;
  if (f < 1) k.level[k.levels++] = level_of(c.levels[lo], 1 - f);
  if (f > 0) k.level[k.levels++] = level_of(c.levels[hi], f);
}

bool finite3(const Vec3& v) { return v.allFinite(); }

}  // namespace

LitConsts make_lit_consts(const FastShadeFrame& frame, std::size_t n, std::size_t characters) {
  const FastLitFrame& lit = *frame.lit;
  if (lit.env == nullptr) fail("fast lit shading: no lit environment");
  if (frame.brdf == nullptr) fail("shade: no BRDF");
  const Brdf& brdf = *frame.brdf;
  const LitEnvironment& env = *lit.env;
  if (brdf.mode == BrdfMode::kKernel)
    fail("fast lit shading: kernel BRDFs are not supported by the fast path (Phong, diffuse, translucency; "
             "the reference shade_lit_mesh takes any kernel)");
  LitConsts k;
  k.hybrid = lit.mode == LightingMode::hybrid;
  k.translucent = brdf.mode == BrdfMode::kTranslucency;
  k.hemisphere = !frame.shadows;
  k.tau = k.translucent ? float(brdf.tau) : 0.0f;
  // ρ about the lobe axis: Phong (α+1)/(2π) z^α; diffuse and translucency's front z/π (α = 1).
  const double alpha = brdf.mode == BrdfMode::kPhong ? brdf.alpha : 1.0;
  if (alpha > 1e6) fail("fast lit shading: Phong α above 10^6 (the lanes' pow takes α·log2 z >= -10^8)");
  k.alpha = float(alpha);
  k.norm = float((alpha + 1) / (2 * kPi));
  for (int l = 0; l < 4; ++l) k.open_t[l] = float(std::sqrt(4 * kPi) * brdf.op.block(0, l, 0));
  const std::size_t L = env.lights.size();
  if (L > std::size_t(kMaxFastLights))
    fail("fast lit shading: " + std::to_string(L) + " lights (at most " + std::to_string(kMaxFastLights) + ")");
  k.lights = int(L);
  int pieces = 0;
  for (std::size_t j = 0; j < L; ++j) {
    const EnvironmentLight& light = env.lights[j];
    if (!finite3(light.direction)) fail("fast lit shading: light " + std::to_string(j) + " has no finite direction");
    for (int a = 0; a < 3; ++a) k.dir[j][a] = float(light.direction(a));
    k.first[j] = pieces;
    if (pieces + light.samples.size() > std::size_t(kMaxFastLightPieces))
      fail("fast lit shading: more than " + std::to_string(kMaxFastLightPieces) +
                   " light pieces (LightExtractionSettings::max_samples)");
    for (const LightSample& p : light.samples) {
      if (!finite3(p.direction) || !p.power.allFinite())
        fail("fast lit shading: light " + std::to_string(j) + " has a non-finite piece");
      for (int a = 0; a < 3; ++a) k.pdir[pieces][a] = float(p.direction(a)), k.ppow[pieces][a] = float(p.power(a));
      ++pieces;
    }
  }
  k.first[L] = pieces;
  const Mat3 to_map = env.rotation.transpose();
  if (!to_map.allFinite()) fail("fast lit shading: the environment's rotation is not finite");
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) k.to_map[a][b] = float(to_map(a, b));
  if (k.hybrid) prefilter_levels(lit, alpha, k);
  if (!lit.light_visibility.empty()) {
    if (lit.light_visibility.size() != characters * n * L)
      fail("fast lit shading: " + std::to_string(lit.light_visibility.size()) + " light visibilities for " +
                   std::to_string(characters) + " character(s) × " + std::to_string(n) + " vertices × " +
                   std::to_string(L) + " lights");
    k.vis = lit.light_visibility.data();
  }
  return k;
}

}  // namespace zhskin::fast
