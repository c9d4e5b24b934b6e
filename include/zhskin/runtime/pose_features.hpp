// Pose features x (METHOD.md §4): the encodings of a pose that step 1 of the shading reads,
// and the joints they use.
#pragma once

#include <string>
#include <vector>

#include "zhskin/runtime/animation.hpp"

namespace zhskin {

enum class FeatureEncoding {
  axis_angle,  // 3 values per joint: angle·axis of q_rel, angle in [0, π] (q_rel.w >= 0)
  quaternion,  // 4 values per joint: q_rel (x, y, z, w) with w >= 0
  matrix,      // 9 values per joint: R(q_rel) row-major
  // 12 values per joint, from the joint's transform in the frame of the features' common
  // ancestor A (the deepest joint above every feature joint's parent), G = G_A⁻¹ G_j, minus
  // the same in the bind pose: the joint's origin (3, divided by the largest bind-pose origin
  // distance from A, so the values are O(1) at any unit) and the columns of G's rotation
  // (9, row-major, scale removed). Occlusion depends on where limbs are relative to each
  // other, which is closer to linear in these than in chained local rotations
  // (docs/generalisation.md).
  geometric,
};
int feature_width(FeatureEncoding e);  // 3, 4, 9 or 12
FeatureEncoding parse_feature_encoding(const std::string& name);  // axis-angle, quaternion, matrix, geometric
const char* feature_encoding_name(FeatureEncoding e);

// The skeleton root: the deepest joint that is an ancestor-or-self of every joint that
// drives a bone with weight. Its own transform and its ancestors' only place the whole
// character, so features never use them. -1 for a character without weights.
int skeleton_root(const Character& c);

// Joints whose local rotation varies in the given clips (all clips when empty): the
// strict descendants of the skeleton root that are ancestors-or-self of a weighted
// joint, whose rotation keys in those clips deviate from that joint's first key by more
// than threshold_radians somewhere. Ascending indices.
inline constexpr double kMovingJointThreshold = 0.5 * 3.14159265358979323846 / 180.0;  // 0.5°
std::vector<int> moving_joints(const Character& c, const std::vector<std::string>& clips = {},
                               double threshold_radians = kMovingJointThreshold);

struct PoseFeatureSpec {
  std::vector<int> joints;  // usually moving_joints(c)
  FeatureEncoding encoding = FeatureEncoding::axis_angle;
  std::size_t size() const { return joints.size() * feature_width(encoding) + 1; }
};

// Features of a pose: per joint j in spec.joints (in order) the local rotation relative
// to the bind pose, q_rel = q_bind⁻¹ · q_pose (so R_pose = R_bind · R_rel), encoded per
// spec.encoding; then a constant 1. Writes spec.size() values.
void pose_features(const Character& c, const PoseFeatureSpec& spec, const Pose& pose, double* out);
std::vector<double> pose_features(const Character& c, const PoseFeatureSpec& spec, const Pose& pose);

// The geometric encoding's pose-independent part: the reference joint A, the length scale and
// the bind pose's 12 values per feature joint. pose_features builds it on every call; a runtime
// that shades many frames keeps one (ShadeTables).
struct GeometricBind {
  int reference = -1;           // A, or -1: the root transform's frame
  Mat4 root_inverse = Mat4::Identity();
  double length_scale = 1;
  std::vector<double> bind;     // 12 per feature joint
};
GeometricBind geometric_bind(const Character& c, const PoseFeatureSpec& spec);
// The geometric features of a pose from its global matrices (global_matrices(c, pose)): what
// pose_features gives for the geometric encoding. Writes spec.size() values.
void geometric_features(const GeometricBind& g, const PoseFeatureSpec& spec, const std::vector<Mat4>& globals,
                        double* out);

}  // namespace zhskin
