// Environment maps for the lighting tests: built from a function of the direction, and their
// total power Σ L Ω (texels read as piecewise constant). Header-only, runtime only.
#pragma once

#include <functional>

#include "zhskin/runtime/lighting.hpp"

namespace zhskin::test {

inline EnvironmentMap map_from(int width, const std::function<Eigen::Vector3d(const Vec3&)>& f) {
  EnvironmentMap m;
  m.width = width, m.height = width / 2;
  for (int y = 0; y < m.height; ++y)
    for (int x = 0; x < m.width; ++x) {
      const Eigen::Vector3d c = f(equirect_direction((x + 0.5) / m.width, (y + 0.5) / m.height));
      m.rgb.insert(m.rgb.end(), {float(c.x()), float(c.y()), float(c.z())});
    }
  return m;
}

inline Eigen::Vector3d map_power(const EnvironmentMap& m) {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (int y = 0; y < m.height; ++y)
    for (int x = 0; x < m.width; ++x)
      p += equirect_texel_solid_angle(y, m.width, m.height) * m.texel(x, y).cast<double>();
  return p;
}

}  // namespace zhskin::test
