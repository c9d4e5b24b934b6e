// The scalar double-precision reference shading, METHOD.md §5 steps 0-5 and §6
// (shade_reference.hpp, docs/shading.md). Correct first: no clamping anywhere, every step validated.
#include <Eigen/Geometry>
#include <cmath>
#include <mutex>
#include <string>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/shade_reference.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin {
namespace {

constexpr double kPi = 3.14159265358979323846;

bool all_finite(const ShLighting& L) { return L.allFinite(); }

// F re-orthonormalised in double (n first, then t by Gram-Schmidt, b = n × t, §2), after
// checking that it is orthonormal and right-handed to 1e-3.
Mat3 checked_frame(const Mat3& F) {
  if (!F.allFinite()) fail("shade: vertex frame is not finite");
  if ((F.transpose() * F - Mat3::Identity()).cwiseAbs().maxCoeff() > 1e-3 || F.determinant() < 0)
    fail("shade: vertex frame is not orthonormal and right-handed");
  const Vec3 n = F.col(2).normalized();
  const Vec3 t = (F.col(0) - F.col(0).dot(n) * n).normalized();
  Mat3 out;
  out.col(0) = t;
  out.col(1) = n.cross(t);
  out.col(2) = n;
  return out;
}

// A rotation taking unit u to +z. rotation_to_z (the minimal, twist-free one) loses
// accuracy as u approaches -z (it divides by 1 + u_z), so there the rows of the Duff
// frame about u are used instead; the twist about z is immaterial (§5 step 2).
Mat3 rotation_taking_to_z(const Vec3& u) {
  if (u.z() > -0.5) return rotation_to_z(u);
  return frame_from_z(u).transpose();
}

Mat3 rotation_about_z(double angle) {
  return Eigen::AngleAxisd(angle, Vec3::UnitZ()).toRotationMatrix();
}

}  // namespace

ZhLobe unoccluded_hemisphere_lobe() {
  // Zonal about +z: h_l0 = sqrt(4π/(2l+1)) g_l y_l0(+z) = g_l, so g_l is the hemisphere
  // indicator's zonal coefficient 2π ∫_0^1 y_l0 dz: √π, √(3π)/2, 0, -√(7π)/8.
  ZhLobe h;
  h.axis = Vec3::UnitZ();
  h.g = Eigen::Vector4d(std::sqrt(kPi), std::sqrt(3 * kPi) / 2, 0.0, -std::sqrt(7 * kPi) / 8);
  return h;
}

ShVector unoccluded_hemisphere_sh() {
  const ZhLobe h = unoccluded_hemisphere_lobe();
  ShVector v = ShVector::Zero();
  for (int l = 0; l < kShBands; ++l) v(sh_index(l, 0)) = h.g(l);
  return v;
}

namespace {

// Step 2: R, the rotation of the vertex frame F that takes the lobe axis to +z, and Q = R Fᵀ.
// Validates the inputs; F is returned re-orthonormalised.
struct LobeFrame {
  Mat3 F, R, Q;
  Vec3 axis;  // world space
};
LobeFrame lobe_frame(const Mat3& frame, const Vec3& position, const Vec3& eye, const ShLighting& lighting,
                     const Brdf& brdf, double twist) {
  if (!all_finite(lighting)) fail("shade: lighting is not finite");
  if (!position.allFinite()) fail("shade: vertex position is not finite");
  if (!eye.allFinite()) fail("shade: eye is not finite");
  if (!std::isfinite(twist)) fail("shade: twist is not finite");
  LobeFrame f;
  f.F = checked_frame(frame);
  const Vec3 n = f.F.col(2);
  f.R = Mat3::Identity();  // diffuse, translucency, kernel about n: the axis is n = F's z
  f.axis = n;
  if (brdf.view_dependent()) {
    const Vec3 d = eye - position;
    const double len = d.norm();
    if (!(len > 0)) fail("shade: the eye coincides with the vertex (no view direction)");
    const Vec3 wo = d / len;                                  // ω_o = normalize(eye - p)
    const Vec3 r = 2.0 * n.dot(wo) * n - wo;                  // r = 2(n·ω_o)n - ω_o
    const Vec3 r_local = (f.F.transpose() * r).normalized();  // Fᵀ r
    f.R = rotation_taking_to_z(r_local);                      // R_r: R_r r_local = +z
    f.axis = r.normalized();
  }
  if (twist != 0.0) f.R = rotation_about_z(twist) * f.R;
  f.Q = f.R * f.F.transpose();  // Q = R_r Fᵀ (world -> lobe frame)
  return f;
}

// Steps 4-5 and §6 from v* (out.v) in the lobe frame f.
void shade_in_lobe_frame(const LobeFrame& f, const ShLighting& lighting, const Brdf& brdf, VertexShade& out) {
  out.to_lobe_frame = f.Q;
  out.axis = f.axis;
  // Step 4: t = M v*.
  out.t = brdf.op.apply(out.v);
  // Step 5: L* = D(Q) L_world, shade_c = t · L*_c.
  out.lighting = rotate_lighting(lighting, f.Q);
  out.front = out.lighting.transpose() * out.t;
  // §6: back = τ (M_1 √(4π) e_0) · L_{-n}, L_{-n} the lighting in a frame whose z is -n:
  // the rotation by π about the lobe frame's x axis, diag(1, -1, -1) Q.
  if (brdf.mode == BrdfMode::kTranslucency) {
    const Mat3 flip = Eigen::Vector3d(1, -1, -1).asDiagonal();
    const ShLighting L_back = rotate_lighting(lighting, flip * f.Q);
    out.back = brdf.tau * (L_back.transpose() * brdf.back);
  }
  out.rgb = out.front + out.back;  // not clamped (docs/shading.md)
}

// Runs shade(i) -> Vector3d for every vertex (oneTBB), reporting the lowest-indexed vertex's
// Error whatever order the threads reach it in.
template <class F>
std::vector<Eigen::Vector3f> for_each_vertex(std::size_t n, F&& shade) {
  std::vector<Eigen::Vector3f> out(n);
  std::mutex error_mutex;
  std::size_t first_bad = n;
  std::string first_error;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 64), [&](const tbb::blocked_range<std::size_t>& range) {
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      try {
        out[i] = shade(i).template cast<float>();
      } catch (const Error& e) {
        const std::lock_guard lock(error_mutex);
        if (i < first_bad) {
          first_bad = i;
          first_error = "vertex " + std::to_string(i) + ": " + e.what();
        }
        return;  // the rest of this range cannot hold a lower index
      }
    }
  });
  if (first_bad < n) fail(first_error);
  return out;
}

void check_mesh_frame_inputs(const SkinnedMesh& mesh, const ShLighting& lighting, const Vec3& eye) {
  const std::size_t n = mesh.count;
  for (const auto* a : {&mesh.px, &mesh.py, &mesh.pz, &mesh.nx, &mesh.ny, &mesh.nz, &mesh.tx, &mesh.ty, &mesh.tz,
                        &mesh.bx, &mesh.by, &mesh.bz})
    if (a->size() != n) fail("shade: skinned mesh arrays disagree with its vertex count");
  if (!all_finite(lighting)) fail("shade: lighting is not finite");
  if (!eye.allFinite()) fail("shade: eye is not finite");
}

}  // namespace

VertexShade shade_vertex_detail(const Mat3& frame, const Vec3& position, const Vec3& eye,
                                std::span<const ZhLobe> lobes, const ShLighting& lighting, const Brdf& brdf,
                                double twist) {
  const LobeFrame f = lobe_frame(frame, position, eye, lighting, brdf, twist);
  VertexShade out;
  // Step 3: rotated lobe axes a* = R a, then v*_i = Σ_x sqrt(4π/(2l+1)) g_l y_i(a*).
  out.v.setZero();
  for (const ZhLobe& lobe : lobes) {
    ZhLobe rotated = lobe;
    rotated.axis = f.R * lobe.axis;
    out.v += zh_to_sh(rotated);  // validates the axis (zero / non-finite) and g
  }
  shade_in_lobe_frame(f, lighting, brdf, out);
  return out;
}

Eigen::Vector3d shade_vertex(const Mat3& frame, const Vec3& position, const Vec3& eye,
                             std::span<const ZhLobe> lobes, const ShLighting& lighting, const Brdf& brdf,
                             double twist) {
  return shade_vertex_detail(frame, position, eye, lobes, lighting, brdf, twist).rgb;
}

VertexShade shade_vertex_sh_detail(const Mat3& frame, const Vec3& position, const Vec3& eye, const ShVector& v,
                                   const ShLighting& lighting, const Brdf& brdf, double twist) {
  if (!v.allFinite()) fail("shade: SH visibility is not finite");
  const LobeFrame f = lobe_frame(frame, position, eye, lighting, brdf, twist);
  VertexShade out;
  out.v = sh_rotation(f.R).apply(v);  // step 3: v* = D(R) v
  shade_in_lobe_frame(f, lighting, brdf, out);
  return out;
}

Eigen::Vector3d shade_vertex_sh(const Mat3& frame, const Vec3& position, const Vec3& eye, const ShVector& v,
                                const ShLighting& lighting, const Brdf& brdf, double twist) {
  return shade_vertex_sh_detail(frame, position, eye, v, lighting, brdf, twist).rgb;
}

std::vector<Eigen::Vector3f> shade_mesh_reference(const SkinnedMesh& mesh, std::span<const ZhLobeF> lobes,
                                                  int lobes_per_vertex, const ShLighting& lighting,
                                                  const Vec3& eye, const Brdf& brdf, bool shadows) {
  const std::size_t n = mesh.count;
  check_mesh_frame_inputs(mesh, lighting, eye);
  if (shadows) {
    if (lobes_per_vertex < 1 || lobes_per_vertex > kZhMaxLobes) fail("shade: lobes per vertex must be 1..3");
    if (lobes.size() != n * std::size_t(lobes_per_vertex))
      fail("shade: " + std::to_string(lobes.size()) + " lobes for " + std::to_string(n) + " vertices × " +
                   std::to_string(lobes_per_vertex));
  }
  const ZhLobe hemisphere = unoccluded_hemisphere_lobe();
  return for_each_vertex(n, [&](std::size_t i) {
    ZhLobes vertex;  // no heap
    if (!shadows) {
      vertex.count = 1;
      vertex.lobe[0] = hemisphere;  // shadows off: v = the unoccluded hemisphere about n
    } else {
      vertex.count = lobes_per_vertex;
      for (int x = 0; x < vertex.count; ++x) {
        const ZhLobeF& f = lobes[i * lobes_per_vertex + x];
        vertex.lobe[x].axis = Vec3(f.axis[0], f.axis[1], f.axis[2]);
        vertex.lobe[x].g = Eigen::Vector4d(f.g[0], f.g[1], f.g[2], f.g[3]);
      }
    }
    const Vec3 p = mesh.position(i).cast<double>();
    return shade_vertex(mesh.frame(i).cast<double>(), p, eye, std::span<const ZhLobe>(vertex.lobe.data(), vertex.count),
                        lighting, brdf);
  });
}

std::vector<Eigen::Vector3f> shade_sh_mesh_reference(const SkinnedMesh& mesh, std::span<const float> sh,
                                                     const ShLighting& lighting, const Vec3& eye, const Brdf& brdf,
                                                     bool shadows) {
  const std::size_t n = mesh.count;
  check_mesh_frame_inputs(mesh, lighting, eye);
  if (shadows && sh.size() != n * kShCoeffs)
    fail("shade: " + std::to_string(sh.size()) + " SH values for " + std::to_string(n) + " vertices × 16");
  const ShVector hemisphere = unoccluded_hemisphere_sh();
  return for_each_vertex(n, [&](std::size_t i) {
    const ShVector v = shadows ? ShVector(Eigen::Map<const Eigen::Matrix<float, kShCoeffs, 1>>(&sh[i * kShCoeffs]).cast<double>())
                               : hemisphere;
    const Vec3 p = mesh.position(i).cast<double>();
    return shade_vertex_sh(mesh.frame(i).cast<double>(), p, eye, v, lighting, brdf);
  });
}

ShadeSetup prepare_shade(const ShadeInput& in) {
  if (in.model == nullptr) fail("shade: no model");
  const PoseModel& model = *in.model;
  model.validate("model");
  const Character& c = model.character;

  const Pose pose = in.pose.empty() ? rest_pose(c) : in.pose;
  check_pose(c, pose, "shade");

  // Step 0: skin (world-space positions and frames F = [t b n]).
  ShadeSetup out;
  Skinner(c).skin_pose(pose, out.mesh);
  out.features = in.features.empty() ? pose_features(c, model.feature_spec, pose) : in.features;
  return out;
}

std::vector<Eigen::Vector3f> shade_reference(const ShadeInput& in) {
  const ShadeSetup setup = prepare_shade(in);
  const PoseModel& model = *in.model;
  const SkinnedMesh& mesh = setup.mesh;
  const std::vector<double>& features = setup.features;
  // Step 1 in the vertex frames (validates the feature length and values), then steps 2-5.
  if (model.target == ModelTarget::sh) {
    std::vector<float> sh;
    model.synthesize_sh(features, sh);
    return shade_sh_mesh_reference(mesh, sh, in.lighting, in.camera.eye, in.brdf, in.shadows);
  }
  std::vector<ZhLobeF> lobes;
  model.synthesize_lobes(features, lobes);
  return shade_mesh_reference(mesh, lobes, model.lobes, in.lighting, in.camera.eye, in.brdf, in.shadows);
}

}  // namespace zhskin
