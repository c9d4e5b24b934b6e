// Runtime character: transforms, validation, look-ups (zhskin/runtime/character.hpp).
#include "zhskin/runtime/character.hpp"

#include <algorithm>
#include <Eigen/SVD>
#include <cmath>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/sh.hpp"

namespace zhskin {

Mat4 Transform::matrix() const {
  Mat4 m = Mat4::Identity();
  m.topLeftCorner<3, 3>() = rotation.toRotationMatrix() * scale.asDiagonal();
  m.topRightCorner<3, 1>() = translation;
  return m;
}

Transform Transform::from_matrix(const Mat4& m) {
  Transform t;
  t.translation = m.topRightCorner<3, 1>();
  Eigen::Matrix3d a = m.topLeftCorner<3, 3>();
  for (int i = 0; i < 3; ++i) t.scale[i] = a.col(i).norm();
  if (a.determinant() < 0) t.scale[0] = -t.scale[0];  // a mirror goes into the x scale
  Eigen::Matrix3d r = a;
  for (int i = 0; i < 3; ++i)
    if (t.scale[i] != 0) r.col(i) /= t.scale[i];
  // Nearest rotation (polar factor) of the column-normalised matrix: exact for T·R·S
  // matrices, the best rotation when there is shear.
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d rot = svd.matrixU() * svd.matrixV().transpose();
  if (rot.determinant() < 0) {
    Eigen::Matrix3d u = svd.matrixU();
    u.col(2) = -u.col(2);
    rot = u * svd.matrixV().transpose();
  }
  t.rotation = Quat(rot).normalized();
  return t;
}

std::size_t Clip::key_count() const {
  std::size_t n = 0;
  for (const auto& tr : tracks) n += tr.key_count();
  return n;
}

std::size_t SkinWeights::max_influences() const {
  std::size_t k = 0;
  for (std::size_t v = 0; v + 1 < offsets.size(); ++v) k = std::max<std::size_t>(k, offsets[v + 1] - offsets[v]);
  return k;
}

namespace {

bool finite3(const Vec3f& v) { return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z()); }
bool finite_d(const Eigen::Vector3d& v) { return v.allFinite(); }

template <class V>
void check_keys(const std::string& what, const std::string& clip, const std::string& joint, const char* comp,
                const std::vector<double>& times, const std::vector<V>& values) {
  const std::string where = what + ": clip '" + clip + "' joint '" + joint + "' " + comp + " keys";
  if (times.size() != values.size())
    fail(where + ": " + std::to_string(times.size()) + " times for " + std::to_string(values.size()) + " values");
  for (std::size_t i = 0; i < times.size(); ++i) {
    if (!std::isfinite(times[i])) fail(where + ": non-finite time");
    if (i > 0 && !(times[i] > times[i - 1])) fail(where + ": times not strictly increasing at key " + std::to_string(i));
  }
}

}  // namespace

void Character::validate(const std::string& what) const {
  const std::size_t n = rest_positions.size();
  auto bad = [&](const std::string& why) { fail(what + ": " + why); };
  if (rest_normals.size() != n) bad("normal count " + std::to_string(rest_normals.size()) + " != vertex count " + std::to_string(n));
  if (rest_tangents.size() != n) bad("tangent count " + std::to_string(rest_tangents.size()) + " != vertex count " + std::to_string(n));
  for (std::size_t i = 0; i < n; ++i) {
    if (!finite3(rest_positions[i])) bad("vertex " + std::to_string(i) + " has a non-finite position");
    if (!finite3(rest_normals[i]) || std::abs(rest_normals[i].norm() - 1.0f) > 1e-3f)
      bad("vertex " + std::to_string(i) + " has a non-unit normal");
    if (!finite3(rest_tangents[i]) || std::abs(rest_tangents[i].norm() - 1.0f) > 1e-3f)
      bad("vertex " + std::to_string(i) + " has a non-unit tangent");
  }
  if (triangles.size() % 3 != 0) bad("triangle index count " + std::to_string(triangles.size()) + " is not a multiple of 3");
  for (std::size_t i = 0; i < triangles.size(); ++i)
    if (triangles[i] >= n) bad("triangle " + std::to_string(i / 3) + " indexes vertex " + std::to_string(triangles[i]) + " of " + std::to_string(n));
  if (joints.empty()) bad("no joints");
  for (std::size_t j = 0; j < joints.size(); ++j) {
    const auto& jt = joints[j];
    if (jt.parent < -1 || jt.parent >= static_cast<std::int32_t>(j))
      bad("joint " + std::to_string(j) + " ('" + jt.name + "') has parent " + std::to_string(jt.parent) + " (parents must come first)");
    if (!finite_d(jt.bind_local.translation) || !finite_d(jt.bind_local.scale) || !jt.bind_local.rotation.coeffs().allFinite() ||
        std::abs(jt.bind_local.rotation.norm() - 1.0) > 1e-6)
      bad("joint '" + jt.name + "' has a non-finite or non-unit bind transform");
  }
  for (std::size_t b = 0; b < bones.size(); ++b) {
    if (bones[b].joint < 0 || bones[b].joint >= static_cast<std::int32_t>(joints.size()))
      bad("bone " + std::to_string(b) + " names joint " + std::to_string(bones[b].joint) + " of " + std::to_string(joints.size()));
    if (!bones[b].inverse_bind.allFinite()) bad("bone " + std::to_string(b) + " has a non-finite inverse bind matrix");
  }
  if (!root_transform.allFinite()) bad("non-finite root transform");
  // weights
  const auto& w = weights;
  if (w.offsets.size() != n + 1) bad("weight offsets have " + std::to_string(w.offsets.size()) + " entries, expected " + std::to_string(n + 1));
  if (w.bones.size() != w.values.size()) bad("weight bone and value counts differ");
  if (w.offsets.front() != 0 || w.offsets.back() != w.values.size()) bad("weight offsets do not span the weight arrays");
  for (std::size_t v = 0; v < n; ++v) {
    const auto b = w.offsets[v], e = w.offsets[v + 1];
    if (e < b || e > w.values.size()) bad("weight offsets decrease or overrun at vertex " + std::to_string(v));
    if (e == b) bad("vertex " + std::to_string(v) + " has no weights");
    double sum = 0;
    for (auto k = b; k < e; ++k) {
      if (w.bones[k] >= bones.size()) bad("vertex " + std::to_string(v) + " weights bone " + std::to_string(w.bones[k]) + " of " + std::to_string(bones.size()));
      if (!(w.values[k] > 0.0f) || !std::isfinite(w.values[k])) bad("vertex " + std::to_string(v) + " has a weight that is not positive");
      sum += w.values[k];
    }
    if (std::abs(sum - 1.0) > 1e-4) bad("vertex " + std::to_string(v) + " weights sum to " + std::to_string(sum));
  }
  // clips
  for (const auto& c : clips) {
    if (!std::isfinite(c.duration) || c.duration < 0) bad("clip '" + c.name + "' has a bad duration");
    std::vector<char> seen(joints.size(), 0);
    for (const auto& t : c.tracks) {
      if (t.joint < 0 || t.joint >= static_cast<std::int32_t>(joints.size()))
        bad("clip '" + c.name + "' has a track for joint " + std::to_string(t.joint) + " of " + std::to_string(joints.size()));
      if (seen[t.joint]++) bad("clip '" + c.name + "' has two tracks for joint '" + joints[t.joint].name + "'");
      const auto& jn = joints[t.joint].name;
      check_keys(what, c.name, jn, "translation", t.translation_times, t.translations);
      check_keys(what, c.name, jn, "rotation", t.rotation_times, t.rotations);
      check_keys(what, c.name, jn, "scale", t.scale_times, t.scales);
      for (const auto& v : t.translations)
        if (!v.allFinite()) bad("clip '" + c.name + "' joint '" + jn + "' has a non-finite translation key");
      for (const auto& v : t.scales)
        if (!v.allFinite()) bad("clip '" + c.name + "' joint '" + jn + "' has a non-finite scale key");
      for (const auto& q : t.rotations)
        if (!q.coeffs().allFinite() || std::abs(q.norm() - 1.0) > 1e-6)
          bad("clip '" + c.name + "' joint '" + jn + "' has a non-unit rotation key");
    }
  }
}

const Clip& Character::clip(std::string_view clip_name) const {
  for (const auto& c : clips)
    if (c.name == clip_name) return c;
  std::string names;
  for (const auto& c : clips) names += (names.empty() ? "'" : ", '") + c.name + "'";
  fail("no animation named '" + std::string(clip_name) + "' (" +
               (clips.empty() ? std::string("the character has no animations") : "animations: " + names) + ")");
}

int Character::find_joint(std::string_view joint_name) const {
  for (std::size_t j = 0; j < joints.size(); ++j)
    if (joints[j].name == joint_name) return static_cast<int>(j);
  return -1;
}

void compute_rest_tangents(Character& c) {
  c.rest_tangents.resize(c.rest_normals.size());
  for (std::size_t i = 0; i < c.rest_normals.size(); ++i) {
    const Mat3 f = frame_from_z(c.rest_normals[i].cast<double>().normalized());  // METHOD.md §2
    c.rest_tangents[i] = f.col(0).cast<float>();
  }
}

Box3 bounding_box(const std::vector<Vec3f>& points) {
  Box3 b;
  if (points.empty()) return b;
  b.min = b.max = points[0].cast<double>();
  for (const auto& p : points) {
    b.min = b.min.cwiseMin(p.cast<double>());
    b.max = b.max.cwiseMax(p.cast<double>());
  }
  return b;
}

}  // namespace zhskin
