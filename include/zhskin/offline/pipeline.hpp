// The offline pipeline, once: the steps every front end runs between a character and an
// evaluated model. zhskin's commands (bake, fit, eval), `zhskin demo` and the Python module
// call these and repeat none of their logic (as ozz-animation keeps one builder per offline
// concept):
//
//   character ──bake_visibility (bake.hpp)──▶ Bake ──fit_bake──▶ FitResult (the model)
//                                                 └──evaluate_model──▶ EvalResult
//
// Settings come in as structs (BakeSettings, FitSettings from FitOptions by fit_settings_from,
// EvalSettings), each with its fingerprint() beside it, which the demo's stage keys are made of.
#pragma once

#include <optional>
#include <string>

#include "zhskin/offline/bake.hpp"
#include "zhskin/offline/eval.hpp"
#include "zhskin/offline/eval_lighting.hpp"
#include "zhskin/offline/fit.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/measures.hpp"

namespace zhskin {

// ---- fit ---------------------------------------------------------------------------------

// The hold-out a fit uses: settings.holdout, or when that is "" the one the bake drew its
// synthetic poses under (bake format v3), or kDefaultHoldout.
std::string fit_holdout(const FitSettings& settings, const Bake& bake);

// The bake a fit reads, where it is not the bake itself (nullopt: read the bake as it is):
// without its synthetic poses when settings.synthetic_poses is false, and with the perturb:S
// hold-out's poses ray-traced (with_holdout_poses). settings.holdout must be resolved.
std::optional<Bake> fit_view(const Bake& bake, const FitSettings& settings);

// The held-out figures `zhskin fit` prints (METHOD.md §7): the model's SH against the baked SH
// on the held-out frames, and (lobe targets) against the per-frame lobe fits.
struct HeldOutFigures {
  ErrorStats error, lobe_fit_error;
  double variance_share = 0;        // of the lobe targets for a lobe model, else of the SH
  double variance_share_total = 0;  // of the baked SH
};

struct FitResult {
  FitSettings settings;  // as fitted: the hold-out resolved
  PoseModel model;
  FitReport report;
  HeldOutFigures held_out;
};

// fit_holdout, fit_view, fit_model (fit.hpp), the held-out figures. settings.progress shows
// the bars.
FitResult fit_bake(const Bake& bake, FitSettings settings);

// ---- eval --------------------------------------------------------------------------------

struct EvalResult {
  EvalReport report;
  std::optional<ShadingModesReport> modes;  // when modes.maps was not empty
  std::string json;                         // docs/formats.md, "Eval JSON" (with the modes)
};

// evaluate (eval.hpp) on evaluation_view(bake, model.holdout), and with modes.maps the shading
// modes under those maps (eval_lighting.hpp) with settings' rays, frames and progress.
// model_mb: the model file's size (reported, not measured here).
EvalResult evaluate_model(const PoseModel& model, double model_mb, const Bake& bake, const EnvironmentMap& env,
                          const EvalSettings& settings, const ShadingModesSettings& modes = {});

}  // namespace zhskin
