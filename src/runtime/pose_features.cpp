// Pose features for the linear pose model (METHOD.md §4; docs/characters.md, "Pose
// features"): local joint rotations relative to the bind pose, for the joints that
// move, below the skeleton root, plus a constant 1.
#include <algorithm>
#include <cmath>

#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/sh.hpp"

namespace zhskin {

int feature_width(FeatureEncoding e) {
  switch (e) {
    case FeatureEncoding::axis_angle: return 3;
    case FeatureEncoding::quaternion: return 4;
    case FeatureEncoding::matrix: return 9;
    case FeatureEncoding::geometric: return 12;
  }
  return 3;
}

const char* feature_encoding_name(FeatureEncoding e) {
  switch (e) {
    case FeatureEncoding::axis_angle: return "axis-angle";
    case FeatureEncoding::quaternion: return "quaternion";
    case FeatureEncoding::matrix: return "matrix";
    case FeatureEncoding::geometric: return "geometric";
  }
  return "?";
}

FeatureEncoding parse_feature_encoding(const std::string& name) {
  for (auto e : {FeatureEncoding::axis_angle, FeatureEncoding::quaternion, FeatureEncoding::matrix,
                 FeatureEncoding::geometric})
    if (name == feature_encoding_name(e)) return e;
  fail("unknown pose feature encoding '" + name + "' (expected axis-angle, quaternion, matrix or geometric)");
}

namespace {

// Joints that drive a bone carrying some weight.
std::vector<char> weighted_joints(const Character& c) {
  std::vector<char> used_bone(c.bones.size(), 0);
  for (std::size_t q = 0; q < c.weights.bones.size(); ++q)
    if (c.weights.values[q] > 0) used_bone[c.weights.bones[q]] = 1;
  std::vector<char> w(c.joints.size(), 0);
  for (std::size_t b = 0; b < c.bones.size(); ++b)
    if (used_bone[b]) w[c.bones[b].joint] = 1;
  return w;
}

int depth(const Character& c, int j) {
  int d = 0;
  while (c.joints[j].parent >= 0) j = c.joints[j].parent, ++d;
  return d;
}

int common_ancestor(const Character& c, int a, int b) {
  int da = depth(c, a), db = depth(c, b);
  while (da > db) a = c.joints[a].parent, --da;
  while (db > da) b = c.joints[b].parent, --db;
  while (a != b) {
    a = c.joints[a].parent;
    b = c.joints[b].parent;
    if (a < 0 || b < 0) return -1;  // separate trees
  }
  return a;
}

double rotation_angle_between(const Quat& a, const Quat& b) {
  const double d = std::min(1.0, std::abs(a.normalized().dot(b.normalized())));
  return 2.0 * std::acos(d);
}

}  // namespace

int skeleton_root(const Character& c) {
  const auto w = weighted_joints(c);
  int root = -2;  // none seen yet
  for (std::size_t j = 0; j < c.joints.size(); ++j) {
    if (!w[j]) continue;
    root = root == -2 ? static_cast<int>(j) : common_ancestor(c, root, static_cast<int>(j));
    if (root == -1) return -1;  // weighted joints in separate trees: nothing is "below" a common root
  }
  return root < 0 ? -1 : root;
}

std::vector<int> moving_joints(const Character& c, const std::vector<std::string>& clip_names, double threshold) {
  const int root = skeleton_root(c);
  if (root < 0) return {};
  const std::size_t nj = c.joints.size();
  // relevant: strict descendants of root that are ancestors-or-self of a weighted joint.
  const auto w = weighted_joints(c);
  std::vector<char> above_weighted(nj, 0);
  for (std::size_t j = nj; j-- > 0;) {  // children come after parents: sweep backwards
    if (w[j]) above_weighted[j] = 1;
    if (above_weighted[j] && c.joints[j].parent >= 0) above_weighted[c.joints[j].parent] = 1;
  }
  std::vector<char> below_root(nj, 0);
  for (std::size_t j = 0; j < nj; ++j) {
    const int p = c.joints[j].parent;
    below_root[j] = p >= 0 && (p == root || below_root[p]);
  }
  std::vector<const Clip*> clips;
  if (clip_names.empty()) {
    for (const auto& cl : c.clips) clips.push_back(&cl);
  } else {
    for (const auto& name : clip_names) clips.push_back(&c.clip(name));
  }
  std::vector<int> out;
  for (std::size_t j = 0; j < nj; ++j) {
    if (!below_root[j] || !above_weighted[j]) continue;
    // Every rotation value this joint takes in the clips: its keys, or its bind rotation
    // in a clip without rotation keys for it.
    bool have_ref = false, moves = false;
    Quat ref;
    auto visit = [&](const Quat& q) {
      if (!have_ref) {
        ref = q;
        have_ref = true;
      } else if (rotation_angle_between(ref, q) > threshold) {
        moves = true;
      }
    };
    for (const Clip* cl : clips) {
      const JointTrack* tr = nullptr;
      for (const auto& t : cl->tracks)
        if (t.joint == static_cast<std::int32_t>(j)) tr = &t;
      if (tr && !tr->rotations.empty()) {
        for (const auto& q : tr->rotations) visit(q);
      } else {
        visit(c.joints[j].bind_local.rotation);
      }
    }
    if (moves) out.push_back(static_cast<int>(j));
  }
  return out;
}

namespace {

// The frame geometric features are measured in: the common ancestor of every feature
// joint's parent (the skeleton root for moving_joints), -1 when there is none.
int geometric_reference_joint(const Character& c, const std::vector<int>& joints) {
  int a = -2;
  for (const int j : joints) {
    const int p = c.joints[j].parent;
    if (p < 0) return -1;
    a = a == -2 ? p : common_ancestor(c, a, p);
    if (a < 0) return -1;
  }
  return a < 0 ? -1 : a;
}

// Origin and scale-free rotation of G = G_A⁻¹ G_j: 12 values (see FeatureEncoding::geometric).
void geometric_values(const Mat4& g, double length_scale, double* o) {
  for (int a = 0; a < 3; ++a) *o++ = g(a, 3) / length_scale;
  Mat3 r = g.topLeftCorner<3, 3>();
  for (int b = 0; b < 3; ++b) {
    const double n = r.col(b).norm();
    if (n > 0) r.col(b) /= n;
  }
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) *o++ = r(a, b);
}

// G_A⁻¹ (the reference joint's global inverse; without one, the root transform's: the features
// never depend on where the character stands).
Mat4 to_reference(const GeometricBind& g, const std::vector<Mat4>& globals) {
  return g.reference >= 0 ? Mat4(globals[g.reference].inverse()) : g.root_inverse;
}

}  // namespace

GeometricBind geometric_bind(const Character& c, const PoseFeatureSpec& spec) {
  GeometricBind g;
  g.reference = geometric_reference_joint(c, spec.joints);
  g.root_inverse = c.root_transform.inverse();
  std::vector<Mat4> globals;
  global_matrices(c, rest_pose(c), globals);
  const Mat4 to_ref = to_reference(g, globals);
  g.length_scale = 0;
  for (const int j : spec.joints) g.length_scale = std::max(g.length_scale, (to_ref * globals[j]).col(3).head<3>().norm());
  if (!(g.length_scale > 0)) g.length_scale = 1;
  g.bind.resize(spec.joints.size() * 12);
  for (std::size_t k = 0; k < spec.joints.size(); ++k)
    geometric_values(to_ref * globals[spec.joints[k]], g.length_scale, &g.bind[12 * k]);
  return g;
}

void geometric_features(const GeometricBind& g, const PoseFeatureSpec& spec, const std::vector<Mat4>& globals,
                        double* out) {
  if (g.bind.size() != 12 * spec.joints.size()) fail("geometric features: the bind values are not the spec's");
  for (const int j : spec.joints)
    if (j < 0 || std::size_t(j) >= globals.size()) fail("feature joint " + std::to_string(j) + " out of range");
  const Mat4 to_ref = to_reference(g, globals);
  for (std::size_t k = 0; k < spec.joints.size(); ++k) {
    geometric_values(to_ref * globals[spec.joints[k]], g.length_scale, out);
    for (int i = 0; i < 12; ++i) out[i] -= g.bind[12 * k + i];
    out += 12;
  }
  *out = 1.0;
}

namespace {

void geometric_features(const Character& c, const PoseFeatureSpec& spec, const Pose& pose, double* out) {
  std::vector<Mat4> globals;
  global_matrices(c, pose, globals);
  geometric_features(geometric_bind(c, spec), spec, globals, out);
}

}  // namespace

void pose_features(const Character& c, const PoseFeatureSpec& spec, const Pose& pose, double* out) {
  if (pose.size() != c.joints.size())
    fail("pose has " + std::to_string(pose.size()) + " joints, the character " + std::to_string(c.joints.size()));
  for (const int j : spec.joints)
    if (j < 0 || j >= static_cast<int>(c.joints.size())) fail("feature joint " + std::to_string(j) + " out of range");
  if (spec.encoding == FeatureEncoding::geometric) return geometric_features(c, spec, pose, out);
  double* o = out;
  for (const int j : spec.joints) {
    // q_rel = q_bind⁻¹ · q_pose: R_pose = R_bind · R_rel (METHOD.md §4). One sign of the
    // double cover, w >= 0, so the angle is in [0, π].
    Quat q = (c.joints[j].bind_local.rotation.conjugate() * pose[j].rotation).normalized();
    if (q.w() < 0) q.coeffs() = -q.coeffs();
    switch (spec.encoding) {
      case FeatureEncoding::axis_angle: {
        const Eigen::Vector3d v = q.vec();
        const double s = v.norm();
        // angle·axis = 2 atan2(|v|, w) v/|v|; the factor tends to 2/w as |v| -> 0.
        const double f = s > 1e-12 ? 2.0 * std::atan2(s, q.w()) / s : 2.0 / q.w();
        *o++ = f * v.x();
        *o++ = f * v.y();
        *o++ = f * v.z();
        break;
      }
      case FeatureEncoding::quaternion:
        *o++ = q.x();
        *o++ = q.y();
        *o++ = q.z();
        *o++ = q.w();
        break;
      case FeatureEncoding::matrix: {
        const Mat3 r = q.toRotationMatrix();
        for (int a = 0; a < 3; ++a)
          for (int b = 0; b < 3; ++b) *o++ = r(a, b);
        break;
      }
      case FeatureEncoding::geometric: break;  // handled above
    }
  }
  *o = 1.0;
}

std::vector<double> pose_features(const Character& c, const PoseFeatureSpec& spec, const Pose& pose) {
  std::vector<double> f(spec.size());
  pose_features(c, spec, pose, f.data());
  return f;
}

}  // namespace zhskin
