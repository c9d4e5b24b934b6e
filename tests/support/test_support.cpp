#include "test_support.hpp"

#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdlib>
#include <optional>
#include <cstdio>
#include <filesystem>

#include <gtest/gtest.h>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/isa.hpp"

namespace zhskin::test {

namespace {
// A test binary run with ZHSKIN_ISA naming kernels this CPU (or build) lacks skips every test
// (tests/CMakeLists.txt runs the shading tests once per compiled ISA).
class IsaEnvironment : public ::testing::Environment {
 public:
  void SetUp() override {
    const char* env = std::getenv("ZHSKIN_ISA");
    if (env == nullptr || *env == '\0' || std::string(env) == "auto") return;
    const std::optional<Isa> isa = parse_isa(env);
    if (isa && !isa_supported(*isa)) GTEST_SKIP() << "ZHSKIN_ISA=" << env << ": not available on this machine";
  }
};
[[maybe_unused]] ::testing::Environment* const isa_environment = ::testing::AddGlobalTestEnvironment(new IsaEnvironment);
}  // namespace

std::string source_dir() { return ZHSKIN_SOURCE_DIR; }
std::string binary_dir() { return ZHSKIN_BINARY_DIR; }
std::string cli_path() { return ZHSKIN_CLI; }

std::string temp_dir() {
  static std::string dir = [] {
    auto p = std::filesystem::temp_directory_path() / ("zhskin_test_" + std::to_string(::getpid()));
    std::filesystem::remove_all(p);
    std::filesystem::create_directories(p);
    return p.string();
  }();
  return dir;
}

std::string assimp_model(const std::string& rel) { return "/usr/share/assimp/models/" + rel; }
std::string blender_world(const std::string& name) {
  return "/usr/share/blender/datafiles/studiolights/world/" + name;
}

CommandResult run_command(const std::string& command) {
  CommandResult r;
  FILE* p = ::popen((command + " 2>&1").c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf;
  std::size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.output.append(buf.data(), n);
  const int st = ::pclose(p);
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

std::string expect_error(const std::function<void()>& f) {
  try {
    f();
  } catch (const zhskin::Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "no zhskin::Error thrown";
  return {};
}

}  // namespace zhskin::test
