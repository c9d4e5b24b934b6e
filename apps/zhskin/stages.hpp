// The pipeline stages as plain functions, shared by their own subcommands and `zhskin demo`.
#pragma once

#include <string>

namespace zhskin::cli {

// zhskin light: prints the 16 RGB SH coefficients of MAP; writes map | reconstruction PNG.
void run_light(const std::string& map_path, const std::string& png, int width);

}  // namespace zhskin::cli
