// The shading modes against the full-map truth (eval_lighting.hpp, docs/lighting.md §6).
#include "zhskin/offline/eval_lighting.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/holdout.hpp"
#include "zhskin/offline/light_shadows.hpp"
#include "zhskin/runtime/lit_shading.hpp"
#include "zhskin/offline/raycast.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/offline/measures.hpp"

namespace zhskin {
namespace {

using Clock = std::chrono::steady_clock;
using Json = nlohmann::ordered_json;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// One of the eval's six kernels: its truth and its lit kernel.
struct ModeKernel {
  TruthKernel truth;
  LitKernel lit;
};

std::vector<ModeKernel> mode_kernels(double tau) {
  std::vector<ModeKernel> k;
  k.push_back({phong_truth(1, BrdfAxis::kNormal), lit_kernel(diffuse_brdf())});
  for (double a : {8.0, 32.0, 128.0}) k.push_back({phong_truth(a), lit_kernel(phong_brdf(a))});
  const Kernel1D exp16 = normalize_kernel([](double z) { return std::exp(16.0 * (z - 1.0)); },
                                          KernelDomain::kHemisphere, 256);
  k.push_back({kernel_truth("exp_16", exp16),
               lit_kernel(kernel_brdf(kernel_operator(exp16, KernelDomain::kHemisphere, 256), BrdfAxis::kReflection,
                                      "exp_16"),
                          [exp16](double z) { return z > 0 ? exp16(z) : 0.0; }, KernelDomain::kHemisphere, "exp_16")});
  k.push_back({translucency_truth(tau), lit_kernel(translucency_brdf(tau))});
  return k;
}

// sqrt(Σ_p ||s - g||² / Σ_p ||g||²) over vertices and RGB.
double rms_against(const std::vector<Eigen::Vector3f>& s, const std::vector<Eigen::Vector3f>& g) {
  double num = 0, den = 0;
  for (std::size_t p = 0; p < g.size(); ++p)
    num += (s[p] - g[p]).cast<double>().squaredNorm(), den += g[p].cast<double>().squaredNorm();
  return den > 0 ? std::sqrt(num / den) : 0.0;
}

ErrorStats mean_std(const std::vector<double>& x) {
  ErrorStats e;
  if (x.empty()) return e;
  for (double v : x) e.mean += v / double(x.size());
  for (double v : x) e.std += (v - e.mean) * (v - e.mean);
  e.std = x.size() > 1 ? std::sqrt(e.std / double(x.size() - 1)) : 0.0;
  return e;
}

struct Mode {
  const char* name;
  LightingMode mode;
  bool rays;  // light visibility from shadow rays (else the SH visibility at the light)
};
constexpr Mode kModes[] = {{"sh", LightingMode::sh, false},
                           {"lights", LightingMode::lights, true},
                           {"lights_shvis", LightingMode::lights, false},
                           {"hybrid", LightingMode::hybrid, true},
                           {"hybrid_shvis", LightingMode::hybrid, false}};
constexpr const char* kMethods[] = {"model", "oracle_baked_sh"};

}  // namespace

const ShadingModeCell* ShadingModesReport::find(const std::string& mode, const std::string& method,
                                                const std::string& map, const std::string& kernel) const {
  for (const ShadingModeCell& c : cells)
    if (c.mode == mode && c.method == method && c.map == map && c.kernel == kernel) return &c;
  return nullptr;
}

ShadingModesReport evaluate_shading_modes(const PoseModel& model, const Bake& bake, const ShadingModesSettings& s) {
  const auto t0 = Clock::now();
  if (s.maps.empty()) throw Error("eval shading modes: no environment maps");
  if (s.rays < 16) throw Error("eval shading modes: rays must be >= 16");
  if (model.character.vertex_count() != bake.vertex_count() || model.character.triangles != bake.character.triangles)
    throw Error("eval shading modes: the model's character '" + model.character.name + "' is not the bake's '" +
                bake.character.name + "'");
  const Holdout split = make_holdout(bake, model.holdout);
  if (split.heldout.empty()) throw Error("eval shading modes: the model's hold-out '" + model.holdout + "' has no held-out frames");
  auto log = [&](const std::string& what) {
    if (s.progress) std::fprintf(stderr, "eval shading modes: %s (%.1f s)\n", what.c_str(), seconds_since(t0));
  };

  ShadingModesReport rep;
  rep.rays = s.rays;
  const std::size_t nv = bake.vertex_count(), nh = split.heldout.size();
  const int ns = std::max(1, std::min<int>(s.shading_frames, int(nh)));
  for (int i = 0; i < ns; ++i) rep.frames.push_back(split.heldout[std::size_t((i + 0.5) * double(nh) / ns)]);
  const std::vector<ModeKernel> kernels = mode_kernels(s.tau);
  const std::size_t nk = kernels.size();
  const std::vector<float> vis[2] = {model_sh(model, bake, rep.frames), select_frames(bake.visibility, nv, rep.frames)};

  // The maps: lights, residual, prefiltered residual per kernel.
  std::vector<LitEnvironment> envs;
  std::vector<EnvironmentMap> maps;
  for (const std::string& file : s.maps) {
    maps.push_back(load_environment(file));
    ShadingModesMap m;
    m.file = file;
    m.name = std::filesystem::path(file).stem().string();
    const auto tp = Clock::now();
    envs.push_back(lit_environment(maps.back(), s.lights));
    for (const ModeKernel& k : kernels) add_prefiltered(envs.back(), k.lit);
    m.prefilter_seconds = seconds_since(tp);
    m.lights = envs.back().lights;
    rep.maps.push_back(m);
    log("lights and prefiltered residual of " + file);
  }
  std::vector<EnvironmentLight> all_lights;  // every map's lights, traced together
  for (const LitEnvironment& e : envs) all_lights.insert(all_lights.end(), e.lights.begin(), e.lights.end());
  const std::size_t nl = all_lights.size();

  Skinner skinner(bake.character);
  SkinnedMesh mesh;
  skinner.skin_pose(bake.pose(0), mesh);
  const Vec3 eye = character_camera(bounding_box(mesh.positions()), 0, 1.0).eye;  // as evaluate()
  const float offset = float(bake.settings.offset_fraction * bounding_box(bake.character.rest_positions).diagonal());
  std::vector<TruthKernel> truth;
  for (const ModeKernel& k : kernels) truth.push_back(k.truth);

  // err[mode][method][map][kernel] per frame
  const std::size_t nmodes = std::size(kModes), nmaps = envs.size();
  std::vector<std::vector<double>> err(nmodes * 2 * nmaps * nk);
  auto at = [&](std::size_t mo, std::size_t me, std::size_t ma, std::size_t k) -> std::vector<double>& {
    return err[((mo * 2 + me) * nmaps + ma) * nk + k];
  };
  std::vector<std::vector<double>> noise(nmaps * nk);
  std::vector<double> mode_ms(nmodes, 0.0);
  LightShadowSettings ls;
  ls.offset = offset;
  LightShadows refit(ls);
  ls.quality = BvhQuality::medium;
  LightShadows rebuild(ls);
  std::vector<float> light_vis, light_vis_rebuilt;
  RayScene scene;
  // The refit tree is first built at the first clip frame's pose, then refitted at every shading frame.
  refit.trace(mesh, bake.character.triangles, all_lights, light_vis);
  for (int i = 0; i < ns; ++i) {
    const std::uint32_t f = rep.frames[std::size_t(i)];
    skinner.skin_pose(bake.pose(f), mesh);
    scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, bake.character.triangles);
    refit.trace(mesh, bake.character.triangles, all_lights, light_vis);
    rebuild.trace(mesh, bake.character.triangles, all_lights, light_vis_rebuilt);
    rep.refit_ms += refit.update_ms / ns, rep.rebuild_ms += rebuild.update_ms / ns;
    rep.trace_ms += refit.trace_ms / ns;
    rep.rays_per_frame = refit.rays;
    for (std::size_t q = 0; q < light_vis.size(); ++q) rep.refit_disagreements += light_vis[q] != light_vis_rebuilt[q];
    std::size_t light_offset = 0;
    for (std::size_t m = 0; m < nmaps; ++m) {
      const std::size_t K = envs[m].lights.size();
      std::vector<float> lv(nv * K);
      for (std::size_t p = 0; p < nv; ++p)
        for (std::size_t j = 0; j < K; ++j) lv[p * K + j] = light_vis[p * nl + light_offset + j];
      light_offset += K;
      TruthSettings ts;
      ts.rays = s.rays, ts.offset = offset, ts.seed = s.seed * 1000003ull + f * 131 + m;
      const auto tt = Clock::now();
      const TruthFrame gt = ground_truth(mesh, scene, eye, truth, nullptr, &maps[m], ts);
      if (i == 0) {  // the truth's own noise, from a second run with other seeds
        TruthSettings ts2 = ts;
        ts2.seed = ts.seed ^ 0x5DEECE66Dull;
        const TruthFrame gt2 = ground_truth(mesh, scene, eye, truth, nullptr, &maps[m], ts2);
        for (std::size_t k = 0; k < nk; ++k) noise[m * nk + k].push_back(rms_against(gt2.env[k], gt.env[k]) / std::sqrt(2.0));
      }
      rep.maps[m].truth_seconds += seconds_since(tt);
      for (std::size_t me = 0; me < 2; ++me) {
        const std::span<const float> v(&vis[me][std::size_t(i) * nv * kShCoeffs], nv * kShCoeffs);
        for (std::size_t mo = 0; mo < nmodes; ++mo)
          for (std::size_t k = 0; k < nk; ++k) {
            const auto ts0 = Clock::now();
            const std::vector<Eigen::Vector3f> shade = shade_lit_mesh(
                mesh, v, envs[m], eye, kernels[k].lit, kModes[mo].mode, kModes[mo].rays ? std::span<const float>(lv) : std::span<const float>());
            if (me == 0 && m == 0 && kernels[k].truth.name == "phong_32") mode_ms[mo] += 1e3 * seconds_since(ts0) / ns;
            at(mo, me, m, k).push_back(rms_against(shade, gt.env[k]));
          }
      }
    }
    log("frame " + std::to_string(i + 1) + "/" + std::to_string(ns));
  }
  rep.rays_per_second = rep.trace_ms > 0 ? double(rep.rays_per_frame) / (rep.trace_ms * 1e-3) : 0.0;
  for (std::size_t m = 0; m < nmaps; ++m)
    for (std::size_t k = 0; k < nk; ++k) rep.maps[m].truth_noise.push_back(mean_std(noise[m * nk + k]).mean);
  for (std::size_t mo = 0; mo < nmodes; ++mo) {
    rep.mode_ms.push_back({kModes[mo].name, mode_ms[mo]});
    for (std::size_t me = 0; me < 2; ++me)
      for (std::size_t m = 0; m < nmaps; ++m)
        for (std::size_t k = 0; k < nk; ++k)
          rep.cells.push_back({kModes[mo].name, kMethods[me], rep.maps[m].name, kEvalKernelNames[k], mean_std(at(mo, me, m, k))});
  }
  rep.seconds = seconds_since(t0);
  return rep;
}

std::string shading_modes_json(const ShadingModesReport& r) {
  Json j;
  Json maps = Json::object();
  for (std::size_t m = 0; m < r.maps.size(); ++m) {
    const ShadingModesMap& mp = r.maps[m];
    Json lights = Json::array();
    for (const EnvironmentLight& l : mp.lights)
      lights.push_back(Json{{"direction", {l.direction.x(), l.direction.y(), l.direction.z()}},
                            {"solid_angle", l.solid_angle},
                            {"radius_degrees", l.radius * 180 / 3.14159265358979323846},
                            {"power", {l.power.x(), l.power.y(), l.power.z()}},
                            {"share", l.share},
                            {"texels", l.texels},
                            {"pieces", l.samples.size()}});
    Json noise = Json::object();
    for (std::size_t k = 0; k < mp.truth_noise.size(); ++k) noise[kEvalKernelNames[k]] = mp.truth_noise[k];
    maps[mp.name] = Json{{"file", mp.file},     {"lights", lights}, {"truth_noise", noise},
                         {"truth_seconds", mp.truth_seconds}, {"prefilter_seconds", mp.prefilter_seconds}};
  }
  j["maps"] = maps;
  j["frames"] = r.frames;
  j["rays"] = r.rays;
  Json modes = Json::object();
  for (const ShadingModeCell& c : r.cells)
    modes[c.mode][c.method][c.map][c.kernel] = Json{{"mean", c.error.mean}, {"std", c.error.std}};
  j["modes"] = modes;
  Json ms = Json::object();
  for (const auto& [name, v] : r.mode_ms) ms[name] = v;
  j["costs"] = Json{{"shadow_refit_ms", r.refit_ms},
                    {"shadow_rebuild_ms", r.rebuild_ms},
                    {"shadow_trace_ms", r.trace_ms},
                    {"shadow_rays_per_frame", r.rays_per_frame},
                    {"shadow_rays_per_second", r.rays_per_second},
                    {"refit_disagreements", r.refit_disagreements},
                    {"reference_mode_ms", ms}};
  j["seconds"] = r.seconds;
  return j.dump(2);
}

std::string with_shading_modes(const std::string& eval_json_text, const ShadingModesReport& report) {
  Json j = Json::parse(eval_json_text);
  j["shading_modes"] = Json::parse(shading_modes_json(report));
  return j.dump(2) + "\n";
}

std::string shading_modes_table(const ShadingModesReport& r) {
  std::ostringstream o;
  char b[64];
  for (const ShadingModesMap& mp : r.maps) {
    o << "\n" << mp.name << " (" << mp.lights.size() << " light(s)";
    for (const EnvironmentLight& l : mp.lights) std::snprintf(b, sizeof b, ", %.1f %%", 100 * l.share), o << b;
    o << " of the map's power), full-map truth:\n\n| method | mode |";
    for (const char* k : kEvalKernelNames) o << " " << k << " |";
    o << "\n|---|---|";
    for (std::size_t k = 0; k < std::size(kEvalKernelNames); ++k) o << "---|";
    o << "\n";
    for (const char* me : kMethods)
      for (const Mode& mo : kModes) {
        o << "| " << me << " | " << mo.name << " |";
        for (const char* k : kEvalKernelNames) {
          const ShadingModeCell* c = r.find(mo.name, me, mp.name, k);
          std::snprintf(b, sizeof b, " %.3f ± %.3f |", c ? c->error.mean : 0.0, c ? c->error.std : 0.0);
          o << b;
        }
        o << "\n";
      }
    o << "| (truth noise) | |";
    for (double n : mp.truth_noise) std::snprintf(b, sizeof b, " %.3f |", n), o << b;
    o << "\n";
  }
  std::snprintf(b, sizeof b, "%.3f", r.refit_ms);
  o << "\nshadow rays per frame: " << r.rays_per_frame << ", refit " << b << " ms";
  std::snprintf(b, sizeof b, "%.3f", r.rebuild_ms);
  o << " (rebuild " << b << " ms)";
  std::snprintf(b, sizeof b, "%.3f ms, %.1f M rays/s", r.trace_ms, r.rays_per_second / 1e6);
  o << ", trace " << b << "; reference shading (model, phong_32):";
  for (const auto& [name, v] : r.mode_ms) std::snprintf(b, sizeof b, " %s %.1f ms", name.c_str(), v), o << b;
  o << "\n";
  return o.str();
}

}  // namespace zhskin
