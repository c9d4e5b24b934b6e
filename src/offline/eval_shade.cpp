// Shading of an SH visibility vector (METHOD.md §5 steps 2-5, §6): the methods whose
// prediction is 16 coefficients rather than lobes (sh_linear, mean, unshadowed, ...).
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>

#include "zhskin/error.hpp"
#include "zhskin/eval.hpp"

namespace zhskin {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Rotation taking unit u to +z; near -z the Duff frame's rows (twist immaterial, §5 step 2).
Mat3 rotation_taking_to_z(const Vec3& u) {
  if (u.z() > -0.5) return rotation_to_z(u);
  return frame_from_z(u).transpose();
}

Mat3 orthonormal_frame(const SkinnedMesh& m, std::size_t p) {
  const Vec3 n = m.normal(p).cast<double>().normalized();
  Vec3 t = m.tangent(p).cast<double>();
  t = (t - n.dot(t) * n).normalized();
  Mat3 F;
  F.col(0) = t, F.col(1) = n.cross(t), F.col(2) = n;
  return F;
}

}  // namespace

std::vector<Eigen::Vector3f> shade_sh_mesh(const SkinnedMesh& mesh, const float* vis, const ShLighting& lighting,
                                           const Vec3& eye, const ShShadeOp& op) {
  std::vector<Eigen::Vector3f> out(mesh.count, Eigen::Vector3f::Zero());
  const ShVector back_lobe = [&] {  // M_1 √(4π) e_0: the unshadowed diffuse lobe (§6)
    ShVector one = ShVector::Zero();
    one(0) = std::sqrt(4 * kPi);
    return phong_operator(1.0).apply(one);
  }();
  const Mat3 flip = Eigen::Vector3d(1, -1, -1).asDiagonal();
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, mesh.count, 64), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t p = r.begin(); p != r.end(); ++p) {
      const Mat3 F = orthonormal_frame(mesh, p);
      ShVector v;
      for (int i = 0; i < kShCoeffs; ++i) v(i) = vis[p * kShCoeffs + i];
      Eigen::Vector3d s;
      if (op.cosine_weighted) {  // ∫ L V max(0, s·n) ds / π = v^cos · L_F / π exactly
        const ShLighting LF = rotate_lighting(lighting, F.transpose());
        s = LF.transpose() * v / kPi;
      } else {
        Mat3 R = Mat3::Identity();
        if (op.axis == BrdfAxis::kReflection && !op.translucency) {
          const Vec3 pos = mesh.position(p).cast<double>();
          const Vec3 d = eye - pos;
          if (!(d.norm() > 0)) throw Error("shade: the eye coincides with a vertex");
          const Vec3 wo = d.normalized(), n = F.col(2);
          const Vec3 rr = 2.0 * n.dot(wo) * n - wo;  // r = 2(n·ω_o)n - ω_o
          R = rotation_taking_to_z((F.transpose() * rr).normalized());
        }
        const ShVector vstar = sh_rotation(R).apply(v);  // v* = D(R_r) v
        const ShVector t = op.op.apply(vstar);            // t = M v*
        const ShLighting Ls = rotate_lighting(lighting, R * F.transpose());  // L* = D(R_r Fᵀ) L
        s = Ls.transpose() * t;
      }
      if (op.translucency) {
        const ShLighting Lb = rotate_lighting(lighting, flip * F.transpose());  // frame with z = -n
        s += op.tau * (Lb.transpose() * back_lobe);
      }
      out[p] = s.cast<float>();
    }
  });
  return out;
}

}  // namespace zhskin
