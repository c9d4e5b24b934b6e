// Animation sampling and joint matrices (zhskin/runtime/character.hpp, docs/characters.md).
#include <algorithm>
#include <cmath>

#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/error.hpp"

namespace zhskin {

namespace {

// The key interval around t: returns i and u with value = lerp(key i, key i+1, u);
// before the first key (i = 0, u = 0), after the last (i = last, u = 0): clamped.
struct KeySpan {
  std::size_t i = 0;
  double u = 0;
};
KeySpan find_span(const std::vector<double>& times, double t) {
  const std::size_t n = times.size();
  if (n == 1 || !(t > times.front())) return {0, 0.0};
  if (t >= times.back()) return {n - 1, 0.0};
  const std::size_t hi = static_cast<std::size_t>(std::upper_bound(times.begin(), times.end(), t) - times.begin());
  const std::size_t lo = hi - 1;
  return {lo, (t - times[lo]) / (times[hi] - times[lo])};
}

Eigen::Vector3d lerp_keys(const std::vector<double>& times, const std::vector<Eigen::Vector3d>& v, double t) {
  const auto s = find_span(times, t);
  if (s.u == 0) return v[s.i];
  return (1 - s.u) * v[s.i] + s.u * v[s.i + 1];
}

// Spherical linear interpolation along the shorter arc (q and -q are one rotation).
Quat slerp_shortest(const Quat& a, Quat b, double u) {
  double d = a.dot(b);
  if (d < 0) {
    b.coeffs() = -b.coeffs();
    d = -d;
  }
  double wa, wb;
  if (d > 0.9999995) {  // nearly equal: lerp (then normalise) avoids dividing by sin θ ≈ 0
    wa = 1 - u;
    wb = u;
  } else {
    const double theta = std::acos(d);
    const double s = std::sin(theta);
    wa = std::sin((1 - u) * theta) / s;
    wb = std::sin(u * theta) / s;
  }
  Quat q;
  q.coeffs() = wa * a.coeffs() + wb * b.coeffs();
  return q.normalized();
}

Quat slerp_keys(const std::vector<double>& times, const std::vector<Quat>& v, double t) {
  const auto s = find_span(times, t);
  if (s.u == 0) return v[s.i];
  return slerp_shortest(v[s.i], v[s.i + 1], s.u);
}

}  // namespace

Pose rest_pose(const Character& c) {
  Pose p(c.joints.size());
  for (std::size_t j = 0; j < c.joints.size(); ++j) p[j] = c.joints[j].bind_local;
  return p;
}

void sample_clip(const Character& c, const Clip& clip, double t, Pose& out) {
  if (!std::isfinite(t)) fail("clip " + clip.name + ": the time " + std::to_string(t) + " is not finite");
  out.resize(c.joints.size());
  for (std::size_t j = 0; j < c.joints.size(); ++j) out[j] = c.joints[j].bind_local;
  for (const auto& tr : clip.tracks) {
    auto& x = out[tr.joint];
    if (!tr.translations.empty()) x.translation = lerp_keys(tr.translation_times, tr.translations, t);
    if (!tr.rotations.empty()) x.rotation = slerp_keys(tr.rotation_times, tr.rotations, t);
    if (!tr.scales.empty()) x.scale = lerp_keys(tr.scale_times, tr.scales, t);
  }
}

Pose sample_clip(const Character& c, const Clip& clip, double t) {
  Pose p;
  sample_clip(c, clip, t, p);
  return p;
}

std::vector<double> clip_times(const Clip& clip, std::size_t n) {
  std::vector<double> t(n);
  for (std::size_t i = 0; i < n; ++i) t[i] = n == 1 ? 0.0 : clip.duration * static_cast<double>(i) / static_cast<double>(n - 1);
  return t;
}

void global_matrices(const Character& c, const Pose& pose, std::vector<Mat4>& out) {
  if (pose.size() != c.joints.size())
    fail("pose has " + std::to_string(pose.size()) + " joints, the character " + std::to_string(c.joints.size()));
  out.resize(c.joints.size());
  for (std::size_t j = 0; j < c.joints.size(); ++j) {
    const int p = c.joints[j].parent;  // parents come first
    out[j] = (p < 0 ? c.root_transform : out[p]) * pose[j].matrix();
  }
}

void skinning_matrices(const Character& c, const std::vector<Mat4>& globals, std::vector<Mat4>& out) {
  out.resize(c.bones.size());
  for (std::size_t b = 0; b < c.bones.size(); ++b) out[b] = globals[c.bones[b].joint] * c.bones[b].inverse_bind;
}

std::vector<Mat4> pose_skinning_matrices(const Character& c, const Pose& pose) {
  std::vector<Mat4> g, s;
  global_matrices(c, pose, g);
  skinning_matrices(c, g, s);
  return s;
}

void check_pose(const Character& c, const Pose& pose, const std::string& what) {
  if (pose.size() != c.joints.size())
    fail(what + ": pose has " + std::to_string(pose.size()) + " joints, the character " +
                 std::to_string(c.joints.size()));
  for (std::size_t j = 0; j < pose.size(); ++j)
    if (!pose[j].translation.allFinite() || !pose[j].rotation.coeffs().allFinite() || !pose[j].scale.allFinite())
      fail(what + ": pose joint " + std::to_string(j) + " is not finite");
}

}  // namespace zhskin
