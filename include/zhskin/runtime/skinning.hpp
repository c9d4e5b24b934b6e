// Linear blend skinning of a posed character (METHOD.md §2; conventions in character.hpp):
// the fast float skinner and its double reference.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "zhskin/runtime/animation.hpp"

namespace zhskin {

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

}  // namespace zhskin
