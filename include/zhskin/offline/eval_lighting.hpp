// The shading modes measured against the full-map truth (issue 26; docs/lighting.md §6,
// docs/formats.md "Eval JSON", key shading_modes). Offline.
//
// On the eval's shading frames (the model's held-out clip frames, the same evenly spread
// subset as evaluate()), for each map: ray-traced ground truth lit by the full map (MIS,
// ground_truth), then every method × mode × kernel's relative RMS error over vertices and RGB.
//   methods: "model" (the evaluated model, synthesize_sh), "oracle_baked_sh" (the bake's SH:
//            perfect order-4 visibility);
//   modes:   "sh" (today's), "lights" and "hybrid" with one shadow ray per vertex and light
//            (light_shadows.hpp), "lights_shvis" and "hybrid_shvis" with the SH visibility at
//            each light's direction instead (the runtime without Embree);
//   kernels: the eval's six (kEvalKernelNames).
#pragma once

#include <string>
#include <vector>

#include "zhskin/offline/eval.hpp"
#include "zhskin/runtime/lights.hpp"
#include "zhskin/offline/measures.hpp"

namespace zhskin {

struct ShadingModesSettings {
  std::vector<std::string> maps;    // environment map files (the CLI's default: forest, city)
  LightExtractionSettings lights;   // K lights per map (default 1)
  int rays = 256;                   // ground-truth kernel samples per vertex (as many map samples)
  int shading_frames = 6;           // as EvalSettings
  double tau = 0.5;
  std::uint64_t seed = 11;
  bool progress = false;
};

// Error stats for one cell (mean and std over frames); absent cells are not stored.
struct ShadingModeCell {
  std::string mode, method, map, kernel;
  ErrorStats error;
};

struct ShadingModesMap {
  std::string name, file;             // name: the file's stem
  std::vector<EnvironmentLight> lights;
  std::vector<double> truth_noise;    // per kernel, as EvalReport::truth_noise_env
  double truth_seconds = 0, prefilter_seconds = 0;
};

struct ShadingModesReport {
  std::vector<std::uint32_t> frames;
  int rays = 0;
  std::vector<ShadingModesMap> maps;
  std::vector<ShadingModeCell> cells;  // mode-major, then method, map, kernel
  // Costs, milliseconds per frame (the mean over the frames and maps): shadow rays (a refit of
  // one tree against a fresh build), and shade_lit_mesh per mode for the model (phong_32).
  double refit_ms = 0, rebuild_ms = 0, trace_ms = 0, rays_per_second = 0;
  std::size_t rays_per_frame = 0;
  std::size_t refit_disagreements = 0;  // light visibilities that differ between refit and rebuild
  std::vector<std::pair<std::string, double>> mode_ms;
  double seconds = 0;

  const ShadingModeCell* find(const std::string& mode, const std::string& method, const std::string& map,
                              const std::string& kernel) const;
};

// bake: evaluation_view(bake, model.holdout), as evaluate() takes it. Throws Error as evaluate()
// (the model and bake disagree, no held-out frames), for no maps, and for a map that cannot be
// read (naming it).
ShadingModesReport evaluate_shading_modes(const PoseModel& model, const Bake& bake,
                                          const ShadingModesSettings& settings);

// The report as a JSON object (docs/formats.md), and eval.json's text with it added as the
// key "shading_modes".
std::string shading_modes_json(const ShadingModesReport& report);
std::string with_shading_modes(const std::string& eval_json_text, const ShadingModesReport& report);
// Markdown: one table per map, rows method × mode, columns the kernels.
std::string shading_modes_table(const ShadingModesReport& report);

}  // namespace zhskin
