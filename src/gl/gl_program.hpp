// Shader programs for the GL library's two users (gpu_shade.cpp: compute; gl_render.cpp:
// vertex + fragment). Internal header.
#pragma once

#include <epoxy/gl.h>

#include <initializer_list>
#include <string>
#include <utility>

namespace zhskin::gl::detail {

// Compiles every (stage type, source) and links them into one program. Throws Error
// "<what> shader does not compile: <log>" or "<what> program does not link: <log>", the
// driver's log on one line, and deletes what it created.
GLuint build_program(std::initializer_list<std::pair<GLenum, const char*>> stages, const std::string& what);

}  // namespace zhskin::gl::detail
