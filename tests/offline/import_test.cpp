// Import of the assimp test models into the runtime character (import.hpp).
// References are computed here straight from assimp's scene (no weld, its own
// interpolation helpers, the textbook skinning formula), never from our importer.
#include <assimp/cimport.h>
#include <assimp/config.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <dlfcn.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <map>

#include "bind_pose_check.hpp"
#include "test_support.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/procedural.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/offline/import.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/raycast.hpp"

using namespace zhskin;

namespace {

const char* kDefault = "X/BCN_Epileptic.X";

std::string model(const std::string& rel) { return test::assimp_model(rel); }

// assimp's C API, reached with dlopen: the test executables link only zhskin's libraries
// (assimp is a private dependency of zhskin_offline), and the reference must come from
// assimp itself, not from our importer. Struct layouts and the inline math (aiMatrix4x4,
// aiQuaternion::Interpolate) come from the headers.
class AssimpScene {
 public:
  AssimpScene(const std::string& path, unsigned flags) {
    static void* lib = ::dlopen("libassimp.so.5", RTLD_NOW | RTLD_LOCAL);
    if (!lib) throw std::runtime_error("cannot dlopen libassimp.so.5");
    auto sym = [](const char* n) {
      void* f = ::dlsym(lib, n);
      if (!f) throw std::runtime_error(std::string("libassimp lacks ") + n);
      return f;
    };
    auto create = reinterpret_cast<aiPropertyStore* (*)()>(sym("aiCreatePropertyStore"));
    auto set_int = reinterpret_cast<void (*)(aiPropertyStore*, const char*, int)>(sym("aiSetImportPropertyInteger"));
    auto import = reinterpret_cast<const aiScene* (*)(const char*, unsigned, aiFileIO*, const aiPropertyStore*)>(
        sym("aiImportFileExWithProperties"));
    auto release_store = reinterpret_cast<void (*)(aiPropertyStore*)>(sym("aiReleasePropertyStore"));
    release_ = reinterpret_cast<void (*)(const aiScene*)>(sym("aiReleaseImport"));
    aiPropertyStore* props = create();
    set_int(props, AI_CONFIG_PP_SBP_REMOVE, aiPrimitiveType_POINT | aiPrimitiveType_LINE);
    scene_ = import(path.c_str(), flags, nullptr, props);
    release_store(props);
  }
  ~AssimpScene() {
    if (scene_) release_(scene_);
  }
  AssimpScene(const AssimpScene&) = delete;
  AssimpScene& operator=(const AssimpScene&) = delete;
  const aiScene* get() const { return scene_; }

 private:
  const aiScene* scene_ = nullptr;
  void (*release_)(const aiScene*) = nullptr;
};

bool has_warning(const ImportReport& r, const std::string& needle) {
  for (const auto& w : r.warnings)
    if (w.find(needle) != std::string::npos) return true;
  return false;
}

using zhskin::test::expect_error;  // tests/support/test_support.hpp

// ---- an independent reference: assimp scene -> world positions at time t ----------

Eigen::Matrix4d ai_mat(const aiMatrix4x4& a) {
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = a[r][c];
  return m;
}

template <class K>
std::size_t key_before(const K* keys, unsigned n, double tick) {
  std::size_t i = 0;
  while (i + 1 < n && keys[i + 1].mTime <= tick) ++i;
  return i;
}

// Local transform of a node at `tick` with assimp's own interpolation routines.
aiMatrix4x4 channel_matrix(const aiNodeAnim* ch, double tick) {
  aiVector3D pos(0, 0, 0), scl(1, 1, 1);
  aiQuaternion rot;
  auto lerp_vec = [&](const aiVectorKey* k, unsigned n) {
    if (tick <= k[0].mTime) return k[0].mValue;
    if (tick >= k[n - 1].mTime) return k[n - 1].mValue;
    const std::size_t i = key_before(k, n, tick);
    const double u = (tick - k[i].mTime) / (k[i + 1].mTime - k[i].mTime);
    return k[i].mValue + (k[i + 1].mValue - k[i].mValue) * float(u);
  };
  if (ch->mNumPositionKeys) pos = lerp_vec(ch->mPositionKeys, ch->mNumPositionKeys);
  if (ch->mNumScalingKeys) scl = lerp_vec(ch->mScalingKeys, ch->mNumScalingKeys);
  if (ch->mNumRotationKeys) {
    const aiQuatKey* k = ch->mRotationKeys;
    const unsigned n = ch->mNumRotationKeys;
    if (tick <= k[0].mTime) rot = k[0].mValue;
    else if (tick >= k[n - 1].mTime) rot = k[n - 1].mValue;
    else {
      const std::size_t i = key_before(k, n, tick);
      const double u = (tick - k[i].mTime) / (k[i + 1].mTime - k[i].mTime);
      aiQuaternion::Interpolate(rot, k[i].mValue, k[i + 1].mValue, float(u));
    }
    rot.Normalize();
  }
  return aiMatrix4x4(scl, rot, pos);
}

struct Reference {
  std::vector<Eigen::Vector3d> positions;  // split vertices, meshes in node order
};

// World positions of every split vertex: Σ_b w_b · G_b(t) · offset_b · v (assimp's
// convention), or G_node(t) · v for unskinned meshes. Meshes visited in the importer's
// node order (depth-first, children in order).
Reference assimp_reference(const aiScene* s, const aiAnimation* anim, double seconds, double tps) {
  std::map<std::string, const aiNodeAnim*> chans;
  if (anim)
    for (unsigned c = 0; c < anim->mNumChannels; ++c) chans[anim->mChannels[c]->mNodeName.C_Str()] = anim->mChannels[c];
  std::map<std::string, Eigen::Matrix4d> global;
  std::vector<std::pair<const aiNode*, Eigen::Matrix4d>> mesh_nodes;
  std::function<void(const aiNode*, const Eigen::Matrix4d&)> walk = [&](const aiNode* n, const Eigen::Matrix4d& parent) {
    auto it = chans.find(n->mName.C_Str());
    const Eigen::Matrix4d local = ai_mat(it != chans.end() ? channel_matrix(it->second, seconds * tps) : n->mTransformation);
    const Eigen::Matrix4d g = parent * local;
    if (!global.count(n->mName.C_Str())) global[n->mName.C_Str()] = g;
    if (n->mNumMeshes) mesh_nodes.push_back({n, g});
    for (unsigned c = 0; c < n->mNumChildren; ++c) walk(n->mChildren[c], g);
  };
  walk(s->mRootNode, Eigen::Matrix4d::Identity());
  Reference ref;
  for (auto& [n, g] : mesh_nodes)
    for (unsigned k = 0; k < n->mNumMeshes; ++k) {
      const aiMesh* m = s->mMeshes[n->mMeshes[k]];
      std::vector<Eigen::Matrix4d> blend(m->mNumVertices, Eigen::Matrix4d::Zero());
      std::vector<double> sum(m->mNumVertices, 0.0);
      for (unsigned b = 0; b < m->mNumBones; ++b) {
        const aiBone* bone = m->mBones[b];
        auto gi = global.find(bone->mName.C_Str());
        if (gi == global.end()) continue;  // bone without node: dropped
        const Eigen::Matrix4d sk = gi->second * ai_mat(bone->mOffsetMatrix);
        for (unsigned w = 0; w < bone->mNumWeights; ++w) {
          blend[bone->mWeights[w].mVertexId] += double(bone->mWeights[w].mWeight) * sk;
          sum[bone->mWeights[w].mVertexId] += bone->mWeights[w].mWeight;
        }
      }
      for (unsigned v = 0; v < m->mNumVertices; ++v) {
        const Eigen::Matrix4d mm = sum[v] > 0 ? Eigen::Matrix4d(blend[v] / sum[v]) : g;
        const aiVector3D p = m->mVertices[v];
        ref.positions.push_back((mm * Eigen::Vector4d(p.x, p.y, p.z, 1)).head<3>());
      }
    }
  return ref;
}

// Our pipeline at the same time, compared through split_to_welded.
double worst_pose_error(const std::string& rel, const std::string& clip_name, double t, double* scale = nullptr) {
  const auto imp = import_character(model(rel));
  AssimpScene ai(model(rel), aiProcess_Triangulate | aiProcess_SortByPType);
  const aiScene* s = ai.get();
  EXPECT_NE(s, nullptr);
  if (!s) return 1e30;
  const aiAnimation* anim = nullptr;
  double tps = 25;
  for (unsigned a = 0; a < s->mNumAnimations; ++a)
    // An unnamed clip is called animation<a> by the importer.
    if (clip_name == s->mAnimations[a]->mName.C_Str() ||
        (s->mAnimations[a]->mName.length == 0 && clip_name == "animation" + std::to_string(a))) {
      anim = s->mAnimations[a];
      tps = anim->mTicksPerSecond > 0 ? anim->mTicksPerSecond : 25;
    }
  const Reference ref = assimp_reference(s, anim, t, tps);
  const Character& c = imp.character;
  Pose pose = clip_name.empty() ? rest_pose(c) : sample_clip(c, c.clip(clip_name), t);
  const auto skinned = skin_reference(c, pose_skinning_matrices(c, pose));
  EXPECT_EQ(ref.positions.size(), imp.report.split_to_welded.size());
  double worst = 0;
  for (std::size_t i = 0; i < ref.positions.size() && i < imp.report.split_to_welded.size(); ++i) {
    const auto w = imp.report.split_to_welded[i];
    if (w == UINT32_MAX) continue;  // in no triangle
    worst = std::max(worst, (skinned.positions[w] - ref.positions[i]).norm());
  }
  if (scale) *scale = bounding_box(c.rest_positions).diagonal();
  return worst;
}

}  // namespace

TEST(Import, DefaultCharacterCountsAndClip) {
  const auto imp = import_character(model(kDefault));
  const auto& c = imp.character;
  const auto& r = imp.report;
  std::printf("BCN_Epileptic: meshes %zu, raw vertices %zu, welded %zu, triangles %zu (read %zu), joints %zu, bones %zu "
              "(skin matrices %zu), max influences %zu\n",
              r.meshes, r.raw_vertices, r.welded_vertices, r.triangles, r.raw_triangles, c.joints.size(), r.bone_joints,
              c.bones.size(), c.weights.max_influences());
  for (const auto& w : r.warnings) std::printf("  warning: %s\n", w.c_str());
  EXPECT_EQ(r.raw_vertices, 15378u);
  EXPECT_EQ(r.bone_joints, 54u);
  // assimp's own JoinIdenticalVertices (which also compares UVs) gives 3014; our weld
  // ignores UVs, so it can only merge as much or more, and never below the count of
  // distinct positions.
  AssimpScene ai(model(kDefault), aiProcess_Triangulate | aiProcess_JoinIdenticalVertices);
  const aiScene* s = ai.get();
  ASSERT_NE(s, nullptr);
  std::size_t joined = 0;
  for (unsigned m = 0; m < s->mNumMeshes; ++m) joined += s->mMeshes[m]->mNumVertices;
  EXPECT_EQ(joined, 3014u);
  EXPECT_LE(r.welded_vertices, joined);
  EXPECT_GT(r.welded_vertices, joined * 9 / 10);
  EXPECT_EQ(r.welded_vertices, c.vertex_count());
  ASSERT_EQ(r.split_to_welded.size(), r.raw_vertices);
  const Clip& clip = c.clip("Epileptisch");
  EXPECT_GT(clip.duration, 0.0);
  EXPECT_GT(clip.key_count(), 0u);
  EXPECT_DOUBLE_EQ(clip.ticks_per_second, 4800.0);
  EXPECT_NO_THROW(c.validate());
}

TEST(Import, DefaultCharacterSubdividedHasTheSizesOfTheScaleIssue) {
  // The characters of issue 34 (zhskin/runtime/procedural.hpp, subdivide): 10,578 and 41,652
  // vertices, measured there by a split of its own.
  const Character c = import_character(model(kDefault)).character;
  const Character one = subdivide(c, 1), two = subdivide(one, 1);
  EXPECT_EQ(one.vertex_count(), 10578u);
  EXPECT_EQ(two.vertex_count(), 41652u);
  EXPECT_EQ(two.triangle_count(), 16 * c.triangle_count());
  EXPECT_NO_THROW(two.validate());
}

TEST(Import, WeldKeepsSplitPositionsAndNormals) {
  // At bind (the nodes' own transforms, no animation; in these files they are the pose the
  // skin was bound in) every split vertex lies where its welded vertex lies, to the weld
  // tolerance, both skinned at the rest pose and as stored.
  for (const char* rel : {kDefault, "X/Testwuson.X", "glTF2/simple_skin/simple_skin.gltf"}) {
    SCOPED_TRACE(rel);
    const auto imp = import_character(model(rel));
    AssimpScene ai(model(rel), aiProcess_Triangulate | aiProcess_SortByPType);
    const aiScene* s = ai.get();
    ASSERT_NE(s, nullptr);
    const Reference ref = assimp_reference(s, nullptr, 0, 1);
    const double diag = bounding_box(imp.character.rest_positions).diagonal();
    const auto skinned = skin_reference(imp.character, pose_skinning_matrices(imp.character, rest_pose(imp.character)));
    double worst = 0, worst_stored = 0;
    for (std::size_t i = 0; i < ref.positions.size(); ++i) {
      const auto w = imp.report.split_to_welded[i];
      if (w == UINT32_MAX) continue;
      worst = std::max(worst, (skinned.positions[w] - ref.positions[i]).norm());
      worst_stored = std::max(worst_stored, (imp.character.rest_positions[w].cast<double>() - ref.positions[i]).norm());
    }
    std::printf("%s bind pose: worst |ours - assimp| = %.3g skinned, %.3g stored (diagonal %.3g)\n", rel, worst,
                worst_stored, diag);
    EXPECT_LT(worst, 1e-4 * diag);
    EXPECT_LT(worst_stored, 1e-4 * diag);
  }
}

// Issue 24: every character the tests use, skinned at its rest pose, gives back its stored
// rest positions, normals and tangents (tests/support/bind_pose_check.hpp).
TEST(Import, StoredRestGeometryIsTheBindPose) {
  for (const char* rel : {kDefault, "X/Testwuson.X", "FBX/animation_with_skeleton.fbx", "X/anim_test.x",
                          "glTF2/simple_skin/simple_skin.gltf"}) {
    SCOPED_TRACE(rel);
    const Character c = import_character(model(rel)).character;
    const test::BindPoseError e = test::bind_pose_error(c);
    std::printf("%s: bind pose vs stored rest: position %.3g of the diagonal %.4g, normal %.3g rad, tangent %.3g rad\n",
                rel, e.position, e.diagonal, e.normal, e.tangent);
    EXPECT_LT(e.position, test::kBindPositionTolerance);
    EXPECT_LT(e.normal, test::kBindAngleTolerance);
    EXPECT_LT(e.tangent, test::kBindAngleTolerance);
  }
}

TEST(Import, DefaultCharacterStandsAlongY) {
  // The box issue 24 measured from zhskin's own skinning at the bind pose:
  // [-0.309 -1.024 -0.297]..[0.277 0.790 0.081], diagonal 1.9438.
  const Box3 box = bounding_box(import_character(model(kDefault)).character.rest_positions);
  const Eigen::Vector3d size = box.max - box.min;
  EXPECT_NEAR(box.diagonal(), 1.9438, 1e-3);
  EXPECT_GT(size.y(), 2 * size.x());
  EXPECT_GT(size.y(), 2 * size.z());
  EXPECT_NEAR(box.min.y(), -1.024, 1e-3);
  EXPECT_NEAR(box.max.y(), 0.790, 1e-3);
}

TEST(Import, JointsNotAtTheBindPoseInTheFileAreRepaired) {
  // In these two files the node transforms of some joints hold another pose than the one
  // the skin was bound in (their bones disagree with the rest about the mesh's placement):
  // FBX/animation_with_skeleton.fbx's Bone.005 by 44 % of the mesh's size, X/anim_test.x's
  // joint2 by 1.7 %. The bones' bind places the mesh where its node puts it, so the stored
  // rest geometry must be the mesh node's transform times the file's vertices (assimp's
  // scene, no weld), and a warning names the joint.
  struct Case {
    const char* file;
    const char* joint;
  };
  for (const Case& k : {Case{"FBX/animation_with_skeleton.fbx", "'Bone.005'"}, Case{"X/anim_test.x", "'joint2'"}}) {
    SCOPED_TRACE(k.file);
    const auto imp = import_character(model(k.file));
    EXPECT_TRUE(has_warning(imp.report, "not at the skin's bind pose in the file (worst " + std::string(k.joint)));
    AssimpScene ai(model(k.file), aiProcess_Triangulate | aiProcess_SortByPType);
    const aiScene* s = ai.get();
    ASSERT_NE(s, nullptr);
    std::vector<Eigen::Vector3d> placed;  // G_node · v, meshes in node order
    std::function<void(const aiNode*, const Eigen::Matrix4d&)> walk = [&](const aiNode* n, const Eigen::Matrix4d& parent) {
      const Eigen::Matrix4d g = parent * ai_mat(n->mTransformation);
      for (unsigned m = 0; m < n->mNumMeshes; ++m) {
        const aiMesh* mesh = s->mMeshes[n->mMeshes[m]];
        for (unsigned v = 0; v < mesh->mNumVertices; ++v) {
          const aiVector3D p = mesh->mVertices[v];
          placed.push_back((g * Eigen::Vector4d(p.x, p.y, p.z, 1)).head<3>());
        }
      }
      for (unsigned c = 0; c < n->mNumChildren; ++c) walk(n->mChildren[c], g);
    };
    walk(s->mRootNode, Eigen::Matrix4d::Identity());
    ASSERT_EQ(placed.size(), imp.report.split_to_welded.size());
    const double diag = bounding_box(imp.character.rest_positions).diagonal();
    double worst = 0;
    for (std::size_t i = 0; i < placed.size(); ++i)
      if (imp.report.split_to_welded[i] != UINT32_MAX)
        worst = std::max(worst, (imp.character.rest_positions[imp.report.split_to_welded[i]].cast<double>() - placed[i]).norm());
    std::printf("%s: stored rest vs the mesh node's placement: worst %.3g (diagonal %.4g)\n", k.file, worst, diag);
    EXPECT_LT(worst, 1e-5 * diag);
  }
}

TEST(Import, AnimatedPosesMatchAssimpSkinning) {
  // Our sampling + skinning against the textbook assimp formula Σ w G offset v, at key
  // times and between keys.
  struct Case {
    const char* file;
    const char* clip;
  };
  // The last three have joints repaired to the bind pose (or a mesh placed by its bones,
  // not its node): their clips must still play as assimp plays them.
  for (const Case& k : {Case{kDefault, "Epileptisch"}, Case{"X/Testwuson.X", "Wuson_Run"},
                        Case{"X/Testwuson.X", "Wuson_Walk"}, Case{"FBX/animation_with_skeleton.fbx", "Armature|ArmatureAction"},
                        Case{"X/anim_test.x", "cylinder_test"}, Case{"glTF2/simple_skin/simple_skin.gltf", "animation0"}}) {
    const auto c = import_character(model(k.file)).character;
    const double dur = c.clip(k.clip).duration;
    for (double u : {0.0, 0.137, 0.5, 0.81, 1.0}) {
      double diag = 0;
      const double err = worst_pose_error(k.file, k.clip, u * dur, &diag);
      std::printf("%s %s t=%.4g s: worst |ours - assimp| = %.3g (diagonal %.3g)\n", k.file, k.clip, u * dur, err, diag);
      EXPECT_LT(err, 2e-4 * diag) << k.file << " " << k.clip << " t=" << u * dur;
    }
  }
}

TEST(Import, EveryNamedModelLoadsAndPosesSanely) {
  for (const char* rel : {kDefault, "X/Testwuson.X", "FBX/animation_with_skeleton.fbx", "X/anim_test.x",
                          "glTF2/simple_skin/simple_skin.gltf"}) {
    SCOPED_TRACE(rel);
    const auto imp = import_character(model(rel));
    const Character& c = imp.character;
    std::printf("%s: %zu raw -> %zu welded vertices, %zu triangles, %zu joints, %zu bones, %zu clips, %zu warnings\n", rel,
                imp.report.raw_vertices, c.vertex_count(), c.triangle_count(), c.joints.size(), imp.report.bone_joints,
                c.clips.size(), imp.report.warnings.size());
    for (const auto& w : imp.report.warnings) std::printf("  warning: %s\n", w.c_str());
    for (const auto& cl : c.clips) std::printf("  clip '%s' %.4g s, %zu keys\n", cl.name.c_str(), cl.duration, cl.key_count());
    ASSERT_NO_THROW(c.validate());
    const double rest_diag = bounding_box(c.rest_positions).diagonal();
    ASSERT_GT(rest_diag, 0);
    Skinner sk(c);
    SkinnedMesh out;
    for (const auto& cl : c.clips)
      for (double t : clip_times(cl, 25)) {
        sk.skin_pose(sample_clip(c, cl, t), out);
        const auto pos = out.positions();
        for (std::size_t i = 0; i < pos.size(); ++i) {
          ASSERT_TRUE(pos[i].allFinite()) << cl.name << " t=" << t << " vertex " << i;
          ASSERT_TRUE(out.frame(i).allFinite()) << cl.name << " t=" << t << " vertex " << i;
        }
        const double d = bounding_box(pos).diagonal();
        EXPECT_LT(d, 3 * rest_diag) << cl.name << " t=" << t;
        EXPECT_GT(d, rest_diag / 3) << cl.name << " t=" << t;
      }
  }
}

TEST(Import, TestwusonClips) {
  const auto c = import_character(model("X/Testwuson.X")).character;
  for (const char* n : {"Wuson_Run", "Wuson_Walk", "Wuson_Bind"}) EXPECT_NO_THROW(c.clip(n)) << n;
}

TEST(Import, BonesWithoutNodesAreDroppedWithAWarning) {
  const auto imp = import_character(model("X/anim_test.x"));
  EXPECT_TRUE(has_warning(imp.report, "names no node")) << "anim_test.x has bones without nodes";
  EXPECT_NO_THROW(imp.character.validate());
}

TEST(Import, FbxWeightsRenormalised) {
  const auto imp = import_character(model("FBX/animation_with_skeleton.fbx"));
  EXPECT_TRUE(has_warning(imp.report, "not summing to 1"));
  const auto& w = imp.character.weights;
  for (std::size_t v = 0; v + 1 < w.offsets.size(); ++v) {
    double s = 0;
    for (auto k = w.offsets[v]; k < w.offsets[v + 1]; ++k) s += w.values[k];
    ASSERT_NEAR(s, 1.0, 1e-5) << "vertex " << v;
  }
}

TEST(Import, GltfWithoutNormalsGetsSmoothNormals) {
  const auto imp = import_character(model("glTF2/simple_skin/simple_skin.gltf"));
  const Character& c = imp.character;
  EXPECT_TRUE(has_warning(imp.report, "normals"));
  // Each vertex normal must lie within 90° of every adjacent face's normal (a smooth
  // normal of a flat sheet agrees with it; here: brute-force over the triangles).
  for (std::size_t t = 0; t < c.triangles.size(); t += 3) {
    const Eigen::Vector3f a = c.rest_positions[c.triangles[t]], b = c.rest_positions[c.triangles[t + 1]],
                          d = c.rest_positions[c.triangles[t + 2]];
    const Eigen::Vector3f fn = (b - a).cross(d - a).normalized();
    for (int k = 0; k < 3; ++k) EXPECT_GT(c.rest_normals[c.triangles[t + k]].dot(fn), 0.5f) << "triangle " << t / 3;
  }
}

TEST(Import, BadInputIsAOneLineError) {
  const std::string dir = test::temp_dir();
  const std::string missing = dir + "/does_not_exist.x";
  std::string e = expect_error([&] { import_character(missing); });
  EXPECT_NE(e.find(missing), std::string::npos) << e;
  EXPECT_EQ(e.find('\n'), std::string::npos) << e;
  // Garbage bytes under several extensions.
  for (const char* ext : {".x", ".fbx", ".gltf", ".dae", ".bin"}) {
    const std::string p = dir + "/garbage" + ext;
    std::ofstream f(p, std::ios::binary);
    for (int i = 0; i < 4096; ++i) f.put(char((i * 7919 + 13) & 0xff));
    f.close();
    e = expect_error([&] { import_character(p); });
    EXPECT_NE(e.find(p), std::string::npos) << e;
    EXPECT_EQ(e.find('\n'), std::string::npos) << e;
  }
  // Empty file and a directory.
  const std::string empty = dir + "/empty.x";
  std::ofstream(empty).close();
  e = expect_error([&] { import_character(empty); });
  EXPECT_NE(e.find(empty), std::string::npos) << e;
  e = expect_error([&] { import_character(dir); });
  EXPECT_NE(e.find("not a regular file"), std::string::npos) << e;
  // A truncated copy of the default character: an error, or a valid character, never a crash.
  const auto bytes = read_file(model(kDefault));
  const std::string trunc = dir + "/truncated.X";
  write_file_atomic(trunc, std::vector<std::uint8_t>(bytes.begin(), bytes.begin() + bytes.size() / 3));
  try {
    import_character(trunc).character.validate();
  } catch (const Error& ex) {
    EXPECT_NE(std::string(ex.what()).find(trunc), std::string::npos) << ex.what();
  }
  // A mesh with a NaN position (an OBJ written here).
  const std::string nan_obj = dir + "/nan.obj";
  {
    std::ofstream f(nan_obj);
    f << "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n";
  }
  try {
    import_character(nan_obj);
    ADD_FAILURE() << "NaN position accepted";
  } catch (const Error& ex) {
    EXPECT_NE(std::string(ex.what()).find(nan_obj), std::string::npos) << ex.what();
  }
  // No triangles: only degenerate faces.
  const std::string flat = dir + "/degenerate.obj";
  {
    std::ofstream f(flat);
    f << "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n";
  }
  e = expect_error([&] { import_character(flat); });
  EXPECT_NE(e.find("no triangles"), std::string::npos) << e;
}

namespace {

// X/anim_test.x as assimp reads it (no post-processing), edited by `edit`, written in
// assimp's own binary format (.assbin), which stores a clip's duration as it is.
std::string edited_assbin(const std::string& name, const std::function<void(aiScene*)>& edit) {
  AssimpScene ai(model("X/anim_test.x"), 0);
  EXPECT_NE(ai.get(), nullptr);
  static void* lib = ::dlopen("libassimp.so.5", RTLD_NOW | RTLD_LOCAL);
  auto export_scene = reinterpret_cast<aiReturn (*)(const aiScene*, const char*, const char*, unsigned)>(
      ::dlsym(lib, "aiExportScene"));
  EXPECT_NE(export_scene, nullptr);
  edit(const_cast<aiScene*>(ai.get()));
  const std::string p = test::temp_dir() + "/" + name;
  EXPECT_EQ(export_scene(ai.get(), "assbin", p.c_str(), 0), aiReturn_SUCCESS);
  return p;
}

}  // namespace

TEST(Import, KeysPastTheStatedDurationExtendTheClip) {
  // Issue 20: a common exporter quirk, keys running a tick past the stated duration, was
  // refused by assimp's validation ("... is larger than aiAnimation::mDuration") before
  // zhskin's documented fix could run. The clip's keys run to 24 ticks (1 s); state 23.
  const std::string p = edited_assbin("past_duration.assbin", [](aiScene* s) {
    ASSERT_EQ(s->mNumAnimations, 1u);
    ASSERT_DOUBLE_EQ(s->mAnimations[0]->mDuration, 24.0);
    ASSERT_DOUBLE_EQ(s->mAnimations[0]->mTicksPerSecond, 24.0);
    s->mAnimations[0]->mDuration = 23.0;
  });
  {
    // assimp itself refuses it.
    AssimpScene ai(p, aiProcess_ValidateDataStructure);
    EXPECT_EQ(ai.get(), nullptr);
  }
  const auto imp = import_character(model("X/anim_test.x"));
  const auto past = import_character(p);
  ASSERT_EQ(past.character.clips.size(), 1u);
  EXPECT_DOUBLE_EQ(past.character.clips[0].duration, 1.0);
  EXPECT_TRUE(has_warning(past.report, "keys run to 1 s, past the stated duration 0.958333 s; duration extended"));
  EXPECT_FALSE(has_warning(imp.report, "past the stated duration"));
  // Everything else is the same character (the .x import differs only in that warning).
  EXPECT_EQ(past.character.rest_positions, imp.character.rest_positions);
  EXPECT_EQ(past.character.clips[0].key_count(), imp.character.clips[0].key_count());
  // From the CLI: exit 0, the warning on one line.
  const auto r = test::run_command(test::cli_path() + " info " + p);
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("\n  animation 'cylinder_test': keys run to 1 s, past the stated duration 0.958333 s; duration "
                          "extended\n"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("cylinder_test: 1 s,"), std::string::npos) << r.output;
}

TEST(Import, OtherValidationFailuresAreStillRefusedAsTheImportersMessage) {
  // Only the duration check is relaxed: a bone weighting a vertex that does not exist is
  // still refused by assimp's validation, and the error says so (issue 20, item 5).
  const std::string p = edited_assbin("bad_weight.assbin", [](aiScene* s) {
    ASSERT_GT(s->mMeshes[0]->mNumBones, 0u);
    s->mMeshes[0]->mBones[0]->mWeights[0].mVertexId = 1000000;
  });
  const std::string e = expect_error([&] { import_character(p); });
  EXPECT_NE(e.find(p + ": cannot import: the importer (assimp) says: Validation failed"), std::string::npos) << e;
  EXPECT_NE(e.find("re-export the file, or try another format"), std::string::npos) << e;
  // A format assimp has no reader for: the error says which and what to try.
  const std::string unknown = test::temp_dir() + "/notes.xyz";
  std::ofstream(unknown) << "not a model\n";
  const std::string u = expect_error([&] { import_character(unknown); });
  EXPECT_NE(u.find("cannot import: the importer (assimp) says: No suitable reader found"), std::string::npos) << u;
  EXPECT_NE(u.find("export it as glTF 2 (.glb), FBX or Collada (.dae)"), std::string::npos) << u;
}

TEST(Import, UnknownAnimationNameListsTheClips) {
  const auto c = import_character(model("X/Testwuson.X")).character;
  const std::string e = expect_error([&] { c.clip("Wuson_Dance"); });
  for (const char* n : {"Wuson_Dance", "Wuson_Run", "Wuson_Walk", "Wuson_Bind"}) EXPECT_NE(e.find(n), std::string::npos) << e;
}

TEST(Import, StaticMeshIsAOnePoseCharacter) {
  const std::string p = test::temp_dir() + "/tet.obj";
  {
    std::ofstream f(p);
    f << "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
  }
  const auto imp = import_character(p);
  const Character& c = imp.character;
  EXPECT_EQ(c.triangle_count(), 4u);
  EXPECT_TRUE(c.clips.empty());
  EXPECT_TRUE(moving_joints(c).empty());
  const auto sk = skin_reference(c, pose_skinning_matrices(c, rest_pose(c)));
  for (std::size_t i = 0; i < c.vertex_count(); ++i)
    EXPECT_LT((sk.positions[i] - c.rest_positions[i].cast<double>()).norm(), 1e-6);
}

TEST(Import, LoadAnyReadsBothForms) {
  const auto c = import_character(model("X/Testwuson.X")).character;
  const std::string p = test::temp_dir() + "/wuson.zhchar";
  save_character(p, c);
  const Character a = load_any_character(p);
  EXPECT_EQ(a.vertex_count(), c.vertex_count());
  EXPECT_EQ(a.clips.size(), c.clips.size());
  const Character b = load_any_character(model("X/Testwuson.X"));
  EXPECT_EQ(b.vertex_count(), c.vertex_count());
}

TEST(Import, TrianglesFaceAlongTheVertexNormals) {
  // Counter-clockwise = front (what the bake's ray offsets and the pictures rely on):
  // each triangle's geometric normal agrees with the sum of its vertex normals.
  for (const char* rel : {kDefault, "X/Testwuson.X", "FBX/animation_with_skeleton.fbx", "X/anim_test.x",
                          "glTF2/simple_skin/simple_skin.gltf"}) {
    const Character c = import_character(model(rel)).character;
    std::size_t agree = 0;
    for (std::size_t t = 0; t < c.triangles.size(); t += 3) {
      const auto& p = c.rest_positions;
      const auto i = c.triangles[t], j = c.triangles[t + 1], k = c.triangles[t + 2];
      const Eigen::Vector3f fn = (p[j] - p[i]).cross(p[k] - p[i]);
      agree += fn.dot(c.rest_normals[i] + c.rest_normals[j] + c.rest_normals[k]) > 0;
    }
    EXPECT_GE(agree, c.triangle_count() * 99 / 100) << rel;
  }
}

// Independent check of orientation: from each vertex, a ray along +n leaves a closed body
// (only other parts can block it), a ray along -n enters it and must hit its far side.
double fraction_blocked_along_normal(const Character& c, float sign) {
  const std::size_t n = c.vertex_count();
  std::vector<float> x(n), y(n), z(n);
  for (std::size_t i = 0; i < n; ++i) {
    x[i] = c.rest_positions[i].x();
    y[i] = c.rest_positions[i].y();
    z[i] = c.rest_positions[i].z();
  }
  RayScene scene;
  scene.build(x.data(), y.data(), z.data(), n, c.triangles);
  const float eps = 1e-4f * bounding_box(c.rest_positions).diagonal();
  std::size_t blocked = 0;
  for (std::size_t i = 0; i < n; ++i)
    blocked += scene.occluded(c.rest_positions[i], sign * c.rest_normals[i], eps, 1e30f);
  return double(blocked) / double(n);
}

TEST(Import, InsideOutMeshesAreTurnedOutwardWithAWarning) {
  // FBX/animation_with_skeleton.fbx is inside out in the file (faces and normals inward).
  const auto imp = import_character(model("FBX/animation_with_skeleton.fbx"));
  bool warned = false;
  for (const auto& w : imp.report.warnings) warned |= w.find("inside out") != std::string::npos;
  EXPECT_TRUE(warned);
  EXPECT_LT(fraction_blocked_along_normal(imp.character, +1), 0.5);
  EXPECT_GT(fraction_blocked_along_normal(imp.character, -1), 0.9);

  // The same tetrahedron wound outward and inward: only the inward one is flipped.
  const std::string dir = test::temp_dir();
  const char* verts = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n";
  for (bool inward : {false, true}) {
    const std::string p = dir + (inward ? "/in.obj" : "/out.obj");
    {
      std::ofstream f(p);
      f << verts << (inward ? "f 1 2 3\nf 1 4 2\nf 1 3 4\nf 2 4 3\n" : "f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n");
    }
    const auto t = import_character(p);
    bool flipped = false;
    for (const auto& w : t.report.warnings) flipped |= w.find("inside out") != std::string::npos;
    EXPECT_EQ(flipped, inward) << p;
    EXPECT_EQ(fraction_blocked_along_normal(t.character, +1), 0.0) << p;
    EXPECT_EQ(fraction_blocked_along_normal(t.character, -1), 1.0) << p;
  }
}

TEST(Import, DefaultCharacterRoundTripsThroughTheRuntimeFile) {
  const Character c = import_character(model(kDefault)).character;
  const std::string p = test::temp_dir() + "/bcn.zhchar";
  save_character(p, c);
  const Character d = load_character(p);
  BinaryWriter a, b;
  write_character(a, c);
  write_character(b, d);
  EXPECT_EQ(a.bytes(), b.bytes());
  EXPECT_EQ(a.bytes(), read_file(p));
  // Same poses from both.
  const auto& clip = d.clip("Epileptisch");
  const auto s0 = skin_reference(c, pose_skinning_matrices(c, sample_clip(c, c.clip("Epileptisch"), 1.234)));
  const auto s1 = skin_reference(d, pose_skinning_matrices(d, sample_clip(d, clip, 1.234)));
  EXPECT_EQ(s0.positions, s1.positions);
}

TEST(Import, DefaultCharacterFeatures) {
  // Features use the joints below the skeleton root (the pelvis), never the root itself
  // or the nodes above it, and they ignore where the character is.
  const Character c = import_character(model(kDefault)).character;
  const int root = skeleton_root(c);
  ASSERT_GE(root, 0);
  const auto moving = moving_joints(c);
  std::printf("skeleton root '%s', %zu moving joints\n", c.joints[root].name.c_str(), moving.size());
  EXPECT_GT(moving.size(), 5u);
  for (int j : moving) {
    int a = c.joints[j].parent;
    while (a >= 0 && a != root) a = c.joints[a].parent;
    EXPECT_EQ(a, root) << c.joints[j].name << " is not below the skeleton root";
  }
  const PoseFeatureSpec spec{moving, FeatureEncoding::axis_angle};
  Pose pose = sample_clip(c, c.clip("Epileptisch"), 2.0);
  const auto f = pose_features(c, spec, pose);
  EXPECT_EQ(f.size(), 3 * moving.size() + 1);
  for (int j = 0; j <= root; ++j) {  // the root and everything before it in the order
    pose[j].rotation = Quat(Eigen::AngleAxisd(0.3 + j, Eigen::Vector3d(1, 2, 3).normalized())) * pose[j].rotation;
    pose[j].translation += Eigen::Vector3d(1, -2, 0.5);
  }
  Character moved = c;
  moved.root_transform(0, 3) = 10;
  EXPECT_EQ(pose_features(moved, spec, pose), f);
}
