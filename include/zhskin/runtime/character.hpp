// The runtime character (METHOD.md §2, §4, §9): one welded, skinned triangle mesh,
// its skeleton, its animation clips, skinning and pose features. No assimp here:
// characters come from zhskin/offline/import.hpp (offline), from the runtime
// character file (docs/formats.md, "Runtime character file") or from the
// procedural builders at the end of this header.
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

#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/procedural.hpp"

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

// ---- the runtime character file (docs/formats.md) ---------------------------
inline constexpr char kCharacterMagic[9] = "ZHSKCHAR";
// Version 2 (issue 24): the same layout as 1; what changed is the meaning of the rest
// geometry: it is the bind pose (skinning at rest_pose gives it back). Version 1 files are
// read as they are: their rest positions may carry a transform that their inverse binds fold
// back out (the importer's old convention), which skinning gets right at every pose.
inline constexpr std::uint32_t kCharacterVersion = 2;

// Embeddable form: writes / reads the header and the whole character; read_character
// validates everything and throws one-line Errors naming reader.path().
void write_character(BinaryWriter& w, const Character& c);
Character read_character(BinaryReader& r);
void save_character(const std::string& path, const Character& c);  // atomic
Character load_character(const std::string& path);
// True when the file starts with the character magic (cheap sniff; no validation).
bool is_character_file(const std::string& path);

// ---- animation sampling ---------------------------------------------------------

// One local transform per joint.
using Pose = std::vector<Transform>;

Pose rest_pose(const Character& c);  // every joint at bind_local

// Throws Error("<what>: ...") unless the pose has one finite transform per joint of c.
void check_pose(const Character& c, const Pose& pose, const std::string& what);

// Samples a clip at time t (seconds): per component, linear interpolation of
// translation and scale, shortest-path slerp of rotation between the two keys around t;
// before the first key / after the last the end key is held (clamped). Components
// without keys keep the bind value. t is not wrapped (clamp it or wrap it yourself).
void sample_clip(const Character& c, const Clip& clip, double t, Pose& out);
Pose sample_clip(const Character& c, const Clip& clip, double t);

// n evenly spaced times over [0, duration], endpoints included (n = 1 -> {0}).
std::vector<double> clip_times(const Clip& clip, std::size_t n);

// G_j = root_transform · L_root · ... · L_j for every joint.
void global_matrices(const Character& c, const Pose& pose, std::vector<Mat4>& out);
// S_k = G_joint(k) · inverse_bind_k for every bone.
void skinning_matrices(const Character& c, const std::vector<Mat4>& globals, std::vector<Mat4>& out);
std::vector<Mat4> pose_skinning_matrices(const Character& c, const Pose& pose);

// ---- skinning ----------------------------------------------------------------------

// Skinned mesh in structure-of-arrays float layout: position p, and the vertex frame
// F = [t b n] (columns, world space, orthonormal, METHOD.md §2).
struct SkinnedMesh {
  std::size_t count = 0;
  std::vector<float> px, py, pz;  // positions
  std::vector<float> nx, ny, nz;  // unit normals (frame column 3)
  std::vector<float> tx, ty, tz;  // unit tangents ⟂ n (frame column 1)
  std::vector<float> bx, by, bz;  // b = n × t (frame column 2)

  void resize(std::size_t n);
  Vec3f position(std::size_t i) const { return {px[i], py[i], pz[i]}; }
  Vec3f normal(std::size_t i) const { return {nx[i], ny[i], nz[i]}; }
  Vec3f tangent(std::size_t i) const { return {tx[i], ty[i], tz[i]}; }
  Vec3f bitangent(std::size_t i) const { return {bx[i], by[i], bz[i]}; }
  Eigen::Matrix3f frame(std::size_t i) const;  // columns t, b, n
  std::vector<Vec3f> positions() const;        // AoS copy (for ray tracers, pictures)
  std::vector<Vec3f> normals() const;
};

enum class Threading { serial, parallel };  // parallel: oneTBB over vertex blocks

// Fast single-precision linear blend skinner (AVX2 on blocks of 8 vertices, oneTBB over
// blocks). Precomputes a padded fixed-k weight layout (k = the character's max
// influences) at construction; skin() allocates nothing once `out` has the right size
// (for up to 512 bones). Keeps a pointer to c: c must outlive the skinner, unchanged.
// Thread-safe for concurrent skin() calls on different outputs; serial and parallel
// runs give bit-identical results.
class Skinner {
 public:
  explicit Skinner(const Character& c);
  // skinning: one matrix per bone (pose_skinning_matrices).
  void skin(const std::vector<Mat4>& skinning, SkinnedMesh& out, Threading threading = Threading::parallel) const;
  void skin_pose(const Pose& pose, SkinnedMesh& out, Threading threading = Threading::parallel) const;
  std::size_t vertex_count() const { return n_; }
  int influences() const { return k_; }

 private:
  const Character* c_;
  std::size_t n_ = 0;
  int k_ = 0;
  // Blocks of 8 vertices (lanes), structure of arrays inside a block:
  std::vector<float> rest_;          // [block][p x y z, n x y z, t x y z][lane]
  std::vector<std::uint32_t> bone_;  // [block][k_][lane], padded with bone 0 / weight 0
  std::vector<float> weight_;        // [block][k_][lane]
};

// Scalar double-precision reference skinning (for tests): the same formulas as Skinner.
struct SkinnedMeshD {
  std::vector<Eigen::Vector3d> positions, normals, tangents, bitangents;
};
SkinnedMeshD skin_reference(const Character& c, const std::vector<Mat4>& skinning);

// ---- pose features (METHOD.md §4) ----------------------------------------------------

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

// ---- procedural characters (tests, examples) --------------------------------------

// A two-bone bending tube above a ground plane. The tube is a closed, capped cylinder of
// radius r along +z from z = gap to z = gap + length; joint 0 "root" at the origin
// carries the lower half and the plane (rigid), joint 1 "bend" (child of root, at
// z_joint = gap + length/2) the upper half; weights blend smoothly (smoothstep) over
// |z - z_joint| < blend. Clip "bend": joint 1 rotates about +x from 0 to bend_degrees
// (linear in angle, clip_keys keys over duration seconds), so the upper half tips
// toward -y. The plane is a square of side plane_size at z = 0, normal +z (two
// triangles, 4 vertices), present when with_plane.
struct TubeParams {
  int segments = 24;  // vertices around the circumference (>= 3)
  int rings = 17;     // rings along the side (>= 3; odd puts a ring exactly at z_joint)
  double radius = 0.1;
  double length = 1.0;
  double gap = 0.05;   // distance from the plane to the bottom cap
  double blend = 0.1;  // half-width of the weight transition
  double bend_degrees = 90;
  int clip_keys = 10;
  double duration = 1.0;
  bool with_plane = true;
  double plane_size = 2.0;
};

// Vertex layout (documented so tests can pick vertices):
//   side rings: ring i at z = gap + length·i/(rings-1), segment s at φ = 2π s/segments,
//     position (r sin φ, r cos φ, z), radial normal (sin φ, cos φ, 0); index
//     i*segments + s. s = 0 is the +y side, s = segments/2 (even segments) the -y side.
//   bottom cap: centre then a rim ring (normal -z); top cap: centre then a rim (normal +z);
//   then the plane's 4 vertices (if any).
struct Tube {
  Character character;
  TubeParams params;
  int side_vertex(int ring, int segment) const { return ring * params.segments + segment; }
  int bottom_centre() const;  // faces the plane (normal -z)
  int top_centre() const;     // the tip: normal +z at rest; unoccluded at rest
  // Side vertex at the ring nearest z_joint on the -y side (the crook's inner side):
  // unoccluded at rest without the plane (straight tube is convex), occluded by the
  // upper half when bent.
  int crook_inner() const;
  // Side vertex on the +y side at the lower quarter of the tube: its hemisphere
  // (normal +y) is never reached by the tube in any pose of the clip; with the plane,
  // its downward directions hit the plane.
  int outer_lower() const;
  int first_plane_vertex() const;  // -1 without plane
};
Tube make_bending_tube(const TubeParams& p = {});

// A closed axis-aligned box of half-size outer_half with a closed cubic cavity of
// half-size inner_half inside (both centred at the origin), each face a grid of
// (subdivisions+1)² vertices with the flat face normal (outer faces point out, cavity
// faces point into the cavity). One joint, no clips: a static one-pose character.
// Every cavity vertex sees nothing (its whole hemisphere hits the cavity walls).
struct CavityBox {
  Character character;
  std::vector<int> cavity_vertices;  // vertices of the inner (cavity) surface
  std::vector<int> outer_vertices;   // vertices of the outer surface
};
CavityBox make_cavity_box(double outer_half = 1.0, double inner_half = 0.5, int subdivisions = 2);

}  // namespace zhskin
