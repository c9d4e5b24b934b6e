// zhskin eval MODEL --bake BAKE: every method against the bake and ray-traced ground truth.

#include <cstdio>
#include <memory>
#include <optional>

#include "command.hpp"
#include "stages.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/pipeline.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/threads.hpp"

namespace zhskin::cli {

EvalSummary run_eval(const std::string& model_path, const std::string& bake_path, const std::string& env_path,
                     const std::string& json_path, const std::string& plots_dir, const EvalSettings& settings,
                     int threads, bool quiet, const ShadingModesSettings& modes) {
  const ThreadLimit limit(threads);
  if (!json_path.empty()) check_output_file(json_path);
  if (!plots_dir.empty()) prepare_output_directory(plots_dir);
  const std::string env_file = env_path.empty() ? std::string(kDefaultEnvironmentMap) : env_path;
  const EnvironmentMap env = load_environment(env_file);  // fails first: cheap
  const PoseModel model = load_model(model_path);
  EvalSettings s = settings;
  s.progress = !quiet && interactive_terminal();
  // zhskin/offline/pipeline.hpp: evaluation_view, evaluate, the shading modes.
  const EvalResult result = evaluate_model(model, double(model_file_bytes(model_path)) / 1e6, load_bake(bake_path), env, s, modes);
  const EvalReport& rep = result.report;
  EvalSummary sum;
  sum.table = eval_table(rep);
  if (result.modes) sum.table += "\nShading modes (docs/lighting.md):\n" + shading_modes_table(*result.modes);
  sum.model_mb = rep.model_mb;
  sum.seconds = rep.seconds;
  if (!json_path.empty()) write_file_atomic(json_path, std::vector<std::uint8_t>(result.json.begin(), result.json.end()));
  std::vector<std::string> plots;
  if (!plots_dir.empty()) plots = write_eval_plots(rep, plots_dir);
  if (!quiet) {
    std::printf("eval %s on %s (%s, %zu vertices): hold-out %s, %zu training / %zu held-out frames; ground truth at "
                "%zu held-out frames, %d rays per vertex and kernel, env %s\n",
                model_path.c_str(), bake_path.c_str(), rep.character.c_str(), rep.vertices, rep.holdout.c_str(),
                rep.training.size(), rep.heldout.size(), rep.shading_frames.size(), rep.rays, env_file.c_str());
    std::printf("model %.2f MB, fitted in %.1f s; eval %.1f s (ground truth %.1f s)\n\n%s", rep.model_mb,
                rep.fit_seconds, rep.seconds, rep.truth_seconds, sum.table.c_str());
    if (!json_path.empty()) std::printf("wrote %s\n", json_path.c_str());
    for (const auto& p : plots) std::printf("wrote %s\n", p.c_str());
  }
  return sum;
}

}  // namespace zhskin::cli

namespace {
ZHSKIN_COMMAND([](CLI::App& app) {
  auto* cmd = app.add_subcommand("eval", "Evaluate a model: visibility and shading error against ray-traced ground truth");
  struct Args {
    std::string model, bake, env, json, plots;
    int rays = 256, frames = 6, threads = 0;
    std::vector<std::string> modes = {std::string(zhskin::kBlenderWorldDir) + "forest.exr", std::string(zhskin::kBlenderWorldDir) + "city.exr"};
    int mode_lights = 1, mode_pieces = 16;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("MODEL", a->model, "Model file from `zhskin fit`")->required();
  cmd->add_option("--bake", a->bake, "The bake the model was fitted on")->required();
  cmd->add_option("--env", a->env, "Environment map (.exr/.hdr; default Blender's forest.exr)");
  cmd->add_option("--json", a->json, "Write the results as JSON (docs/formats.md, Eval JSON)");
  cmd->add_option("--plots", a->plots, "Write figure 3 and 5 PNGs into this folder (gnuplot)");
  cmd->add_option("--rays", a->rays, "Ground-truth rays per vertex and kernel")->capture_default_str();
  cmd->add_option("--frames", a->frames, "At most this many held-out frames get ground truth")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  cmd->add_option("--threads", a->threads, "Threads (0: all cores)")->capture_default_str();
  cmd->add_option("--modes", a->modes, "Maps for the shading modes sh, lights, hybrid ('none': skip; docs/lighting.md)")
      ->capture_default_str();
  cmd->add_option("--mode-lights", a->mode_lights, "Lights per map for the shading modes")
      ->capture_default_str()
      ->check(CLI::Range(0, 16));
  cmd->add_option("--mode-pieces", a->mode_pieces, "Pieces per light for the shading modes (1: a delta)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  cmd->callback([a] {
    zhskin::ShadingModesSettings modes;
    if (!(a->modes.size() == 1 && a->modes[0] == "none")) modes.maps = a->modes;
    modes.lights.lights = a->mode_lights;
    modes.lights.max_samples = a->mode_pieces;
    zhskin::EvalSettings settings;
    settings.rays = a->rays;
    settings.shading_frames = a->frames;
    zhskin::cli::run_eval(a->model, a->bake, a->env, a->json, a->plots, settings, a->threads, false, modes);
  });
});
}  // namespace
