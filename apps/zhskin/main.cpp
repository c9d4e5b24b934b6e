// zhskin command-line tool: `zhskin <command> --help` for each command.
#include <unistd.h>

#include <csignal>

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <iostream>

#include "command.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/progress.hpp"

namespace zhskin::cli {

std::vector<CommandSetup>& command_registry() {
  static std::vector<CommandSetup> registry;
  return registry;
}

bool interactive_terminal() { return Progress::terminal_default(); }

void print_error(const char* message) {
  std::fflush(stdout);  // what the command printed first, so that the error is the last line
  std::fprintf(stderr, "zhskin: error: %s\n", message);
  std::fflush(stderr);
}

}  // namespace zhskin::cli

int main(int argc, char** argv) {
  // A write past RLIMIT_FSIZE or into a FIFO whose reader has gone fails with EFBIG or EPIPE
  // instead of killing the process: the output's one-line error says so, and the temporary
  // is removed (zhskin/runtime/output_file.hpp).
  std::signal(SIGXFSZ, SIG_IGN);
  std::signal(SIGPIPE, SIG_IGN);
  // Each line as it is printed, also into a redirected log: a killed run still says how far it
  // got (progress bars go to a terminal's standard error).
  std::setvbuf(stdout, nullptr, _IOLBF, 0);
  CLI::App app{"zhskin: real-time self-shadowing of skinned characters with 1D BRDFs"};
  app.require_subcommand(1);
  for (auto& setup : zhskin::cli::command_registry()) setup(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);  // --help
    // A usage error: one line, like every other error (CLI11 would add a second).
    std::fprintf(stderr, "zhskin: error: %s (see --help)\n", e.what());
    return 2;
  } catch (const zhskin::Error& e) {
    zhskin::cli::print_error(e.what());
    return 1;
  } catch (const std::bad_alloc&) {
    zhskin::cli::print_error("out of memory");
    return 1;
  } catch (const std::exception& e) {
    zhskin::cli::print_error(e.what());
    return 1;
  }
  return 0;
}
