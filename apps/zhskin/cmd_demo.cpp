// zhskin demo: the main job on the default character, every output under --out.
// Stages: character info -> lighting (SH projection and its picture) -> bake -> ambient
// picture -> fit -> evaluation against ray-traced ground truth.
// A stage whose inputs and settings did not change since the last run is reused (a
// `.key` file beside each output holds the hash of what produced it).
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "command.hpp"
#include "stages.hpp"
#include "zhskin/bake.hpp"
#include "zhskin/character_import.hpp"
#include "zhskin/error.hpp"
#include "zhskin/io.hpp"

namespace {

namespace fs = std::filesystem;
const char* kDefaultCharacter = "/usr/share/assimp/models/X/BCN_Epileptic.X";
const char* kDefaultEnv = "/usr/share/blender/datafiles/studiolights/world/forest.exr";

std::string hex(std::uint64_t v) {
  char b[17];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(v));
  return b;
}

std::uint64_t file_hash(const std::string& path) {
  const auto bytes = zhskin::read_file(path);
  return zhskin::fnv1a64(bytes.data(), bytes.size());
}

// True when `output` exists and its key file holds `key`.
bool up_to_date(const std::string& output, const std::string& key) {
  std::ifstream in(output + ".key");
  std::string k;
  return fs::exists(output) && std::getline(in, k) && k == key;
}
void mark_done(const std::string& output, const std::string& key) {
  const std::vector<std::uint8_t> bytes(key.begin(), key.end());
  zhskin::write_file_atomic(output + ".key", bytes);
}

struct DemoOptions {
  std::string out = "out/demo", character = kDefaultCharacter, env = kDefaultEnv;
  std::vector<std::string> animations;
  int frames = 120, rays = 1024, lobes = 2;
  std::string holdout = "blocks:20";
  int eval_rays = 512, eval_frames = 6;
};

void run_demo(const DemoOptions& o) {
  using namespace zhskin;
  using namespace zhskin::cli;
  const auto t0 = std::chrono::steady_clock::now();
  std::error_code ec;
  fs::create_directories(o.out, ec);
  if (ec) fail(o.out, "cannot create the output directory: " + ec.message());
  const std::string stem = fs::path(o.character).stem().string();
  std::printf("== zhskin demo: %s under %s, outputs in %s\n\n", o.character.c_str(), o.env.c_str(), o.out.c_str());

  std::printf("== 1/6 character: %s\n", o.character.c_str());
  run_info(o.character);

  std::printf("\n== 2/6 lighting: %s\n", o.env.c_str());
  run_light(o.env, o.out + "/lighting_sh.png", 512);

  std::printf("\n== 3/6 bake\n");
  BakeSettings bs;
  bs.animations = o.animations;
  bs.frames = o.frames;
  bs.rays = o.rays;
  const std::string bake_path = o.out + "/" + stem + ".zhbake";
  std::ostringstream bake_key;
  bake_key << "bake " << hex(file_hash(o.character)) << " frames " << bs.frames << " rays " << bs.rays << " seed "
           << bs.seed << " offset " << bs.offset_fraction;
  for (const auto& a : bs.animations) bake_key << " anim " << a;
  BakeSummary bake{};
  bool bake_reused = up_to_date(bake_path, bake_key.str());
  if (bake_reused) {
    std::printf("reused %s (its character and settings did not change)\n", bake_path.c_str());
  } else {
    bake = run_bake(o.character, bs, 0, false, bake_path, false);
    mark_done(bake_path, bake_key.str());
  }

  std::printf("\n== 4/6 ambient-visibility picture\n");
  run_ambient(bake_path, o.out + "/bake_ambient.png", {}, 400, 0);

  std::printf("\n== 5/6 fit\n");
  FitSettings fs_;
  fs_.lobes = o.lobes;
  fs_.holdout = o.holdout;
  const std::string model_path = o.out + "/" + stem + ".zhmodel";
  const std::string fit_key = "fit " + hex(file_hash(bake_path)) + " lobes " + std::to_string(o.lobes) + " holdout " +
                              o.holdout;
  // The fit is cheap; it is rerun whenever its inputs changed, and re-evaluated either way.
  const bool fit_reused = up_to_date(model_path, fit_key);
  const FitSummary fit = run_fit(bake_path, fs_, 0, model_path, false);
  if (!fit_reused) mark_done(model_path, fit_key);

  std::printf("\n== 6/6 evaluation against ray-traced ground truth (held-out frames)\n");
  const EvalSummary eval = run_eval(model_path, bake_path, o.env, o.out + "/eval.json", o.out + "/plots", o.eval_rays,
                                    o.eval_frames, 0, true);
  std::printf("%s", eval.table.c_str());

  const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("\n== summary (%.1f s)\n", total);
  std::printf("  files:           %s/{lighting_sh.png, bake_ambient.png, %s.zhbake, %s.zhmodel, eval.json, plots/}\n",
              o.out.c_str(), stem.c_str(), stem.c_str());
  if (bake_reused)
    std::printf("  bake:            reused (delete %s to redo it)\n", bake_path.c_str());
  else
    std::printf("  bake:            %zu frames x %zu vertices in %.1f s (%.1f M rays/s)   paper: 1-10 hours\n",
                bake.frames, bake.vertices, bake.seconds, bake.rays_per_second / 1e6);
  std::printf("  fit:             %.1f s                                           paper: < 5 minutes\n", fit.seconds);
  std::printf("  model:           %.2f MB (%d lobes)                               paper: 4.6-11.2 MB\n", fit.model_mb,
              o.lobes);
  std::printf("  held-out error:  %.4f +- %.4f (visibility, %s); variance share left %.3f\n", fit.heldout_error.mean,
              fit.heldout_error.std, o.holdout.c_str(), fit.variance_share_total);
}

ZHSKIN_COMMAND([](CLI::App& app) {
  auto* cmd = app.add_subcommand("demo", "Run the main job (bake, fit, pictures) on a character; outputs under --out");
  auto o = std::make_shared<DemoOptions>();
  cmd->add_option("--out", o->out, "Output directory")->capture_default_str();
  cmd->add_option("--character", o->character, "Character file (any assimp-readable skinned mesh)")->capture_default_str();
  cmd->add_option("--animation", o->animations, "Clip(s) to use (default: all)");
  cmd->add_option("--env", o->env, "Environment map (.exr or .hdr)")->capture_default_str();
  cmd->add_option("--frames", o->frames, "Frames per animation")->capture_default_str();
  cmd->add_option("--rays", o->rays, "Rays per vertex")->capture_default_str();
  cmd->add_option("--lobes", o->lobes, "ZH lobes")->capture_default_str();
  cmd->add_option("--holdout", o->holdout, "Hold-out spec of the fit")->capture_default_str();
  cmd->add_option("--eval-rays", o->eval_rays, "Ground-truth rays per vertex and kernel")->capture_default_str();
  cmd->add_option("--eval-frames", o->eval_frames, "Held-out frames with ray-traced ground truth")->capture_default_str();
  cmd->callback([o] { run_demo(*o); });
});

}  // namespace
