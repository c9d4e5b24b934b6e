// Shared by the shading tests (tests/runtime/shade_*_test.cpp, tests/gl/gpu_shade_test.cpp):
// every shading mode with and without shadows, SH-target models on the procedural tube, and the
// reference's input. Header-only, runtime library only.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "zhskin/runtime/shade_reference.hpp"
#include "zhskin/runtime/synthetic_model.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/procedural.hpp"

namespace zhskin::test {

// max_p |a_p|_∞ over per-vertex RGB.
inline double max_abs(const std::vector<Eigen::Vector3f>& a) {
  double m = 0;
  for (const auto& v : a) m = std::max(m, double(v.cwiseAbs().maxCoeff()));
  return m;
}

// max_p |a_p - b_p|_∞ / max_p |b_p|_∞ over per-vertex RGB. Different sizes give +∞ and a NaN
// anywhere gives NaN, so that either fails every bound.
inline double relative_error(const std::vector<Eigen::Vector3f>& a, const std::vector<Eigen::Vector3f>& b) {
  if (a.size() != b.size()) return INFINITY;
  double e = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const double d = (a[i] - b[i]).cwiseAbs().maxCoeff();
    if (!(d == d)) return NAN;
    e = std::max(e, d);
  }
  return e / max_abs(b);
}

// A random but well-lit order-4 SH lighting (band 0 of 2.5 plus uniform noise in [-1, 1]).
inline ShLighting random_lighting(std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(-1, 1);
  ShLighting L;
  for (int i = 0; i < 16; ++i)
    for (int c = 0; c < 3; ++c) L(i, c) = (i == 0 ? 2.5 : 0.0) + U(rng);
  return L;
}

struct BrdfCase {
  Brdf brdf;
  bool shadows;
};

// Phong at several α (0, 1, 8, 12 unshadowed, 40.5), diffuse (shadows on and off), translucency
// (τ = 0.3, and 1 unshadowed), a sphere kernel about r and a hemisphere kernel about n.
inline std::vector<BrdfCase> shading_modes() {
  const Brdf kern_r = kernel_brdf(
      kernel_operator([](double z) { return 0.3 + z * z * z; }, KernelDomain::kSphere), BrdfAxis::kReflection, "cubic");
  const Brdf kern_n = kernel_brdf(kernel_operator([](double z) { return std::exp(2 * z); }, KernelDomain::kHemisphere),
                                  BrdfAxis::kNormal, "exp");
  return {{phong_brdf(1), true},         {phong_brdf(8), true},   {phong_brdf(40.5), true},
          {phong_brdf(0), true},         {diffuse_brdf(), true},  {translucency_brdf(0.3), true},
          {translucency_brdf(1), false}, {phong_brdf(12), false}, {diffuse_brdf(), false},
          {kern_r, true},                {kern_n, true}};
}

// An SH-target model on the tube (synthetic_model.hpp): the paper's linear form (u = x), or with a
// pose code g (a tiny random MLP with code_outputs outputs), so that step 1 runs over u = [g(x); 1].
inline PoseModel sh_tube_model(int code_outputs, std::uint32_t seed = 5,
                               FeatureEncoding features = FeatureEncoding::axis_angle) {
  SyntheticModelOptions o;
  o.features = features;
  o.target = ModelTarget::sh;
  o.code_outputs = code_outputs;
  o.code_hidden = 5;
  o.slope = 0.2;
  o.seed = seed;
  return synthetic_model(make_bending_tube({.segments = 12, .rings = 9}).character, o);
}

// The reference's input for one frame.
inline ShadeInput shade_input(const PoseModel& model, const Pose& pose, const ShLighting& lighting, const Vec3& eye,
                              const Brdf& brdf, bool shadows = true) {
  ShadeInput in;
  in.model = &model;
  in.pose = pose;
  in.lighting = lighting;
  in.camera.eye = eye;
  in.brdf = brdf;
  in.shadows = shadows;
  return in;
}

// A model of the bending tube (segments x rings) with lobe targets: every vertex on every
// axis-angle feature of the moving joints (the last feature the constant one), and per (vertex,
// feature), in that order, coefficients(constant, rng, U, m.coefficients) appending its
// params_per_vertex values, rng seeded with seed and U uniform on [-1, 1]. Not validated.
template <class Coefficients>
PoseModel random_tube_lobe_model(int segments, int rings, int lobes, ZhAxisEncoding encoding, std::uint32_t seed,
                                 Coefficients&& coefficients) {
  PoseModel m;
  m.character = make_bending_tube({.segments = segments, .rings = rings}).character;
  m.feature_spec = {moving_joints(m.character), FeatureEncoding::axis_angle};
  m.lobes = lobes;
  m.encoding = encoding;
  m.params_per_vertex = zh_param_count(lobes, encoding);
  const std::size_t nv = m.vertex_count(), F = m.feature_count();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(-1, 1);
  for (std::size_t p = 0; p < nv; ++p) {
    m.feature_offsets.push_back(static_cast<std::uint32_t>(p * F));
    for (std::size_t j = 0; j < F; ++j) {
      m.feature_index.push_back(static_cast<std::uint16_t>(j));
      coefficients(j + 1 == F, rng, U, m.coefficients);
    }
  }
  m.feature_offsets.push_back(static_cast<std::uint32_t>(nv * F));
  return m;
}

}  // namespace zhskin::test
