// zhskin bench's lit cases (cmd_bench_lit.cpp): the fast CPU path's hybrid mode beside sh.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "zhskin/runtime/isa.hpp"
#include "zhskin/runtime/lighting.hpp"
#include "zhskin/runtime/model.hpp"

namespace zhskin::cli {

// Measures sh, hybrid_shvis and hybrid (1 light, the caller's visibility array) alternately for 1
// and all_threads threads, seconds per case and thread count, plus the shadow rays' per-frame
// cost; prints them and returns the bench JSON's "lit" block (docs/formats.md).
nlohmann::json run_lit_bench(const PoseModel& model, const EnvironmentMap& map, const std::string& map_name, Isa isa,
                             int all_threads, double seconds);

}  // namespace zhskin::cli
