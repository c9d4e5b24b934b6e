// Every settings struct's fingerprint (the demo's stage keys, zhskin/offline/pipeline.hpp) covers
// every field: each field is changed in turn on a copy, and each change must change the
// fingerprint (and no two changes may collide). A field added to a struct fails the build first
// (the static_assert on its size beside its fingerprint), then this test until it is listed here.
// Also: fit_settings_from (FitOptions -> FitSettings) and its refusals.
#include <gtest/gtest.h>

#include <functional>
#include <set>

#include "../../apps/zhskin/stages.hpp"  // RenderArgs, BenchArgs: the demo's picture and bench stages
#include "test_support.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/offline/eval.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/threads.hpp"

using namespace zhskin;

namespace {

template <class Settings>
using Changes = std::vector<std::pair<const char*, std::function<void(Settings&)>>>;

// Each change alone on a copy of base: the fingerprint differs from base's and from every other.
template <class Settings>
void expect_every_field_counts(const Settings& base, const Changes<Settings>& changes) {
  const std::uint64_t f0 = fingerprint(base);
  EXPECT_EQ(fingerprint(Settings(base)), f0) << "not a function of the fields alone";
  std::set<std::uint64_t> seen = {f0};
  for (const auto& [field, change] : changes) {
    Settings s = base;
    change(s);
    const std::uint64_t f = fingerprint(s);
    EXPECT_NE(f, f0) << field << " is not in the fingerprint";
    EXPECT_TRUE(seen.insert(f).second) << field << ": collides with another field's change";
  }
}

}  // namespace

TEST(Fingerprint, BakeSettingsEveryField) {
  const BakeSettings base = shipped_bake_settings();
  expect_every_field_counts<BakeSettings>(base, {
      {"animations", [](BakeSettings& s) { s.animations.push_back("Walk"); }},
      {"frames", [](BakeSettings& s) { s.frames += 1; }},
      {"rays", [](BakeSettings& s) { s.rays *= 2; }},
      {"augment_rays", [](BakeSettings& s) { s.augment_rays += 1; }},
      {"offset_fraction", [](BakeSettings& s) { s.offset_fraction *= 1.0000001; }},
      {"seed", [](BakeSettings& s) { s.seed += 1; }},
      {"encoding", [](BakeSettings& s) { s.encoding = FeatureEncoding::quaternion; }},
      {"augment.blend", [](BakeSettings& s) { s.augment.blend += 1; }},
      {"augment.mix", [](BakeSettings& s) { s.augment.mix += 1; }},
      {"augment.perturb", [](BakeSettings& s) { s.augment.perturb += 1; }},
      {"augment.shuffle", [](BakeSettings& s) { s.augment.shuffle += 1; }},
      {"augment.box", [](BakeSettings& s) { s.augment.box += 1; }},
      {"augment.mix_extend", [](BakeSettings& s) { s.augment.mix_extend *= 1.0000001; }},
      {"augment.perturb_radians", [](BakeSettings& s) { s.augment.perturb_radians *= 1.0000001; }},
      {"holdout", [](BakeSettings& s) { s.holdout = "every:3"; }},
  });
}

TEST(Fingerprint, FitSettingsEveryField) {
  for (const FitSettings& base : {shipped_fit_settings(), paper_fit_settings()}) {
    SCOPED_TRACE(model_kind_name(base.model));
    expect_every_field_counts<FitSettings>(base, {
        {"model", [](FitSettings& s) { s.model = s.model == ModelKind::linear ? ModelKind::pose_code : ModelKind::linear; }},
        {"target", [](FitSettings& s) { s.target = s.target == ModelTarget::sh ? ModelTarget::lobes : ModelTarget::sh; }},
        {"synthetic_poses", [](FitSettings& s) { s.synthetic_poses = !s.synthetic_poses; }},
        {"basis", [](FitSettings& s) { s.basis += 1; }},
        {"code", [](FitSettings& s) { s.code = s.code == PoseCode::Kind::mlp ? PoseCode::Kind::kernel : PoseCode::Kind::mlp; }},
        {"mlp.hidden", [](FitSettings& s) { s.mlp.hidden.push_back(8); }},
        {"mlp.steps", [](FitSettings& s) { s.mlp.steps += 1; }},
        {"mlp.batch", [](FitSettings& s) { s.mlp.batch += 1; }},
        {"mlp.learning_rate", [](FitSettings& s) { s.mlp.learning_rate *= 1.0000001; }},
        {"mlp.final_rate_ratio", [](FitSettings& s) { s.mlp.final_rate_ratio *= 1.0000001; }},
        {"mlp.weight_decay", [](FitSettings& s) { s.mlp.weight_decay *= 1.0000001; }},
        {"mlp.seed", [](FitSettings& s) { s.mlp.seed += 1; }},
        {"kernel.centres", [](FitSettings& s) { s.kernel.centres += 1; }},
        {"kernel.width_factors", [](FitSettings& s) { s.kernel.width_factors.back() *= 1.0000001; }},
        {"kernel.ridge", [](FitSettings& s) { s.kernel.ridge.push_back(1.0); }},
        {"kernel.folds", [](FitSettings& s) { s.kernel.folds += 1; }},
        {"kernel.seed", [](FitSettings& s) { s.kernel.seed += 7; }},
        {"refine_basis", [](FitSettings& s) { s.refine_basis = !s.refine_basis; }},
        {"storage", [](FitSettings& s) { s.storage = s.storage == CoefficientStorage::f16 ? CoefficientStorage::f32 : CoefficientStorage::f16; }},
        {"lobes", [](FitSettings& s) { s.lobes = s.lobes == 3 ? 1 : s.lobes + 1; }},
        {"encoding", [](FitSettings& s) { s.encoding = s.encoding == ZhAxisEncoding::kUnitXYZ ? ZhAxisEncoding::kHemisphereXY : ZhAxisEncoding::kUnitXYZ; }},
        {"holdout", [](FitSettings& s) { s.holdout += "x"; }},
        {"subsets", [](FitSettings& s) { s.subsets = s.subsets == JointSubsets::chain ? JointSubsets::select : JointSubsets::chain; }},
        {"cv_folds", [](FitSettings& s) { s.cv_folds += 1; }},
        {"lobe_ridge", [](FitSettings& s) { s.lobe_ridge *= 1.0000001; }},
        {"max_joints", [](FitSettings& s) { s.max_joints += 1; }},
        {"min_gain", [](FitSettings& s) { s.min_gain *= 1.0000001; }},
        {"ridge_per_vertex", [](FitSettings& s) { s.ridge_per_vertex = !s.ridge_per_vertex; }},
        {"clamp_features", [](FitSettings& s) { s.clamp_features = !s.clamp_features; }},
        {"features (set or not)", [](FitSettings& s) { s.features = s.features ? std::nullopt : std::optional(FeatureEncoding::matrix); }},
        {"features (which)", [](FitSettings& s) { s.features = s.features == FeatureEncoding::matrix ? FeatureEncoding::quaternion : FeatureEncoding::matrix; }},
        {"sh_refine_iterations", [](FitSettings& s) { s.sh_refine_iterations += 1; }},
        {"sh_refine_lambda_scale", [](FitSettings& s) { s.sh_refine_lambda_scale *= 1.0000001; }},
    });
    FitSettings quiet = base;
    quiet.progress = !quiet.progress;  // a progress bar does not change the model
    EXPECT_EQ(fingerprint(quiet), fingerprint(base));
  }
}

TEST(Fingerprint, EvalSettingsEveryField) {
  expect_every_field_counts<EvalSettings>(EvalSettings{}, {
      {"rays", [](EvalSettings& s) { s.rays += 1; }},
      {"shading_frames", [](EvalSettings& s) { s.shading_frames += 1; }},
      {"tau", [](EvalSettings& s) { s.tau *= 1.0000001; }},
      {"seed", [](EvalSettings& s) { s.seed += 1; }},
  });
}

TEST(Fingerprint, RenderArgsEveryField) {
  using cli::RenderArgs;
  auto text = [](std::string RenderArgs::*m) { return [m](RenderArgs& a) { a.*m += "x"; }; };
  expect_every_field_counts<RenderArgs>(RenderArgs{}, {
      {"baseline", text(&RenderArgs::baseline)}, {"model", text(&RenderArgs::model)},
      {"animation", text(&RenderArgs::animation)}, {"env", text(&RenderArgs::env)}, {"brdf", text(&RenderArgs::brdf)},
      {"camera", text(&RenderArgs::camera)}, {"up", text(&RenderArgs::up)}, {"output", text(&RenderArgs::output)},
      {"path", text(&RenderArgs::path)}, {"mode", text(&RenderArgs::mode)},
      {"light_visibility", text(&RenderArgs::light_visibility)},
      {"time", [](RenderArgs& a) { a.time += 0.5; }}, {"frames", [](RenderArgs& a) { a.frames += 1; }},
      {"width", [](RenderArgs& a) { a.width += 1; }}, {"height", [](RenderArgs& a) { a.height += 1; }},
      {"compare", [](RenderArgs& a) { a.compare = !a.compare; }},
      {"no_shadows", [](RenderArgs& a) { a.no_shadows = !a.no_shadows; }},
      {"software", [](RenderArgs& a) { a.software = !a.software; }},
      {"mode_lights", [](RenderArgs& a) { a.mode_lights += 1; }}, {"rays", [](RenderArgs& a) { a.rays += 1; }},
      {"exposure", [](RenderArgs& a) { a.exposure += 0.25f; }}, {"fps", [](RenderArgs& a) { a.fps += 1; }},
      {"seed", [](RenderArgs& a) { a.seed += 1; }},
  });
}

TEST(Fingerprint, BenchArgsEveryField) {
  using cli::BenchArgs;
  expect_every_field_counts<BenchArgs>(BenchArgs{}, {
      {"model", [](BenchArgs& a) { a.model = "m"; }}, {"json", [](BenchArgs& a) { a.json = "j"; }},
      {"env", [](BenchArgs& a) { a.env += "x"; }}, {"baseline", [](BenchArgs& a) { a.baseline = "b"; }},
      {"seconds", [](BenchArgs& a) { a.seconds += 0.5; }}, {"paths", [](BenchArgs& a) { a.paths = "cpu"; }},
  });
}

// ---- fit_settings_from: what every front end turns its options into -------------------------

TEST(FitOptions, UnsetFieldsKeepTheModelKindsDefaults) {
  FitOptions code, linear;
  linear.model = "linear";
  FitSettings shipped = shipped_fit_settings(), paper = paper_fit_settings();
  shipped.holdout = paper.holdout = "";  // unset: the bake's own
  EXPECT_EQ(fingerprint(fit_settings_from(code)), fingerprint(shipped));
  EXPECT_EQ(fingerprint(fit_settings_from(linear)), fingerprint(paper));
}

TEST(FitOptions, GivenFieldsOverride) {
  FitOptions o;
  o.model = "linear", o.features = "geometric", o.storage = "f16", o.lobes = 3, o.holdout = "every:4";
  o.joints = "chain", o.encoding = "xyz", o.ridge = "vertex", o.seed = 9, o.folds = 4, o.synthetic = true;
  const FitSettings s = fit_settings_from(o);
  EXPECT_EQ(s.model, ModelKind::linear);
  EXPECT_EQ(s.features, FeatureEncoding::geometric);
  EXPECT_EQ(s.storage, CoefficientStorage::f16);
  EXPECT_EQ(s.lobes, 3);
  EXPECT_EQ(s.holdout, "every:4");
  EXPECT_EQ(s.subsets, JointSubsets::chain);
  EXPECT_EQ(s.encoding, ZhAxisEncoding::kUnitXYZ);
  EXPECT_TRUE(s.ridge_per_vertex);
  EXPECT_EQ(s.mlp.seed, 9u);
  EXPECT_EQ(s.kernel.seed, 9u);
  EXPECT_EQ(s.cv_folds, 4);
  EXPECT_TRUE(s.synthetic_poses);
  EXPECT_EQ(s.target, ModelTarget::lobes);  // the linear model's default
}

TEST(FitOptions, OutOfRangeIsABadArgumentNamingTheOption) {
  const std::vector<std::pair<std::function<void(FitOptions&)>, std::string>> cases = {
      {[](FitOptions& o) { o.basis = 0; }, "fit: basis (--basis): 0 is outside [1, 4096]"},
      {[](FitOptions& o) { o.refine_sh = -1; }, "fit: refine_sh (--refine-sh): -1 is outside [0, 100]"},
      {[](FitOptions& o) { o.learning_rate = std::nan(""); }, "fit: learning_rate (--learning-rate): nan is outside"},
      {[](FitOptions& o) { o.hidden = std::vector<int>{}; }, "fit: hidden (--hidden): needs at least one layer width"},
      {[](FitOptions& o) { o.targets = "both"; }, "fit: targets (--targets): 'both' is not one of sh, lobes"},
      {[](FitOptions& o) { o.model = "cubic"; }, "unknown model 'cubic'"},
  };
  for (const auto& [change, message] : cases) {
    FitOptions o;
    change(o);
    try {
      (void)fit_settings_from(o);
      ADD_FAILURE() << "accepted: " << message;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << e.what();
      EXPECT_EQ(e.kind(), ErrorKind::bad_argument) << e.what();
    }
  }
}

// ---- the thread count, once (zhskin/runtime/threads.hpp) --------------------------------------

TEST(Threads, ALimitBoundsEveryLoopAndEndsWithItsScope) {
  const std::size_t all = threads_available();
  {
    const ThreadLimit one(1);
    EXPECT_EQ(one.threads(), 1);
    EXPECT_EQ(threads_available(), 1u);
    EXPECT_EQ(ranges_for(1000, 2), 1u);
  }
  EXPECT_EQ(threads_available(), all);
  EXPECT_EQ(ThreadLimit(0).threads(), int(all));  // 0: every core
  EXPECT_EQ(ranges_for(3, 2), 1u);                // at least two items per range
  EXPECT_EQ(ranges_for(0, 2), 1u);
  EXPECT_EQ(ranges_for(1000, 2), all);
}
