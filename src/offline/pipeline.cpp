// The offline pipeline's steps (pipeline.hpp): what every front end runs after the bake.
#include "zhskin/offline/pipeline.hpp"

#include <numeric>

#include "zhskin/offline/holdout.hpp"
#include "zhskin/offline/lobe_fit.hpp"

namespace zhskin {

std::string fit_holdout(const FitSettings& s, const Bake& bake) {
  if (!s.holdout.empty()) return s.holdout;
  return bake.settings.holdout.empty() ? kDefaultHoldout : bake.settings.holdout;
}

std::optional<Bake> fit_view(const Bake& bake, const FitSettings& s) {
  std::optional<Bake> view;
  if (!s.synthetic_poses) view = without_synthetic_poses(bake);  // nothing of them is needed
  // The perturb:S poses get the bake's own features; fit_model re-encodes every pose, these too,
  // for a linear model of other features (the pose code computes its own from the poses).
  if (HoldoutSpec::parse(s.holdout).rule == HoldoutSpec::Rule::perturb)
    view = with_holdout_poses(view ? *view : bake, s.holdout, s.progress);
  return view;
}

namespace {

HeldOutFigures held_out_figures(const PoseModel& model, const Bake& bake, const FitReport& rep, const FitSettings& s) {
  HeldOutFigures h;
  const std::size_t nv = bake.vertex_count();
  const auto& held = rep.holdout.heldout;
  const auto& clip_train = rep.holdout.clip_training;  // the share's mean: over the clip training frames
  if (held.empty()) return h;
  const std::vector<float> predicted = model_sh(model, bake, held);
  h.error = visibility_error(predicted, bake.visibility, nv, held);
  h.variance_share_total = variance_share(predicted, bake.visibility, nv, held, clip_train);
  h.variance_share = h.variance_share_total;
  if (model.target == ModelTarget::lobes) {  // also against what lobes can do: the per-frame fits
    std::vector<std::uint32_t> all(bake.frame_count());
    std::iota(all.begin(), all.end(), 0u);
    const std::vector<float> lobe_ref = lobe_params_to_sh(rep.lobes.params, nv, s.lobes, s.encoding, all);
    h.variance_share = variance_share(predicted, lobe_ref, nv, held, clip_train);
    h.lobe_fit_error = visibility_error(select_frames(lobe_ref, nv, held), bake.visibility, nv, held);
  }
  return h;
}

}  // namespace

FitResult fit_bake(const Bake& bake, FitSettings settings) {
  FitResult r;
  settings.holdout = fit_holdout(settings, bake);
  const std::optional<Bake> view = fit_view(bake, settings);
  const Bake& fitted = view ? *view : bake;
  r.model = fit_model(fitted, settings, &r.report);
  r.held_out = held_out_figures(r.model, fitted, r.report, settings);
  r.settings = std::move(settings);
  return r;
}

EvalResult evaluate_model(const PoseModel& model, double model_mb, const Bake& bake, const EnvironmentMap& env,
                          const EvalSettings& s, const ShadingModesSettings& modes) {
  EvalResult r;
  const Bake view = evaluation_view(bake, model.holdout, s.progress);
  r.report = evaluate(model, model_mb, view, env, s);
  r.json = eval_json(r.report);
  if (!modes.maps.empty()) {
    ShadingModesSettings ms = modes;
    ms.rays = s.rays, ms.shading_frames = s.shading_frames, ms.progress = s.progress;
    r.modes = evaluate_shading_modes(model, view, ms);
    r.json = with_shading_modes(r.json, *r.modes);
  }
  return r;
}

}  // namespace zhskin
