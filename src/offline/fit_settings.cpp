// What `zhskin fit` fits (fit_settings.hpp): names of the choices and the shipped defaults.
#include "zhskin/offline/fit_settings.hpp"

#include <algorithm>
#include <cmath>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin {

JointSubsets parse_joint_subsets(const std::string& name) {
  if (name == "global") return JointSubsets::global;
  if (name == "chain") return JointSubsets::chain;
  if (name == "select") return JointSubsets::select;
  throw Error("unknown joint subset rule '" + name + "' (expected global, chain or select)");
}

const char* joint_subsets_name(JointSubsets s) {
  switch (s) {
    case JointSubsets::global: return "global";
    case JointSubsets::chain: return "chain";
    case JointSubsets::select: return "select";
  }
  return "?";
}

FitSettings shipped_fit_settings() {
  FitSettings s;
  s.model = ModelKind::pose_code;
  s.target = ModelTarget::sh;
  s.features = FeatureEncoding::geometric;
  // int8 coefficients with a scale per block of 16 vertices and input (model.hpp): on the shipped
  // model the held-out errors move by 1e-4 or less against float16, the file is 31 % smaller and
  // one character shades 1.3x as fast (docs/runtime.md, "int8 coefficients").
  s.storage = CoefficientStorage::i8;
  // Measured on the default character's shipped bake, blocks:20 (docs/generalisation.md):
  // 6000 steps of 512 rows leave 0.118 of the held-out variance and 0.048 diffuse error,
  // against 0.129 and 0.051 at the library's 3000 x 256, for about twice the fit time.
  s.mlp.steps = 6000;
  s.mlp.batch = 512;
  return s;
}

FitSettings paper_fit_settings() {
  FitSettings s;
  s.synthetic_poses = false;
  s.features = FeatureEncoding::axis_angle;
  return s;
}

FitSettings fit_defaults(ModelKind kind) {
  return kind == ModelKind::pose_code ? shipped_fit_settings() : paper_fit_settings();
}

namespace {

// "fit: refine_sh (--refine-sh)": the keyword of Python's fit() and the CLI's option.
std::string option_name(const char* keyword) {
  std::string cli = keyword;
  std::replace(cli.begin(), cli.end(), '_', '-');
  return std::string("fit: ") + keyword + " (--" + cli + ")";
}

template <class T>
T in_range(const char* option, T v, T lo, T hi) {
  if (!(v >= lo && v <= hi))  // NaN too
    fail(ErrorKind::bad_argument, option_name(option),
         std::to_string(v) + " is outside [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return v;
}

std::string one_of(const char* option, const std::string& v, std::initializer_list<const char*> choices) {
  std::string list;
  for (const char* c : choices) {
    if (v == c) return v;
    list += (list.empty() ? "" : ", ") + std::string(c);
  }
  fail(ErrorKind::bad_argument, option_name(option), "'" + v + "' is not one of " + list);
}

}  // namespace

FitSettings fit_settings_from(const FitOptions& o) {
  FitSettings s = fit_defaults(parse_model_kind(o.model));
  if (o.targets) s.target = one_of("targets", *o.targets, {"sh", "lobes"}) == "sh" ? ModelTarget::sh : ModelTarget::lobes;
  if (o.features) s.features = parse_feature_encoding(*o.features);
  if (o.storage) s.storage = parse_coefficient_storage(*o.storage);
  s.holdout = o.holdout.value_or("");  // "": the bake's own (fit_holdout, pipeline.hpp)
  if (o.code) s.code = one_of("code", *o.code, {"mlp", "kernel"}) == "kernel" ? PoseCode::Kind::kernel : PoseCode::Kind::mlp;
  if (o.joints) s.subsets = parse_joint_subsets(*o.joints);
  if (o.encoding) s.encoding = parse_lobe_encoding(*o.encoding);
  if (o.ridge) s.ridge_per_vertex = one_of("ridge", *o.ridge, {"vertex", "group"}) == "vertex";
  if (o.basis) s.basis = in_range("basis", *o.basis, 1, 4096);
  if (o.steps) s.mlp.steps = in_range("steps", *o.steps, 1, 10000000);
  if (o.batch) s.mlp.batch = in_range("batch", *o.batch, 1, 1000000);
  if (o.lobes) s.lobes = in_range("lobes", *o.lobes, 1, 3);
  if (o.centres) s.kernel.centres = in_range("centres", *o.centres, 1, 100000);
  if (o.max_joints) s.max_joints = in_range("max_joints", *o.max_joints, 0, 64);
  if (o.folds) s.cv_folds = in_range("folds", *o.folds, 2, 100);
  if (o.refine_sh) s.sh_refine_iterations = in_range("refine_sh", *o.refine_sh, 0, 100);
  if (o.hidden) {
    if (o.hidden->empty()) fail(ErrorKind::bad_argument, option_name("hidden"), "needs at least one layer width");
    for (int w : *o.hidden) in_range("hidden", w, 1, 65536);
    s.mlp.hidden = *o.hidden;
  }
  if (o.synthetic) s.synthetic_poses = *o.synthetic;
  if (o.refine_basis) s.refine_basis = *o.refine_basis;
  if (o.clamp) s.clamp_features = *o.clamp;
  if (o.seed) s.mlp.seed = s.kernel.seed = *o.seed;
  if (o.learning_rate) s.mlp.learning_rate = in_range("learning_rate", *o.learning_rate, 1e-8, 1.0);
  if (o.min_gain) s.min_gain = in_range("min_gain", *o.min_gain, 0.0, 1.0);
  if (o.refine_lambda) s.sh_refine_lambda_scale = in_range("refine_lambda", *o.refine_lambda, 0.0, 1e6);
  if (o.lobe_ridge) s.lobe_ridge = in_range("lobe_ridge", *o.lobe_ridge, 0.0, 1e6);
  return s;
}

ZhAxisEncoding parse_lobe_encoding(const std::string& name) {
  if (name == "xy") return ZhAxisEncoding::kHemisphereXY;
  if (name == "xyz") return ZhAxisEncoding::kUnitXYZ;
  if (name == "band1") return ZhAxisEncoding::kBand1Vector;
  fail("unknown lobe encoding '" + name + "' (expected xy, xyz or band1)");
}

std::uint64_t fingerprint(const FitSettings& s) {
  // A field added to FitSettings (or to its MlpSettings, KernelSettings) changes these sizes:
  // put it in the fingerprint below, and in tests/offline/fingerprint_test.cpp, then update them.
  static_assert(sizeof(FitSettings) == 272, "FitSettings changed: fingerprint the new field");
  static_assert(sizeof(MlpSettings) == 64, "MlpSettings changed: fingerprint the new field");
  static_assert(sizeof(KernelSettings) == 72, "KernelSettings changed: fingerprint the new field");
  BinaryWriter w;
  w.put_string("FitSettings 1");
  w.put(std::int32_t(s.model)), w.put(std::int32_t(s.target)), w.put(s.synthetic_poses), w.put(s.basis);
  w.put(std::int32_t(s.code));
  w.put_vector(s.mlp.hidden), w.put(s.mlp.steps), w.put(s.mlp.batch), w.put(s.mlp.learning_rate);
  w.put(s.mlp.final_rate_ratio), w.put(s.mlp.weight_decay), w.put(s.mlp.seed);
  w.put(s.kernel.centres), w.put_vector(s.kernel.width_factors), w.put_vector(s.kernel.ridge), w.put(s.kernel.folds);
  w.put(s.kernel.seed);
  w.put(s.refine_basis), w.put(std::int32_t(s.storage)), w.put(s.lobes), w.put(std::int32_t(s.encoding));
  w.put_string(s.holdout), w.put(std::int32_t(s.subsets)), w.put(s.cv_folds), w.put(s.lobe_ridge);
  w.put(s.max_joints), w.put(s.min_gain), w.put(s.ridge_per_vertex), w.put(s.clamp_features);
  w.put(s.features.has_value()), w.put(std::int32_t(s.features.value_or(FeatureEncoding::axis_angle)));
  w.put(s.sh_refine_iterations), w.put(s.sh_refine_lambda_scale);
  // not `progress`: it shows a bar, the model is the same
  return fnv1a64(w.bytes().data(), w.bytes().size());
}

ModelKind parse_model_kind(const std::string& name) {
  if (name == "linear") return ModelKind::linear;
  if (name == "pose-code") return ModelKind::pose_code;
  throw Error("unknown model '" + name + "' (expected pose-code or linear)");
}

const char* model_kind_name(ModelKind k) { return k == ModelKind::pose_code ? "pose-code" : "linear"; }

}  // namespace zhskin
