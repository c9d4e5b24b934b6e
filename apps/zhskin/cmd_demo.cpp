// zhskin demo: the main job on the default character, every output under --out.
// Stages so far: environment lighting (SH projection and its picture).
#include <cstdio>
#include <filesystem>
#include <string>

#include "command.hpp"
#include "stages.hpp"
#include "zhskin/error.hpp"

namespace {

const char* kDefaultEnv = "/usr/share/blender/datafiles/studiolights/world/forest.exr";

void run_demo(const std::string& out, const std::string& env) {
  std::error_code ec;
  std::filesystem::create_directories(out, ec);
  if (ec) zhskin::fail(out, "cannot create the output directory: " + ec.message());
  std::printf("== zhskin demo: outputs under %s\n\n== lighting: %s\n", out.c_str(), env.c_str());
  zhskin::cli::run_light(env, out + "/lighting_sh.png", 512);
  std::printf("\n== summary\n  lighting picture: %s/lighting_sh.png\n", out.c_str());
}

ZHSKIN_COMMAND([](CLI::App& app) {
  auto* cmd = app.add_subcommand("demo", "Run the main job on the default character; outputs under --out");
  auto out = std::make_shared<std::string>("out/demo");
  auto env = std::make_shared<std::string>(kDefaultEnv);
  cmd->add_option("--out", *out, "Output directory");
  cmd->add_option("--env", *env, "Environment map (.exr or .hdr)");
  cmd->callback([=] { run_demo(*out, *env); });
});

}  // namespace
