// Per-frame ZH lobe fits of a bake (offline, METHOD.md §3): the targets of the lobe models and
// the best any c-lobe model can do.
#pragma once

#include <cstdint>
#include <vector>

#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/zh.hpp"

namespace zhskin {

// Lobe parameters (zh.hpp flat encoding) of every frame and vertex: frames × vertices × d.
// Each vertex runs through each animation's frames in order, the first cold-fitted and the
// rest warm-started from the previous frame, so parameters move continuously.
struct LobeFits {
  int lobes = 0, d = 0;
  ZhAxisEncoding encoding = ZhAxisEncoding::kHemisphereXY;
  std::vector<float> params;    // frames × vertices × d
  std::vector<float> residual;  // frames × vertices: ||v - Σh||² of each fit
  double seconds = 0;
};
LobeFits fit_lobes(const Bake& bake, int lobes, ZhAxisEncoding encoding, double lobe_ridge, bool progress);


// SH of every vertex of every listed frame from lobe parameters (frames × vertices × d).
// Returns listed-frames × vertices × 16.
std::vector<float> lobe_params_to_sh(const std::vector<float>& params, std::size_t vertices, int lobes,
                                     ZhAxisEncoding encoding, const std::vector<std::uint32_t>& frames);

}  // namespace zhskin
