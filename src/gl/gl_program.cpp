// build_program (gl_program.hpp): compile, link, and one-line driver logs in the errors.
#include "gl_program.hpp"

#include <algorithm>
#include <cstring>
#include <vector>

#include "zhskin/runtime/error.hpp"

namespace zhskin::gl::detail {

namespace {

std::string one_line(std::string log) {
  log.resize(std::strlen(log.c_str()));  // up to the driver's terminating NUL
  std::replace(log.begin(), log.end(), '\n', ' ');
  return log;
}

}  // namespace

GLuint build_program(std::initializer_list<std::pair<GLenum, const char*>> stages, const std::string& what) {
  std::vector<GLuint> shaders;
  const auto delete_shaders = [&] {
    for (GLuint s : shaders) glDeleteShader(s);
  };
  for (const auto& [type, source] : stages) {
    const GLuint s = glCreateShader(type);
    shaders.push_back(s);
    glShaderSource(s, 1, &source, nullptr);
    glCompileShader(s);
    GLint ok = 0;
    glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
    if (!ok) {
      GLint len = 0;
      glGetShaderiv(s, GL_INFO_LOG_LENGTH, &len);
      std::string log(std::size_t(std::max(len, 1)), '\0');
      glGetShaderInfoLog(s, len, nullptr, log.data());
      delete_shaders();
      fail(what + " shader does not compile: " + one_line(log));
    }
  }
  const GLuint program = glCreateProgram();
  for (GLuint s : shaders) glAttachShader(program, s);
  glLinkProgram(program);
  delete_shaders();  // the program keeps them while it lives
  GLint ok = 0;
  glGetProgramiv(program, GL_LINK_STATUS, &ok);
  if (!ok) {
    GLint len = 0;
    glGetProgramiv(program, GL_INFO_LOG_LENGTH, &len);
    std::string log(std::size_t(std::max(len, 1)), '\0');
    glGetProgramInfoLog(program, len, nullptr, log.data());
    glDeleteProgram(program);
    fail(what + " program does not link: " + one_line(log));
  }
  return program;
}

}  // namespace zhskin::gl::detail
