// The runtime character (METHOD.md §2, §9): one welded, skinned triangle mesh, its
// skeleton and its animation clips, as data. No assimp here: characters come from
// zhskin/offline/import.hpp (offline), from the runtime character file (character_file.hpp,
// docs/formats.md "Runtime character file") or from the procedural builders
// (procedural.hpp). Posing them: animation.hpp; skinning: skinning.hpp; pose features:
// pose_features.hpp.
//
// Spaces and conventions (docs/characters.md has the long form):
//   * "Character space" is the space of rest_positions, and rest_positions (with
//     rest_normals, rest_tangents) are the bind-pose geometry: exactly what skinning at
//     rest_pose(c) (every joint at bind_local) produces. World = root_transform ·
//     character space. For an imported file that is the file's world space with each
//     skinned mesh placed by its bones' bind matrices, which need not be its node's own
//     transform (docs/characters.md, "Spaces and conventions").
//   * Joints are stored parents-first (parent < own index; the root has parent -1).
//     A joint's local transform is T·R·S (translate · rotate · scale, column vectors).
//     Global joint matrix: G_j = root_transform · L_root · ... · L_j.
//   * Skinning goes through "bones": a bone is a joint plus an inverse bind matrix
//     (character space -> joint space at bind; assimp's aiBone::mOffsetMatrix composed
//     with the inverse of the mesh's bind placement C). Skinning matrix of bone k:
//     S_k = G_joint(k) · inverse_bind_k. Several bones may share a joint (when two meshes
//     disagree on its bind matrix); vertices rigid on a node get a bone on that node.
//   * Linear blend skinning with the per-vertex weights (sum 1 per vertex):
//       M = Σ_k w_k S_k,  p' = M p,  n' = cof(A) n / |.|,  t' = A t,
//     A the upper-left 3x3 of M and cof(A) its cofactor matrix (= det(A) A⁻ᵀ, taken with
//     the sign of det(A)): the exact inverse transpose up to a positive factor, equal to
//     A itself for rigid blends. The frame F = [t b n] (METHOD.md §2): t' made
//     orthogonal to n' (Gram-Schmidt) and normalised, b = n × t.
//   * Times are seconds. Rotations are unit quaternions (Eigen: w, x, y, z; stored x y z w).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>


namespace zhskin {

using Mat4 = Eigen::Matrix4d;
using Vec3f = Eigen::Vector3f;
using Quat = Eigen::Quaterniond;

// Local joint transform T·R·S.
struct Transform {
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  Quat rotation = Quat::Identity();  // unit
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();

  Mat4 matrix() const;  // T·R·S as a 4x4 affine matrix
  // Polar-style decomposition of an affine matrix with positive scales (a negative
  // determinant is carried by a negative x scale). Shear is lost (the importer warns).
  static Transform from_matrix(const Mat4& m);
};

struct Joint {
  std::string name;
  std::int32_t parent = -1;  // index of the parent joint, < own index; -1 for a root
  Transform bind_local;      // the rest pose = the bind pose (the node's local transform in
                             // the file, unless that is not the skin's bind: docs/characters.md)
};

struct Bone {
  std::int32_t joint = 0;                      // which joint drives it
  Mat4 inverse_bind = Mat4::Identity();        // character space -> joint space at bind
};

// Keyframe track of one joint in one clip. Times ascending, seconds. An empty key list
// means "this component keeps the joint's bind value".
struct JointTrack {
  std::int32_t joint = 0;
  std::vector<double> translation_times;
  std::vector<Eigen::Vector3d> translations;
  std::vector<double> rotation_times;
  std::vector<Quat> rotations;
  std::vector<double> scale_times;
  std::vector<Eigen::Vector3d> scales;

  std::size_t key_count() const { return translations.size() + rotations.size() + scales.size(); }
};

struct Clip {
  std::string name;
  double duration = 0;          // seconds, >= the last key time (importer extends it)
  double ticks_per_second = 0;  // as imported (informational; times are already seconds)
  std::vector<JointTrack> tracks;  // at most one per joint

  std::size_t key_count() const;
};

// Per-vertex bone weights in CSR form: vertex v has the weights
// [offsets[v], offsets[v+1]) of bones / values, each positive, summing to 1 (to float
// rounding), sorted by decreasing weight. offsets has vertex_count() + 1 entries.
struct SkinWeights {
  std::vector<std::uint32_t> offsets;
  std::vector<std::uint32_t> bones;
  std::vector<float> values;

  std::size_t influences(std::size_t v) const { return offsets[v + 1] - offsets[v]; }
  std::size_t max_influences() const;
};

struct Character {
  std::string name;                   // e.g. the source file's stem
  std::vector<Vec3f> rest_positions;  // character space, welded
  std::vector<Vec3f> rest_normals;    // unit
  std::vector<Vec3f> rest_tangents;   // unit, ⟂ normal: first column of frame_from_z(normal)
  std::vector<std::uint32_t> triangles;  // 3 indices per triangle, counter-clockwise = front
  std::vector<Joint> joints;
  std::vector<Bone> bones;
  SkinWeights weights;
  std::vector<Clip> clips;
  Mat4 root_transform = Mat4::Identity();  // character space -> world (placement)

  std::size_t vertex_count() const { return rest_positions.size(); }
  std::size_t triangle_count() const { return triangles.size() / 3; }

  // Throws Error("<what>: ...") naming the first inconsistency (sizes, indices out of
  // range, parents not before children, NaN/Inf, weights not positive or not summing to
  // 1 within 1e-4, unsorted key times, non-unit quaternions ...).
  void validate(const std::string& what = "character") const;

  // The clip of that exact name; throws Error listing the clip names that exist.
  const Clip& clip(std::string_view clip_name) const;
  int find_joint(std::string_view joint_name) const;  // -1 when absent
};

// Recomputes rest_tangents from rest_normals (frame_from_z, METHOD.md §2).
void compute_rest_tangents(Character& c);

// Axis-aligned bounding box of a point set: {min, max}. Empty set -> {0, 0}.
struct Box3 {
  Eigen::Vector3d min = Eigen::Vector3d::Zero();
  Eigen::Vector3d max = Eigen::Vector3d::Zero();
  double diagonal() const { return (max - min).norm(); }
};
Box3 bounding_box(const std::vector<Vec3f>& points);

}  // namespace zhskin
