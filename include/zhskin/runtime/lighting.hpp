// Environment lighting as RGB SH (16 coefficients per channel, bands 0..3).
//
// Environment maps are equirectangular (latitude-longitude) images in world space with
// +Y up: texel (u, v) in [0,1]² (v = 0 the top row) maps to
//   θ = π v, φ = 2π (u - 1/2),  s = (sin θ sin φ, cos θ, -sin θ cos φ),
// so the image centre looks along -Z. Each texel is weighted by its true solid angle
// (2π/W)(cos θ_top - cos θ_bottom). docs/formats.md restates this.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "zhskin/runtime/sh.hpp"

namespace zhskin {

// Linear RGB radiance, row-major, rows from the top (+Y) down.
struct EnvironmentMap {
  int width = 0;
  int height = 0;
  std::vector<float> rgb;  // width * height * 3

  Eigen::Vector3f texel(int x, int y) const {
    const float* p = &rgb[(static_cast<std::size_t>(y) * width + x) * 3];
    return {p[0], p[1], p[2]};
  }
};

// RGB SH lighting: column c holds the 16 coefficients of channel c.
using ShLighting = Eigen::Matrix<double, kShCoeffs, 3>;

// Largest map accepted (texels), to refuse absurd sizes before allocating.
inline constexpr long long kMaxEnvironmentTexels = 1LL << 27;

// The environment maps every command defaults to: Blender's CC0 studio-light worlds (Debian's
// blender-data), forest.exr unless a command says otherwise.
inline constexpr const char kBlenderWorldDir[] = "/usr/share/blender/datafiles/studiolights/world/";
inline constexpr const char kDefaultEnvironmentMap[] = "/usr/share/blender/datafiles/studiolights/world/forest.exr";

// Loads an .exr (tinyexr) or .hdr (stb_image) map. Throws Error naming the file for a
// missing, unreadable, truncated, non-float, empty, absurdly large or non-finite map.
// Negative texels (some EXR encoders leave tiny negatives) are clamped to 0.
EnvironmentMap load_environment(const std::string& path);

// Direction of texel centre (x, y), and the inverse map of a direction to (u, v).
Vec3 equirect_direction(double u, double v);
Eigen::Vector2d equirect_uv(const Vec3& s);

// Solid angle of a texel of row `row` (0 = top) in a width x height map:
// (2π/width)(cos θ_top - cos θ_bottom).
double equirect_texel_solid_angle(int row, int width, int height);

// Bilinear lookup of the map in direction s (wraps in u, clamps in v).
Eigen::Vector3f sample_environment(const EnvironmentMap& env, const Vec3& s);

// Projects the map onto SH: L_i = Σ_texels L(texel) y_i(s_texel) Ω_texel.
ShLighting project_environment(const EnvironmentMap& env);

// Lighting of g(s) = L(Rᵀ s): the environment turned by R.
ShLighting rotate_lighting(const ShLighting& L, const Mat3& R);

// A directional light of irradiance-normalised intensity E: the delta δ(s, d) E, whose
// SH projection is E y_i(d) (rings; for tests).
ShLighting directional_light(const Vec3& d, const Eigen::Vector3d& E);

// A disc (spherical cap) light of angular radius `radius` (radians) about d with constant
// radiance: exact SH projection of the cap indicator.
ShLighting disc_light(const Vec3& d, double radius, const Eigen::Vector3d& radiance);

// A constant environment of radiance c: L_00 = c sqrt(4π), all else 0.
ShLighting constant_lighting(const Eigen::Vector3d& c);

// Evaluates the SH lighting in direction s.
Eigen::Vector3d eval_lighting(const ShLighting& L, const Vec3& s);

}  // namespace zhskin
