// The import's split vertices: every mesh instance expanded into character space at the bind
// pose with merged, renormalised weights (expand_mesh), inside-out meshes flipped, missing
// normals computed, and the weld of split vertices that agree in position, normal and weights
// (import_scene.hpp holds the state; import.cpp the scene traversal).
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>

#include "import_scene.hpp"

namespace zhskin::import_detail {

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

std::uint32_t Importer::bone_for(int joint, const Mat4& ib) {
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

void Importer::expand_mesh(unsigned mesh_index, int node) {
  const aiMesh* mesh = scene->mMeshes[mesh_index];
  const std::string mname = mesh->mName.length ? mesh->mName.C_Str() : std::string("#").append(std::to_string(rep.meshes));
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
bool Importer::inside_out(std::size_t tris0) const {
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
void Importer::compute_normals(std::uint32_t base, unsigned nv, std::size_t tris0) {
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

void Importer::weld() {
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

}  // namespace zhskin::import_detail
