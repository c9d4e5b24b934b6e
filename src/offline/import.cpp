// Import of skinned, animated meshes through assimp into the runtime Character
// (zhskin/offline/import.hpp; docs/characters.md, "Import").
//
// The isolation of the import from hostile files (a forked child, a large stack) is in
// import_isolated.cpp.
//
// Steps: read the scene (triangulate, drop points and lines, validate); order the node
// tree parents-first and keep the nodes that matter (bone nodes, mesh nodes and their
// ancestors) as joints; find each skinned mesh's bind placement and repair joints that are
// not at the bind pose in the file; expand every mesh instance into split vertices in
// character space at the bind pose with merged, renormalised weights; compute missing
// normals; weld; drop degenerate triangles; convert the animations.
#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>
#include <numeric>
#include <sstream>
#include <unordered_map>

#include "import_isolated.hpp"
#include "zhskin/offline/import.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/character_file.hpp"

namespace zhskin {

using import_detail::run_isolated;
using import_detail::run_with_large_stack;
using import_detail::short_message;

namespace {

constexpr double kPi = 3.14159265358979323846;

// Node hierarchies deeper than this are refused (real skeletons are < 100 deep). assimp's
// parsers and its scene validation recurse once per level, so the import runs on a thread
// with a large stack (import_isolated.hpp) that survives far deeper files than the limit
// instead of overflowing (docs/robustness.md).
constexpr int kMaxNodeDepth = 1000;

// An error from assimp as one line that says it is assimp's, and what to try where there is
// something to try (docs/characters.md, "When the importer refuses a file").
std::string importer_message(const std::string& what, const std::string& ext) {
  const std::string why = short_message(what);
  if (why.empty()) return "the importer (assimp) read nothing (an unknown format or a corrupt file)";
  std::string tip;
  auto has = [&](const char* s) { return why.find(s) != std::string::npos; };
  if (has("No suitable reader found"))
    tip = "assimp has no reader for " + (ext.empty() ? std::string("this file") : "'" + ext + "' files") +
          " or does not recognise its content: export it as glTF 2 (.glb), FBX or Collada (.dae)";
  else if (has("could not open referenced file") || has("Unable to open file"))
    tip = "the file refers to another file that is missing: keep the files it refers to beside it";
  else if (has("MDL sequence file"))
    tip = "this is a sequence file of a Half-Life model: give the model's main .mdl";
  else if (has("No meshes remaining"))
    tip = "the file holds no triangles; points and lines are dropped";
  else if (has("Validation failed"))
    tip = "the scene assimp built breaks its own rules: re-export the file, or try another format";
  else if (has("XML parse error") || has("malformed XML"))
    tip = "assimp 5.2 cannot parse this XML file: re-export it, or try another format";
  return "the importer (assimp) says: " + why + (tip.empty() ? "" : " (" + tip + ")");
}

Mat4 to_mat4(const aiMatrix4x4& a) {
  Mat4 m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = a[r][c];  // assimp: row-major storage, column vectors
  return m;
}

std::string fmt(double x) {
  std::ostringstream s;
  s.precision(6);
  s << x;
  return s.str();
}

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

bool same_weights(const SplitVertex& a, const SplitVertex& b, double tol) {
  // Union of the two sorted lists, missing entries weigh 0.
  std::size_t i = 0, j = 0;
  while (i < a.w.size() || j < b.w.size()) {
    if (j >= b.w.size() || (i < a.w.size() && a.w[i].first < b.w[j].first)) {
      if (a.w[i].second > tol) return false;
      ++i;
    } else if (i >= a.w.size() || b.w[j].first < a.w[i].first) {
      if (b.w[j].second > tol) return false;
      ++j;
    } else {
      if (std::abs(a.w[i].second - b.w[j].second) > tol) return false;
      ++i, ++j;
    }
  }
  return true;
}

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

  void read_nodes() {
    // Iterative DFS so that hostile depths cannot blow the stack.
    std::vector<std::pair<const aiNode*, int>> stack{{scene->mRootNode, -1}};
    std::vector<int> depth;  // per node, the root at 0
    while (!stack.empty()) {
      auto [nd, parent] = stack.back();
      stack.pop_back();
      if (node_index.count(nd)) error("corrupt scene: node graph is not a tree");
      const int idx = static_cast<int>(nodes.size());
      depth.push_back(parent < 0 ? 0 : depth[parent] + 1);
      if (depth.back() > kMaxNodeDepth)
        error("node hierarchy is deeper than " + std::to_string(kMaxNodeDepth) + " levels (at node '" +
              std::string(nd->mName.C_Str()) + "')");
      nodes.push_back(nd);
      node_parent.push_back(parent);
      const Mat4 local = to_mat4(nd->mTransformation);
      if (!local.allFinite()) error("node '" + std::string(nd->mName.C_Str()) + "' has a non-finite transform");
      node_global.push_back(parent < 0 ? local : Mat4(node_global[parent] * local));
      node_index[nd] = idx;
      node_by_name.emplace(nd->mName.C_Str(), idx);
      for (unsigned c = nd->mNumChildren; c-- > 0;)
        if (nd->mChildren[c]) stack.push_back({nd->mChildren[c], idx});
    }
  }

  int node_named(const std::string& name) {
    const auto n = node_by_name.count(name);
    if (n == 0) return -1;
    if (n > 1) warn("several nodes are named '" + name + "'; using the first");
    int best = INT32_MAX;
    auto [a, b] = node_by_name.equal_range(name);
    for (auto it = a; it != b; ++it) best = std::min(best, it->second);
    return best;
  }

  // Joints: bone nodes, mesh nodes and their ancestors, parents first (node order).
  void make_joints() {
    std::vector<char> need(nodes.size(), 0);
    for (std::size_t i = 0; i < nodes.size(); ++i)
      if (nodes[i]->mNumMeshes > 0) need[i] = 1;
    for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
      const aiMesh* mesh = scene->mMeshes[m];
      for (unsigned b = 0; b < mesh->mNumBones; ++b) {
        const int nd = node_named(mesh->mBones[b]->mName.C_Str());
        if (nd >= 0) need[nd] = 1;
      }
    }
    for (std::size_t i = nodes.size(); i-- > 0;)
      if (need[i] && node_parent[i] >= 0) need[node_parent[i]] = 1;
    node_joint.assign(nodes.size(), -1);
    for (std::size_t i = 0; i < nodes.size(); ++i) {
      if (!need[i]) continue;
      Joint j;
      j.name = nodes[i]->mName.C_Str();
      j.parent = node_parent[i] < 0 ? -1 : node_joint[node_parent[i]];
      const Mat4 local = to_mat4(nodes[i]->mTransformation);
      j.bind_local = Transform::from_matrix(local);
      const double err = (j.bind_local.matrix() - local).cwiseAbs().maxCoeff();
      if (err > 1e-4 * (1 + local.cwiseAbs().maxCoeff()))
        warn("joint '" + j.name + "' has a sheared transform; kept its nearest T·R·S (error " + fmt(err) + ")");
      node_joint[i] = static_cast<int>(ch.joints.size());
      ch.joints.push_back(std::move(j));
    }
  }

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

  void bind_pose() {
    const std::size_t nj = ch.joints.size();
    std::vector<int> depth(nj, 0);
    for (std::size_t j = 0; j < nj; ++j) depth[j] = ch.joints[j].parent < 0 ? 0 : depth[ch.joints[j].parent] + 1;
    joint_global.assign(nj, Mat4::Identity());
    for (std::size_t j = 0; j < nj; ++j)
      joint_global[j] = (ch.joints[j].parent < 0 ? Mat4::Identity() : joint_global[ch.joints[j].parent]) *
                        ch.joints[j].bind_local.matrix();
    // Each mesh's C from its shallowest bone (the most weight among equals): a child that
    // disagrees with its parent is the one repaired, so a chain is repaired once.
    struct Use {
      unsigned mesh;
      Mat4 offset;
      double weight;
    };
    std::vector<std::vector<Use>> uses(nj);
    mesh_bind.assign(scene->mNumMeshes, {});
    for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
      const aiMesh* mesh = scene->mMeshes[m];
      MeshBind& mb = mesh_bind[m];
      int best = -1;
      double best_weight = -1;
      for (unsigned b = 0; b < mesh->mNumBones; ++b) {
        const aiBone* bone = mesh->mBones[b];
        const int nd = node_named(bone->mName.C_Str());
        if (nd < 0 || node_joint[nd] < 0) continue;
        const Mat4 off = to_mat4(bone->mOffsetMatrix);
        if (!off.allFinite()) error("bone '" + std::string(bone->mName.C_Str()) + "' has a non-finite offset matrix");
        double w = 0;
        for (unsigned k = 0; k < bone->mNumWeights; ++k)
          if (std::isfinite(bone->mWeights[k].mWeight) && bone->mWeights[k].mWeight > 0) w += bone->mWeights[k].mWeight;
        const int j = node_joint[nd];
        uses[j].push_back({m, off, w});
        // Bones that weight something first, then the shallowest, then the heaviest.
        const bool better = best < 0 || (w > 0 && !(best_weight > 0)) ||
                            ((w > 0) == (best_weight > 0) &&
                             (depth[j] < depth[best] || (depth[j] == depth[best] && w > best_weight)));
        if (better) {
          best = j;
          best_weight = w;
          mb.placement = joint_global[j] * off;
        }
      }
      if (best < 0 || !mesh->mVertices || mesh->mNumVertices == 0) continue;
      // A singular bind placement (a zero-scale offset matrix) places nothing: the mesh
      // keeps its node's transform, as for a mesh without bones.
      if (!mb.placement.allFinite() || !(std::abs(mb.placement.topLeftCorner<3, 3>().determinant()) > 1e-300)) {
        mb.placement = Mat4::Identity();
        continue;
      }
      mb.skinned = true;
      Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e300), hi = -lo;
      for (unsigned i = 0; i < mesh->mNumVertices; ++i) {
        const aiVector3D& v = mesh->mVertices[i];
        const Eigen::Vector3d p(v.x, v.y, v.z);
        if (!p.allFinite()) continue;  // refused when the mesh is expanded
        lo = lo.cwiseMin(p);
        hi = hi.cwiseMax(p);
      }
      if (!(lo.array() <= hi.array()).all()) lo = hi = Eigen::Vector3d::Zero();
      for (int c = 0; c < 8; ++c)
        mb.corners.col(c) << (c & 1 ? hi.x() : lo.x()), (c & 2 ? hi.y() : lo.y()), (c & 4 ? hi.z() : lo.z()), 1.0;
      const Eigen::Matrix<double, 3, 8> placed = (mb.placement * mb.corners).topRows<3>();
      const double size = (placed.rowwise().maxCoeff() - placed.rowwise().minCoeff()).norm();
      mb.size = size > 0 && std::isfinite(size) ? size : 1.0;
    }
    // Parents first: a joint none of whose bones agrees with its mesh's C takes the
    // transform that the bone with the most weight states.
    for (std::size_t j = 0; j < nj; ++j) {
      const int parent = ch.joints[j].parent;
      const Mat4 pg = parent < 0 ? Mat4::Identity() : joint_global[parent];
      joint_global[j] = pg * ch.joints[j].bind_local.matrix();
      if (uses[j].empty()) continue;
      double agree = 1e300;
      const Use* heaviest = nullptr;
      for (const Use& u : uses[j]) {
        if (!mesh_bind[u.mesh].skinned || !(u.weight > 0)) continue;  // a bone that weights nothing moves nothing
        agree = std::min(agree, bind_deviation(mesh_bind[u.mesh], joint_global[j] * u.offset));
        if (!heaviest || u.weight > heaviest->weight) heaviest = &u;
      }
      if (!heaviest || agree <= kBindTolerance) continue;
      const Mat4 target = mesh_bind[heaviest->mesh].placement * heaviest->offset.inverse();
      const Mat4 local = pg.inverse() * target;
      if (!local.allFinite()) continue;
      repairs.push_back({int(j), ch.joints[j].bind_local, agree});
      ch.joints[j].bind_local = Transform::from_matrix(local);
      joint_global[j] = pg * ch.joints[j].bind_local.matrix();
    }
    std::size_t reported = 0;
    const Repair* worst = nullptr;
    for (const Repair& r : repairs)
      if (r.deviation > kBindWarning) {
        ++reported;
        if (!worst || r.deviation > worst->deviation) worst = &r;
      }
    if (worst)
      warn(std::to_string(reported) + (reported == 1 ? " joint is" : " joints are") +
           " not at the skin's bind pose in the file (worst '" + ch.joints[worst->joint].name + "', off by " +
           fmt(worst->deviation) + " of the mesh's size): rest pose set to the bind pose; the clips keep the file's values");
  }

  // The clips sample the file's transform where they have no keys (assimp's convention):
  // after a repair that is no longer bind_local, so it becomes a key.
  void keep_file_transforms_in_clips() {
    for (Clip& clip : ch.clips) {
      for (const Repair& r : repairs) {
        auto it = std::find_if(clip.tracks.begin(), clip.tracks.end(), [&](const JointTrack& t) { return t.joint == r.joint; });
        if (it == clip.tracks.end()) {
          JointTrack t;
          t.joint = r.joint;
          clip.tracks.push_back(std::move(t));
          it = std::prev(clip.tracks.end());
        }
        if (it->translations.empty()) it->translation_times = {0.0}, it->translations = {r.file.translation};
        if (it->rotations.empty()) it->rotation_times = {0.0}, it->rotations = {r.file.rotation};
        if (it->scales.empty()) it->scale_times = {0.0}, it->scales = {r.file.scale};
      }
      std::sort(clip.tracks.begin(), clip.tracks.end(), [](const auto& x, const auto& y) { return x.joint < y.joint; });
    }
  }

  std::map<std::pair<int, std::uint64_t>, std::vector<std::uint32_t>> bone_lookup;
  std::uint32_t bone_for(int joint, const Mat4& ib) {
    // Bones with the same joint and (to 1e-6 relative) the same inverse bind are one bone.
    const auto key = std::make_pair(joint, std::uint64_t(0));
    auto& cands = bone_lookup[key];
    for (auto b : cands) {
      const Mat4& o = ch.bones[b].inverse_bind;
      if ((o - ib).cwiseAbs().maxCoeff() <= 1e-6 * (1 + ib.cwiseAbs().maxCoeff())) return b;
    }
    ch.bones.push_back({joint, ib});
    const auto b = static_cast<std::uint32_t>(ch.bones.size() - 1);
    cands.push_back(b);
    return b;
  }

  std::vector<SplitVertex> split;
  std::vector<std::uint32_t> split_tris;
  std::size_t missing_normal_meshes = 0, renormalised = 0, unweighted = 0, orphan_bones = 0;
  double worst_sum_error = 0;

  void expand_mesh(unsigned mesh_index, int node) {
    const aiMesh* mesh = scene->mMeshes[mesh_index];
    const std::string mname = mesh->mName.length ? mesh->mName.C_Str() : "#" + std::to_string(rep.meshes);
    const int joint = node_joint[node];
    // Vertices with weights are placed by the mesh's bind placement C; those without ride
    // rigidly on the mesh node, placed by its transform g.
    const Mat4& g = joint_global[joint];
    const MeshBind& mb = mesh_bind[mesh_index];
    const Mat4& c_bind = mb.skinned ? mb.placement : g;
    const Eigen::Matrix3d a = c_bind.topLeftCorner<3, 3>();
    const std::uint32_t base = static_cast<std::uint32_t>(split.size());
    const unsigned nv = mesh->mNumVertices;
    if (!mesh->mVertices || nv == 0) return;
    ++rep.meshes;
    rep.raw_vertices += nv;
    // Weights: aiBone per joint; mOffsetMatrix maps mesh space to bone space, so in
    // character space the inverse bind is offset · C⁻¹.
    const Mat4 c_inv = c_bind.inverse(), g_inv = g.inverse();
    std::vector<std::vector<std::pair<std::uint32_t, double>>> w(nv);
    for (unsigned b = 0; b < mesh->mNumBones; ++b) {
      const aiBone* bone = mesh->mBones[b];
      ++rep.skin_bones;
      const int bn = node_named(bone->mName.C_Str());
      if (bn < 0) {
        ++orphan_bones;
        warn("mesh '" + mname + "': bone '" + std::string(bone->mName.C_Str()) +
             "' names no node; its weights are dropped");
        continue;
      }
      const Mat4 off = to_mat4(bone->mOffsetMatrix);
      if (!off.allFinite()) error("bone '" + std::string(bone->mName.C_Str()) + "' has a non-finite offset matrix");
      const std::uint32_t bi = bone_for(node_joint[bn], off * c_inv);
      for (unsigned k = 0; k < bone->mNumWeights; ++k) {
        const auto& vw = bone->mWeights[k];
        if (vw.mVertexId >= nv) error("bone '" + std::string(bone->mName.C_Str()) + "' weights vertex " +
                                      std::to_string(vw.mVertexId) + " of " + std::to_string(nv));
        if (!std::isfinite(vw.mWeight) || vw.mWeight <= 0) continue;
        w[vw.mVertexId].push_back({bi, vw.mWeight});
      }
    }
    bool normals_ok = mesh->mNormals != nullptr;
    const Eigen::Matrix3d n_bind = a.inverse().transpose(), n_rigid = g.topLeftCorner<3, 3>().inverse().transpose();
    for (unsigned i = 0; i < nv; ++i) {
      const aiVector3D& v = mesh->mVertices[i];
      if (!std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z))
        error("mesh '" + mname + "' vertex " + std::to_string(i) + " has a non-finite position");
      const bool rigid = w[i].empty();
      SplitVertex s;
      s.p = ((rigid ? g : c_bind) * Eigen::Vector4d(v.x, v.y, v.z, 1)).head<3>();
      if (normals_ok) {
        const aiVector3D& n = mesh->mNormals[i];
        const Eigen::Vector3d nn = (rigid ? n_rigid : n_bind) * Eigen::Vector3d(n.x, n.y, n.z);
        if (!nn.allFinite() || nn.norm() < 1e-12) normals_ok = false;
        else s.n = nn.normalized();
      }
      split.push_back(std::move(s));
    }
    std::uint32_t rigid_bone = UINT32_MAX;
    for (unsigned i = 0; i < nv; ++i) {
      auto& ws = w[i];
      std::sort(ws.begin(), ws.end());
      // Merge repeated entries of one bone.
      std::vector<std::pair<std::uint32_t, double>> merged;
      for (const auto& x : ws)
        if (!merged.empty() && merged.back().first == x.first) merged.back().second += x.second;
        else merged.push_back(x);
      double sum = 0;
      for (const auto& x : merged) sum += x.second;
      if (merged.empty()) {
        // No weights: rigid on the mesh's own node.
        if (mesh->mNumBones > 0) ++unweighted;
        if (rigid_bone == UINT32_MAX) rigid_bone = bone_for(joint, g_inv);
        merged.push_back({rigid_bone, 1.0});
        sum = 1;
      }
      if (std::abs(sum - 1) > 1e-3) ++renormalised;
      worst_sum_error = std::max(worst_sum_error, std::abs(sum - 1));
      for (auto& x : merged) x.second /= sum;
      split[base + i].w = std::move(merged);
    }
    // Triangles.
    std::size_t tris0 = split_tris.size();
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      const aiFace& face = mesh->mFaces[f];
      if (face.mNumIndices != 3) continue;
      ++rep.raw_triangles;
      for (int k = 0; k < 3; ++k) {
        if (face.mIndices[k] >= nv) error("mesh '" + mname + "' face " + std::to_string(f) + " indexes a missing vertex");
        split_tris.push_back(base + face.mIndices[k]);
      }
    }
    // A mirroring node transform (det < 0) reverses the winding of what it places.
    if (a.determinant() < 0)
      for (std::size_t t = tris0; t < split_tris.size(); t += 3) std::swap(split_tris[t + 1], split_tris[t + 2]);
    if (!normals_ok) {
      ++missing_normal_meshes;
      compute_normals(base, nv, tris0);
    }
    if (inside_out(tris0)) {
      // Both the winding and the normals face inward (the enclosed volume is negative):
      // every ray would start inside the body, and the bake would be black.
      for (std::size_t t = tris0; t < split_tris.size(); t += 3) std::swap(split_tris[t + 1], split_tris[t + 2]);
      for (unsigned i = 0; i < nv; ++i) split[base + i].n = -split[base + i].n;
      warn("mesh '" + mname + "' is inside out (its faces and normals point inward): flipped");
    }
  }

  // True when the triangles from tris0 on enclose a clearly negative volume (divergence
  // theorem about their centroid, beyond 1 % of the bounding box) and their normals agree
  // with that inward winding: an inside-out closed mesh. Open meshes have a small,
  // origin-dependent volume and are left alone.
  bool inside_out(std::size_t tris0) const {
    if (split_tris.size() == tris0) return false;
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero(), lo = Eigen::Vector3d::Constant(1e300), hi = -lo;
    for (std::size_t t = tris0; t < split_tris.size(); ++t) {
      const Eigen::Vector3d& p = split[split_tris[t]].p;
      centroid += p;
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    centroid /= double(split_tris.size() - tris0);
    double volume = 0, agree = 0;
    for (std::size_t t = tris0; t < split_tris.size(); t += 3) {
      const auto& A = split[split_tris[t]];
      const auto& B = split[split_tris[t + 1]];
      const auto& C = split[split_tris[t + 2]];
      const Eigen::Vector3d a = A.p - centroid, b = B.p - centroid, c = C.p - centroid;
      volume += a.dot(b.cross(c)) / 6;
      agree += (b - a).cross(c - a).dot(A.n + B.n + C.n) >= 0 ? 1 : -1;
    }
    return volume < -0.01 * (hi - lo).prod() && agree > 0;
  }

  // Area-weighted face normals summed over the split vertices of one mesh instance that
  // share a position (within the weld tolerance): a smooth surface.
  void compute_normals(std::uint32_t base, unsigned nv, std::size_t tris0) {
    std::vector<Eigen::Vector3d> acc(nv, Eigen::Vector3d::Zero());
    for (std::size_t t = tris0; t < split_tris.size(); t += 3) {
      const auto a = split_tris[t], b = split_tris[t + 1], c = split_tris[t + 2];
      const Eigen::Vector3d fn = (split[b].p - split[a].p).cross(split[c].p - split[a].p);  // 2·area·normal
      for (auto v : {a, b, c}) acc[v - base] += fn;
    }
    // Group by position.
    Box3 box;
    box.min = box.max = split[base].p;
    for (unsigned i = 0; i < nv; ++i) box.min = box.min.cwiseMin(split[base + i].p), box.max = box.max.cwiseMax(split[base + i].p);
    const double eps = std::max(opt.weld_position_tolerance * box.diagonal(), 1e-30);
    PointGrid grid(eps);
    std::vector<std::uint32_t> group(nv);
    for (unsigned i = 0; i < nv; ++i) {
      group[i] = i;
      grid.for_near(split[base + i].p, [&](std::uint32_t j) {
        if ((split[base + j].p - split[base + i].p).norm() <= eps) {
          group[i] = group[j];
          return true;
        }
        return false;
      });
      if (group[i] == i) grid.insert(split[base + i].p, i);
    }
    std::vector<Eigen::Vector3d> gsum(nv, Eigen::Vector3d::Zero());
    for (unsigned i = 0; i < nv; ++i) gsum[group[i]] += acc[i];
    for (unsigned i = 0; i < nv; ++i) {
      Eigen::Vector3d n = gsum[group[i]];
      split[base + i].n = n.norm() > 0 ? Eigen::Vector3d(n.normalized()) : Eigen::Vector3d(0, 0, 1);
    }
  }

  void weld() {
    Box3 box;
    box.min = box.max = split[0].p;
    for (const auto& s : split) box.min = box.min.cwiseMin(s.p), box.max = box.max.cwiseMax(s.p);
    const double eps = opt.weld_position_tolerance * box.diagonal();
    const double cos_tol = std::cos(opt.weld_normal_degrees * kPi / 180);
    PointGrid grid(std::max(eps, 1e-30));
    std::vector<std::uint32_t> reps;  // welded vertex -> representative split vertex
    rep.split_to_welded.resize(split.size());
    for (std::uint32_t i = 0; i < split.size(); ++i) {
      const auto& s = split[i];
      std::uint32_t found = UINT32_MAX;
      grid.for_near(s.p, [&](std::uint32_t w) {
        const auto& r = split[reps[w]];
        if ((r.p - s.p).norm() <= eps && r.n.dot(s.n) >= cos_tol && same_weights(r, s, opt.weld_weight_tolerance)) {
          found = w;
          return true;
        }
        return false;
      });
      if (found == UINT32_MAX) {
        found = static_cast<std::uint32_t>(reps.size());
        reps.push_back(i);
        grid.insert(s.p, found);
      }
      rep.split_to_welded[i] = found;
    }
    // Triangles through the map; degenerate ones (repeated index or zero area) dropped.
    std::vector<std::uint32_t> tris;
    std::size_t degenerate = 0;
    const double min_area2 = std::pow(1e-12 * box.diagonal() * box.diagonal(), 2);
    for (std::size_t t = 0; t < split_tris.size(); t += 3) {
      const auto a = rep.split_to_welded[split_tris[t]], b = rep.split_to_welded[split_tris[t + 1]],
                 c = rep.split_to_welded[split_tris[t + 2]];
      const auto &pa = split[reps[a]].p, &pb = split[reps[b]].p, &pc = split[reps[c]].p;
      if (a == b || b == c || a == c || (pb - pa).cross(pc - pa).squaredNorm() <= min_area2) {
        ++degenerate;
        continue;
      }
      tris.insert(tris.end(), {a, b, c});
    }
    if (degenerate) warn(std::to_string(degenerate) + " degenerate triangles (repeated vertex or zero area) dropped");
    if (tris.empty()) error("no triangles (after dropping " + std::to_string(degenerate) + " degenerate ones)");
    // Compact away welded vertices that no triangle uses.
    std::vector<std::uint32_t> remap(reps.size(), UINT32_MAX);
    std::vector<std::uint32_t> kept;
    for (auto& v : tris) {
      if (remap[v] == UINT32_MAX) {
        remap[v] = static_cast<std::uint32_t>(kept.size());
        kept.push_back(v);
      }
      v = remap[v];
    }
    // Keep the welded order by first appearance in the split order instead of triangle
    // order: renumber so vertex indices increase with their representative.
    std::vector<std::uint32_t> order(kept.size());
    std::iota(order.begin(), order.end(), 0u);
    std::sort(order.begin(), order.end(), [&](auto x, auto y) { return kept[x] < kept[y]; });
    std::vector<std::uint32_t> final_of(kept.size());
    for (std::uint32_t k = 0; k < order.size(); ++k) final_of[order[k]] = k;
    for (auto& v : tris) v = final_of[v];
    if (kept.size() < reps.size())
      warn(std::to_string(reps.size() - kept.size()) + " vertices used by no triangle dropped");
    for (auto& m : rep.split_to_welded) m = remap[m] == UINT32_MAX ? UINT32_MAX : final_of[remap[m]];
    rep.triangles = tris.size() / 3;
    rep.welded_vertices = kept.size();
    ch.triangles = std::move(tris);
    ch.rest_positions.resize(kept.size());
    ch.rest_normals.resize(kept.size());
    ch.weights.offsets.assign(1, 0);
    for (std::uint32_t k = 0; k < order.size(); ++k) {
      const auto& s = split[reps[kept[order[k]]]];
      ch.rest_positions[k] = s.p.cast<float>();
      ch.rest_normals[k] = s.n.cast<float>().normalized();
      auto ws = s.w;
      std::sort(ws.begin(), ws.end(), [](const auto& x, const auto& y) { return x.second > y.second; });
      float sum = 0;
      for (const auto& x : ws) sum += float(x.second);
      for (const auto& x : ws) {
        ch.weights.bones.push_back(x.first);
        ch.weights.values.push_back(float(x.second) / sum);
      }
      ch.weights.offsets.push_back(static_cast<std::uint32_t>(ch.weights.values.size()));
    }
  }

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

  // assimp's validation refuses a key more than 0.001 tick past the stated duration ("is
  // larger than aiAnimation::mDuration"), a common exporter quirk (a key one tick past the
  // end). zhskin's own rule extends such a clip, with a warning (read_animations): so the
  // stated durations are kept here and the scene's extended to its last key before the
  // validation runs; every other check of the validation stays. Null arrays are left for
  // the validation to refuse.
  void keep_stated_durations(aiScene* s) {
    if (!s->mAnimations) return;
    for (unsigned a = 0; a < s->mNumAnimations; ++a) {
      aiAnimation* an = s->mAnimations[a];
      stated_ticks.push_back(an ? an->mDuration : 0.0);
      if (!an || !an->mChannels || !(an->mDuration > 0)) continue;
      double last = an->mDuration;
      auto scan = [&](const auto* keys, unsigned n) {
        if (keys)
          for (unsigned k = 0; k < n; ++k)
            if (std::isfinite(keys[k].mTime)) last = std::max(last, keys[k].mTime);
      };
      for (unsigned c = 0; c < an->mNumChannels; ++c)
        if (const aiNodeAnim* na = an->mChannels[c]) {
          scan(na->mPositionKeys, na->mNumPositionKeys);
          scan(na->mRotationKeys, na->mNumRotationKeys);
          scan(na->mScalingKeys, na->mNumScalingKeys);
        }
      an->mDuration = last;
    }
  }

  void read_animations() {
    for (unsigned a = 0; a < scene->mNumAnimations; ++a) {
      const aiAnimation* an = scene->mAnimations[a];
      Clip clip;
      clip.name = an->mName.C_Str();
      if (clip.name.empty()) {
        clip.name = "animation" + std::to_string(a);
        warn("animation " + std::to_string(a) + " has no name; called it '" + clip.name + "'");
      }
      for (const auto& other : ch.clips)
        if (other.name == clip.name) {
          const std::string renamed = clip.name + "#" + std::to_string(a);
          warn("two animations are named '" + clip.name + "'; the later is called '" + renamed + "'");
          clip.name = renamed;
        }
      double tps = an->mTicksPerSecond;
      if (!(tps > 0) || !std::isfinite(tps)) {
        warn("animation '" + clip.name + "' has ticks per second " + fmt(tps) + "; using " + fmt(opt.default_ticks_per_second));
        tps = opt.default_ticks_per_second;
      }
      clip.ticks_per_second = tps;
      const double stated_tick = a < stated_ticks.size() ? stated_ticks[a] : an->mDuration;
      const double stated = std::isfinite(stated_tick) && stated_tick > 0 ? stated_tick / tps : 0.0;
      double last = 0;
      if (an->mNumMeshChannels || an->mNumMorphMeshChannels)
        warn("animation '" + clip.name + "': mesh / morph channels are not supported and were ignored");
      std::vector<char> has_track(ch.joints.size(), 0);
      for (unsigned c = 0; c < an->mNumChannels; ++c) {
        const aiNodeAnim* na = an->mChannels[c];
        const std::string nn = na->mNodeName.C_Str();
        const int nd = node_named(nn);
        if (nd < 0) {
          warn("animation '" + clip.name + "': channel for unknown node '" + nn + "' ignored");
          continue;
        }
        const int j = node_joint[nd];
        if (j < 0) continue;  // a node that moves nothing of the mesh
        if (has_track[j]++) {
          warn("animation '" + clip.name + "': second channel for node '" + nn + "' ignored");
          continue;
        }
        JointTrack tr;
        tr.joint = j;
        const std::string where = "animation '" + clip.name + "' node '" + nn + "'";
        struct V3 {
          Eigen::Vector3d value;
          const Eigen::Vector3d& coeffs() const { return value; }
        };
        struct Q {
          Quat value;
          auto coeffs() const { return value.coeffs(); }
        };
        auto v3 = [](const aiVector3D& v) { return V3{Eigen::Vector3d(v.x, v.y, v.z)}; };
        auto qt = [](const aiQuaternion& q) {
          Quat e(q.w, q.x, q.y, q.z);
          const double n = e.norm();
          if (!(n > 1e-12)) return Q{Quat(NAN, NAN, NAN, NAN)};
          return Q{Quat(e.coeffs() / n)};
        };
        read_keys(where, na->mNumPositionKeys, na->mPositionKeys, tps, v3, tr.translation_times, tr.translations, last);
        read_keys(where, na->mNumRotationKeys, na->mRotationKeys, tps, qt, tr.rotation_times, tr.rotations, last);
        read_keys(where, na->mNumScalingKeys, na->mScalingKeys, tps, v3, tr.scale_times, tr.scales, last);
        if (tr.key_count()) clip.tracks.push_back(std::move(tr));
      }
      clip.duration = stated;
      if (last > stated * (1 + 1e-9) + 1e-12) {
        if (stated > 0)
          warn("animation '" + clip.name + "': keys run to " + fmt(last) + " s, past the stated duration " + fmt(stated) +
               " s; duration extended");
        clip.duration = last;
      }
      std::sort(clip.tracks.begin(), clip.tracks.end(), [](const auto& x, const auto& y) { return x.joint < y.joint; });
      ch.clips.push_back(std::move(clip));
    }
  }

  // memory: the file's bytes (import_character_from_memory) instead of reading path.
  void run(const void* memory = nullptr, std::size_t memory_size = 0) {
    Assimp::Importer imp;
    imp.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE, aiPrimitiveType_POINT | aiPrimitiveType_LINE);
    // Read without post-processing, keep the stated clip durations, then validate and
    // post-process (assimp's validation refuses keys past the stated duration, which
    // zhskin's own rule turns into a longer clip: keep_stated_durations).
    const std::string ext = std::filesystem::path(path).extension().string();
    if (memory) {
      if (memory_size == 0) fail(path, "cannot import: empty file");
      scene = imp.ReadFileFromMemory(memory, memory_size, 0, ext.empty() ? "" : ext.c_str() + 1);
    } else {
      scene = imp.ReadFile(path, 0);
    }
    if (scene) {
      keep_stated_durations(const_cast<aiScene*>(scene));
      scene = imp.ApplyPostProcessing(aiProcess_ValidateDataStructure | aiProcess_Triangulate | aiProcess_SortByPType);
    }
    if (!scene) fail(path, "cannot import: " + importer_message(imp.GetErrorString(), ext));
    if (!scene->mRootNode) fail(path, "cannot import: the scene has no nodes");
    if (scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE)
      fail(path, "cannot import: the importer (assimp) found no meshes in the file (an incomplete scene: a skeleton, "
                 "animation or camera file?)");
    if (scene->mMetaData) {
      double unit = 0;
      float unitf = 0;
      if (scene->mMetaData->Get("UnitScaleFactor", unit) || (scene->mMetaData->Get("UnitScaleFactor", unitf) && (unit = unitf, true)))
        if (unit != 1 && unit > 0) warn("file unit: 1 unit = " + fmt(unit) + " cm (kept as is, no rescale)");
    }
    ch.name = std::filesystem::path(path).stem().string();
    read_nodes();
    make_joints();
    bind_pose();
    for (std::size_t i = 0; i < nodes.size(); ++i)
      for (unsigned k = 0; k < nodes[i]->mNumMeshes; ++k) {
        const unsigned m = nodes[i]->mMeshes[k];
        if (m >= scene->mNumMeshes) error("node '" + std::string(nodes[i]->mName.C_Str()) + "' names a missing mesh");
        expand_mesh(m, static_cast<int>(i));
      }
    if (split.empty() || split_tris.empty()) error("no triangles");
    if (missing_normal_meshes)
      warn(std::to_string(missing_normal_meshes) + " meshes without (valid) normals: computed smooth area-weighted normals");
    if (renormalised)
      warn(std::to_string(renormalised) + " vertices had weights not summing to 1 (worst off by " + fmt(worst_sum_error) +
           "): renormalised");
    if (unweighted) warn(std::to_string(unweighted) + " vertices of skinned meshes had no weights: rigid on their mesh node");
    (void)orphan_bones;
    {
      std::vector<char> seen(ch.joints.size(), 0);
      for (unsigned m = 0; m < scene->mNumMeshes; ++m)
        for (unsigned b = 0; b < scene->mMeshes[m]->mNumBones; ++b) {
          const int nd = node_named(scene->mMeshes[m]->mBones[b]->mName.C_Str());
          if (nd >= 0 && node_joint[nd] >= 0 && !seen[node_joint[nd]]++) ++rep.bone_joints;
        }
    }
    weld();
    compute_rest_tangents(ch);
    read_animations();
    keep_file_transforms_in_clips();
    try {
      ch.validate("imported character");
    } catch (const Error& e) {
      fail(path, e.what());
    }
  }
};

}  // namespace

ImportedCharacter import_character(const std::string& path, const ImportOptions& options) {
  // assimp opens the file by its name (and the files it refers to): check it here first, so
  // that a directory or a named pipe is refused in one line instead of reaching assimp
  // (which would wait forever on a pipe). InputFile (io.hpp) gives the messages.
  check_input_file(path);
  auto work = [&] {
    Importer im;
    im.path = path;
    im.opt = options;
    run_with_large_stack([&] { im.run(); });
    return ImportedCharacter{std::move(im.ch), std::move(im.rep)};
  };
  return options.isolate ? run_isolated(path, options.isolate_cpu_seconds, work) : work();
}

ImportedCharacter import_character_from_memory(const void* data, std::size_t size, const std::string& name,
                                               const ImportOptions& options) {
  auto work = [&] {
    Importer im;
    im.path = name;
    im.opt = options;
    run_with_large_stack([&] { im.run(data, size); });
    return ImportedCharacter{std::move(im.ch), std::move(im.rep)};
  };
  return options.isolate ? run_isolated(name, options.isolate_cpu_seconds, work) : work();
}

Character load_any_character(const std::string& path, const ImportOptions& options) {
  if (is_character_file(path)) return load_character(path);
  return import_character(path, options).character;
}

}  // namespace zhskin
