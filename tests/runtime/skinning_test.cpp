// Linear blend skinning: against matrices written out by hand on the procedural tube,
// frame orthonormality, normals under non-uniform scale, and the fast float skinner
// (serial and threaded) against the double-precision reference.
#include <gtest/gtest.h>

#include <cmath>
#include <Eigen/SVD>
#include <algorithm>
#include <functional>
#include <random>

#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/procedural.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/error.hpp"

using namespace zhskin;

namespace {

constexpr double kPi = 3.14159265358979323846;

// R_x(a) and translations as explicit 4x4s.
Mat4 rot_x(double a) {
  Mat4 m = Mat4::Identity();
  m(1, 1) = std::cos(a), m(1, 2) = -std::sin(a);
  m(2, 1) = std::sin(a), m(2, 2) = std::cos(a);
  return m;
}
Mat4 translate(double x, double y, double z) {
  Mat4 m = Mat4::Identity();
  m(0, 3) = x, m(1, 3) = y, m(2, 3) = z;
  return m;
}

// Inverse transpose of a 3x3 by the adjugate formula, written out.
Eigen::Matrix3d inverse_transpose(const Eigen::Matrix3d& a) {
  Eigen::Matrix3d cof;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      const int i1 = (i + 1) % 3, i2 = (i + 2) % 3, j1 = (j + 1) % 3, j2 = (j + 2) % 3;
      cof(i, j) = a(i1, j1) * a(i2, j2) - a(i1, j2) * a(i2, j1);
    }
  const double det = a(0, 0) * cof(0, 0) + a(0, 1) * cof(0, 1) + a(0, 2) * cof(0, 2);
  return cof / det;  // (A⁻¹)ᵀ = cof(A) / det(A)
}

double weight_of(const Character& c, std::size_t v, std::uint32_t bone) {
  for (auto k = c.weights.offsets[v]; k < c.weights.offsets[v + 1]; ++k)
    if (c.weights.bones[k] == bone) return c.weights.values[k];
  return 0;
}

void expect_orthonormal_frames(const SkinnedMesh& m, float tol) {
  for (std::size_t i = 0; i < m.count; ++i) {
    const Eigen::Matrix3f f = m.frame(i);
    EXPECT_LT((f.transpose() * f - Eigen::Matrix3f::Identity()).cwiseAbs().maxCoeff(), tol) << "vertex " << i;
    EXPECT_NEAR(f.determinant(), 1.0f, tol) << "vertex " << i;
  }
}

// A random character: n vertices, up to kmax influences, nb bones on a flat skeleton.
Character random_character(std::size_t n, int kmax, int nb, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  Character c;
  c.joints.push_back({"root", -1, {}});
  for (int b = 0; b < nb; ++b) {
    c.joints.push_back({"j" + std::to_string(b), 0, {}});
    c.bones.push_back({b + 1, Mat4::Identity()});
  }
  c.weights.offsets.push_back(0);
  for (std::size_t i = 0; i < n; ++i) {
    c.rest_positions.push_back(Eigen::Vector3f(u(rng), u(rng), u(rng)));
    c.rest_normals.push_back(Eigen::Vector3f(u(rng), u(rng), u(rng) + 0.01f).normalized());
    const int k = 1 + int(rng() % kmax);
    std::vector<float> w(k);
    float s = 0;
    for (auto& x : w) s += (x = float(0.05 + std::abs(u(rng))));
    std::sort(w.begin(), w.end(), std::greater<>());
    for (int q = 0; q < k; ++q) {
      c.weights.bones.push_back(std::uint32_t((i * 7 + q * 13) % nb));
      c.weights.values.push_back(w[q] / s);
    }
    c.weights.offsets.push_back(std::uint32_t(c.weights.values.size()));
  }
  for (std::size_t i = 0; i + 2 < n; i += 3) c.triangles.insert(c.triangles.end(), {std::uint32_t(i), std::uint32_t(i + 1), std::uint32_t(i + 2)});
  compute_rest_tangents(c);
  c.validate();
  return c;
}

std::vector<Mat4> random_affine(int nb, unsigned seed, bool allow_mirror) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Mat4> m(nb);
  for (auto& x : m) {
    x = Mat4::Identity();
    const Eigen::Quaterniond q = Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized();
    const Eigen::Vector3d s(0.5 + std::abs(u(rng)), 0.5 + std::abs(u(rng)), 0.5 + std::abs(u(rng)));
    x.topLeftCorner<3, 3>() = q.toRotationMatrix() * s.asDiagonal();
    if (allow_mirror && (rng() & 1)) x.row(0) *= -1;
    x.topRightCorner<3, 1>() = Eigen::Vector3d(u(rng), u(rng), u(rng)) * 3;
  }
  return m;
}

}  // namespace

TEST(Skinning, TubeAgainstHandMatrices) {
  const TubeParams p{.segments = 10, .rings = 11, .blend = 0.2};
  const Tube t = make_bending_tube(p);
  const Character& c = t.character;
  const double zj = p.gap + p.length / 2;
  const Skinner sk(c);
  for (double time : {0.0, 0.3, 0.77, 1.0}) {
    const double a = time / p.duration * p.bend_degrees * kPi / 180;
    // By hand: bone 0 = identity, bone 1 = T(zj) R_x(a) T(-zj).
    const Mat4 s1 = translate(0, 0, zj) * rot_x(a) * translate(0, 0, -zj);
    const auto mats = pose_skinning_matrices(c, sample_clip(c, c.clip("bend"), time));
    ASSERT_EQ(mats.size(), 2u);
    EXPECT_LT((mats[0] - Mat4::Identity()).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT((mats[1] - s1).cwiseAbs().maxCoeff(), 1e-12);
    const SkinnedMeshD ref = skin_reference(c, mats);
    SkinnedMesh fast;
    sk.skin(mats, fast);
    for (std::size_t v = 0; v < c.vertex_count(); ++v) {
      const double w1 = weight_of(c, v, 1), w0 = 1 - w1;
      const Mat4 m = w0 * Mat4::Identity() + w1 * s1;
      const Eigen::Vector3d p0 = c.rest_positions[v].cast<double>();
      const Eigen::Vector3d pe = (m * p0.homogeneous()).head<3>();
      const Eigen::Vector3d ne = (inverse_transpose(m.topLeftCorner<3, 3>()) * c.rest_normals[v].cast<double>()).normalized();
      EXPECT_LT((ref.positions[v] - pe).norm(), 1e-12) << v;
      EXPECT_LT((ref.normals[v] - ne).norm(), 1e-12) << v;
      EXPECT_LT((fast.position(v).cast<double>() - pe).norm(), 2e-6) << v;
      EXPECT_LT((fast.normal(v).cast<double>() - ne).norm(), 2e-6) << v;
      // Rigid vertices: normal and tangent turn with the bone exactly.
      if (w1 == 1.0) {
        const Eigen::Matrix3d r = s1.topLeftCorner<3, 3>();
        EXPECT_LT((ref.normals[v] - r * c.rest_normals[v].cast<double>()).norm(), 1e-6);
        EXPECT_LT((ref.tangents[v] - r * c.rest_tangents[v].cast<double>()).norm(), 1e-6);
      }
    }
    expect_orthonormal_frames(fast, 2e-6f);
  }
}

TEST(Skinning, TipFollowsTheBendByHand) {
  // The tip (top cap centre) at angle a sits at (0, -(L/2) sin a, zj + (L/2) cos a).
  const TubeParams p{.segments = 8, .rings = 9};
  const Tube t = make_bending_tube(p);
  const Character& c = t.character;
  const double zj = p.gap + p.length / 2, h = p.length / 2;
  for (double time : {0.0, 0.5, 1.0}) {
    const double a = time * kPi / 2;
    SkinnedMesh m;
    Skinner(c).skin_pose(sample_clip(c, c.clip("bend"), time), m);
    const Vec3f tip = m.position(t.top_centre());
    EXPECT_NEAR(tip.x(), 0, 1e-6);
    EXPECT_NEAR(tip.y(), -h * std::sin(a), 1e-6);
    EXPECT_NEAR(tip.z(), zj + h * std::cos(a), 1e-6);
    const Vec3f n = m.normal(t.top_centre());
    EXPECT_NEAR(n.y(), -std::sin(a), 1e-6);
    EXPECT_NEAR(n.z(), std::cos(a), 1e-6);
    // Plane and the lower half stay put.
    for (int k = 0; k < 4; ++k)
      EXPECT_EQ(m.position(t.first_plane_vertex() + k), c.rest_positions[t.first_plane_vertex() + k]);
  }
}

TEST(Skinning, NormalsUnderNonUniformScaleUseTheInverseTranspose) {
  // One vertex on the plane x + y = 1 (normal (1,1,0)/√2), scaled by diag(2, 1, 1): the
  // surface becomes x/2 + y = 1, normal ∝ (1/2, 1, 0).
  Character c;
  c.joints.push_back({"root", -1, {}});
  c.bones.push_back({0, Mat4::Identity()});
  c.rest_positions = {Vec3f(0.5f, 0.5f, 0)};
  c.rest_normals = {Vec3f(1, 1, 0).normalized()};
  c.weights = {{0, 1}, {0}, {1.0f}};
  compute_rest_tangents(c);
  Mat4 s = Mat4::Identity();
  s(0, 0) = 2;
  const Eigen::Vector3d expect = Eigen::Vector3d(0.5, 1, 0).normalized();
  const auto ref = skin_reference(c, {s});
  EXPECT_LT((ref.normals[0] - expect).norm(), 1e-12);
  SkinnedMesh m;
  Skinner(c).skin({s}, m);
  EXPECT_LT((m.normal(0).cast<double>() - expect).norm(), 1e-6);
  // A mirror keeps the normal on the same side of the surface: with x -> -x the plane
  // -x + y = 1 has outward normal (-1, 1, 0)/√2.
  Mat4 mir = Mat4::Identity();
  mir(0, 0) = -1;
  Skinner(c).skin({mir}, m);
  EXPECT_LT((m.normal(0).cast<double>() - Eigen::Vector3d(-1, 1, 0).normalized()).norm(), 1e-6);
}

TEST(Skinning, FastEqualsReferenceOnRandomCharacters) {
  for (unsigned seed : {1u, 2u, 3u}) {
    const int nb = 9;
    const Character c = random_character(1237, 7, nb, seed);
    const auto mats = random_affine(nb, seed * 11, seed == 3);
    const auto ref = skin_reference(c, mats);
    const Skinner sk(c);
    EXPECT_EQ(sk.influences(), 7);
    SkinnedMesh serial, parallel;
    sk.skin(mats, serial, Threading::serial);
    sk.skin(mats, parallel, Threading::parallel);
    double worst_p = 0, worst_n = 0, worst_t = 0;
    for (std::size_t v = 0; v < c.vertex_count(); ++v) {
      const double scale = 1 + ref.positions[v].norm();
      worst_p = std::max(worst_p, (serial.position(v).cast<double>() - ref.positions[v]).norm() / scale);
      // Blends of random matrices can be badly conditioned; compare where they are not.
      Mat4 m = Mat4::Zero();
      for (auto k = c.weights.offsets[v]; k < c.weights.offsets[v + 1]; ++k) m += c.weights.values[k] * mats[c.weights.bones[k]];
      const Eigen::JacobiSVD<Eigen::Matrix3d> svd(m.topLeftCorner<3, 3>());
      if (svd.singularValues()(2) < 0.05 * svd.singularValues()(0)) continue;
      worst_n = std::max(worst_n, (serial.normal(v).cast<double>() - ref.normals[v]).norm());
      worst_t = std::max(worst_t, (serial.tangent(v).cast<double>() - ref.tangents[v]).norm());
      EXPECT_LT((serial.bitangent(v).cast<double>() - ref.bitangents[v]).norm(), 1e-4) << v;
    }
    std::printf("seed %u: worst relative position error %.3g, normal %.3g, tangent %.3g\n", seed, worst_p, worst_n, worst_t);
    EXPECT_LT(worst_p, 1e-5);
    EXPECT_LT(worst_n, 1e-4);
    EXPECT_LT(worst_t, 1e-4);
    expect_orthonormal_frames(serial, 1e-5f);
    // Threads change nothing: the same arithmetic per vertex, bit for bit.
    EXPECT_EQ(serial.px, parallel.px);
    EXPECT_EQ(serial.nz, parallel.nz);
    EXPECT_EQ(serial.bx, parallel.bx);
  }
}

TEST(Skinning, CollapsedBlendStillGivesAFrame) {
  // Half identity, half a half-turn about the normal: the blend 0.5 (I + R_z(π)) =
  // diag(0, 0, 1) collapses the tangent plane (the candy-wrapper extreme). Normal and
  // tangent are then undefined; the skinner falls back to A·n_rest and its Frisvad basis.
  Character c;
  c.joints.push_back({"root", -1, {}});
  c.bones.push_back({0, Mat4::Identity()});
  c.bones.push_back({0, Mat4::Identity()});
  c.rest_positions = {Vec3f(0.3f, 0.2f, 0.1f)};
  c.rest_normals = {Vec3f(0, 0, 1)};
  c.weights = {{0, 2}, {0, 1}, {0.5f, 0.5f}};
  compute_rest_tangents(c);
  Mat4 half_turn = Mat4::Identity();
  half_turn(0, 0) = half_turn(1, 1) = -1;
  SkinnedMesh out;
  Skinner(c).skin({Mat4::Identity(), half_turn}, out);
  EXPECT_NEAR(out.position(0).x(), 0, 1e-7);
  EXPECT_NEAR(out.position(0).z(), 0.1, 1e-7);
  EXPECT_LT((out.normal(0) - Vec3f(0, 0, 1)).norm(), 1e-6);
  expect_orthonormal_frames(out, 1e-5f);
}

TEST(Skinning, WrongMatrixCountIsAnError) {
  const Tube t = make_bending_tube({.segments = 4, .rings = 3});
  SkinnedMesh out;
  EXPECT_THROW(Skinner(t.character).skin({Mat4::Identity()}, out), Error);
  EXPECT_THROW(skin_reference(t.character, {}), Error);
}
