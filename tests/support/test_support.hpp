// Helpers shared by the tests: paths to data, the CLI, and running a command.
#pragma once

#include <functional>
#include <string>

namespace zhskin::test {

std::string source_dir();      // the repository root
std::string binary_dir();      // the CMake build directory
std::string cli_path();        // the zhskin executable (empty when not built)
std::string temp_dir();        // a fresh per-process scratch directory
std::string assimp_model(const std::string& rel);  // /usr/share/assimp/models/<rel>
std::string blender_world(const std::string& name); // Blender's studiolights/world/<name>

struct CommandResult {
  int status = -1;         // exit status (or -1 when it did not exit normally)
  std::string output;      // stdout and stderr together
};
CommandResult run_command(const std::string& command);

// Runs f; returns the message of the zhskin::Error it throws, or records a test failure and
// returns "" when it throws none.
std::string expect_error(const std::function<void()>& f);

}  // namespace zhskin::test
