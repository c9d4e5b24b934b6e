// Each zhskin subcommand lives in its own apps/zhskin/cmd_<name>.cpp and registers
// itself with ZHSKIN_COMMAND: a function that adds a CLI11 subcommand to the app and
// sets its callback. main.cpp runs the parser and turns zhskin::Error into a one-line
// message and exit status 1.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <vector>

namespace zhskin::cli {

using CommandSetup = std::function<void(CLI::App&)>;

std::vector<CommandSetup>& command_registry();

struct CommandRegistrar {
  explicit CommandRegistrar(CommandSetup setup) { command_registry().push_back(std::move(setup)); }
};

// True when stderr is a terminal and CI is not set: progress bars only then.
bool interactive_terminal();

// The one line every failure prints: "zhskin: error: MESSAGE" on stderr, flushed.
void print_error(const char* message);

}  // namespace zhskin::cli

#define ZHSKIN_CONCAT_INNER(a, b) a##b
#define ZHSKIN_CONCAT(a, b) ZHSKIN_CONCAT_INNER(a, b)
#define ZHSKIN_COMMAND(...) \
  static ::zhskin::cli::CommandRegistrar ZHSKIN_CONCAT(zhskin_command_, __LINE__)(__VA_ARGS__)
