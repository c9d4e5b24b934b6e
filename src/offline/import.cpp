// Import of skinned, animated meshes through assimp into the runtime Character
// (zhskin/offline/import.hpp; docs/characters.md, "Import").
//
// This file: the assimp scene traversal (nodes, joints, the bind pose, the clips) and the
// entry points. The split vertices, their normals and the weld are in import_weld.cpp (the
// shared state: import_scene.hpp); the isolation of the import from hostile files (a forked
// child, a large stack) is in import_isolated.cpp.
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
#include "import_scene.hpp"
#include "zhskin/offline/import.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/character_file.hpp"

namespace zhskin {
namespace import_detail {

namespace {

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

}  // namespace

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

void Importer::read_nodes() {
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

int Importer::node_named(const std::string& name) {
  const auto n = node_by_name.count(name);
  if (n == 0) return -1;
  if (n > 1) warn("several nodes are named '" + name + "'; using the first");
  int best = INT32_MAX;
  auto [a, b] = node_by_name.equal_range(name);
  for (auto it = a; it != b; ++it) best = std::min(best, it->second);
  return best;
}

// Joints: bone nodes, mesh nodes and their ancestors, parents first (node order).
void Importer::make_joints() {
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

void Importer::bind_pose() {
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
void Importer::keep_file_transforms_in_clips() {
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

// assimp's validation refuses a key more than 0.001 tick past the stated duration ("is
// larger than aiAnimation::mDuration"), a common exporter quirk (a key one tick past the
// end). zhskin's own rule extends such a clip, with a warning (read_animations): so the
// stated durations are kept here and the scene's extended to its last key before the
// validation runs; every other check of the validation stays. Null arrays are left for
// the validation to refuse.
void Importer::keep_stated_durations(aiScene* s) {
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

void Importer::read_animations() {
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
void Importer::run(const void* memory, std::size_t memory_size) {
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

}  // namespace import_detail

using import_detail::Importer;
using import_detail::run_isolated;
using import_detail::run_with_large_stack;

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
