// zhskin fit BAKE -o MODEL: per-frame ZH lobes, then the linear pose model.
#include <tbb/global_control.h>

#include <cstdio>
#include <memory>
#include <numeric>
#include <thread>

#include "command.hpp"
#include "stages.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/output_file.hpp"
#include "zhskin/offline/fit.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/lobe_fit.hpp"
#include "zhskin/offline/measures.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin::cli {

std::vector<int> parse_widths(const std::string& text) {
  std::vector<int> out;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t comma = std::min(text.find(',', start), text.size());
    const std::string part = text.substr(start, comma - start);
    char* end = nullptr;
    const long v = std::strtol(part.c_str(), &end, 10);
    if (part.empty() || *end != '\0' || v < 1 || v > 65536)
      throw Error("--hidden '" + text + "': expected comma-separated layer widths in [1, 65536]");
    out.push_back(int(v));
    start = comma + 1;
  }
  return out;
}

ZhAxisEncoding parse_lobe_encoding(const std::string& name) {
  if (name == "xy") return ZhAxisEncoding::kHemisphereXY;
  if (name == "xyz") return ZhAxisEncoding::kUnitXYZ;
  if (name == "band1") return ZhAxisEncoding::kBand1Vector;
  throw Error("unknown lobe encoding '" + name + "' (expected xy, xyz or band1)");
}

namespace {

void print_fit(const std::string& bake_path, const std::string& output, const FitSettings& s, const PoseModel& model,
               const FitReport& rep, const FitSummary& sum) {
  const std::string what = model.target == ModelTarget::sh ? "16 SH coefficients" : std::to_string(model.lobes) + " lobes";
  std::printf("fitted %s: %s model of %s, %zu %s features (%s, mean %.1f inputs per vertex), hold-out %s: %zu training "
              "(%zu clip frames), %zu held-out frames\n",
              bake_path.c_str(), model.kind_name(), what.c_str(), model.feature_count(),
              feature_encoding_name(model.feature_spec.encoding), model.joint_subsets.c_str(),
              rep.mean_features_per_vertex, model.holdout.c_str(), rep.trained.size(), rep.holdout.clip_training.size(),
              rep.holdout.heldout.size());
  if (model.is_pose_code())
    std::printf("  basis %d columns (%.4f of the training variance) %.1f s, code %s (%zu parameters, training error "
                "%.4f) %.1f s, lobe fits %.1f s -> %s, %.2f MB\n",
                model.code.outputs, rep.basis_captured, rep.basis_seconds, model.code.kind_name(),
                model.code.parameter_count(), rep.code_error, rep.code_seconds, rep.lobe_seconds, output.c_str(),
                sum.model_mb);
  else
    std::printf("  lobe fits %.2f s, linear model %.2f s (ridge %.3g x trace/j by %d-fold CV) -> %s, %.2f MB\n",
                rep.lobe_seconds, rep.model_seconds, rep.ridge_relative, s.cv_folds, output.c_str(), sum.model_mb);
  if (rep.holdout.heldout.empty()) return;
  if (model.target == ModelTarget::lobes)
    std::printf("  held-out visibility error %.4f +- %.4f (per-frame lobe fit alone: %.4f); variance share left "
                "%.3f (vs lobe fits), %.3f (vs baked SH)\n",
                sum.heldout_error.mean, sum.heldout_error.std, sum.lobe_fit_error.mean, sum.variance_share,
                sum.variance_share_total);
  else
    std::printf("  held-out visibility error %.4f +- %.4f; variance share left %.3f (vs baked SH)\n",
                sum.heldout_error.mean, sum.heldout_error.std, sum.variance_share_total);
}

}  // namespace

FitSummary run_fit(const std::string& bake_path, const FitSettings& settings, int threads, const std::string& output,
                   bool quiet) {
  const int hw = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads > 0 ? threads : hw);
  check_output_file(output);  // before the fit, not after it
  FitSettings s = settings;
  s.progress = !quiet && interactive_terminal();
  Bake loaded = load_bake(bake_path);
  if (!s.synthetic_poses) loaded = without_synthetic_poses(loaded);  // nothing of them is needed
  if (s.holdout.empty())  // the hold-out the bake drew its synthetic poses under (v3), else the default
    s.holdout = loaded.settings.holdout.empty() ? kDefaultHoldout : loaded.settings.holdout;
  // The linear model reads the bake's features (before the perturb:S poses get theirs); the
  // pose code computes its own from the stored poses.
  if (s.features && s.model == ModelKind::linear) encode_bake_features(loaded, *s.features);
  const Bake bake = with_holdout_poses(loaded, s.holdout, s.progress);  // perturb:S poses
  FitReport rep;
  const PoseModel model = fit_model(bake, s, &rep);
  const std::uint64_t model_bytes = save_model(output, model);
  if (!rep.warning.empty()) std::fprintf(stderr, "zhskin: warning: %s\n", rep.warning.c_str());

  FitSummary sum;
  sum.seconds = model.fit_seconds;
  sum.model_mb = double(model_bytes) / 1e6;
  const std::size_t nv = bake.vertex_count();
  const auto& held = rep.holdout.heldout;
  const auto& clip_train = rep.holdout.clip_training;  // the share's mean: over the clip training frames
  if (!held.empty()) {
    const std::vector<float> predicted = model_sh(model, bake, held);
    sum.heldout_error = visibility_error(predicted, bake.visibility, nv, held);
    sum.variance_share_total = variance_share(predicted, bake.visibility, nv, held, clip_train);
    sum.variance_share = sum.variance_share_total;
    if (model.target == ModelTarget::lobes) {  // also against what lobes can do: the per-frame fits
      std::vector<std::uint32_t> all(bake.frame_count());
      std::iota(all.begin(), all.end(), 0u);
      const std::vector<float> lobe_ref = lobe_params_to_sh(rep.lobes.params, nv, s.lobes, s.encoding, all);
      sum.variance_share = variance_share(predicted, lobe_ref, nv, held, clip_train);
      sum.lobe_fit_error = visibility_error(select_frames(lobe_ref, nv, held), bake.visibility, nv, held);
    }
  }
  if (!quiet) print_fit(bake_path, output, s, model, rep, sum);
  return sum;
}

}  // namespace zhskin::cli

namespace {

ZHSKIN_COMMAND([](CLI::App& app) {
  auto* cmd = app.add_subcommand("fit", "Fit the pose model over a bake: the pose code model (default) or the paper's linear one");
  struct Args {
    std::string bake, output, features, encoding = "band1", joints = zhskin::joint_subsets_name(zhskin::FitSettings{}.subsets);
    std::string ridge = zhskin::FitSettings{}.ridge_per_vertex ? "vertex" : "group";
    zhskin::FitSettings settings = zhskin::shipped_fit_settings();
    std::string holdout;  // empty: the bake's
    // The text forms of the shipped settings' choices (the options override them).
    std::string model = zhskin::model_kind_name(settings.model), targets, code = "mlp", hidden = "256,256",
                storage = zhskin::coefficient_storage_name(settings.storage);
    int threads = 0;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("BAKE", a->bake, "Bake file from `zhskin bake`")->required();
  cmd->add_option("-o,--output", a->output, "Model file to write")->required();
  cmd->add_option("--model", a->model,
                  "pose-code (mean + U g(x), g a small MLP or kernel ridge: docs/generalisation.md) or linear (the paper)")
      ->capture_default_str()
      ->check(CLI::IsMember({"pose-code", "linear"}));
  cmd->add_option("--targets", a->targets, "What the model predicts per vertex: sh (16 coefficients) or lobes "
                                           "(default: sh for pose-code, lobes for linear)")
      ->check(CLI::IsMember({"sh", "lobes"}));
  cmd->add_option("--code", a->code, "pose-code: g is an mlp or kernel ridge")
      ->capture_default_str()
      ->check(CLI::IsMember({"mlp", "kernel"}));
  cmd->add_option("--basis", a->settings.basis, "pose-code: K, the basis columns (code values)")
      ->capture_default_str()
      ->check(CLI::Range(1, 4096));
  cmd->add_option("--hidden", a->hidden, "pose-code MLP: hidden layer widths, comma-separated")->capture_default_str();
  cmd->add_option("--steps", a->settings.mlp.steps, "pose-code MLP: Adam steps")->capture_default_str()->check(CLI::Range(1, 10000000));
  cmd->add_option("--batch", a->settings.mlp.batch, "pose-code MLP: minibatch rows")->capture_default_str()->check(CLI::Range(1, 1000000));
  cmd->add_option("--learning-rate", a->settings.mlp.learning_rate, "pose-code MLP: Adam's initial step")
      ->capture_default_str()
      ->check(CLI::Range(1e-8, 1.0));
  cmd->add_option("--centres", a->settings.kernel.centres, "pose-code kernel: centres M")->capture_default_str()->check(CLI::Range(1, 100000));
  cmd->add_option("--seed", a->settings.mlp.seed, "pose-code: seed of the basis and the code's training")->capture_default_str();
  cmd->add_option("--refine-basis", a->settings.refine_basis,
                  "pose-code: re-solve the basis and mean for the trained code's values (true/false)")
      ->capture_default_str();
  cmd->add_option("--synthetic", a->settings.synthetic_poses,
                  "Train on the bake's synthetic poses too (true), or on its clip frames only (false)")
      ->capture_default_str();
  cmd->add_option("--storage", a->storage,
                  "Coefficients in the model file: i8 (int8 with a scale per vertex and row, about a quarter of "
                  "f32), f16 (half) or f32 (docs/runtime.md)")
      ->capture_default_str()
      ->check(CLI::IsMember({"i8", "f16", "f32"}));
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
                  "default: geometric for pose-code, the bake's (axis-angle) for linear");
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
    else if (a->model == "linear") a->settings.features.reset();  // the bake's own
    a->settings.ridge_per_vertex = a->ridge == "vertex";
    a->settings.holdout = a->holdout;
    a->settings.model = zhskin::parse_model_kind(a->model);
    a->settings.storage = zhskin::parse_coefficient_storage(a->storage);
    const bool code = a->settings.model == zhskin::ModelKind::pose_code;
    a->settings.target = (a->targets.empty() ? code : a->targets == "sh") ? zhskin::ModelTarget::sh : zhskin::ModelTarget::lobes;
    a->settings.code = a->code == "kernel" ? zhskin::PoseCode::Kind::kernel : zhskin::PoseCode::Kind::mlp;
    a->settings.kernel.seed = a->settings.mlp.seed;
    a->settings.mlp.hidden = zhskin::cli::parse_widths(a->hidden);
    zhskin::cli::run_fit(a->bake, a->settings, a->threads, a->output, false);
  });
});

}  // namespace
