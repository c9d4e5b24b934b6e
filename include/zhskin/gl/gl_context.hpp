// A headless OpenGL 4.5 core context through EGL (no window, no display server): on an
// NVIDIA or Mesa GPU through EGL_EXT_platform_device, else Mesa's surfaceless platform
// (llvmpipe on machines with no GPU). Drawing goes to framebuffer objects; compute
// shaders need no surface at all. Function pointers come from libepoxy.
#pragma once

#include <memory>
#include <string>

namespace zhskin::gl {

class HeadlessContext {
 public:
  // Throws zhskin::Error with a one-line reason when there is no EGL device or the
  // driver offers no OpenGL 4.5 core context ("OpenGL 4.5 not available: ...").
  static std::unique_ptr<HeadlessContext> create();
  ~HeadlessContext();
  HeadlessContext(const HeadlessContext&) = delete;
  HeadlessContext& operator=(const HeadlessContext&) = delete;

  void make_current();
  std::string renderer() const;  // GL_RENDERER, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)"
  std::string version() const;   // GL_VERSION
  std::string platform() const;  // "device", "surfaceless" or "default"

 private:
  HeadlessContext() = default;
  struct State;
  std::unique_ptr<State> state_;
};

// True when create() would succeed (tests use it to skip with a clear message).
bool headless_gl_available(std::string* why_not = nullptr);

// Throws Error("<who>OpenGL error 0x.... in <what>") when the current context has a GL error
// pending (who: "" or a prefix such as "shadow maps: ").
void check_gl_error(const char* what, const char* who = "");

}  // namespace zhskin::gl
