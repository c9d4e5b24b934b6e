// An environment map prefiltered by a 1D kernel (issue 26; docs/lighting.md §3). Runtime.
//
//   P_ρ(r) = ∫_S2 ρ(s·r) L(s) ds        for every unit direction r,
//
// ρ(z) a 1D kernel (z = cos θ to r) as in brdf.hpp: for normalised Phong
// (α+1)/(2π) max(0, z)^α, P is the unshadowed glossy reflection of the map about r.
// No visibility: the hybrid mode scales it by an SH shadow ratio (lit_shading.hpp).
//
// How it is built (once per map and kernel): the map is rebinned, area-exactly, to a
// resolution set by the kernel's width (texels of about σ/8, σ the kernel's RMS angle);
// P is summed over the rebinned texels, ρ from a 4096-entry table in z, inside the
// kernel's support (ρ >= 1e-6 × its maximum), at the centres of an output equirect grid of
// texels of about σ/8; a lookup is bilinear in that grid, across the poles too. Measured
// against direct quadrature over the full-resolution map in tests/runtime/prefilter_test.cpp.
#pragma once

#include <string>
#include <vector>

#include "zhskin/runtime/brdf.hpp"
#include "zhskin/runtime/lighting.hpp"

namespace zhskin {

// Rebins an equirect map to width x height texels, exactly in solid angle: each new texel is
// the solid-angle-weighted mean of the old texels it overlaps (the map read as piecewise
// constant), so Σ L Ω is conserved. Throws Error for an inconsistent map or a size < 1.
EnvironmentMap rebin_environment(const EnvironmentMap& env, int width, int height);

// RMS angle (radians) of a kernel about its axis, sqrt(∫ρ θ² ds / ∫ρ ds), by quadrature in z.
// Throws Error when ∫ρ is not positive.
double kernel_rms_angle(const Kernel1D& rho, KernelDomain domain);

struct PrefilterSettings {
  int width = 0;          // output grid width (height = width / 2); 0: from the kernel's width
  int source_width = 0;   // rebinned source width; 0: from the kernel's width (at most the map's)
  double support = 1e-6;  // ρ below support × max ρ is not summed
};

struct PrefilteredEnvironment {
  std::string name;       // the kernel's key (lit_shading.hpp matches kernels by it)
  EnvironmentMap map;     // P at the texel centres of an equirect grid
  int source_width = 0, source_height = 0;
  double support_z = -1;  // the lowest z summed
  double rms_angle = 0;   // σ of the kernel

  // P(r) for a unit direction r (the map's frame): bilinear in the grid, wrapping in longitude
  // and across the poles (above the first row's centres the row on the other side of the pole,
  // half a turn away, is the second row), so the lookup stays second-order accurate there.
  Eigen::Vector3f lookup(const Vec3& r) const;
};

// Builds P_ρ of env. Throws Error for an inconsistent map, a kernel whose integral is not
// positive, a non-finite kernel value, or widths outside [8, 8192].
PrefilteredEnvironment prefilter_environment(const EnvironmentMap& env, const Kernel1D& rho, KernelDomain domain,
                                             const std::string& name, const PrefilterSettings& settings = {});

// The Phong family at several exponents, for any α in between (the fast paths' table): levels
// at the given α (ascending, >= 0, at least one), P_α looked up at the two levels that bracket
// α and mixed linearly in log(α + 1); clamped to the end levels outside. Error as above.
struct PhongPrefilterChain {
  std::vector<double> alphas;
  std::vector<PrefilteredEnvironment> levels;
  Eigen::Vector3f lookup(double alpha, const Vec3& r) const;
};
PhongPrefilterChain phong_prefilter_chain(const EnvironmentMap& env, const std::vector<double>& alphas);
// The default levels: α = 0, 1, 2, 4, ..., 512 with the half-octaves between (20 levels).
std::vector<double> default_phong_chain_alphas();

// The normalised Phong kernel (α+1)/(2π) max(0, z)^α as a function (Error for α < 0).
Kernel1D phong_kernel(double alpha);

}  // namespace zhskin
