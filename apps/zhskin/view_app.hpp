// zhskin view: the interactive viewer (GLFW window, Dear ImGui controls, the OpenGL renderer
// of gl_render.hpp). docs/viewer.md lists the controls.
#pragma once

#include <string>

namespace zhskin::cli {

struct ViewOptions {
  std::string model, env, animation, brdf = "phong:16", up, path = "cpu";
  std::string mode = "sh";  // sh | lights | hybrid (view_modes.hpp)
  int mode_lights = 1;      // lights taken out of the map for lights / hybrid
  double time = 0;
  bool no_shadows = false, split = false, paused = false;
  int width = 1280, height = 760;
  std::string screenshot;  // non-empty: render `frames` frames, save the last, exit
  int frames = 10;
};

// Throws Error with a one-line reason: no display (pointing to `zhskin render`), no OpenGL
// 4.5 window, a model or map that fails to load, an unwritable screenshot path.
void run_view(const ViewOptions& options);

}  // namespace zhskin::cli
