// Every input a fuzz target ever found (tests/data/bad/fuzz/<target>/, docs/robustness.md)
// is run again through that target's own harness, compiled in here: each must end in a
// zhskin::Error or a clean read, never a crash, a sanitizer report (make test-asan) or
// another exception. tests/data/bad/fuzz/assimp_crash/ holds inputs that crash assimp
// itself (not fixable here): imported with the default isolation they must come back as
// the one-line "importer crashed" error; tests/data/bad/fuzz/assimp_hang/ holds inputs that
// send assimp into a near-endless loop: with a 2 s CPU limit they must come back as the
// "ran past its CPU-time limit" error.
#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <map>

#include "test_support.hpp"
#include "zhskin/offline/import.hpp"
#include "zhskin/runtime/io.hpp"

// Each harness defines LLVMFuzzerTestOneInput; renamed here, one function per target.
#define LLVMFuzzerTestOneInput fuzz_character_input
#include "../../fuzz/fuzz_character.cpp"
#undef LLVMFuzzerTestOneInput
#define LLVMFuzzerTestOneInput fuzz_bake_input
#include "../../fuzz/fuzz_bake.cpp"
#undef LLVMFuzzerTestOneInput
#define LLVMFuzzerTestOneInput fuzz_bake_body_input
#include "../../fuzz/fuzz_bake_body.cpp"
#undef LLVMFuzzerTestOneInput
#define LLVMFuzzerTestOneInput fuzz_model_input
#include "../../fuzz/fuzz_model.cpp"
#undef LLVMFuzzerTestOneInput
#define LLVMFuzzerTestOneInput fuzz_model_body_input
#include "../../fuzz/fuzz_model_body.cpp"
#undef LLVMFuzzerTestOneInput
#define LLVMFuzzerTestOneInput fuzz_checkpoint_input
#include "../../fuzz/fuzz_checkpoint.cpp"
#undef LLVMFuzzerTestOneInput
#define LLVMFuzzerTestOneInput fuzz_kernel_table_input
#include "../../fuzz/fuzz_kernel_table.cpp"
#undef LLVMFuzzerTestOneInput
#define LLVMFuzzerTestOneInput fuzz_environment_input
#include "../../fuzz/fuzz_environment.cpp"
#undef LLVMFuzzerTestOneInput
#define LLVMFuzzerTestOneInput fuzz_import_input
#include "../../fuzz/fuzz_import.cpp"
#undef LLVMFuzzerTestOneInput

namespace fs = std::filesystem;

TEST(FuzzRegression, EveryFoundInputIsHandled) {
  using Harness = int (*)(const std::uint8_t*, std::size_t);
  const std::map<std::string, Harness> harness = {
      {"fuzz_character", fuzz_character_input},     {"fuzz_bake", fuzz_bake_input},
      {"fuzz_bake_body", fuzz_bake_body_input},     {"fuzz_model", fuzz_model_input},
      {"fuzz_model_body", fuzz_model_body_input},   {"fuzz_checkpoint", fuzz_checkpoint_input},
      {"fuzz_kernel_table", fuzz_kernel_table_input}, {"fuzz_environment", fuzz_environment_input},
      {"fuzz_import", fuzz_import_input}};
  setenv("ZHSKIN_FUZZ_TMP", zhskin::test::temp_dir().c_str(), 1);
  const fs::path root = fs::path(zhskin::test::source_dir()) / "tests/data/bad/fuzz";
  std::size_t cases = 0;
  for (const auto& dir : fs::directory_iterator(root)) {
    if (!dir.is_directory()) continue;
    const std::string target = dir.path().filename().string();
    if (target == "assimp_crash") {
      for (const auto& f : fs::directory_iterator(dir.path())) {
        const std::vector<std::uint8_t> bytes = zhskin::read_file(f.path().string());
        const std::string e = zhskin::test::expect_error(
            [&] { (void)zhskin::import_character_from_memory(bytes.data(), bytes.size(), f.path().string()); });
        EXPECT_NE(e.find("the importer (assimp) crashed"), std::string::npos) << e;
        ++cases;
      }
      continue;
    }
    if (target == "assimp_hang") {
      zhskin::ImportOptions options;
      options.isolate_cpu_seconds = 2;
      for (const auto& f : fs::directory_iterator(dir.path())) {
        const std::vector<std::uint8_t> bytes = zhskin::read_file(f.path().string());
        const std::string e = zhskin::test::expect_error([&] {
          (void)zhskin::import_character_from_memory(bytes.data(), bytes.size(), f.path().string(), options);
        });
        EXPECT_NE(e.find("ran past its CPU-time limit (2 s)"), std::string::npos) << e;
        ++cases;
      }
      continue;
    }
    ASSERT_TRUE(harness.count(target)) << "no harness for " << dir.path();
    for (const auto& f : fs::directory_iterator(dir.path())) {
      SCOPED_TRACE(f.path().string());
      const std::vector<std::uint8_t> bytes = zhskin::read_file(f.path().string());
      EXPECT_NO_THROW(harness.at(target)(bytes.data(), bytes.size()));
      ++cases;
    }
  }
  EXPECT_GT(cases, 0u);
  std::printf("%zu found inputs replayed\n", cases);
}
