// Issue 24: the stored rest geometry of a character is its bind pose. Skinning at the rest
// pose (every joint at bind_local) must give back the stored rest positions, normals and
// tangents: this measures how far it lands, with both skinners (the float SIMD one the
// runtime uses and the double reference). Header-only, for runtime and offline tests.
#pragma once

#include <algorithm>
#include <cmath>

#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/skinning.hpp"

namespace zhskin::test {

struct BindPoseError {
  double position = 0;  // worst |skinned − stored|, × 1 / the rest box diagonal
  double normal = 0;    // worst angle between skinned and stored normal, radians
  double tangent = 0;   // the same for the tangent
  double diagonal = 0;  // of the stored rest box
};

inline double angle_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));  // accurate for small angles too
}

inline BindPoseError bind_pose_error(const Character& c) {
  BindPoseError e;
  e.diagonal = bounding_box(c.rest_positions).diagonal();
  const Pose rest = rest_pose(c);
  const SkinnedMeshD ref = skin_reference(c, pose_skinning_matrices(c, rest));
  SkinnedMesh fast;
  Skinner(c).skin_pose(rest, fast, Threading::serial);
  for (std::size_t v = 0; v < c.vertex_count(); ++v) {
    const Eigen::Vector3d p = c.rest_positions[v].cast<double>(), n = c.rest_normals[v].cast<double>(),
                          t = c.rest_tangents[v].cast<double>();
    for (const auto& [sp, sn, st] :
         {std::tuple{ref.positions[v], ref.normals[v], ref.tangents[v]},
          std::tuple{Eigen::Vector3d(fast.position(v).cast<double>()), Eigen::Vector3d(fast.normal(v).cast<double>()),
                     Eigen::Vector3d(fast.tangent(v).cast<double>())}}) {
      e.position = std::max(e.position, (sp - p).norm() / e.diagonal);
      e.normal = std::max(e.normal, angle_between(sn, n));
      e.tangent = std::max(e.tangent, angle_between(st, t));
    }
  }
  return e;
}

// The limits: 1e-5 of the box diagonal, 1e-4 rad.
inline constexpr double kBindPositionTolerance = 1e-5, kBindAngleTolerance = 1e-4;

}  // namespace zhskin::test
