// zhskin demo: the main job on a character (default: X/BCN_Epileptic.X under Blender's
// forest.exr), every output under --out:
//   info -> lighting -> bake -> ambient picture -> fit -> eval against ray-traced truth ->
//   comparison images and an animation (when built with OpenGL) -> bench -> report.html.
// A stage whose inputs and settings did not change since the last run is reused and says so
// (a `.key` file beside each output holds the hash of what produced it, then the stage's
// figures as JSON for the summary).
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "command.hpp"
#include "demo_report.hpp"
#include "peak_memory.hpp"
#include "stages.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/holdout.hpp"

namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;
using zhskin::cli::DemoReport;
const char* kDefaultCharacter = "/usr/share/assimp/models/X/BCN_Epileptic.X";

std::string hex(std::uint64_t v) {
  char b[17];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(v));
  return b;
}

std::string file_hash(const std::string& path) {
  const auto bytes = zhskin::read_file(path);
  return hex(zhskin::fnv1a64(bytes.data(), bytes.size()));
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

struct DemoOptions {
  std::string out = "out/demo", character = kDefaultCharacter, env = zhskin::kDefaultEnvironmentMap;
  std::vector<std::string> animations, clips;
  int frames = 120, rays = 1024;
  std::string holdout = zhskin::kDefaultHoldout, augment = zhskin::kDefaultBakeAugment, model = "pose-code";
  int augment_rays = zhskin::kDefaultAugmentRays;
  int eval_rays = 512, eval_frames = 6;
  double bench_seconds = 0.3;
  int picture_rays = 512, animation_frames = 48, animation_rays = 256;
  bool pictures = true, bench = true;
};

// One reusable stage: `output` is up to date when it exists and its key file's first line
// is `key`; the second line holds the stage's figures (JSON) from the run that made it.
class Stages {
 public:
  explicit Stages(zhskin::cli::DemoReport& report) : report_(report) {}

  // Runs `work` (which returns the figures to remember) unless `output` is up to date.
  // Returns the figures, fresh or remembered.
  Json run(const std::string& name, const std::string& output, const std::string& stage_key,
           const std::function<Json()>& work) {
    // The file-format versions join every key: a newer zhskin redoes what an older one made
    // (the character's too: its version says how characters are imported).
    const std::string key = "v" + std::to_string(zhskin::kBakeVersion) + "." + std::to_string(zhskin::kModelVersion) +
                            "." + std::to_string(zhskin::kCharacterVersion) + " " + stage_key;
    std::ifstream in(output + ".key");
    std::string k, figures;
    if (fs::exists(output) && std::getline(in, k) && k == key) {
      std::getline(in, figures);
      std::printf("reused %s (its inputs and settings did not change)\n", output.c_str());
      report_.stages.push_back({name, "reused " + fs::path(output).filename().string()});
      reused_.push_back(name);
      return figures.empty() ? Json::object() : Json::parse(figures, nullptr, false);
    }
    const auto t0 = std::chrono::steady_clock::now();
    zhskin::cli::reset_peak_resident();
    Json j = work();
    const double s = seconds_since(t0);
    const double peak_gb = double(zhskin::cli::peak_resident_bytes()) / 1e9;
    j["stage_seconds"] = s;
    j["stage_peak_gb"] = peak_gb;
    std::printf("%s: %.1f s, peak resident %.2f GB\n", name.c_str(), s, peak_gb);
    const std::string text = key + "\n" + j.dump() + "\n";
    zhskin::write_file_atomic(output + ".key", std::vector<std::uint8_t>(text.begin(), text.end()));
    char b[64];
    std::snprintf(b, sizeof b, "ran in %.1f s, peak %.2f GB", s, peak_gb);
    report_.stages.push_back({name, b});
    return j;
  }
  const std::vector<std::string>& reused() const { return reused_; }

 private:
  zhskin::cli::DemoReport& report_;
  std::vector<std::string> reused_;
};

// A settings fingerprint as a stage key's word (each settings struct has its fingerprint()).
template <class Settings>
std::string key_of(const Settings& s) {
  char b[24];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(fingerprint(s)));  // found by ADL
  return b;
}

std::vector<std::string> pngs_starting(const std::string& dir, const std::string& prefix) {
  std::vector<std::string> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.path().extension() == ".png" && e.path().filename().string().rfind(prefix, 0) == 0)
      out.push_back(e.path().string());
  std::sort(out.begin(), out.end());
  return out;
}

// The files of one demo run and their hashes (the stage keys), filled stage by stage.
struct DemoFiles {
  std::string stem;  // the character file's
  std::string light_png, bake_path, bake_hash, ambient_png, model_path, paper_path, model_hash, paper_hash;
  std::string eval_path, bench_path;
  Json bake, fit, paper_fit;  // the stages' figures
};

// Stage 3: the bake, with the shipped settings and the demo's options.
Json bake_stage(const DemoOptions& o, Stages& stages, const std::string& bake_path) {
  using namespace zhskin;
  using namespace zhskin::cli;
  BakeSettings bs = shipped_bake_settings();
  bs.animations = o.animations;
  bs.frames = o.frames;
  bs.rays = o.rays;
  bs.augment = parse_bake_augment(o.augment);
  bs.augment_rays = o.augment_rays;
  bs.holdout = o.holdout;
  std::string bake_key = "bake " + file_hash(o.character) + " " + key_of(bs);
  for (const auto& c : o.clips) bake_key += " clip " + c;
  return stages.run("bake", bake_path, bake_key, [&] {
    const BakeSummary s = run_bake(o.character, bs, 0, false, bake_path, false, o.clips);
    return Json{{"seconds", s.seconds}, {"frames", s.frames}, {"vertices", s.vertices},
                {"mrays_per_second", s.rays_per_second / 1e6}};
  });
}

// Stage 5: the model and the paper's linear model beside it.
void fit_stages(const DemoOptions& o, Stages& stages, DemoFiles& f) {
  using namespace zhskin;
  using namespace zhskin::cli;
  const std::string &bake_path = f.bake_path, &bake_hash = f.bake_hash, &model_path = f.model_path,
                    &paper_path = f.paper_path;
  FitOptions model_options, paper_options;
  model_options.model = o.model, paper_options.model = "linear";
  model_options.holdout = paper_options.holdout = o.holdout;
  const FitSettings fs_ = fit_settings_from(model_options), paper_fs = fit_settings_from(paper_options);
  f.fit = stages.run("fit", model_path, "fit " + bake_hash + " " + key_of(fs_), [&] {
    const FitSummary s = run_fit(bake_path, fs_, 0, model_path, false);
    return Json{{"seconds", s.seconds}, {"model_mb", s.model_mb}};
  });
  f.paper_fit = stages.run("fit paper_linear", paper_path, "fit " + bake_hash + " " + key_of(paper_fs), [&] {
    const FitSummary s = run_fit(bake_path, paper_fs, 0, paper_path, false);
    return Json{{"seconds", s.seconds}, {"model_mb", s.model_mb}};
  });
}

// zhskin render's arguments for the demo's comparisons: the paper's linear model | zhskin |
// ray-traced truth under the demo's map, with brdf, along animation, into output.
zhskin::cli::RenderArgs comparison_args(const DemoOptions& o, const DemoFiles& files, const std::string& brdf,
                                        const std::string& animation, const std::string& output) {
  zhskin::cli::RenderArgs ra;
  ra.model = files.model_path;
  ra.baseline = files.paper_path;
  ra.env = o.env;
  ra.brdf = brdf;
  ra.animation = animation;
  ra.compare = true;
  ra.output = output;
  return ra;
}

// Stage 7: three of the held-out frames that eval traced (first, middle, last), three Phong
// exponents at each, translucency at the middle one; then the whole clip as a sequence.
void picture_stages(const DemoOptions& o, Stages& stages, DemoReport& report, const DemoFiles& files) {
  using namespace zhskin;
  using namespace zhskin::cli;
  const std::string &bake_path = files.bake_path, &eval_path = files.eval_path, &model_hash = files.model_hash,
                    &paper_hash = files.paper_hash;
  std::error_code ec;
  const auto eb = read_file(eval_path);
  const Json ej = Json::parse(eb.begin(), eb.end(), nullptr, false);
  std::vector<std::size_t> shown;
  if (!ej.is_discarded() && ej["shading_frames"].is_array() && !ej["shading_frames"].empty()) {
    const auto& sf = ej["shading_frames"];
    for (std::size_t i : {std::size_t(0), sf.size() / 2, sf.size() - 1})
      if (shown.empty() || shown.back() != sf[i].get<std::size_t>()) shown.push_back(sf[i].get<std::size_t>());
  }
  const Bake b = load_bake(bake_path);
  const std::string dir = o.out + "/compare";
  fs::create_directories(dir, ec);
  std::vector<std::pair<std::string, std::string>> jobs;  // brdf, frame label
  for (std::size_t k = 0; k < shown.size(); ++k) {
    const BakeFrame& f = b.frames.at(shown[k]);
    std::vector<std::string> brdfs = {"phong:2", "phong:16", "phong:128"};
    if (k == shown.size() / 2) brdfs.push_back("translucency:0.5");
    for (const auto& brdf : brdfs) {
      char name[160];
      std::snprintf(name, sizeof name, "%s/%s_frame%03zu.png", dir.c_str(),
                    brdf.substr(0, brdf.find(':')) == "phong" ? ("phong" + brdf.substr(6)).c_str() : "translucency",
                    shown[k]);
      const std::string png = name;
      const std::string caption = brdf + " at held-out frame " + std::to_string(shown[k]) + " (" +
                                  b.settings.animations.at(f.animation) + ", t = " + std::to_string(f.time).substr(0, 4) +
                                  " s): the paper's linear model | zhskin | ray-traced truth";
      RenderArgs ra = comparison_args(o, files, brdf, b.settings.animations.at(f.animation), png);
      ra.time = f.time;
      ra.rays = o.picture_rays;
      stages.run("picture " + fs::path(png).filename().string(), png,
                 "compare " + model_hash + " " + paper_hash + " " + file_hash(o.env) + " " + key_of(ra), [&] {
                   run_render(ra);
                   return Json::object();
                 });
      report.comparisons.push_back({png, caption});
    }
  }
  // Real-map lighting (docs/lighting.md): the hybrid mode beside the SH mode and the full-map
  // truth at the middle frame, Phong 32.
  if (!shown.empty()) {
    const std::size_t frame = shown[shown.size() / 2];
    const BakeFrame& f = b.frames.at(frame);
    char name[160];
    std::snprintf(name, sizeof name, "%s/hybrid_phong32_frame%03zu.png", dir.c_str(), frame);
    const std::string png = name;
    RenderArgs ra = comparison_args(o, files, "phong:32", b.settings.animations.at(f.animation), png);
    ra.baseline.clear();
    ra.mode = "hybrid";
    ra.time = f.time;
    ra.rays = o.picture_rays;
    stages.run("picture " + fs::path(png).filename().string(), png,
               "compare hybrid " + model_hash + " " + file_hash(o.env) + " " + key_of(ra), [&] {
                 run_render(ra);
                 return Json::object();
               });
    report.comparisons.push_back(
        {png, "phong:32 at held-out frame " + std::to_string(frame) +
                  " under the whole map: the SH mode | hybrid (1 light + the prefiltered residual) | ray-traced truth "
                  "lit by the full map"});
  }
  const std::string anim_dir = o.out + "/animation";
  // The clip that was baked (a sub-clip, say).
  RenderArgs ra = comparison_args(o, files, "phong:16", b.settings.animations.front(), anim_dir);
  ra.frames = o.animation_frames;
  ra.rays = o.animation_rays;
  ra.width = ra.height = 320;
  stages.run("animation", anim_dir + "/frame_0000.png",
             "animation " + model_hash + " " + paper_hash + " " + file_hash(o.env) + " " + key_of(ra), [&] {
               run_render(ra);
               return Json::object();
             });
  if (fs::exists(anim_dir + "/animation.mp4")) report.animation = anim_dir + "/animation.mp4";
}

// Stage 8: the bench of the model beside the paper's, into bench.json.
void bench_stage(const DemoOptions& o, Stages& stages, const DemoFiles& f) {
  using namespace zhskin;
  using namespace zhskin::cli;
  const std::string &bench_path = f.bench_path, &model_path = f.model_path, &paper_path = f.paper_path,
                    &model_hash = f.model_hash, &paper_hash = f.paper_hash;
  BenchArgs a;
  a.model = model_path;
  a.baseline = paper_path;
  a.json = bench_path;
  a.env = o.env;
  a.seconds = o.bench_seconds;
  stages.run("bench", bench_path, "bench " + model_hash + " " + paper_hash + " " + file_hash(o.env) + " " + key_of(a), [&] {
    run_bench(a);
    return Json::object();
  });
}

// report.html, from the stages' own outputs, fresh or reused; its path.
std::string write_report(const DemoOptions& o, DemoReport& report, const DemoFiles& f, const Json& eval) {
  using namespace zhskin;
  using namespace zhskin::cli;
  const std::string &eval_path = f.eval_path, &bench_path = f.bench_path, &ambient_png = f.ambient_png,
                    &light_png = f.light_png;
  const Json &bake = f.bake, &fit = f.fit;
  report.settings = {{"character", o.character},
                     {"environment", o.env},
                     {"animations", o.animations.empty() ? std::string(o.clips.empty() ? "all" : "the --clip sub-clips") : o.animations.front()},
                     {"bake", std::to_string(o.frames) + " frames per clip x " + std::to_string(o.rays) + " rays, synthetic poses " +
                                  o.augment + " x " + std::to_string(o.augment_rays) + " rays"},
                     {"fit", o.model + " model, hold-out " + o.holdout + "; beside it the paper's linear 2-lobe model on the clip frames"},
                     {"ground truth", std::to_string(o.eval_frames) + " held-out frames x " +
                                          std::to_string(o.eval_rays) + " rays per vertex and kernel"}};
  report.bake_seconds = bake.value("seconds", -1.0);
  report.bake_mrays_per_second = bake.value("mrays_per_second", -1.0);
  report.fit_seconds = fit.value("seconds", -1.0);
  report.model_mb = eval.value("model_mb", -1.0);
  report.eval_json = eval_path;
  if (o.bench) report.bench_json = bench_path;
  for (const auto& p : pngs_starting(o.out + "/plots", "fig3_")) report.figures.push_back({p, "Figure 3, redrawn"});
  for (const auto& p : pngs_starting(o.out + "/plots", "fig5_")) report.figures.push_back({p, "Figure 5, redrawn"});
  report.figures.push_back({ambient_png, "Baked ambient visibility at three frames (ray-cast with Embree)"});
  report.figures.push_back({light_png, "The environment map and its order-4 SH projection"});
  const std::string report_path = o.out + "/report.html";
  write_demo_report(report_path, report);
  return report_path;
}

// The summary: what was made, what was reused, and the figures beside the paper's.
void print_summary(const DemoOptions& o, const Stages& stages, const DemoReport& report, const DemoFiles& f,
                   const Json& eval, const std::string& report_path, double seconds) {
  using namespace zhskin;
  using namespace zhskin::cli;
  const std::string& stem = f.stem;
  const std::string& bench_path = f.bench_path;
  const Json &bake = f.bake, &paper_fit = f.paper_fit;
  const Json& zhc = eval["methods"]["model"];
  std::printf("\n== summary (%.1f s)\n", seconds);
  std::printf("  report:          %s\n", report_path.c_str());
  std::printf("  files:           %s/{%s.zhbake, %s.zhmodel, eval.json, bench.json, compare/, animation/, plots/}\n", o.out.c_str(),
              stem.c_str(), stem.c_str());
  if (!stages.reused().empty()) {
    std::string list;
    std::size_t pictures = 0;
    for (const auto& s : stages.reused()) {
      if (s.rfind("picture ", 0) == 0) {
        ++pictures;
        continue;
      }
      list += (list.empty() ? "" : ", ") + s;
    }
    if (pictures) list += ", " + std::to_string(pictures) + " comparison pictures";
    std::printf("  reused stages:   %s (delete their outputs to redo them)\n", list.c_str());
  }
  const Json& fit = f.fit;
  std::printf("  bake:            %d frames x %d rays in %.1f s (%.1f M rays/s), peak resident %.2f GB   paper: 1-10 hours\n",
              bake.value("frames", 0), o.rays, report.bake_seconds, report.bake_mrays_per_second,
              bake.value("stage_peak_gb", 0.0));
  std::printf("  fit:             %.1f s, peak resident %.2f GB                      paper: < 5 minutes\n",
              report.fit_seconds, fit.value("stage_peak_gb", 0.0));
  std::printf("  model:           %.2f MB (%s; the paper's linear model %.2f MB)       paper: 4.6-11.2 MB\n",
              report.model_mb, eval.value("model_kind", std::string("?")).c_str(), paper_fit.value("model_mb", 0.0));
  const auto& ve = zhc["visibility_error"];
  const Json& paper = eval["methods"]["paper_linear"];
  std::printf("  held-out error:  %.4f +- %.4f (visibility, %s); variance share left %.3f (the paper's model: %.3f)\n",
              ve.value("mean", 0.0), ve.value("std", 0.0), o.holdout.c_str(), zhc.value("variance_share_total", 0.0),
              paper.value("variance_share_total", 0.0));
  const auto shade = [&](const char* method, const char* kernel) {
    const Json& m = eval["methods"][method]["shading_error"]["sh"][kernel];
    return m.is_object() ? m.value("mean", 0.0) : 0.0;
  };
  std::printf("  shading error:   diffuse %.3f, phong_32 %.3f vs ray-traced truth (paper's model: %.3f, %.3f; "
              "unshadowed: %.3f, %.3f)\n",
              shade("model", "phong_1"), shade("model", "phong_32"), shade("paper_linear", "phong_1"),
              shade("paper_linear", "phong_32"), shade("unshadowed", "phong_1"), shade("unshadowed", "phong_32"));
  if (o.bench) {
    const auto bb = read_file(bench_path);
    const Json b = Json::parse(bb.begin(), bb.end(), nullptr, false);
    if (!b.is_discarded())
      for (const auto& c : b["cases"])
        if (c.value("name", "") == "character" && c.value("threads", 0) == b["machine"].value("threads", 0)) {
          const std::string where =
              c.value("path", "") == "gpu"
                  ? "GPU " + c.value("device", std::string("?")) + ", step 1 on the " + c.value("synthesis", std::string("?"))
                  : "CPU, " + std::to_string(c.value("threads", 0)) + " threads";
          char versus[96] = "";
          if (c.contains("fps_over_baseline"))
            std::snprintf(versus, sizeof versus, ", %.2fx the paper's model's rate", c.value("fps_over_baseline", 0.0));
          std::printf("  shading speed:   %.0f frames/s (%s), %.0fx ray tracing%s   paper: > 170 Hz\n", c.value("fps", 0.0),
                      where.c_str(), c.value("speedup_vs_raytrace", 0.0), versus);
        }
  }
}

void run_demo(const DemoOptions& o) {
  using namespace zhskin;
  using namespace zhskin::cli;
  const auto t0 = std::chrono::steady_clock::now();
  std::error_code ec;
  prepare_output_directory(o.out);  // a file, a FIFO, a dangling link, read-only: refused before any work
  check_input_file(o.character);  // missing, a directory, a pipe, ...: one line (io.hpp)
  check_input_file(o.env);
  DemoFiles f;
  f.stem = fs::path(o.character).stem().string();
  const std::string& stem = f.stem;
  DemoReport report;
  report.character = o.character;
  report.env = o.env;
  Stages stages(report);
  std::printf("== zhskin demo: %s under %s, outputs in %s\n\n", o.character.c_str(), o.env.c_str(), o.out.c_str());

  std::printf("== 1/8 character: %s\n", o.character.c_str());
  run_info(o.character, o.clips);

  std::printf("\n== 2/8 lighting: %s\n", o.env.c_str());
  f.light_png = o.out + "/lighting_sh.png";
  const std::string& light_png = f.light_png;
  stages.run("lighting", light_png, "light " + file_hash(o.env) + " width 512", [&] {
    run_light(o.env, light_png, 512);
    return Json::object();
  });

  std::printf("\n== 3/8 bake\n");
  f.bake_path = o.out + "/" + stem + ".zhbake";
  f.bake = bake_stage(o, stages, f.bake_path);
  f.bake_hash = file_hash(f.bake_path);

  std::printf("\n== 4/8 ambient-visibility picture\n");
  f.ambient_png = o.out + "/bake_ambient.png";
  const std::string& ambient_png = f.ambient_png;
  stages.run("ambient picture", ambient_png, "ambient " + f.bake_hash + " size 400", [&] {
    run_ambient(f.bake_path, ambient_png, {}, 400, 0);
    return Json::object();
  });

  std::printf("\n== 5/8 fit: the model, and the paper's linear model beside it\n");
  f.model_path = o.out + "/" + stem + ".zhmodel", f.paper_path = o.out + "/" + stem + ".paper_linear.zhmodel";
  fit_stages(o, stages, f);
  f.model_hash = file_hash(f.model_path), f.paper_hash = file_hash(f.paper_path);
  const std::string &bake_path = f.bake_path, &bake_hash = f.bake_hash, &model_path = f.model_path,
                    &model_hash = f.model_hash;

  std::printf("\n== 6/8 evaluation against ray-traced ground truth (held-out frames)\n");
  f.eval_path = o.out + "/eval.json";
  const std::string& eval_path = f.eval_path;
  EvalSettings es;
  es.rays = o.eval_rays;
  es.shading_frames = o.eval_frames;
  stages.run("eval", eval_path, "eval " + model_hash + " " + bake_hash + " " + file_hash(o.env) + " " + key_of(es),
             [&] {
               const EvalSummary s = run_eval(model_path, bake_path, o.env, eval_path, o.out + "/plots", es, 0, false);
               return Json{{"seconds", s.seconds}};
             });

  std::printf("\n== 7/8 pictures: the paper's linear model | zhskin | ray-traced ground truth\n");
  if (o.pictures) picture_stages(o, stages, report, f);
  else std::printf("skipped (--no-pictures)\n");

  std::printf("\n== 8/8 bench\n");
  f.bench_path = o.out + "/bench.json";
  if (o.bench) bench_stage(o, stages, f);
  else std::printf("skipped (--no-bench)\n");

  // The report and the summary read the stages' own outputs, fresh or reused.
  const auto bytes = read_file(eval_path);
  const Json eval = Json::parse(bytes.begin(), bytes.end(), nullptr, false);
  if (eval.is_discarded()) fail(eval_path, "not valid JSON");
  const std::string report_path = write_report(o, report, f, eval);
  print_summary(o, stages, report, f, eval, report_path, seconds_since(t0));
}

ZHSKIN_COMMAND([](CLI::App& app) {
  auto* cmd = app.add_subcommand("demo", "Run the main job (bake, fit, eval, pictures, bench, report) on a character");
  auto o = std::make_shared<DemoOptions>();
  cmd->add_option("--out", o->out, "Output directory")->capture_default_str();
  cmd->add_option("--character", o->character, "Character file (any assimp-readable skinned mesh)")->capture_default_str();
  cmd->add_option("--animation", o->animations, "Clip(s) to use (default: all; with --clip, the sub-clips)");
  cmd->add_option("--clip", o->clips, "Named sub-clip NAME=CLIP:START-END (seconds, or ticks with a t suffix); repeatable")
      ->allow_extra_args(false);
  cmd->add_option("--env", o->env, "Environment map (.exr or .hdr)")->capture_default_str();
  cmd->add_option("--frames", o->frames, "Frames per animation")->capture_default_str();
  cmd->add_option("--rays", o->rays, "Rays per vertex")->capture_default_str();
  cmd->add_option("--model", o->model, "pose-code (shipped) or linear (the paper's)")
      ->capture_default_str()
      ->check(CLI::IsMember({"pose-code", "linear"}));
  cmd->add_option("--augment", o->augment, "Synthetic training poses of the bake (zhskin bake --augment)")->capture_default_str();
  cmd->add_option("--augment-rays", o->augment_rays, "Rays per vertex of the synthetic poses")->capture_default_str();
  cmd->add_option("--holdout", o->holdout, "Hold-out spec of the bake's synthetic poses and the fit")->capture_default_str();
  cmd->add_option("--eval-rays", o->eval_rays, "Ground-truth rays per vertex and kernel")->capture_default_str();
  cmd->add_option("--eval-frames", o->eval_frames, "Held-out frames with ray-traced ground truth")->capture_default_str();
  cmd->add_option("--bench-seconds", o->bench_seconds, "Seconds per bench case")->capture_default_str();
  cmd->add_option("--picture-rays", o->picture_rays, "Ground-truth rays per vertex of the comparison images")
      ->capture_default_str();
  cmd->add_option("--animation-frames", o->animation_frames, "Frames of the comparison animation")->capture_default_str();
  cmd->add_flag("!--no-pictures", o->pictures, "Skip the comparison images and the animation");
  cmd->add_flag("!--no-bench", o->bench, "Skip the bench");
  cmd->callback([o] { run_demo(*o); });
});

}  // namespace
