// The headless EGL context: OpenGL 4.5 core, usable without a window (llvmpipe here).
#include <epoxy/gl.h>
#include <gtest/gtest.h>

#include "zhskin/gl/gl_context.hpp"

namespace zhskin::gl {
namespace {

TEST(HeadlessContext, OffersOpenGL45CoreWithComputeShaders) {
  auto context = HeadlessContext::create();
  ASSERT_NE(context, nullptr);
  EXPECT_GE(epoxy_gl_version(), 45);
  EXPECT_FALSE(context->renderer().empty());
  GLint profile = 0;
  glGetIntegerv(GL_CONTEXT_PROFILE_MASK, &profile);
  EXPECT_TRUE(profile & GL_CONTEXT_CORE_PROFILE_BIT);
  GLint groups = 0;
  glGetIntegeri_v(GL_MAX_COMPUTE_WORK_GROUP_COUNT, 0, &groups);
  EXPECT_GT(groups, 0);
  std::printf("renderer: %s, version %s, platform %s\n", context->renderer().c_str(), context->version().c_str(),
              context->platform().c_str());
}

TEST(HeadlessContext, ClearsAFramebufferAndReadsItBack) {
  auto context = HeadlessContext::create();
  GLuint fbo = 0, colour = 0;
  glCreateFramebuffers(1, &fbo);
  glCreateRenderbuffers(1, &colour);
  glNamedRenderbufferStorage(colour, GL_RGBA8, 4, 4);
  glNamedFramebufferRenderbuffer(fbo, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, colour);
  ASSERT_EQ(glCheckNamedFramebufferStatus(fbo, GL_FRAMEBUFFER), GLenum(GL_FRAMEBUFFER_COMPLETE));
  glBindFramebuffer(GL_FRAMEBUFFER, fbo);
  glViewport(0, 0, 4, 4);
  glClearColor(1.0f, 0.5f, 0.0f, 1.0f);
  glClear(GL_COLOR_BUFFER_BIT);
  unsigned char pixel[4] = {};
  glReadPixels(1, 2, 1, 1, GL_RGBA, GL_UNSIGNED_BYTE, pixel);
  EXPECT_EQ(pixel[0], 255);
  EXPECT_NEAR(pixel[1], 128, 1);
  EXPECT_EQ(pixel[2], 0);
  glDeleteFramebuffers(1, &fbo);
  glDeleteRenderbuffers(1, &colour);
}

}  // namespace
}  // namespace zhskin::gl
