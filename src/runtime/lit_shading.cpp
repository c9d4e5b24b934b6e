// Shading modes sh, lights and hybrid: the double reference (lit_shading.hpp, docs/lighting.md).
#include "zhskin/runtime/lit_shading.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/skinning.hpp"

namespace zhskin {
namespace {

constexpr double kPi = 3.14159265358979323846;

double diffuse_rho(double z) { return z > 0 ? z / kPi : 0.0; }

}  // namespace

const char* lighting_mode_name(LightingMode m) {
  switch (m) {
    case LightingMode::sh: return "sh";
    case LightingMode::lights: return "lights";
    case LightingMode::hybrid: return "hybrid";
  }
  return "?";
}

LightingMode parse_lighting_mode(const std::string& name) {
  for (LightingMode m : {LightingMode::sh, LightingMode::lights, LightingMode::hybrid})
    if (name == lighting_mode_name(m)) return m;
  throw Error("lighting mode '" + name + "': expected sh, lights or hybrid");
}

Brdf LitKernel::front_brdf() const { return translucency() ? diffuse_brdf() : brdf; }

LitKernel lit_kernel(const Brdf& brdf) {
  switch (brdf.mode) {
    case BrdfMode::kPhong: return lit_kernel(brdf, phong_kernel(brdf.alpha), KernelDomain::kHemisphere, brdf.spec);
    case BrdfMode::kDiffuse:
    case BrdfMode::kTranslucency: return lit_kernel(brdf, diffuse_rho, KernelDomain::kHemisphere, "diffuse");
    case BrdfMode::kKernel: break;
  }
  throw Error("lit kernel '" + brdf.spec + "': a kernel BRDF needs its kernel function (lit_kernel(brdf, rho, ...))");
}

LitKernel lit_kernel(const Brdf& brdf, Kernel1D rho, KernelDomain domain, const std::string& name) {
  if (!rho) throw Error("lit kernel '" + name + "': no kernel function");
  LitKernel k;
  k.brdf = brdf;
  k.rho = std::move(rho);
  k.domain = domain;
  k.name = name;
  return k;
}

const PrefilteredEnvironment& LitEnvironment::prefiltered_for(const LitKernel& kernel) const {
  for (const PrefilteredEnvironment& p : prefiltered)
    if (p.name == kernel.name) return p;
  throw Error("hybrid shading: no prefiltered residual for kernel '" + kernel.name + "' (add_prefiltered first)");
}

Eigen::Vector3d LitEnvironment::prefiltered_at(const PrefilteredEnvironment& p, const Vec3& a) const {
  return p.lookup(rotation.transpose() * a).cast<double>();
}

LitEnvironment lit_environment(const EnvironmentMap& env, const LightExtractionSettings& settings) {
  LightExtraction x = extract_lights(env, settings);
  LitEnvironment out;
  out.sh = project_environment(env);
  out.residual_sh = settings.lights > 0 ? project_environment(x.residual) : out.sh;
  out.lights = std::move(x.lights);
  out.residual = std::move(x.residual);
  return out;
}

void add_prefiltered(LitEnvironment& env, const LitKernel& kernel, const PrefilterSettings& settings) {
  for (const PrefilteredEnvironment& p : env.prefiltered)
    if (p.name == kernel.name) return;
  env.prefiltered.push_back(prefilter_environment(env.residual, kernel.rho, kernel.domain, kernel.name, settings));
}

LitEnvironment rotate_lit_environment(const LitEnvironment& env, const Mat3& R) {
  LitEnvironment out = env;
  const ShMatrix D = sh_rotation(R).dense();
  out.sh = D * env.sh;
  out.residual_sh = D * env.residual_sh;
  out.lights = rotate_lights(env.lights, R);
  out.rotation = R * env.rotation;
  return out;
}

void rotate_lit_lighting(const LitEnvironment& env, const Mat3& R, LitEnvironment& out) {
  out.sh = rotate_lighting(env.sh, R);
  out.residual_sh = rotate_lighting(env.residual_sh, R);
  out.lights.resize(env.lights.size());
  for (std::size_t j = 0; j < env.lights.size(); ++j) {
    const EnvironmentLight& a = env.lights[j];
    EnvironmentLight& b = out.lights[j];
    b.solid_angle = a.solid_angle, b.power = a.power, b.radius = a.radius, b.spread = a.spread;
    b.share = a.share, b.peak = a.peak, b.texels = a.texels;
    b.direction = (R * a.direction).normalized();
    b.samples.resize(a.samples.size());
    for (std::size_t k = 0; k < a.samples.size(); ++k)
      b.samples[k] = LightSample{(R * a.samples[k].direction).normalized(), a.samples[k].power};
  }
  out.rotation = R * env.rotation;
}

double sh_visibility_at(const ShVector& v, const Mat3& frame, const Vec3& omega) {
  if (!(omega.dot(frame.col(2)) > 0)) return 0.0;
  const Vec3 l = frame.transpose() * omega;
  double y[kShCoeffs];
  sh_eval_unit(l.x(), l.y(), l.z(), y);
  double s = 0;
  for (int i = 0; i < kShCoeffs; ++i) s += v(i) * y[i];
  return std::clamp(s, 0.0, 1.0);
}

Eigen::Vector3d light_front(const EnvironmentLight& light, const LitKernel& kernel, const Vec3& axis, const Vec3& n) {
  Eigen::Vector3d s = Eigen::Vector3d::Zero();
  for (const LightSample& p : light.samples)
    if (p.direction.dot(n) > 0) s += kernel.rho(p.direction.dot(axis)) * p.power;
  return s;
}

Eigen::Vector3d light_back(const EnvironmentLight& light, const LitKernel& kernel, const Vec3& n) {
  Eigen::Vector3d s = Eigen::Vector3d::Zero();
  if (!kernel.translucency()) return s;
  for (const LightSample& p : light.samples) s += diffuse_rho(-p.direction.dot(n)) * p.power;
  return kernel.brdf.tau * s;
}

Eigen::Vector3d hybrid_ratio(const Eigen::Vector3d& shadowed, const Eigen::Vector3d& unshadowed) {
  const double big = unshadowed.cwiseAbs().maxCoeff();
  const double su = unshadowed.sum(), ss = shadowed.sum();
  const double fallback = su > 0 ? std::clamp(ss / su, 0.0, 1.0) : 1.0;
  Eigen::Vector3d r;
  for (int c = 0; c < 3; ++c)
    r[c] = unshadowed[c] > 1e-6 * big && big > 0 ? std::clamp(shadowed[c] / unshadowed[c], 0.0, 1.0) : fallback;
  return r;
}

Vec3 lit_axis(const Brdf& brdf, const Vec3& n, const Vec3& position, const Vec3& eye) {
  if (!brdf.view_dependent()) return n;
  const Vec3 d = eye - position;
  if (!(d.norm() > 0)) throw Error("shade: the eye coincides with the vertex (no view direction)");
  const Vec3 wo = d.normalized();
  return (2.0 * n.dot(wo) * n - wo).normalized();
}

std::vector<Eigen::Vector3f> shade_lit_mesh(const SkinnedMesh& mesh, std::span<const float> vis,
                                            const LitEnvironment& env, const Vec3& eye, const LitKernel& kernel,
                                            LightingMode mode, std::span<const float> light_visibility) {
  const std::size_t n = mesh.count, K = env.lights.size();
  const bool shadows = !vis.empty();
  if (shadows && vis.size() != n * kShCoeffs)
    throw Error("lit shading: " + std::to_string(vis.size()) + " SH values for " + std::to_string(n) +
                " vertices × 16");
  if (!light_visibility.empty() && light_visibility.size() != n * K)
    throw Error("lit shading: " + std::to_string(light_visibility.size()) + " light visibilities for " +
                std::to_string(n) + " vertices × " + std::to_string(K) + " lights");
  if (mode == LightingMode::sh) return shade_sh_mesh_reference(mesh, vis, env.sh, eye, kernel.brdf, shadows);

  const bool hybrid = mode == LightingMode::hybrid;
  // The SH side: lights mode the residual as today (with translucency's back from SH); hybrid
  // the front only, shadowed and unshadowed, for the ratio.
  std::vector<Eigen::Vector3f> base, open;
  base = shade_sh_mesh_reference(mesh, vis, env.residual_sh, eye, hybrid ? kernel.front_brdf() : kernel.brdf, shadows);
  const PrefilteredEnvironment* pre = nullptr;
  if (hybrid) {
    // The unshadowed shade: visibility ≡ 1 (√(4π) e_0), so the ratio holds the horizon too.
    std::vector<float> one(n * kShCoeffs, 0.0f);
    for (std::size_t i = 0; i < n; ++i) one[i * kShCoeffs] = float(std::sqrt(4 * kPi));
    open = shade_sh_mesh_reference(mesh, one, env.residual_sh, eye, kernel.front_brdf(), true);
    pre = &env.prefiltered_for(kernel);
  }
  std::vector<Eigen::Vector3f> out(n);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 64), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      const Mat3 F = mesh.frame(i).cast<double>();
      const Vec3 nrm = F.col(2).normalized(), p = mesh.position(i).cast<double>();
      const Vec3 axis = lit_axis(kernel.brdf, nrm, p, eye);
      ShVector v = ShVector::Zero();
      if (shadows)
        for (int c = 0; c < kShCoeffs; ++c) v(c) = vis[i * kShCoeffs + c];
      Eigen::Vector3d s = Eigen::Vector3d::Zero();
      if (hybrid) {
        s = env.prefiltered_at(*pre, axis).cwiseProduct(hybrid_ratio(base[i].cast<double>(), open[i].cast<double>()));
        if (kernel.translucency()) s += kernel.brdf.tau * env.prefiltered_at(*pre, -nrm);
      } else {
        s = base[i].cast<double>();
      }
      for (std::size_t j = 0; j < K; ++j) {
        const EnvironmentLight& L = env.lights[j];
        double V;
        if (!light_visibility.empty()) V = std::clamp(double(light_visibility[i * K + j]), 0.0, 1.0);
        else if (shadows) V = sh_visibility_at(v, F, L.direction);
        else V = L.direction.dot(nrm) > 0 ? 1.0 : 0.0;
        if (V > 0) s += V * light_front(L, kernel, axis, nrm);
        s += light_back(L, kernel, nrm);
      }
      out[i] = s.cast<float>();
    }
  });
  return out;
}

std::vector<Eigen::Vector3f> shade_lit_reference(const ShadeInput& in, const LitEnvironment& env,
                                                 const LitKernel& kernel, LightingMode mode,
                                                 std::span<const float> light_visibility) {
  const ShadeSetup setup = prepare_shade(in);
  std::vector<float> sh;
  if (in.shadows) in.model->synthesize_sh(setup.features, sh);
  return shade_lit_mesh(setup.mesh, sh, env, in.camera.eye, kernel, mode, light_visibility);
}

}  // namespace zhskin
