// The evaluation (zhskin/offline/eval.hpp): the SH-visibility shader against the runtime reference
// shading, the eval JSON's keys on a small procedural bake, and bad input.
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <random>

#include "test_support.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/eval.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/procedural.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/fit.hpp"

using namespace zhskin;

namespace {

constexpr double kPi = 3.14159265358979323846;

Tube small_tube(int segments = 12) {
  TubeParams p;
  p.segments = segments;
  p.rings = 9;
  p.clip_keys = 5;
  return make_bending_tube(p);
}

SkinnedMesh bent_mesh(const Tube& t) {
  SkinnedMesh m;
  Skinner(t.character).skin_pose(sample_clip(t.character, t.character.clips[0], 0.7), m);
  return m;
}

ShLighting test_lighting() {
  return disc_light(Vec3(0.3, -0.5, 0.8).normalized(), 0.6, Eigen::Vector3d(2.0, 1.0, 0.5)) +
         constant_lighting(Eigen::Vector3d(0.2, 0.3, 0.4));
}

double max_rel_diff(const std::vector<Eigen::Vector3f>& a, const std::vector<Eigen::Vector3f>& b) {
  double worst = 0, scale = 0;
  for (const auto& x : b) scale = std::max(scale, double(x.cwiseAbs().maxCoeff()));
  for (std::size_t i = 0; i < a.size(); ++i) worst = std::max(worst, double((a[i] - b[i]).cwiseAbs().maxCoeff()));
  return worst / scale;
}

EnvironmentMap gradient_map() {
  EnvironmentMap m;
  m.width = 32, m.height = 16;
  for (int y = 0; y < m.height; ++y)
    for (int x = 0; x < m.width; ++x) {
      const float top = 1.0f - float(y) / m.height;
      m.rgb.insert(m.rgb.end(), {0.2f + top, 0.3f + 0.5f * top, 0.4f + 0.1f * float(x) / m.width});
    }
  return m;
}

struct SmallSetup {
  Tube tube = small_tube();
  Bake bake;
  PoseModel model;
  explicit SmallSetup(const std::string& holdout = "every:3") {
    BakeSettings bs;
    bs.frames = 12;
    bs.rays = 128;
    bake = bake_visibility(tube.character, bs).bake;
    FitSettings fs;
    fs.holdout = holdout;
    fs.cv_folds = 3;
    model = fit_model(bake, fs);
  }
};

}  // namespace

// `unshadowed`: the SH shader with the hemisphere SH equals the runtime reference shading
// with shadows off (the unoccluded hemisphere lobe), for diffuse, Phong and translucency.
TEST(Eval, UnshadowedEqualsReferenceWithHemisphereVisibility) {
  const Tube t = small_tube();
  const SkinnedMesh mesh = bent_mesh(t);
  const ShLighting L = test_lighting();
  const Vec3 eye(0.5, -4, 1.2);
  const ShVector h = unoccluded_hemisphere_sh();
  std::vector<float> vis(mesh.count * kShCoeffs);
  for (std::size_t p = 0; p < mesh.count; ++p)
    for (int i = 0; i < kShCoeffs; ++i) vis[p * kShCoeffs + i] = float(h(i));
  struct Case {
    Brdf brdf;
    ShShadeOp op;
  };
  const std::vector<Case> cases = {
      {diffuse_brdf(), {phong_operator(1), BrdfAxis::kNormal}},
      {phong_brdf(8), {phong_operator(8), BrdfAxis::kReflection}},
      {phong_brdf(128), {phong_operator(128), BrdfAxis::kReflection}},
      {translucency_brdf(0.5), {phong_operator(1), BrdfAxis::kNormal, true, 0.5}},
  };
  for (const Case& c : cases) {
    const auto ref = shade_mesh_reference(mesh, {}, 0, L, eye, c.brdf, false);
    const auto got = shade_sh_mesh(mesh, vis.data(), L, eye, c.op);
    EXPECT_LT(max_rel_diff(got, ref), 1e-5) << c.brdf.spec;
  }
}

// Lobe visibility converted to SH and shaded by the SH shader equals the runtime reference
// shading of the lobes themselves (random two-lobe visibility per vertex).
TEST(Eval, ShShaderMatchesReferenceOnLobes) {
  const Tube t = small_tube();
  const SkinnedMesh mesh = bent_mesh(t);
  const ShLighting L = test_lighting();
  const Vec3 eye(0.5, -4, 1.2);
  std::mt19937 rng(5);
  std::normal_distribution<float> g;
  std::vector<ZhLobeF> lobes(mesh.count * 2);
  std::vector<float> vis(mesh.count * kShCoeffs);
  for (std::size_t p = 0; p < mesh.count; ++p) {
    for (int x = 0; x < 2; ++x) {
      ZhLobeF& l = lobes[p * 2 + x];
      const Eigen::Vector3f a = Eigen::Vector3f(g(rng), g(rng), std::abs(g(rng)) + 0.5f).normalized();
      const float gl[4] = {1.5f + 0.2f * g(rng), 0.8f * g(rng), 0.3f * g(rng), 0.2f * g(rng)};
      for (int i = 0; i < 3; ++i) l.axis[i] = a(i);
      for (int i = 0; i < 4; ++i) l.g[i] = gl[i];
    }
    zh_to_sh(&lobes[p * 2], 2, &vis[p * kShCoeffs]);
  }
  for (const Brdf& b : {diffuse_brdf(), phong_brdf(32), translucency_brdf(0.3)}) {
    ShShadeOp op{b.op, b.axis, b.mode == BrdfMode::kTranslucency, b.tau};
    const auto ref = shade_mesh_reference(mesh, lobes, 2, L, eye, b, true);
    const auto got = shade_sh_mesh(mesh, vis.data(), L, eye, op);
    EXPECT_LT(max_rel_diff(got, ref), 1e-4) << b.spec;
  }
}

// The cosine-weighted path: with v^cos of the unoccluded hemisphere (brute-force quadrature
// of max(0, z)), (1/π) v^cos · L_F equals diffuse shading with visibility ≡ 1 (exact: the
// clamped cosine vanishes below the horizon).
TEST(Eval, CosineWeightedShadingMatchesDiffuse) {
  const Tube t = small_tube();
  const SkinnedMesh mesh = bent_mesh(t);
  const ShLighting L = test_lighting();
  const ShVector vc = sh_project([](const Vec3& s) { return std::max(0.0, s.z()); }, 1 << 18);
  std::vector<float> vis(mesh.count * kShCoeffs);
  for (std::size_t p = 0; p < mesh.count; ++p)
    for (int i = 0; i < kShCoeffs; ++i) vis[p * kShCoeffs + i] = float(vc(i));
  ShShadeOp op;
  op.cosine_weighted = true;
  const auto got = shade_sh_mesh(mesh, vis.data(), L, Vec3(0, -4, 1), op);
  ZhLobe one;
  one.axis = Vec3::UnitZ();
  one.g = Eigen::Vector4d(std::sqrt(4 * kPi), 0, 0, 0);
  double worst = 0, scale = 0;
  for (std::size_t p = 0; p < mesh.count; ++p) {
    const Eigen::Vector3d ref = shade_vertex(mesh.frame(p).cast<double>(), mesh.position(p).cast<double>(),
                                             Vec3(0, -4, 1), std::span<const ZhLobe>(&one, 1), L, diffuse_brdf());
    worst = std::max(worst, (got[p].cast<double>() - ref).cwiseAbs().maxCoeff());
    scale = std::max(scale, ref.cwiseAbs().maxCoeff());
  }
  EXPECT_LT(worst / scale, 1e-4);
}

// A whole (small) evaluation: every key of the JSON layout, nulls exactly where
// the cosine-weighted baseline has no answer, and sane values.
TEST(Eval, JsonHasEveryKey) {
  SmallSetup s;
  EvalSettings es;
  es.rays = 32;
  es.shading_frames = 2;
  const EvalReport rep = evaluate(s.model, 1.25, s.bake, gradient_map(), es);
  const nlohmann::json j = nlohmann::json::parse(eval_json(rep));
  EXPECT_DOUBLE_EQ(j.at("model_mb").get<double>(), 1.25);
  EXPECT_TRUE(j.at("fit_seconds").is_number());
  EXPECT_EQ(j.at("holdout").get<std::string>(), "every:3");
  for (const char* name :
       {"model", "paper_linear", "zh1", "zh3", "sh_linear", "cos_sh_linear", "mean", "unshadowed", "zh2_fullsphere"}) {
    SCOPED_TRACE(name);
    const auto& m = j.at("methods").at(name);
    EXPECT_TRUE(m.at("visibility_error").at("mean").is_number());
    EXPECT_TRUE(m.at("visibility_error").at("std").is_number());
    EXPECT_TRUE(m.at("variance_share").is_number());
    EXPECT_TRUE(m.at("variance_share_total").is_number());
    for (const char* light : {"sh", "env"})
      for (const char* k : kEvalKernelNames) {
        const auto& e = m.at("shading_error").at(light).at(k);
        const bool null_expected = std::string(name) == "cos_sh_linear" && std::string(k) != "phong_1" &&
                                   std::string(k) != "translucency";
        if (null_expected) {
          EXPECT_TRUE(e.is_null()) << light << " " << k;
        } else {
          ASSERT_TRUE(e.is_object()) << light << " " << k;
          EXPECT_GE(e.at("mean").get<double>(), 0.0);
          EXPECT_LT(e.at("mean").get<double>(), 2.0);
          EXPECT_TRUE(e.at("std").is_number());
        }
      }
  }
  // The per-vertex training mean leaves exactly all of the pose-dependent variance.
  EXPECT_GT(j["methods"]["mean"]["variance_share"].get<double>(), 0.99);
  EXPECT_LT(j["methods"]["mean"]["variance_share"].get<double>(), 1.01);
}

TEST(Eval, ModelOfAnotherCharacterIsAnError) {
  SmallSetup s;
  SmallSetup other;
  other.bake.character = small_tube(10).character;  // a different mesh
  try {
    evaluate(s.model, 1, other.bake, gradient_map(), {});
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("fitted to character"), std::string::npos) << e.what();
  }
}

TEST(Eval, HoldoutWithoutFramesIsAnError) {
  SmallSetup s("none");
  try {
    evaluate(s.model, 1, s.bake, gradient_map(), {});
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no held-out frames"), std::string::npos) << e.what();
  }
}

TEST(Eval, MissingEnvironmentMapIsAnError) {
  const std::string cli = zhskin::test::cli_path();
  if (cli.empty()) GTEST_SKIP() << "zhskin CLI not built";
  SmallSetup s;
  const std::string dir = zhskin::test::temp_dir();
  save_bake(dir + "/t.zhbake", s.bake);
  save_model(dir + "/t.zhmodel", s.model);
  const auto r = zhskin::test::run_command(cli + " eval " + dir + "/t.zhmodel --bake " + dir +
                                           "/t.zhbake --env " + dir + "/no_such_map.exr");
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("no_such_map.exr"), std::string::npos) << r.output;
}
