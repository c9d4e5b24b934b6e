// The pipeline stages as plain functions, shared by their own subcommands and `zhskin demo`.
#pragma once

#include <cstddef>
#include <string>

#include "zhskin/bake.hpp"

namespace zhskin::cli {

// zhskin light: prints the 16 RGB SH coefficients of MAP; writes map | reconstruction PNG.
void run_light(const std::string& map_path, const std::string& png, int width);

struct BakeSummary {
  double seconds = 0;
  std::size_t frames = 0, vertices = 0, resumed_frames = 0;
  double rays_per_second = 0;
};
// zhskin bake: loads the character, bakes (threads = 0: all cores), writes output
// atomically (checkpointing to output.partial, resuming from it when asked).
BakeSummary run_bake(const std::string& input, const BakeSettings& settings, int threads, bool resume,
                     const std::string& output, bool quiet);

}  // namespace zhskin::cli
