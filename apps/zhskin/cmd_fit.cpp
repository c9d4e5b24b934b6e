// zhskin fit BAKE -o MODEL: per-frame ZH lobes, then the linear pose model.
#include <tbb/global_control.h>

#include <cstdio>
#include <memory>
#include <numeric>
#include <thread>

#include "command.hpp"
#include "stages.hpp"
#include "zhskin/error.hpp"
#include "zhskin/fit.hpp"

namespace zhskin::cli {

ZhAxisEncoding parse_lobe_encoding(const std::string& name) {
  if (name == "xy") return ZhAxisEncoding::kHemisphereXY;
  if (name == "xyz") return ZhAxisEncoding::kUnitXYZ;
  if (name == "band1") return ZhAxisEncoding::kBand1Vector;
  throw Error("unknown lobe encoding '" + name + "' (expected xy, xyz or band1)");
}

FitSummary run_fit(const std::string& bake_path, const FitSettings& settings, int threads, const std::string& output,
                   bool quiet) {
  const int hw = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads > 0 ? threads : hw);
  FitSettings s = settings;
  s.progress = !quiet && interactive_terminal();
  Bake loaded = load_bake(bake_path);
  if (s.holdout.empty())  // the hold-out the bake drew its synthetic poses under (v3), else the default
    s.holdout = loaded.settings.holdout.empty() ? kDefaultHoldout : loaded.settings.holdout;
  if (s.features) encode_bake_features(loaded, *s.features);  // before the perturb:S poses get features
  const Bake bake = with_holdout_poses(loaded, s.holdout, s.progress);  // perturb:S poses
  FitReport rep;
  const PoseModel model = fit_model(bake, s, &rep);
  save_model(output, model);

  FitSummary sum;
  sum.seconds = model.fit_seconds;
  sum.model_mb = double(model_file_bytes(output)) / 1e6;
  const std::size_t nv = bake.vertex_count();
  const auto& held = rep.holdout.heldout;
  if (!held.empty()) {
    std::vector<std::uint32_t> all(bake.frame_count());
    std::iota(all.begin(), all.end(), 0u);
    const std::vector<float> predicted = model_sh(model, bake, held);
    const std::vector<float> lobe_ref = lobe_params_to_sh(rep.lobes.params, nv, s.lobes, s.encoding, all);
    sum.heldout_error = visibility_error(predicted, bake.visibility, nv, held);
    sum.variance_share = variance_share(predicted, lobe_ref, nv, held, rep.holdout.training);
    sum.variance_share_total = variance_share(predicted, bake.visibility, nv, held, rep.holdout.training);
    const std::vector<float> lobe_held = select_frames(lobe_ref, nv, held);
    sum.lobe_fit_error = visibility_error(lobe_held, bake.visibility, nv, held);
  }
  if (!quiet) {
    std::printf("fitted %s: %d lobes, %zu %s features (%s, mean %.1f per vertex), hold-out %s: %zu training, %zu held-out frames\n",
                bake_path.c_str(), s.lobes, bake.feature_spec.size(), feature_encoding_name(bake.feature_spec.encoding),
                joint_subsets_name(s.subsets),
                rep.mean_features_per_vertex, s.holdout.c_str(), rep.holdout.training.size(), held.size());
    std::printf("  lobe fits %.2f s, linear model %.2f s (ridge %.3g x trace/j by %d-fold CV) -> %s, %.2f MB\n",
                rep.lobe_seconds, rep.model_seconds, rep.ridge_relative, s.cv_folds, output.c_str(), sum.model_mb);
    if (!held.empty())
      std::printf("  held-out visibility error %.4f +- %.4f (per-frame lobe fit alone: %.4f); variance share left "
                  "%.3f (vs lobe fits), %.3f (vs baked SH)\n",
                  sum.heldout_error.mean, sum.heldout_error.std, sum.lobe_fit_error.mean, sum.variance_share,
                  sum.variance_share_total);
  }
  return sum;
}

}  // namespace zhskin::cli

namespace {

ZHSKIN_COMMAND([](CLI::App& app) {
  auto* cmd = app.add_subcommand("fit", "Fit ZH lobes over a bake and the linear pose -> lobes model");
  struct Args {
    std::string bake, output, features, encoding = "band1", joints = zhskin::joint_subsets_name(zhskin::FitSettings{}.subsets);
    std::string ridge = zhskin::FitSettings{}.ridge_per_vertex ? "vertex" : "group";
    zhskin::FitSettings settings;
    std::string holdout;  // empty: the bake's
    int threads = 0;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("BAKE", a->bake, "Bake file from `zhskin bake`")->required();
  cmd->add_option("-o,--output", a->output, "Model file to write")->required();
  cmd->add_option("--lobes", a->settings.lobes, "ZH lobes per vertex (1..3)")->capture_default_str()->check(CLI::Range(1, 3));
  cmd->add_option("--holdout", a->holdout,
                  "blocks:N | half | animation:NAME | every:K | perturb:S | none (default: the bake's own, "
                  "from zhskin bake --holdout)");
  cmd->add_option("--joints", a->joints,
                  "Per-vertex feature sets: global (the paper), chain (kinematic neighbourhood) or select "
                  "(forward selection by CV)")
      ->capture_default_str();
  cmd->add_option("--max-joints", a->settings.max_joints, "select: at most this many joints per vertex")
      ->capture_default_str()
      ->check(CLI::Range(0, 64));
  cmd->add_option("--min-gain", a->settings.min_gain, "select: add a joint only if it lowers the CV error by this share")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--clamp", a->settings.clamp_features,
                  "Clamp features into the training poses' range at runtime (true/false)")
      ->capture_default_str();
  cmd->add_option("--ridge", a->ridge, "Ridge weight by CV per vertex or per group of vertices sharing a feature set")
      ->capture_default_str()
      ->check(CLI::IsMember({"vertex", "group"}));
  cmd->add_option("--features", a->features,
                  "Pose features: axis-angle, quaternion, matrix, geometric (docs/generalisation.md); "
                  "default: the bake's (axis-angle)");
  cmd->add_option("--refine-sh", a->settings.sh_refine_iterations,
                  "Levenberg-Marquardt iterations per vertex on the SH error of the synthesised lobes after the "
                  "ridge (0: off; docs/generalisation.md)")
      ->capture_default_str()
      ->check(CLI::Range(0, 100));
  cmd->add_option("--refine-lambda", a->settings.sh_refine_lambda_scale,
                  "--refine-sh ridge weight, relative to the CV ridge weight in parameter space")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1e6));
  cmd->add_option("--encoding", a->encoding, "Lobe axis encoding: xy (a_z >= 0), xyz, band1")->capture_default_str();
  cmd->add_option("--lobe-ridge", a->settings.lobe_ridge, "Ridge on the g of each per-frame lobe fit")
      ->capture_default_str();
  cmd->add_option("--folds", a->settings.cv_folds, "Cross-validation folds for the ridge weight")->capture_default_str();
  cmd->add_option("--threads", a->threads, "Threads (0: all cores)")->capture_default_str();
  cmd->callback([a] {
    a->settings.encoding = zhskin::cli::parse_lobe_encoding(a->encoding);
    a->settings.subsets = zhskin::parse_joint_subsets(a->joints);
    if (!a->features.empty()) a->settings.features = zhskin::parse_feature_encoding(a->features);
    a->settings.ridge_per_vertex = a->ridge == "vertex";
    a->settings.holdout = a->holdout;
    zhskin::cli::run_fit(a->bake, a->settings, a->threads, a->output, false);
  });
});

}  // namespace
