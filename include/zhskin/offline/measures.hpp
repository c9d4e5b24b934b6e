// The measures of METHOD.md §7 (offline): a model's SH at bake frames, the visibility error
// and the share of pose-dependent variance left. Used by the fit's report and by eval.
#pragma once

#include <cstdint>
#include <vector>

#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/model.hpp"

namespace zhskin {

// The model's SH prediction at the listed bake frames (listed × vertices × 16), from the
// frames' own pose features.
std::vector<float> model_sh(const PoseModel& model, const Bake& bake, const std::vector<std::uint32_t>& frames);

// Bake SH (unweighted or cosine-weighted) rearranged to the listed frames' order.
std::vector<float> select_frames(const std::vector<float>& per_frame, std::size_t vertices,
                                 const std::vector<std::uint32_t>& frames);

struct ErrorStats {
  double mean = 0, std = 0;
};
// Per frame Σ_p ||v̂ - v||² / Σ_p ||v||², mean and standard deviation over frames.
// predicted: frames.size() × vertices × 16 (in frames' order); reference: the bake layout.
ErrorStats visibility_error(const std::vector<float>& predicted, const std::vector<float>& reference,
                            std::size_t vertices, const std::vector<std::uint32_t>& frames);
// Share of pose-dependent variance left: Σ ||v̂ - ref||² / Σ ||mean_p - ref||², mean_p the
// per-vertex mean of ref over the training frames.
double variance_share(const std::vector<float>& predicted, const std::vector<float>& reference, std::size_t vertices,
                      const std::vector<std::uint32_t>& heldout, const std::vector<std::uint32_t>& training);

}  // namespace zhskin
