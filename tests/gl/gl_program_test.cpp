// build_program (src/gl/gl_program.hpp): compiles and links the stages, and turns a driver
// failure into one line naming what failed.
#include "../../src/gl/gl_program.hpp"

#include <gtest/gtest.h>

#include <algorithm>

#include "test_support.hpp"
#include "zhskin/gl/gl_context.hpp"

namespace zhskin::gl {
namespace {

constexpr const char* kCompute = "#version 450\nlayout(local_size_x = 1) in;\nvoid main() {}\n";

TEST(GlProgram, LinksAComputeProgram) {
  auto context = HeadlessContext::create();
  ASSERT_NE(context, nullptr);
  const GLuint p = detail::build_program({{GL_COMPUTE_SHADER, kCompute}}, "test");
  EXPECT_TRUE(glIsProgram(p));
  glDeleteProgram(p);
}

TEST(GlProgram, FailuresAreOneLineNamingTheProgram) {
  auto context = HeadlessContext::create();
  ASSERT_NE(context, nullptr);
  const std::string compile = test::expect_error(
      [] { detail::build_program({{GL_COMPUTE_SHADER, "#version 450\nvoid main() { not glsl; }\n"}}, "the test"); });
  EXPECT_EQ(compile.rfind("the test shader does not compile: ", 0), 0u) << compile;
  EXPECT_EQ(std::count(compile.begin(), compile.end(), '\n'), 0) << compile;
  // A vertex shader that writes an output the fragment shader reads with another type
  // compiles stage by stage and fails only at link time.
  const char* vs = "#version 450\nlayout(location = 0) out vec4 c;\nvoid main() { c = vec4(1); gl_Position = vec4(0); }\n";
  const char* fs = "#version 450\nlayout(location = 0) flat in ivec4 c;\nout vec4 o;\nvoid main() { o = vec4(c); }\n";
  const std::string link = test::expect_error(
      [&] { detail::build_program({{GL_VERTEX_SHADER, vs}, {GL_FRAGMENT_SHADER, fs}}, "the test"); });
  EXPECT_EQ(link.rfind("the test program does not link: ", 0), 0u) << link;
  EXPECT_EQ(std::count(link.begin(), link.end(), '\n'), 0) << link;
}

}  // namespace
}  // namespace zhskin::gl
