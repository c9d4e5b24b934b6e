// out/demo/report.html: one self-contained page (images inlined as data: URIs) with the
// comparison images, the redrawn figures 3 and 5, the error table (from eval.json), the
// timing table against the paper (from bench.json and the stage times) and the settings.
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace zhskin::cli {

struct DemoReport {
  std::string character, env;
  std::vector<std::pair<std::string, std::string>> settings;  // name, value
  struct Image {
    std::string path, caption;
  };
  std::vector<Image> comparisons;  // unshadowed | zhskin | ray-traced, per frame and BRDF
  std::vector<Image> figures;      // figure 3, figure 5 and the other pictures
  std::string animation;           // .mp4 (inlined as a <video>) or "" when none
  std::string eval_json, bench_json;  // "" when the stage did not run
  struct Stage {
    std::string name, status;  // e.g. "bake", "ran in 10.4 s" / "reused"
  };
  std::vector<Stage> stages;
  double bake_seconds = -1, bake_mrays_per_second = -1, fit_seconds = -1, model_mb = -1;
};

// Writes the page atomically; images that are missing are reported by name and skipped
// (the page says so). Throws Error when eval_json / bench_json is given but unreadable.
void write_demo_report(const std::string& path, const DemoReport& report);

}  // namespace zhskin::cli
