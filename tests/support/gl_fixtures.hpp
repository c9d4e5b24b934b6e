// GoogleTest fixtures for the OpenGL tests (tests/gl), two policies:
//   PerTestGlContext: a fresh headless OpenGL 4.5 context per test, the test skipped without one
//     (the renderer and the shadow maps: drawing is optional in a build);
//   SharedGlContext: one context for the whole test binary, created by the first suite that needs
//     it, and a test FAILS without it (the GPU shading path must be tested: CI has Mesa llvmpipe).
#pragma once

#include <gtest/gtest.h>

#include <cstdio>
#include <memory>
#include <string>

#include "zhskin/gl/gl_context.hpp"
#include "zhskin/runtime/error.hpp"

namespace zhskin::test {

class PerTestGlContext : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string why;
    if (!gl::headless_gl_available(&why)) GTEST_SKIP() << "no OpenGL 4.5: " << why;
    context_ = gl::HeadlessContext::create();
  }
  std::unique_ptr<gl::HeadlessContext> context_;
};

// The binary's shared context (null when none could be created).
inline std::unique_ptr<gl::HeadlessContext>& shared_gl_context() {
  static std::unique_ptr<gl::HeadlessContext> c;
  return c;
}

class SharedGlContext : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    std::unique_ptr<gl::HeadlessContext>& c = shared_gl_context();
    if (c) return;
    try {
      c = gl::HeadlessContext::create();
      std::printf("GPU shading on: %s (%s, %s)\n", c->renderer().c_str(), c->version().c_str(), c->platform().c_str());
    } catch (const Error& e) {
      std::printf("no OpenGL 4.5: %s\n", e.what());
    }
  }
  void SetUp() override {
    ASSERT_TRUE(shared_gl_context() != nullptr)
        << "no headless OpenGL 4.5 context: the GPU path cannot be tested (CI has Mesa llvmpipe; install it "
           "with scripts/install-deps)";
    shared_gl_context()->make_current();
  }
};

}  // namespace zhskin::test
