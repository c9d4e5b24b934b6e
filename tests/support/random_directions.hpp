// Random directions and rotations for the tests: each from a fresh standard normal
// distribution (a normalised Gaussian vector, or quaternion), deterministic for the generator.
#pragma once

#include <Eigen/Geometry>
#include <random>

#include "zhskin/runtime/sh.hpp"

namespace zhskin::test {

// A direction uniform on the unit sphere.
inline Vec3 random_direction(std::mt19937& rng) {
  std::normal_distribution<double> n;
  return Vec3(n(rng), n(rng), n(rng)).normalized();
}

// A rotation uniform over SO(3).
inline Mat3 random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> n;
  return Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized().toRotationMatrix();
}

}  // namespace zhskin::test
