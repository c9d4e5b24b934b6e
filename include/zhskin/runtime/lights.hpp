// Dominant lights of an environment map and the residual left without them (issue 26;
// docs/lighting.md). Runtime: no Embree.
//
// A light is grown from the brightest texel left in the map: the texels connected to it
// (4-neighbours, wrapping in longitude and across the poles) whose luminance is at least
// `threshold` times that texel's, brightest first, up to `max_solid_angle`. It is moved out
// of the map: each of its texels keeps the fill radiance (the solid-angle-weighted mean of
// the texels bordering the light, per channel, never above the texel's own value) and the
// light takes the rest, so residual + lights = the map exactly (band 0 of the SH
// projection, the total power, is conserved to rounding; tested).
//
// Luminance is Rec. 709 (0.2126 R + 0.7152 G + 0.0722 B), as the ground truth's map sampler.
// Directions are world (map) directions, equirect convention of lighting.hpp.
#pragma once

#include <string>
#include <vector>

#include "zhskin/runtime/lighting.hpp"

namespace zhskin {

// One piece of a light: a direction and the RGB power ∫ L ds of the texels it stands for.
struct LightSample {
  Vec3 direction = Vec3::UnitY();
  Eigen::Vector3d power = Eigen::Vector3d::Zero();
};

struct EnvironmentLight {
  Vec3 direction = Vec3::UnitY();  // unit: the luminance-power-weighted mean of its texel directions
  double solid_angle = 0;          // Σ Ω of its texels (sr)
  Eigen::Vector3d power = Eigen::Vector3d::Zero();  // RGB ∫ (L - fill) ds over its texels
  double radius = 0;   // angular radius of a cap of the same solid angle, acos(1 - Ω/2π) (radians)
  double spread = 0;   // RMS angle of its power about `direction` (radians)
  double share = 0;    // its luminance power over the whole map's
  double peak = 0;     // luminance of its brightest texel
  std::size_t texels = 0;
  // Pieces whose powers sum to `power` (at most LightExtractionSettings::max_samples): its
  // texels binned on a square grid in the plane tangent to `direction`, one piece per cell.
  std::vector<LightSample> samples;
};

struct LightExtractionSettings {
  int lights = 1;                 // K: how many lights to take (fewer when the map runs out)
  double threshold = 0.05;        // a light's texels: luminance >= threshold × its brightest
  double max_solid_angle = 0.05;  // sr: a light stops growing there (a cap of 7.3° radius)
  int max_samples = 16;           // pieces per light (1: the light is a delta at `direction`)
};

struct LightExtraction {
  std::vector<EnvironmentLight> lights;  // brightest first
  EnvironmentMap residual;               // the map without them
  double map_power = 0;                  // the map's luminance power Σ lum·Ω
};

// Throws Error for an empty or inconsistent map, lights < 0, threshold outside (0, 1],
// max_solid_angle <= 0 or max_samples < 1.
LightExtraction extract_lights(const EnvironmentMap& env, const LightExtractionSettings& settings = {});

// The lights turned by R (directions R ω), for a map turned by R.
std::vector<EnvironmentLight> rotate_lights(const std::vector<EnvironmentLight>& lights, const Mat3& R);

// SH projection of the lights as deltas at their pieces, Σ_k E_k y_i(ω_k): with the
// residual's projection it approximates the map's (band 0 exactly).
ShLighting project_lights(const std::vector<EnvironmentLight>& lights);

// Luminance of an RGB radiance or power (Rec. 709).
inline double luminance(const Eigen::Vector3d& c) { return 0.2126 * c.x() + 0.7152 * c.y() + 0.0722 * c.z(); }

}  // namespace zhskin
