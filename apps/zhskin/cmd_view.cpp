// zhskin view MODEL [--env MAP]: the interactive viewer (view_app.cpp); --screenshot FILE
// --frames N renders N frames, saves the last and exits (tests under Xvfb, README pictures).
#include <memory>

#include "command.hpp"
#include "view_app.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/shade_reference.hpp"

namespace zhskin::cli {
namespace {

ZHSKIN_COMMAND([](CLI::App& app) {
  auto* cmd = app.add_subcommand("view", "Interactive viewer: animation, lighting, camera, BRDF, shadows (GLFW + ImGui)");
  auto a = std::make_shared<ViewOptions>();
  cmd->add_option("MODEL", a->model, "Model file from `zhskin fit`")->required();
  cmd->add_option("--env", a->env, "Environment map (.exr/.hdr; default Blender's forest.exr)");
  cmd->add_option("--animation", a->animation, "Clip to start with (default: the first)");
  cmd->add_option("--time", a->time, "Clip time to start at (seconds)")->capture_default_str();
  cmd->add_option("--brdf", a->brdf, brdf_syntax())->capture_default_str();
  cmd->add_option("--up", a->up, "World up axis (default: the character's tallest axis)")
      ->check(CLI::IsMember({"x", "y", "z"}));
  cmd->add_option("--path", a->path, "Start on the cpu or the gpu (OpenGL compute) shading path")
      ->capture_default_str()
      ->check(CLI::IsMember({"cpu", "gpu"}));
  cmd->add_flag("--no-shadows", a->no_shadows, "Start with shadows off");
  cmd->add_flag("--split", a->split, "Start in split view (zhskin | unshadowed)");
  cmd->add_flag("--paused", a->paused, "Start with the animation paused");
  cmd->add_option("--width", a->width, "Window width")->capture_default_str()->check(CLI::Range(320, 8192));
  cmd->add_option("--height", a->height, "Window height")->capture_default_str()->check(CLI::Range(240, 8192));
  cmd->add_option("--screenshot", a->screenshot, "Render --frames frames, save the last as this PNG, exit");
  cmd->add_option("--frames", a->frames, "Frames to render before the screenshot")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  cmd->callback([a] { run_view(*a); });
});

}  // namespace
}  // namespace zhskin::cli
