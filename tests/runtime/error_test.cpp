// zhskin::Error's kinds (error.hpp): what a caller can branch on without reading messages.
// Each case makes the failure for real (a missing file, a file of the wrong kind, a bad
// spec string, a write into a directory that does not exist) and checks kind and message.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <functional>
#include <string>

#include "zhskin/runtime/brdf.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/isa.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/procedural.hpp"
#include "zhskin/runtime/synthetic_model.hpp"

using namespace zhskin;
namespace fs = std::filesystem;

namespace {

// The Error `f` throws (fails the test when it throws nothing or something else).
Error thrown_by(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e;
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a zhskin::Error: " << e.what();
    return Error("");
  }
  ADD_FAILURE() << "nothing thrown";
  return Error("");
}

fs::path scratch_dir() {
  const fs::path d = fs::temp_directory_path() / ("zhskin_error_test_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

}  // namespace

TEST(Error, AMissingFileIsAnIoError) {
  const std::string path = (scratch_dir() / "missing.zhmodel").string();
  const Error e = thrown_by([&] { load_model(path); });
  EXPECT_EQ(e.kind(), ErrorKind::io);
  EXPECT_EQ(std::string(e.what()), path + ": does not exist");
}

TEST(Error, AFileOfAnotherKindIsBadInput) {
  const std::string path = (scratch_dir() / "not_a_model.zhmodel").string();
  write_file_atomic(path, std::vector<std::uint8_t>(64, 'x'));
  const Error e = thrown_by([&] { load_model(path); });
  EXPECT_EQ(e.kind(), ErrorKind::bad_input);
  EXPECT_EQ(std::string(e.what()).rfind(path + ": ", 0), 0u) << e.what();
}

TEST(Error, ABadSpecStringIsABadArgument) {
  const Error e = thrown_by([] { parse_brdf("phong:-1"); });
  EXPECT_EQ(e.kind(), ErrorKind::bad_argument);
  EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos);
}

TEST(Error, WritingIntoAMissingDirectoryIsAnIoError) {
  const std::string path = (scratch_dir() / "no" / "such" / "dir" / "out.bin").string();
  const Error e = thrown_by([&] { write_file_atomic(path, {1, 2, 3}); });
  EXPECT_EQ(e.kind(), ErrorKind::io);
  EXPECT_FALSE(fs::exists(path));
}

TEST(Error, FailChoosesTheKindFromThePath) {
  EXPECT_EQ(thrown_by([] { fail("a.bin", "truncated"); }).kind(), ErrorKind::bad_input);
  EXPECT_EQ(thrown_by([] { fail("a.bin", "truncated"); }).what(), std::string("a.bin: truncated"));
  EXPECT_EQ(thrown_by([] { fail("sizes disagree"); }).kind(), ErrorKind::bad_argument);
  EXPECT_EQ(thrown_by([] { fail(ErrorKind::internal, "", "broken invariant"); }).kind(), ErrorKind::internal);
  EXPECT_STREQ(error_kind_name(ErrorKind::io), "I/O");
  EXPECT_STREQ(error_kind_name(ErrorKind::bad_input), "bad input");
}

// Errors whose "path" is no file (an environment variable, an object handed in by the caller)
// are bad arguments (issue 35); the same checks on a file's contents stay bad input (BadModel.*).
TEST(Error, AnUnknownIsaInTheEnvironmentIsABadArgument) {
  ::setenv("ZHSKIN_ISA", "mmx", 1);
  const Error e = thrown_by([] { (void)default_isa(); });
  ::unsetenv("ZHSKIN_ISA");
  EXPECT_EQ(e.kind(), ErrorKind::bad_argument);
  EXPECT_EQ(std::string(e.what()).rfind("ZHSKIN_ISA: unknown ISA 'mmx'", 0), 0u) << e.what();
}

TEST(Error, AnInconsistentModelInMemoryIsABadArgument) {
  TubeParams p;
  p.segments = 4;
  p.rings = 4;
  PoseModel m = synthetic_model(make_bending_tube(p).character);
  m.params_per_vertex += 1;  // no longer the coefficients' layout
  const Error in_memory = thrown_by([&] { m.validate("model"); });
  EXPECT_EQ(in_memory.kind(), ErrorKind::bad_argument) << in_memory.what();
  EXPECT_EQ(std::string(in_memory.what()).rfind("model: ", 0), 0u) << in_memory.what();
}
