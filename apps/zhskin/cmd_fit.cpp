// zhskin fit BAKE -o MODEL: per-frame ZH lobes, then the linear pose model.

#include <cstdio>
#include <memory>
#include <sstream>

#include "command.hpp"
#include "stages.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/output_file.hpp"
#include "zhskin/offline/pipeline.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/runtime/threads.hpp"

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
                sum.held_out.error.mean, sum.held_out.error.std, sum.held_out.lobe_fit_error.mean,
                sum.held_out.variance_share, sum.held_out.variance_share_total);
  else
    std::printf("  held-out visibility error %.4f +- %.4f; variance share left %.3f (vs baked SH)\n",
                sum.held_out.error.mean, sum.held_out.error.std, sum.held_out.variance_share_total);
}

}  // namespace

FitSummary run_fit(const std::string& bake_path, const FitSettings& settings, int threads, const std::string& output,
                   bool quiet) {
  const ThreadLimit limit(threads);
  check_output_file(output);  // before the fit, not after it
  FitSettings s = settings;
  s.progress = !quiet && interactive_terminal();
  const FitResult fit = fit_bake(load_bake(bake_path), s);  // zhskin/offline/pipeline.hpp
  const std::uint64_t model_bytes = save_model(output, fit.model);
  if (!fit.report.warning.empty()) std::fprintf(stderr, "zhskin: warning: %s\n", fit.report.warning.c_str());
  FitSummary sum;
  sum.seconds = fit.model.fit_seconds;
  sum.model_mb = double(model_bytes) / 1e6;
  sum.held_out = fit.held_out;
  if (!quiet) print_fit(bake_path, output, fit.settings, fit.model, fit.report, sum);
  return sum;
}

}  // namespace zhskin::cli

namespace {

// "(default: V)" from the pose code's settings (and the linear model's, where they differ).
template <class T>
std::string dflt(const T& shipped, const T& paper) {
  std::ostringstream o;
  o << std::boolalpha << " (default: " << shipped;
  if (!(paper == shipped)) o << "; linear: " << paper;
  o << ")";
  return o.str();
}

ZHSKIN_COMMAND([](CLI::App& app) {
  auto* cmd = app.add_subcommand("fit", "Fit the pose model over a bake: the pose code model (default) or the paper's linear one");
  struct Args {
    std::string bake, output, hidden;
    zhskin::FitOptions options;  // unset: the model kind's defaults (zhskin/offline/fit_settings.hpp)
    int threads = 0;
  };
  auto a = std::make_shared<Args>();
  auto& o = a->options;
  const zhskin::FitSettings S = zhskin::shipped_fit_settings(), P = zhskin::paper_fit_settings();
  const auto storage = [](const zhskin::FitSettings& s) { return std::string(zhskin::coefficient_storage_name(s.storage)); };
  const auto features = [](const zhskin::FitSettings& s) {
    return std::string(s.features ? zhskin::feature_encoding_name(*s.features) : "the bake's");
  };
  cmd->add_option("BAKE", a->bake, "Bake file from `zhskin bake`")->required();
  cmd->add_option("-o,--output", a->output, "Model file to write")->required();
  cmd->add_option("--model", o.model,
                  "pose-code (mean + U g(x), g a small MLP or kernel ridge: docs/generalisation.md) or linear (the "
                  "paper's model); the other options default to its settings")
      ->capture_default_str();
  cmd->add_option("--targets", o.targets, "What the model predicts per vertex: sh (16 coefficients) or lobes" +
                                              dflt<std::string>("sh", "lobes"));
  cmd->add_option("--code", o.code, "pose-code: g is an mlp or kernel ridge (default: mlp)");
  cmd->add_option("--basis", o.basis, "pose-code: K, the basis columns (code values)" + dflt(S.basis, S.basis));
  cmd->add_option("--hidden", a->hidden, "pose-code MLP: hidden layer widths, comma-separated (default: 256,256)");
  cmd->add_option("--steps", o.steps, "pose-code MLP: Adam steps" + dflt(S.mlp.steps, S.mlp.steps));
  cmd->add_option("--batch", o.batch, "pose-code MLP: minibatch rows" + dflt(S.mlp.batch, S.mlp.batch));
  cmd->add_option("--learning-rate", o.learning_rate, "pose-code MLP: Adam's initial step" + dflt(S.mlp.learning_rate, S.mlp.learning_rate));
  cmd->add_option("--centres", o.centres, "pose-code kernel: centres M" + dflt(S.kernel.centres, S.kernel.centres));
  cmd->add_option("--seed", o.seed, "pose-code: seed of the basis and the code's training" + dflt(S.mlp.seed, S.mlp.seed));
  cmd->add_option("--refine-basis", o.refine_basis,
                  "pose-code: re-solve the basis and mean for the trained code's values (true/false)" +
                      dflt(S.refine_basis, P.refine_basis));
  cmd->add_option("--synthetic", o.synthetic,
                  "Train on the bake's synthetic poses too (true), or on its clip frames only (false)" +
                      dflt(S.synthetic_poses, P.synthetic_poses));
  cmd->add_option("--storage", o.storage,
                  "Coefficients in the model file: i8 (int8 with a scale per vertex and row, about a quarter of "
                  "f32), f16 (half) or f32 (docs/runtime.md)" + dflt(storage(S), storage(P)));
  cmd->add_option("--lobes", o.lobes, "ZH lobes per vertex (1..3)" + dflt(S.lobes, P.lobes));
  cmd->add_option("--holdout", o.holdout,
                  "blocks:N | half | animation:NAME | every:K | perturb:S | none (default: the bake's own, "
                  "from zhskin bake --holdout)");
  cmd->add_option("--joints", o.joints,
                  "Per-vertex feature sets: global (the paper), chain (kinematic neighbourhood) or select "
                  "(forward selection by CV)" + dflt<std::string>(zhskin::joint_subsets_name(S.subsets), zhskin::joint_subsets_name(P.subsets)));
  cmd->add_option("--max-joints", o.max_joints, "select: at most this many joints per vertex" + dflt(S.max_joints, P.max_joints));
  cmd->add_option("--min-gain", o.min_gain, "select: add a joint only if it lowers the CV error by this share" +
                                                dflt(S.min_gain, P.min_gain));
  cmd->add_option("--clamp", o.clamp, "Clamp features into the training poses' range at runtime (true/false)" +
                                          dflt(S.clamp_features, P.clamp_features));
  cmd->add_option("--ridge", o.ridge, "Ridge weight by CV per vertex or per group of vertices sharing a feature set" +
                                          dflt<std::string>(S.ridge_per_vertex ? "vertex" : "group", P.ridge_per_vertex ? "vertex" : "group"));
  cmd->add_option("--features", o.features,
                  "Pose features: axis-angle, quaternion, matrix, geometric (docs/generalisation.md)" +
                      dflt(features(S), features(P)));
  cmd->add_option("--refine-sh", o.refine_sh,
                  "Levenberg-Marquardt iterations per vertex on the SH error of the synthesised lobes after the "
                  "ridge (0: off; docs/generalisation.md)" + dflt(S.sh_refine_iterations, P.sh_refine_iterations));
  cmd->add_option("--refine-lambda", o.refine_lambda,
                  "--refine-sh ridge weight, relative to the CV ridge weight in parameter space" +
                      dflt(S.sh_refine_lambda_scale, P.sh_refine_lambda_scale));
  cmd->add_option("--encoding", o.encoding, "Lobe axis encoding: xy (a_z >= 0), xyz, band1 (default: band1)");
  cmd->add_option("--lobe-ridge", o.lobe_ridge, "Ridge on the g of each per-frame lobe fit" + dflt(S.lobe_ridge, P.lobe_ridge));
  cmd->add_option("--folds", o.folds, "Cross-validation folds for the ridge weight" + dflt(S.cv_folds, P.cv_folds));
  cmd->add_option("--threads", a->threads, "Threads (0: all cores)")->capture_default_str();
  cmd->callback([a] {
    if (!a->hidden.empty()) a->options.hidden = zhskin::cli::parse_widths(a->hidden);
    zhskin::cli::run_fit(a->bake, zhskin::fit_settings_from(a->options), a->threads, a->output, false);
  });
});

}  // namespace
