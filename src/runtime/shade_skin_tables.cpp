// Step 0's tables for the fused skinning of the fast shading (shade_kernels.hpp, SkinBlocks) and
// the baseline-ISA helpers its kernels call: the same formulas as Skinner (skinning.cpp), in
// blocks of 16 lanes with the block's bones as rows of lane weights.
#include <algorithm>

#include "shade_kernels.hpp"
#include "zhskin/runtime/sh.hpp"

namespace zhskin::fast {

SkinBlocks make_skin_blocks(const Character& c) {
  SkinBlocks s;
  s.n = c.vertex_count();
  s.blocks = (s.n + W - 1) / W;
  s.bones = c.bones.size();
  s.rest.assign(s.blocks * 9 * W, 0.0f);
  s.bone_rows.assign(1, 0);
  std::vector<std::uint32_t> used;
  for (std::size_t blk = 0; blk < s.blocks; ++blk) {
    // Padding lanes repeat the last vertex (finite arithmetic, never stored).
    const auto vertex = [&](int lane) { return std::min(blk * W + lane, s.n - 1); };
    used.clear();
    for (int lane = 0; lane < W; ++lane) {
      const std::size_t v = vertex(lane);
      float* r = &s.rest[blk * 9 * W];
      const Vec3f& p = c.rest_positions[v];
      const Vec3f& nn = c.rest_normals[v];
      const Vec3f& t = c.rest_tangents[v];
      const float vals[9] = {p.x(), p.y(), p.z(), nn.x(), nn.y(), nn.z(), t.x(), t.y(), t.z()};
      for (int a = 0; a < 9; ++a) r[a * W + lane] = vals[a];
      for (auto q = c.weights.offsets[v]; q < c.weights.offsets[v + 1]; ++q) used.push_back(c.weights.bones[q]);
    }
    std::sort(used.begin(), used.end());
    used.erase(std::unique(used.begin(), used.end()), used.end());
    const std::size_t row0 = s.bone.size();
    s.bone.insert(s.bone.end(), used.begin(), used.end());
    s.weight.resize(s.bone.size() * W, 0.0f);
    for (int lane = 0; lane < W; ++lane) {
      const std::size_t v = vertex(lane);
      for (auto q = c.weights.offsets[v]; q < c.weights.offsets[v + 1]; ++q) {
        const auto at = std::lower_bound(used.begin(), used.end(), c.weights.bones[q]);
        s.weight[(row0 + std::size_t(at - used.begin())) * W + lane] += c.weights.values[q];
      }
    }
    s.bone_rows.push_back(std::uint32_t(s.bone.size()));
  }
  return s;
}

void repair_collapsed_frame(const float a[9], const float n0[3], bool n_zero, float t[3], float b[3], float n[3]) {
  Vec3 nn(n[0], n[1], n[2]);
  if (n_zero) {
    const Vec3 r(n0[0], n0[1], n0[2]);
    Mat3 A;
    A << a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8];
    nn = A * r;
    if (!(nn.norm() > 1e-12)) nn = r;
  }
  const Mat3 f = frame_from_z(nn.normalized());
  for (int i = 0; i < 3; ++i) t[i] = float(f(i, 0)), b[i] = float(f(i, 1)), n[i] = float(f(i, 2));
}

void pack_bone_matrices(const std::vector<Mat4>& skinning, float* mats) {
  for (std::size_t b = 0; b < skinning.size(); ++b)
    for (int r = 0; r < 3; ++r)
      for (int col = 0; col < 4; ++col) mats[12 * b + 4 * r + col] = static_cast<float>(skinning[b](r, col));
}

}  // namespace zhskin::fast
