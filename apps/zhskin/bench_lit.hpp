// zhskin bench's lit cases (cmd_bench_lit.cpp): the fast CPU path's hybrid mode beside sh, and
// the GPU path's (when there is one).
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "zhskin/runtime/isa.hpp"
#include "zhskin/runtime/lighting.hpp"
#include "zhskin/runtime/model.hpp"

namespace zhskin::cli {

// Measures sh, hybrid_shvis and hybrid (1 light, the caller's visibility array) alternately for 1
// and all_threads threads, seconds per case and thread count, plus the shadow rays' per-frame
// cost; prints them and returns the bench JSON's "lit" block (docs/formats.md). gpu: also the
// three cases on the GPU path (GpuShadeEngine, step 1 in the shader and on the CPU) into the
// block's "gpu" object ({"available": false, "reason"} without OpenGL 4.5).
nlohmann::json run_lit_bench(const PoseModel& model, const EnvironmentMap& map, const std::string& map_name, Isa isa,
                             int all_threads, double seconds, bool gpu = true);

}  // namespace zhskin::cli
