// The import's working state (import.cpp: the assimp scene traversal, the bind pose, the
// clips; import_weld.cpp: the split vertices, their normals and the weld). Private to
// src/offline; import.cpp's file comment gives the steps.
#pragma once

#include <assimp/scene.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <map>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "zhskin/offline/import.hpp"
#include "zhskin/runtime/error.hpp"

namespace zhskin::import_detail {

inline constexpr double kPi = 3.14159265358979323846;

// Node hierarchies deeper than this are refused (real skeletons are < 100 deep). assimp's
// parsers and its scene validation recurse once per level, so the import runs on a thread
// with a large stack (import_isolated.hpp) that survives far deeper files than the limit
// instead of overflowing (docs/robustness.md).
inline constexpr int kMaxNodeDepth = 1000;

Mat4 to_mat4(const aiMatrix4x4& a);
// x with 6 significant digits, for messages.
std::string fmt(double x);

// A raw (split) vertex before welding.
struct SplitVertex {
  Eigen::Vector3d p;
  Eigen::Vector3d n;
  std::vector<std::pair<std::uint32_t, double>> w;  // (bone, weight), sorted by bone, sum 1
};

// Uniform-grid hash over positions: finds the earlier points within eps of a query.
class PointGrid {
 public:
  explicit PointGrid(double cell) : cell_(cell > 0 ? cell : 1e-30) {}
  template <class F>
  void for_near(const Eigen::Vector3d& p, F&& f) const {
    const auto c = cell_of(p);
    for (long dx = -1; dx <= 1; ++dx)
      for (long dy = -1; dy <= 1; ++dy)
        for (long dz = -1; dz <= 1; ++dz) {
          auto it = cells_.find(key(c[0] + dx, c[1] + dy, c[2] + dz));
          if (it == cells_.end()) continue;
          for (auto idx : it->second)
            if (f(idx)) return;
        }
  }
  void insert(const Eigen::Vector3d& p, std::uint32_t idx) {
    const auto c = cell_of(p);
    cells_[key(c[0], c[1], c[2])].push_back(idx);
  }

 private:
  std::array<long, 3> cell_of(const Eigen::Vector3d& p) const {
    return {static_cast<long>(std::floor(p.x() / cell_)), static_cast<long>(std::floor(p.y() / cell_)),
            static_cast<long>(std::floor(p.z() / cell_))};
  }
  static std::uint64_t key(long x, long y, long z) {
    const auto h = [](long v) { return static_cast<std::uint64_t>(v) * 0x9E3779B97F4A7C15ull; };
    return h(x) ^ (h(y) >> 1) ^ (h(z) << 1) ^ (static_cast<std::uint64_t>(y) * 0xC2B2AE3D27D4EB4Full) ^
           (static_cast<std::uint64_t>(z) * 0x165667B19E3779F9ull);
  }
  double cell_;
  std::unordered_map<std::uint64_t, std::vector<std::uint32_t>> cells_;
};

// True when two sorted weight lists agree within tol (missing entries weigh 0).
bool same_weights(const SplitVertex& a, const SplitVertex& b, double tol);

struct Importer {
  std::string path;
  ImportOptions opt;
  ImportReport rep;
  Character ch;
  const aiScene* scene = nullptr;

  std::vector<const aiNode*> nodes;  // parents first
  std::vector<int> node_parent;
  std::vector<Mat4> node_global;     // at bind (the file's node transforms)
  std::unordered_map<const aiNode*, int> node_index;
  std::unordered_multimap<std::string, int> node_by_name;
  std::vector<int> node_joint;       // node -> joint or -1

  [[noreturn]] void error(const std::string& why) const { fail(path, why); }
  void warn(const std::string& w) { rep.warnings.push_back(w); }

  // Scene traversal, the bind pose and the clips (import.cpp).
  void read_nodes();
  int node_named(const std::string& name);
  void make_joints();

  // ---- the bind pose (docs/characters.md, "Spaces and conventions") ----------------------
  //
  // Skinning in assimp's convention puts a vertex v of a mesh at Σ_b w_b G_b O_b v (G_b the
  // bone's node global, O_b its offset matrix). At the rest pose (every joint at bind_local)
  // the bones of one mesh agree on C = G_b O_b, the mesh's placement at bind, whenever the
  // file's node transforms are the pose the skin was bound in. The stored rest positions
  // are then C v, and the inverse binds O_b C⁻¹, so that skinning at the rest pose gives
  // the rest positions back (S_b = G_b O_b C⁻¹ = I) and every other pose is assimp's.
  // C is not the mesh node's own transform in general (X/BCN_Epileptic.X: a quarter turn).
  // A joint whose file transform disagrees with its bones' C (the file holds another pose,
  // FBX/animation_with_skeleton.fbx) gets the transform the bind matrices state as its
  // bind_local; the clips keep the file's values as keys where they have none.
  struct MeshBind {
    bool skinned = false;                  // some bone of the mesh names a node
    Mat4 placement = Mat4::Identity();     // C: mesh space -> character space at bind
    Eigen::Matrix<double, 4, 8> corners;   // the mesh-space bounding box, homogeneous
    double size = 1;                       // diagonal of C · box
  };
  std::vector<MeshBind> mesh_bind;         // per scene mesh
  std::vector<Mat4> joint_global;          // at the rest pose, after the repairs below
  struct Repair {
    int joint;
    Transform file;      // the file's local transform, kept by the clips
    double deviation;    // of the file's transform from the bind, × the mesh's size
  };
  std::vector<Repair> repairs;
  // Below this (relative to a mesh's size) bones agree: float noise in the file's matrices.
  static constexpr double kBindTolerance = 1e-6;
  // Repairs larger than this are reported (the file's node transforms hold another pose).
  static constexpr double kBindWarning = 1e-4;

  double bind_deviation(const MeshBind& mb, const Mat4& c) const {
    return ((c - mb.placement) * mb.corners).colwise().norm().maxCoeff() / mb.size;
  }

  void bind_pose();
  void keep_file_transforms_in_clips();

  std::map<std::pair<int, std::uint64_t>, std::vector<std::uint32_t>> bone_lookup;
  std::uint32_t bone_for(int joint, const Mat4& ib);

  // Mesh expansion, normals and welding (import_weld.cpp).
  std::vector<SplitVertex> split;
  std::vector<std::uint32_t> split_tris;
  std::size_t missing_normal_meshes = 0, renormalised = 0, unweighted = 0, orphan_bones = 0;
  double worst_sum_error = 0;

  void expand_mesh(unsigned mesh_index, int node);
  bool inside_out(std::size_t tris0) const;
  void compute_normals(std::uint32_t base, unsigned nv, std::size_t tris0);
  void weld();

  template <class V, class Conv>
  void read_keys(const std::string& where, unsigned n, const V* keys, double tps, Conv conv, std::vector<double>& times,
                 auto& values, double& last) {
    std::vector<std::size_t> idx;
    for (unsigned k = 0; k < n; ++k) idx.push_back(k);
    std::stable_sort(idx.begin(), idx.end(), [&](auto a, auto b) { return keys[a].mTime < keys[b].mTime; });
    std::size_t dropped = 0;
    for (auto k : idx) {
      const double t = keys[k].mTime / tps;
      auto v = conv(keys[k].mValue);
      bool ok = std::isfinite(t) && v.coeffs().allFinite();
      if (ok && !times.empty() && !(t > times.back())) ok = false;  // repeated time: keep the first
      if (!ok) {
        ++dropped;
        continue;
      }
      times.push_back(t);
      values.push_back(v.value);
      last = std::max(last, t);
    }
    if (dropped) warn(where + ": " + std::to_string(dropped) + " keys with repeated or non-finite times/values dropped");
  }

  // The clip durations as the file states them (ticks), before keep_stated_durations
  // extends the scene's for assimp's validation.
  std::vector<double> stated_ticks;

  void keep_stated_durations(aiScene* s);
  void read_animations();
  void run(const void* memory = nullptr, std::size_t memory_size = 0);
};

}  // namespace zhskin::import_detail
