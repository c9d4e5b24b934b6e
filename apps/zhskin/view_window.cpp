// The viewer's window and its read-back (view_window.hpp).
#include "view_window.hpp"

#ifdef ZHSKIN_HAVE_VIEWER
#include <epoxy/gl.h>
#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_opengl3.h>
#include <imgui.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "zhskin/runtime/error.hpp"

namespace zhskin::cli {
namespace {

void glfw_error(int code, const char* description) {
  std::fprintf(stderr, "zhskin view: GLFW error %d: %s\n", code, description);
}

}  // namespace

ViewWindow::ViewWindow(const ViewOptions& o, const std::string& title) {
  glfwSetErrorCallback(glfw_error);
  if (!glfwInit()) {
    const char* display = std::getenv("DISPLAY");
    fail(std::string("cannot open the display '") + (display ? display : "") +
         "' (GLFW init failed): draw pictures headless with `zhskin render`");
  }
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 4);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 5);
  glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
  glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
  glfwWindowHint(GLFW_SAMPLES, 4);
  window_ = glfwCreateWindow(o.width, o.height, title.c_str(), nullptr, nullptr);
  if (!window_) {
    glfwTerminate();
    fail("cannot open an OpenGL 4.5 core window on this display; draw pictures headless with `zhskin render`");
  }
  glfwMakeContextCurrent(window_);
  glfwSwapInterval(o.screenshot.empty() ? 1 : 0);
  IMGUI_CHECKVERSION();
  ImGui::CreateContext();
  ImGui::GetIO().IniFilename = nullptr;  // no imgui.ini beside the user's files
  ImGui::StyleColorsDark();
  ImGui_ImplGlfw_InitForOpenGL(window_, true);
  ImGui_ImplOpenGL3_Init("#version 410 core");
}

ViewWindow::~ViewWindow() {
  ImGui_ImplOpenGL3_Shutdown();
  ImGui_ImplGlfw_Shutdown();
  ImGui::DestroyContext();
  glfwDestroyWindow(window_);
  glfwTerminate();
}

ImageRGB8 read_back_buffer(int w, int h) {
  std::vector<std::uint8_t> rgba(std::size_t(w) * h * 4);
  glReadBuffer(GL_BACK);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, w, h, GL_RGBA, GL_UNSIGNED_BYTE, rgba.data());
  ImageRGB8 img(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const std::uint8_t* p = &rgba[(std::size_t(h - 1 - y) * w + x) * 4];
      img.set(x, y, p[0], p[1], p[2]);
    }
  return img;
}

}  // namespace zhskin::cli
#endif  // ZHSKIN_HAVE_VIEWER
