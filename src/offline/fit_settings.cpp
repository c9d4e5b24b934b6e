// What `zhskin fit` fits (fit_settings.hpp): names of the choices and the shipped defaults.
#include "zhskin/offline/fit_settings.hpp"

#include "zhskin/runtime/error.hpp"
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

ModelKind parse_model_kind(const std::string& name) {
  if (name == "linear") return ModelKind::linear;
  if (name == "pose-code") return ModelKind::pose_code;
  throw Error("unknown model '" + name + "' (expected pose-code or linear)");
}

const char* model_kind_name(ModelKind k) { return k == ModelKind::pose_code ? "pose-code" : "linear"; }

}  // namespace zhskin
