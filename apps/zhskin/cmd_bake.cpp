// zhskin bake FILE -o OUT: ray-cast SH visibility over a character's animation frames.

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <thread>

#include "bake_distributed.hpp"
#include "command.hpp"
#include "stages.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/offline/import.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/output_file.hpp"
#include "zhskin/runtime/sub_clip.hpp"
#include "zhskin/runtime/threads.hpp"

namespace zhskin::cli {

BakeSummary run_bake(const std::string& input, const BakeSettings& settings_in, int threads, bool resume,
                     const std::string& output, bool quiet, const std::vector<std::string>& clips) {
  const auto t0 = std::chrono::steady_clock::now();
  // The outputs before any work: a bake that runs to its end and cannot write is a bake lost.
  check_output_file(output);
  const bool to_file = !writes_through(output);  // -o /dev/null, a FIFO: no checkpoint beside it
  if (resume && !to_file) fail(ErrorKind::bad_argument, output, "--resume needs a file output (its checkpoint goes beside it)");
  Character character = load_any_character(input);
  add_sub_clips(character, clips);
  BakeSettings settings = settings_in;
  if (settings.animations.empty()) settings.animations = sub_clip_names(clips);  // not their source again
  const ThreadLimit limit(threads);
  BakeRun run;
  if (to_file) run.checkpoint = output + ".partial";
  run.resume = resume;
  run.progress = !quiet && interactive_terminal();
  BakeResult result = bake_visibility(character, settings, run);
  if (!result.warning.empty()) std::fprintf(stderr, "zhskin: warning: %s\n", result.warning.c_str());
  save_bake(output, result.bake);
  std::error_code ec;
  if (!run.checkpoint.empty()) std::filesystem::remove(run.checkpoint, ec);

  BakeSummary sum;
  sum.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  sum.frames = result.bake.frame_count();
  sum.vertices = result.bake.vertex_count();
  sum.resumed_frames = result.resumed_frames;
  double traced = 0;  // rays traced by this run (half of each frame's directions)
  for (std::size_t f = sum.resumed_frames; f < sum.frames; ++f)
    traced += double(sum.vertices) * (result.bake.settings.rays_for(result.bake.frames[f]) / 2);
  sum.rays_per_second = sum.seconds > 0 ? traced / sum.seconds : 0;
  if (!quiet) {
    const BakeSettings& bs = result.bake.settings;
    std::printf("baked %s: %zu frames (%zu resumed; synthetic poses %s at %d rays, from hold-out %s's training "
                "frames) x %zu vertices, %d rays (%d traced) per vertex, %zu moving joints\n",
                input.c_str(), sum.frames, sum.resumed_frames, bs.augment.spec().c_str(),
                bs.augment_rays > 0 ? bs.augment_rays : bs.rays, bs.holdout.c_str(), sum.vertices, bs.rays,
                bs.rays / 2, result.bake.feature_spec.joints.size());
    std::printf("  %.2f s, %.1f M rays/s on %d threads -> %s\n", sum.seconds, sum.rays_per_second / 1e6,
                limit.threads(), output.c_str());
  }
  return sum;
}

}  // namespace zhskin::cli

namespace {

ZHSKIN_COMMAND([](CLI::App& app) {
  auto* cmd = app.add_subcommand("bake", "Ray-cast per-vertex SH visibility over animation frames");
  struct Args {
    std::string input, output;
    zhskin::BakeSettings settings = zhskin::shipped_bake_settings();
    std::string augment = zhskin::kDefaultBakeAugment;
    std::vector<std::string> clips;
    int threads = 0;
    bool resume = false;
  };
  auto a = std::make_shared<Args>();
  // FILE and -o are required unless --batch (checked by run_distributed_bake).
  cmd->add_option("FILE", a->input, "Character: any assimp-readable skinned mesh, or a zhskin character file");
  cmd->add_option("-o,--output", a->output, "Bake file to write");
  cmd->add_option("--animation", a->settings.animations, "Clip to bake (exact name as `zhskin info` prints; repeatable; default: all)");
  cmd->add_option("--frames", a->settings.frames, "Frames per animation, t_k = k*duration/N")->capture_default_str();
  cmd->add_option("--rays", a->settings.rays, "Directions over the whole sphere per vertex (half are traced)")
      ->capture_default_str();
  cmd->add_option("--threads", a->threads, "Threads (0: all cores)")->capture_default_str();
  cmd->add_option("--seed", a->settings.seed, "Seed of the per-vertex direction twist")->capture_default_str();
  cmd->add_option("--offset", a->settings.offset_fraction, "Ray origin offset along n, x bounding-box diagonal")
      ->capture_default_str();
  cmd->add_option("--augment", a->augment,
                  "Synthetic training poses: none, or a comma list of shuffle:N, box:N, perturb:N[:S], blend:N, "
                  "mix:N[:E] (docs/bake.md)")
      ->capture_default_str();
  cmd->add_option("--augment-rays", a->settings.augment_rays,
                  "Directions per vertex for the synthetic poses (0: as --rays)")
      ->capture_default_str();
  cmd->add_option("--holdout", a->settings.holdout,
                  "Draw the synthetic poses from this hold-out's training frames only (blocks:N | half | "
                  "animation:NAME | every:K | perturb:S | none); zhskin fit then uses it")
      ->capture_default_str();
  cmd->add_flag("--resume", a->resume, "Continue a stopped bake from OUTPUT.partial (same settings only)");
  cmd->add_option("--clip", a->clips, "Named sub-clip NAME=CLIP:START-END (seconds, or ticks with a t suffix); "
                                      "repeatable; without --animation only the sub-clips are baked")
      ->allow_extra_args(false);
  auto distributed = zhskin::cli::add_distributed_bake_options(cmd);
  cmd->callback([a, distributed] {
    a->settings.augment = zhskin::parse_bake_augment(a->augment);
    if (!a->clips.empty() && (distributed->mpi || !distributed->batch.empty()))
      throw zhskin::Error("bake: --clip works on a plain bake, not with --mpi or --batch");
    if (zhskin::cli::run_distributed_bake(*distributed, {a->input, a->output, a->settings, a->threads, a->resume}))
      return;
    zhskin::cli::run_bake(a->input, a->settings, a->threads, a->resume, a->output, false, a->clips);
  });
});

}  // namespace
