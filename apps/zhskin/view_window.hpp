// The window of `zhskin view` (view_app.cpp): GLFW with an OpenGL 4.5 core context and Dear
// ImGui on it, and the read-back of its back buffer for --screenshot. Only in a build with the
// viewer (ZHSKIN_HAVE_VIEWER).
#pragma once

#include <string>

#include "view_app.hpp"
#include "zhskin/runtime/image.hpp"

struct GLFWwindow;

namespace zhskin::cli {

// Opens the window (options.width × options.height, vsync unless a screenshot is taken), makes
// its context current and sets Dear ImGui up on it; the destructor tears both down. Throws Error
// (pointing to `zhskin render`) when GLFW cannot open the display or no OpenGL 4.5 core window.
class ViewWindow {
 public:
  ViewWindow(const ViewOptions& options, const std::string& title);
  ~ViewWindow();
  ViewWindow(const ViewWindow&) = delete;
  ViewWindow& operator=(const ViewWindow&) = delete;
  GLFWwindow* get() const { return window_; }

 private:
  GLFWwindow* window_ = nullptr;
};

// The w × h back buffer of the current context, top row first.
ImageRGB8 read_back_buffer(int w, int h);

}  // namespace zhskin::cli
