// Shadow rays for the lights (zhskin/offline/light_shadows.hpp) against the analytic shadow of a plate
// over a ground grid, refit against rebuild after the plate moves, cone rays at a shadow edge;
// the reference modes from a model (shade_lit_reference) against shade_lit_mesh and
// shade_reference; the eval of the modes (eval_lighting.hpp) on a small bake; bad input.
#include <gtest/gtest.h>
#include <tinyexr.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "env_maps.hpp"
#include "fitted_tube.hpp"
#include "test_support.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/eval_lighting.hpp"
#include "zhskin/offline/light_shadows.hpp"
#include "zhskin/runtime/lit_shading.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/procedural.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/fit.hpp"

using namespace zhskin;

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kGrid = 21;      // ground vertices per side, x and z in [-1, 1]
constexpr float kPlateY = 1.0f, kPlateHalf = 0.31f;

struct Scene {
  SkinnedMesh mesh;
  std::vector<std::uint32_t> triangles;
};

// A ground grid at y = 0 (normals +y) and a square plate at y = 1 centred at (cx, 1, 0), its
// normals +y too.
Scene plate_over_ground(float cx) {
  Scene s;
  const std::size_t n = kGrid * kGrid + 4;
  s.mesh.resize(n);
  auto put = [&](std::size_t i, float x, float y, float z) {
    s.mesh.px[i] = x, s.mesh.py[i] = y, s.mesh.pz[i] = z;
    s.mesh.nx[i] = 0, s.mesh.ny[i] = 1, s.mesh.nz[i] = 0;
    s.mesh.tx[i] = 1, s.mesh.ty[i] = 0, s.mesh.tz[i] = 0;
    s.mesh.bx[i] = 0, s.mesh.by[i] = 0, s.mesh.bz[i] = -1;
  };
  for (int a = 0; a < kGrid; ++a)
    for (int b = 0; b < kGrid; ++b) put(std::size_t(a) * kGrid + b, -1 + 2.0f * a / (kGrid - 1), 0, -1 + 2.0f * b / (kGrid - 1));
  for (int a = 0; a + 1 < kGrid; ++a)
    for (int b = 0; b + 1 < kGrid; ++b) {
      const std::uint32_t i = a * kGrid + b;
      s.triangles.insert(s.triangles.end(), {i, i + 1, i + kGrid, i + 1, i + kGrid + 1, i + kGrid});
    }
  const std::uint32_t p = kGrid * kGrid;
  put(p, cx - kPlateHalf, kPlateY, -kPlateHalf), put(p + 1, cx + kPlateHalf, kPlateY, -kPlateHalf);
  put(p + 2, cx + kPlateHalf, kPlateY, kPlateHalf), put(p + 3, cx - kPlateHalf, kPlateY, kPlateHalf);
  s.triangles.insert(s.triangles.end(), {p, p + 1, p + 2, p, p + 2, p + 3});
  return s;
}

EnvironmentLight light_from(const Vec3& d, double radius = 0.0) {
  EnvironmentLight l;
  l.direction = d.normalized();
  l.radius = radius;
  l.samples = {{l.direction, Eigen::Vector3d(1, 1, 1)}};
  return l;
}

// Analytic: a ground vertex is shadowed when its ray along d crosses the plate's square.
float expected(const Scene& s, std::size_t i, const Vec3& d, float cx) {
  if (!(d.y() > 0)) return 0.0f;                       // below the tangent plane (every normal is +y)
  if (i >= std::size_t(kGrid) * kGrid) return 1.0f;  // the plate's vertices face the sky
  const double t = kPlateY / d.y(), x = s.mesh.px[i] + t * d.x(), z = s.mesh.pz[i] + t * d.z();
  return std::abs(x - cx) < kPlateHalf && std::abs(z) < kPlateHalf ? 0.0f : 1.0f;
}

}  // namespace

TEST(LightShadows, MatchTheAnalyticShadowOfAPlate) {
  const Scene s = plate_over_ground(0.0f);
  const std::vector<EnvironmentLight> lights = {light_from(Vec3(0, 1, 0)), light_from(Vec3(0.45, 1, -0.2)),
                                                light_from(Vec3(0.3, -1, 0))};
  LightShadows shadows;
  std::vector<float> v;
  shadows.trace(s.mesh, s.triangles, lights, v);
  ASSERT_EQ(v.size(), s.mesh.count * lights.size());
  int shadowed = 0;
  for (std::size_t i = 0; i < s.mesh.count; ++i)
    for (std::size_t j = 0; j < lights.size(); ++j) {
      ASSERT_EQ(v[i * 3 + j], expected(s, i, lights[j].direction, 0.0f)) << "vertex " << i << " light " << j;
      shadowed += j < 2 && v[i * 3 + j] == 0;
    }
  EXPECT_GT(shadowed, 20);  // the plate does shadow a patch of the grid
  EXPECT_GT(shadows.rays, 0u);
  EXPECT_GE(shadows.update_ms, 0.0);
}

// The plate moves: the refitted tree follows it and agrees with a fresh build.
TEST(LightShadows, RefitFollowsTheMeshAndAgreesWithARebuild) {
  const std::vector<EnvironmentLight> lights = {light_from(Vec3(0.2, 1, 0.1))};
  LightShadows refit, rebuild({.quality = BvhQuality::medium});
  std::vector<float> a, b;
  for (float cx : {0.0f, 0.4f, -0.5f}) {
    const Scene s = plate_over_ground(cx);
    refit.trace(s.mesh, s.triangles, lights, a);
    rebuild.trace(s.mesh, s.triangles, lights, b);
    EXPECT_EQ(a, b) << "plate at " << cx;
    for (std::size_t i = 0; i < s.mesh.count; ++i)
      ASSERT_EQ(a[i], expected(s, i, lights[0].direction, cx)) << "vertex " << i << ", plate at " << cx;
  }
}

// Cone rays over a 10° light: fractions k/N at the penumbra, 0 and 1 away from it.
TEST(LightShadows, ConeRaysGivePenumbraFractions) {
  const Scene s = plate_over_ground(0.0f);
  const std::vector<EnvironmentLight> lights = {light_from(Vec3(0, 1, 0), 10 * kPi / 180)};
  LightShadows cone({.rays_per_light = 8});
  std::vector<float> v;
  cone.trace(s.mesh, s.triangles, lights, v);
  int partial = 0;
  for (std::size_t i = 0; i < s.mesh.count; ++i) {
    ASSERT_NEAR(v[i] * 8, std::round(v[i] * 8), 1e-5);
    partial += v[i] > 0 && v[i] < 1;
  }
  EXPECT_GT(partial, 0);
  EXPECT_EQ(v[(kGrid / 2) * kGrid + kGrid / 2], 0.0f);  // under the plate's centre: the whole cone blocked
  EXPECT_EQ(v[0], 1.0f);                                 // the grid's corner: none blocked
}

TEST(LightShadows, BadInputIsAnError) {
  Scene s = plate_over_ground(0.0f);
  s.mesh.nx.pop_back();
  LightShadows shadows;
  std::vector<float> v;
  EXPECT_NE(test::expect_error([&] { shadows.trace(s.mesh, s.triangles, {light_from(Vec3::UnitY())}, v); })
                .find("disagree"),
            std::string::npos);
  Scene t = plate_over_ground(0.0f);
  t.triangles.push_back(999999), t.triangles.push_back(0), t.triangles.push_back(1);
  EXPECT_NE(test::expect_error([&] { shadows.trace(t.mesh, t.triangles, {light_from(Vec3::UnitY())}, v); })
                .find("out of range"),
            std::string::npos);
  EXPECT_NE(test::expect_error([] { LightShadows({.rays_per_light = 0}); }).find(">= 1"), std::string::npos);
}

namespace {

EnvironmentMap sky_and_sun(int w) {
  const Vec3 sun = Vec3(0.3, 0.8, 0.5).normalized();
  return test::map_from(w, [&](const Vec3& s) {
    const double c = s.dot(sun) > std::cos(3 * kPi / 180) ? 2000.0 : 0.4 + 0.3 * s.y();
    return Eigen::Vector3d(c, 0.9 * c, 0.8 * c);
  });
}

}  // namespace

// The reference from a model and a pose is shade_lit_mesh on the skinned mesh and the model's SH,
// and its sh mode is shade_reference under the map's SH.
TEST(LitReference, FromAModelMatchesTheMeshPathAndShadeReference) {
  const PoseModel model = load_model(test::fitted_tube_model_path());
  LitEnvironment env = lit_environment(sky_and_sun(128), {.lights = 1});
  const LitKernel k = lit_kernel(phong_brdf(16));
  add_prefiltered(env, k);
  ShadeInput in;
  in.model = &model;
  const Character& c = model.character;
  in.pose = sample_clip(c, c.clips.at(0), 0.4 * c.clips[0].duration);
  in.camera.eye = Vec3(0.3, 1.0, 6.0);
  SkinnedMesh mesh;
  Skinner(c).skin_pose(in.pose, mesh);
  std::vector<float> sh;
  model.synthesize_sh(pose_features(c, model.feature_spec, in.pose), sh);
  for (LightingMode m : {LightingMode::sh, LightingMode::lights, LightingMode::hybrid}) {
    const auto a = shade_lit_reference(in, env, k, m);
    const auto b = shade_lit_mesh(mesh, sh, env, in.camera.eye, k, m);
    ASSERT_EQ(a.size(), b.size());
    for (std::size_t i = 0; i < a.size(); ++i) ASSERT_EQ(a[i], b[i]) << lighting_mode_name(m) << " vertex " << i;
  }
  in.lighting = env.sh;
  in.brdf = k.brdf;
  const auto ref = shade_reference(in);
  const auto sh_mode = shade_lit_reference(in, env, k, LightingMode::sh);
  for (std::size_t i = 0; i < ref.size(); ++i) ASSERT_LT((ref[i] - sh_mode[i]).norm(), 1e-5 * (1 + ref[i].norm()));
  // Rays and the SH fallback both give finite shades; shadows off lights every vertex at least as much.
  LightShadows shadows;
  std::vector<float> v;
  shadows.trace(mesh, c.triangles, env.lights, v);
  const auto rays = shade_lit_reference(in, env, k, LightingMode::hybrid, v);
  for (const auto& x : rays) ASSERT_TRUE(x.allFinite());
  in.shadows = false;
  const auto open = shade_lit_reference(in, env, k, LightingMode::lights);
  double lit = 0, shadowed = 0;
  for (std::size_t i = 0; i < open.size(); ++i) lit += open[i].sum(), shadowed += rays[i].sum();
  EXPECT_GT(lit, shadowed);
}

// The modes' eval on a small bake: every mode × method × map × kernel cell in the JSON, errors
// sane, and the lights modes beating sh under a sun for the glossy kernels with the oracle.
TEST(EvalLighting, EveryModeOnTwoMaps) {
  const Tube tube = make_bending_tube({.segments = 12, .rings = 9, .clip_keys = 5});
  BakeSettings bs;
  bs.frames = 12;
  bs.rays = 128;
  const Bake bake = bake_visibility(tube.character, bs).bake;
  FitSettings fs;
  fs.holdout = "every:3";
  fs.cv_folds = 3;
  const PoseModel model = fit_model(bake, fs);
  std::vector<std::string> files;
  for (int k = 0; k < 2; ++k) {
    const EnvironmentMap m = sky_and_sun(k == 0 ? 128 : 96);
    files.push_back(test::temp_dir() + "/map" + std::to_string(k) + ".exr");
    const char* err = nullptr;
    ASSERT_EQ(SaveEXR(m.rgb.data(), m.width, m.height, 3, 0, files.back().c_str(), &err), 0);
  }
  ShadingModesSettings s;
  s.maps = files;
  s.rays = 64;
  s.shading_frames = 2;
  const ShadingModesReport rep = evaluate_shading_modes(model, evaluation_view(bake, model.holdout), s);
  const nlohmann::json j = nlohmann::json::parse(shading_modes_json(rep));
  for (const char* mode : {"sh", "lights", "lights_shvis", "hybrid", "hybrid_shvis"})
    for (const char* method : {"model", "oracle_baked_sh"})
      for (const char* map : {"map0", "map1"})
        for (const char* k : kEvalKernelNames) {
          const auto& e = j.at("modes").at(mode).at(method).at(map).at(k);
          EXPECT_GE(e.at("mean").get<double>(), 0.0) << mode << method << map << k;
          // sh's order-4 lighting rings badly under this 3° sun of 2000 (errors up to ~5)
          EXPECT_LT(e.at("mean").get<double>(), std::string(mode) == "sh" ? 20.0 : 2.0) << mode << method << map << k;
        }
  EXPECT_EQ(j.at("maps").at("map0").at("lights").size(), 1u);
  EXPECT_GT(j.at("costs").at("shadow_rays_per_frame").get<double>(), 0);
  EXPECT_EQ(j.at("costs").at("refit_disagreements").get<int>(), 0);
  for (const char* map : {"map0", "map1"})
    EXPECT_LT(rep.find("hybrid", "oracle_baked_sh", map, "phong_32")->error.mean,
              rep.find("sh", "oracle_baked_sh", map, "phong_32")->error.mean);
  // with_shading_modes adds the block to an eval JSON text.
  const nlohmann::json merged = nlohmann::json::parse(with_shading_modes("{\"seconds\": 1}", rep));
  EXPECT_TRUE(merged.at("shading_modes").at("modes").is_object());
  EXPECT_NE(shading_modes_table(rep).find("| model | hybrid |"), std::string::npos);
  s.maps = {test::temp_dir() + "/missing.exr"};
  EXPECT_NE(test::expect_error([&] { evaluate_shading_modes(model, evaluation_view(bake, model.holdout), s); })
                .find("missing.exr"),
            std::string::npos);
}
