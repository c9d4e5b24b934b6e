// Linear blend skinning of positions, normals and rest tangents into the per-vertex
// frames F = [t b n] (METHOD.md §2, §5 step 0; zhskin/character.hpp).
//
// Skinner: single precision, vertices in blocks of 8 lanes (structure of arrays, so the
// per-lane arithmetic vectorises to AVX2), a fixed k influences per vertex padded with
// zero weights, blocks spread over oneTBB workers. skin_reference: the same formulas in
// scalar double precision for tests.
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>

#include "zhskin/character.hpp"
#include "zhskin/error.hpp"
#include "zhskin/sh.hpp"

namespace zhskin {

namespace {
constexpr int kLanes = 8;
constexpr int kAttrs = 9;            // rest px py pz nx ny nz tx ty tz
constexpr std::size_t kMaxStackBones = 512;
constexpr std::size_t kGrainBlocks = 48;  // 384 vertices per task
}  // namespace

void SkinnedMesh::resize(std::size_t n) {
  count = n;
  for (auto* v : {&px, &py, &pz, &nx, &ny, &nz, &tx, &ty, &tz, &bx, &by, &bz}) v->resize(n);
}

Eigen::Matrix3f SkinnedMesh::frame(std::size_t i) const {
  Eigen::Matrix3f f;
  f.col(0) = tangent(i);
  f.col(1) = bitangent(i);
  f.col(2) = normal(i);
  return f;
}

std::vector<Vec3f> SkinnedMesh::positions() const {
  std::vector<Vec3f> v(count);
  for (std::size_t i = 0; i < count; ++i) v[i] = position(i);
  return v;
}

std::vector<Vec3f> SkinnedMesh::normals() const {
  std::vector<Vec3f> v(count);
  for (std::size_t i = 0; i < count; ++i) v[i] = normal(i);
  return v;
}

Skinner::Skinner(const Character& c) : c_(&c), n_(c.vertex_count()) {
  if (c.weights.offsets.size() != n_ + 1 || c.rest_normals.size() != n_ || c.rest_tangents.size() != n_)
    fail("", "skinner: inconsistent character (validate() it first)");
  k_ = std::max<int>(1, static_cast<int>(c.weights.max_influences()));
  const std::size_t blocks = (n_ + kLanes - 1) / kLanes;
  rest_.assign(blocks * kAttrs * kLanes, 0.0f);
  bone_.assign(blocks * k_ * kLanes, 0);
  weight_.assign(blocks * k_ * kLanes, 0.0f);
  for (std::size_t blk = 0; blk < blocks; ++blk) {
    for (int lane = 0; lane < kLanes; ++lane) {
      // Padding lanes repeat the last vertex (finite arithmetic, never stored).
      const std::size_t v = std::min(blk * kLanes + lane, n_ - 1);
      float* r = &rest_[blk * kAttrs * kLanes];
      const Vec3f& p = c.rest_positions[v];
      const Vec3f& nn = c.rest_normals[v];
      const Vec3f& t = c.rest_tangents[v];
      const float vals[kAttrs] = {p.x(), p.y(), p.z(), nn.x(), nn.y(), nn.z(), t.x(), t.y(), t.z()};
      for (int a = 0; a < kAttrs; ++a) r[a * kLanes + lane] = vals[a];
      const auto b = c.weights.offsets[v], e = c.weights.offsets[v + 1];
      for (auto q = b; q < e; ++q) {
        const std::size_t slot = (blk * k_ + (q - b)) * kLanes + lane;
        bone_[slot] = c.weights.bones[q];
        weight_[slot] = c.weights.values[q];
      }
    }
  }
}

void Skinner::skin(const std::vector<Mat4>& skinning, SkinnedMesh& out, Threading threading) const {
  const std::size_t nb = c_->bones.size();
  if (skinning.size() != nb)
    fail("", "skinning: " + std::to_string(skinning.size()) + " matrices for " + std::to_string(nb) + " bones");
  // Bone matrices as float 3x4, row-major (rows of M; the last row is 0 0 0 1).
  std::array<float, 12 * kMaxStackBones> stack_mats;
  std::vector<float> heap_mats;
  float* mats = stack_mats.data();
  if (nb > kMaxStackBones) {
    heap_mats.resize(12 * nb);
    mats = heap_mats.data();
  }
  for (std::size_t b = 0; b < nb; ++b)
    for (int r = 0; r < 3; ++r)
      for (int col = 0; col < 4; ++col) mats[12 * b + 4 * r + col] = static_cast<float>(skinning[b](r, col));
  if (out.count != n_) out.resize(n_);

  const int k = k_;
  const std::size_t n = n_;
  auto run_blocks = [&, mats](std::size_t b0, std::size_t b1) {
    for (std::size_t blk = b0; blk < b1; ++blk) {
      // M = Σ_k w_k S_k per lane.
      alignas(32) float m[12][kLanes] = {};
      const std::uint32_t* bi = &bone_[blk * k * kLanes];
      const float* wi = &weight_[blk * k * kLanes];
      for (int q = 0; q < k; ++q) {
        for (int e = 0; e < 12; ++e)
          for (int l = 0; l < kLanes; ++l) m[e][l] += wi[q * kLanes + l] * mats[12 * bi[q * kLanes + l] + e];
      }
      const float* r = &rest_[blk * kAttrs * kLanes];
      alignas(32) float o[12][kLanes];  // p, n, t, b
      for (int l = 0; l < kLanes; ++l) {
        const float px = r[0 * kLanes + l], py = r[1 * kLanes + l], pz = r[2 * kLanes + l];
        const float nx = r[3 * kLanes + l], ny = r[4 * kLanes + l], nz = r[5 * kLanes + l];
        const float tx = r[6 * kLanes + l], ty = r[7 * kLanes + l], tz = r[8 * kLanes + l];
        // A's columns a0, a1, a2.
        const float a0x = m[0][l], a0y = m[4][l], a0z = m[8][l];
        const float a1x = m[1][l], a1y = m[5][l], a1z = m[9][l];
        const float a2x = m[2][l], a2y = m[6][l], a2z = m[10][l];
        // p' = M p
        o[0][l] = a0x * px + a1x * py + a2x * pz + m[3][l];
        o[1][l] = a0y * px + a1y * py + a2y * pz + m[7][l];
        o[2][l] = a0z * px + a1z * py + a2z * pz + m[11][l];
        // cof(A) = [a1×a2, a2×a0, a0×a1] (columns) = det(A)·A⁻ᵀ.
        const float c0x = a1y * a2z - a1z * a2y, c0y = a1z * a2x - a1x * a2z, c0z = a1x * a2y - a1y * a2x;
        const float c1x = a2y * a0z - a2z * a0y, c1y = a2z * a0x - a2x * a0z, c1z = a2x * a0y - a2y * a0x;
        const float c2x = a0y * a1z - a0z * a1y, c2y = a0z * a1x - a0x * a1z, c2z = a0x * a1y - a0y * a1x;
        const float det = a0x * c0x + a0y * c0y + a0z * c0z;
        float qx = c0x * nx + c1x * ny + c2x * nz;
        float qy = c0y * nx + c1y * ny + c2y * nz;
        float qz = c0z * nx + c1z * ny + c2z * nz;
        const float nlen2 = qx * qx + qy * qy + qz * qz;
        const float ninv = (det < 0 ? -1.0f : 1.0f) / std::sqrt(nlen2);
        qx *= ninv;
        qy *= ninv;
        qz *= ninv;
        // t' = A t, made orthogonal to n' and normalised.
        float ux = a0x * tx + a1x * ty + a2x * tz;
        float uy = a0y * tx + a1y * ty + a2y * tz;
        float uz = a0z * tx + a1z * ty + a2z * tz;
        const float d = ux * qx + uy * qy + uz * qz;
        ux -= d * qx;
        uy -= d * qy;
        uz -= d * qz;
        const float tlen2 = ux * ux + uy * uy + uz * uz;
        const float tinv = tlen2 > 1e-30f ? 1.0f / std::sqrt(tlen2) : 0.0f;
        ux *= tinv;
        uy *= tinv;
        uz *= tinv;
        o[3][l] = qx, o[4][l] = qy, o[5][l] = qz;
        o[6][l] = ux, o[7][l] = uy, o[8][l] = uz;
        // b = n × t
        o[9][l] = qy * uz - qz * uy;
        o[10][l] = qz * ux - qx * uz;
        o[11][l] = qx * uy - qy * ux;
      }
      const std::size_t v0 = blk * kLanes;
      const int lanes = static_cast<int>(std::min<std::size_t>(kLanes, n - v0));
      float* dst[12] = {out.px.data(), out.py.data(), out.pz.data(), out.nx.data(), out.ny.data(), out.nz.data(),
                        out.tx.data(), out.ty.data(), out.tz.data(), out.bx.data(), out.by.data(), out.bz.data()};
      if (lanes == kLanes) {
        for (int a = 0; a < 12; ++a)
          for (int l = 0; l < kLanes; ++l) dst[a][v0 + l] = o[a][l];
      } else {
        for (int a = 0; a < 12; ++a)
          for (int l = 0; l < lanes; ++l) dst[a][v0 + l] = o[a][l];
      }
      // Degenerate tangent (t' ∥ n'): fall back to the Frisvad basis of n' (rare).
      for (int l = 0; l < lanes; ++l) {
        if (o[6][l] == 0.0f && o[7][l] == 0.0f && o[8][l] == 0.0f) {
          const Mat3 f = frame_from_z(Vec3(o[3][l], o[4][l], o[5][l]).normalized());
          const std::size_t v = v0 + l;
          out.tx[v] = float(f(0, 0)), out.ty[v] = float(f(1, 0)), out.tz[v] = float(f(2, 0));
          out.bx[v] = float(f(0, 1)), out.by[v] = float(f(1, 1)), out.bz[v] = float(f(2, 1));
        }
      }
    }
  };
  const std::size_t blocks = (n_ + kLanes - 1) / kLanes;
  if (threading == Threading::serial || blocks <= kGrainBlocks) {
    run_blocks(0, blocks);
  } else {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks, kGrainBlocks),
                      [&](const tbb::blocked_range<std::size_t>& r) { run_blocks(r.begin(), r.end()); });
  }
}

void Skinner::skin_pose(const Pose& pose, SkinnedMesh& out, Threading threading) const {
  skin(pose_skinning_matrices(*c_, pose), out, threading);
}

SkinnedMeshD skin_reference(const Character& c, const std::vector<Mat4>& skinning) {
  if (skinning.size() != c.bones.size())
    fail("", "skinning: " + std::to_string(skinning.size()) + " matrices for " + std::to_string(c.bones.size()) + " bones");
  const std::size_t n = c.vertex_count();
  SkinnedMeshD out;
  out.positions.resize(n);
  out.normals.resize(n);
  out.tangents.resize(n);
  out.bitangents.resize(n);
  for (std::size_t v = 0; v < n; ++v) {
    Mat4 m = Mat4::Zero();
    for (auto q = c.weights.offsets[v]; q < c.weights.offsets[v + 1]; ++q)
      m += static_cast<double>(c.weights.values[q]) * skinning[c.weights.bones[q]];
    const Mat3 a = m.topLeftCorner<3, 3>();
    out.positions[v] = a * c.rest_positions[v].cast<double>() + m.topRightCorner<3, 1>();
    // Normals by the inverse transpose (the skinner's cofactor form differs by det > 0).
    const Vec3 nrm = (a.inverse().transpose() * c.rest_normals[v].cast<double>()).normalized();
    Vec3 t = a * c.rest_tangents[v].cast<double>();
    t -= t.dot(nrm) * nrm;
    t = t.norm() > 1e-15 ? Vec3(t.normalized()) : Vec3(frame_from_z(nrm).col(0));
    out.normals[v] = nrm;
    out.tangents[v] = t;
    out.bitangents[v] = nrm.cross(t);
  }
  return out;
}

}  // namespace zhskin
