// Synthetic pose models (model.hpp) of realistic magnitude, without a bake: for tests, benches
// and timing a model shape before fitting one. Every vertex uses every step-1 input (a global
// model); the constant row holds a plausible visibility (the unoccluded hemisphere, perturbed),
// the other rows small random slopes, so step 1 is a real pose-dependent mat-vec. Deterministic
// for a seed.
#pragma once

#include <cstdint>

#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin {

struct SyntheticModelOptions {
  ModelTarget target = ModelTarget::sh;
  int lobes = 2;                                          // lobe targets
  ZhAxisEncoding encoding = ZhAxisEncoding::kBand1Vector;  // lobe targets
  int code_outputs = 0;   // K: 0 = the paper's linear model (u = x); else an MLP pose code g with K outputs
  int code_hidden = 16;   // the MLP's one hidden layer (tanh)
  double slope = 0.05;    // scale of the non-constant rows (per unit input)
  FeatureEncoding features = FeatureEncoding::axis_angle;  // of the moving joints
  std::uint32_t seed = 1;
};

// A validated model of c over its moving joints' features. Throws Error for lobes
// outside 1..3 or code_outputs < 0.
PoseModel synthetic_model(const Character& c, const SyntheticModelOptions& options = {});

}  // namespace zhskin
