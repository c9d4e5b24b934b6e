// Headless EGL context creation: device platform first (NVIDIA, Mesa with a render node),
// then Mesa's surfaceless platform, then the default display. OpenGL 4.5 core, no surface
// (EGL_KHR_surfaceless_context).
#include "zhskin/gl/gl_context.hpp"

#include <epoxy/egl.h>
#include <epoxy/gl.h>

#include <cstdio>
#include <string>
#include <vector>

#include "zhskin/runtime/error.hpp"

namespace zhskin::gl {

struct HeadlessContext::State {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
  std::string platform;
};

namespace {

bool has_extension(const char* list, const char* name) {
  return list && epoxy_extension_in_string(list, name);
}

// Candidate displays, best first, each with its platform name.
std::vector<std::pair<EGLDisplay, std::string>> candidate_displays() {
  std::vector<std::pair<EGLDisplay, std::string>> out;
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  if (has_extension(client, "EGL_EXT_platform_device") && has_extension(client, "EGL_EXT_device_enumeration")) {
    EGLDeviceEXT devices[16];
    EGLint count = 0;
    if (eglQueryDevicesEXT(16, devices, &count))
      for (EGLint i = 0; i < count; ++i) {
        EGLDisplay d = eglGetPlatformDisplayEXT(EGL_PLATFORM_DEVICE_EXT, devices[i], nullptr);
        if (d != EGL_NO_DISPLAY) out.push_back({d, "device"});
      }
  }
  if (has_extension(client, "EGL_MESA_platform_surfaceless")) {
    EGLDisplay d = eglGetPlatformDisplayEXT(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
    if (d != EGL_NO_DISPLAY) out.push_back({d, "surfaceless"});
  }
  EGLDisplay d = eglGetDisplay(EGL_DEFAULT_DISPLAY);
  if (d != EGL_NO_DISPLAY) out.push_back({d, "default"});
  return out;
}

// An OpenGL 4.5 core context on `display`, or EGL_NO_CONTEXT with `why` filled.
EGLContext try_context(EGLDisplay display, std::string& why) {
  EGLint major = 0, minor = 0;
  if (!eglInitialize(display, &major, &minor)) {
    why = "eglInitialize failed";
    return EGL_NO_CONTEXT;
  }
  const char* ext = eglQueryString(display, EGL_EXTENSIONS);
  if (!has_extension(ext, "EGL_KHR_surfaceless_context")) {
    why = "EGL display lacks EGL_KHR_surfaceless_context";
    eglTerminate(display);
    return EGL_NO_CONTEXT;
  }
  if (!eglBindAPI(EGL_OPENGL_API)) {
    why = "EGL display offers no desktop OpenGL";
    eglTerminate(display);
    return EGL_NO_CONTEXT;
  }
  const EGLint config_attribs[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_SURFACE_TYPE, 0, EGL_NONE};
  EGLConfig config = nullptr;
  EGLint n = 0;
  bool have_config = eglChooseConfig(display, config_attribs, &config, 1, &n) && n > 0;
  const EGLint context_attribs[] = {EGL_CONTEXT_MAJOR_VERSION, 4, EGL_CONTEXT_MINOR_VERSION, 5,
                                    EGL_CONTEXT_OPENGL_PROFILE_MASK, EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                                    EGL_NONE};
  EGLContext context = eglCreateContext(display, have_config ? config : EGL_NO_CONFIG_KHR, EGL_NO_CONTEXT,
                                        context_attribs);
  if (context == EGL_NO_CONTEXT) {
    why = "OpenGL 4.5 not available: the driver refused a 4.5 core context";
    eglTerminate(display);
  }
  return context;
}

}  // namespace

std::unique_ptr<HeadlessContext> HeadlessContext::create() {
  std::string why = "no EGL display";
  for (auto& [display, platform] : candidate_displays()) {
    EGLContext context = try_context(display, why);
    if (context == EGL_NO_CONTEXT) continue;
    if (!eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context)) {
      why = "eglMakeCurrent failed";
      eglDestroyContext(display, context);
      eglTerminate(display);
      continue;
    }
    if (epoxy_gl_version() < 45) {
      why = "OpenGL 4.5 not available: the context reports version " + std::to_string(epoxy_gl_version() / 10) +
            "." + std::to_string(epoxy_gl_version() % 10);
      eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
      eglDestroyContext(display, context);
      eglTerminate(display);
      continue;
    }
    std::unique_ptr<HeadlessContext> out(new HeadlessContext());
    out->state_ = std::make_unique<State>();
    out->state_->display = display;
    out->state_->context = context;
    out->state_->platform = platform;
    return out;
  }
  fail("no headless OpenGL: " + why + " (zhskin needs EGL and OpenGL 4.5; CPU shading still works)");
}

HeadlessContext::~HeadlessContext() {
  if (!state_) return;
  eglMakeCurrent(state_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  eglDestroyContext(state_->display, state_->context);
  eglTerminate(state_->display);
}

void HeadlessContext::make_current() {
  if (!eglMakeCurrent(state_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, state_->context))
    fail("eglMakeCurrent failed");
}

std::string HeadlessContext::renderer() const { return reinterpret_cast<const char*>(glGetString(GL_RENDERER)); }
std::string HeadlessContext::version() const { return reinterpret_cast<const char*>(glGetString(GL_VERSION)); }
std::string HeadlessContext::platform() const { return state_->platform; }

bool headless_gl_available(std::string* why_not) {
  try {
    HeadlessContext::create();
    return true;
  } catch (const Error& e) {
    if (why_not) *why_not = e.what();
    return false;
  }
}

void check_gl_error(const char* what, const char* who) {
  const GLenum e = glGetError();
  if (e != GL_NO_ERROR) {
    char code[16];
    std::snprintf(code, sizeof code, "0x%04x", unsigned(e));
    fail(std::string(who) + "OpenGL error " + code + " in " + what);
  }
}

}  // namespace zhskin::gl
