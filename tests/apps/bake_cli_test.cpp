// zhskin bake / fit through the CLI: a bake killed with SIGKILL mid-way resumes to the same
// bytes as an uninterrupted one; bad input gives one-line errors and exit status 1.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include "test_support.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/procedural.hpp"
#include "tubes.hpp"
#include "zhskin/runtime/character.hpp"

using namespace zhskin;
namespace fs = std::filesystem;

namespace {

using zhskin::test::file_bytes;
const std::string& tube_file() { return zhskin::test::tube_character_file(); }

}  // namespace

TEST(BakeCli, KilledBakeResumesBitIdentical) {
  const std::string cli = zhskin::test::cli_path(), dir = zhskin::test::temp_dir();
  ASSERT_FALSE(cli.empty());
  const std::string common = " --frames 40 --rays 2048 --augment none --threads 2 ";
  auto r = zhskin::test::run_command(cli + " bake " + tube_file() + common + "-o " + dir + "/full.zhbake");
  ASSERT_EQ(r.status, 0) << r.output;

  int killed_with_progress = 0;
  for (int trial = 0; trial < 3; ++trial) {
    const std::string out = dir + "/killed" + std::to_string(trial) + ".zhbake";
    const pid_t pid = zhskin::test::spawn_quiet({cli, "bake", tube_file(), "--frames", "40", "--rays", "2048", "--augment", "none", "--threads", "2", "-o", out});
    // Wait until a few frames are in the checkpoint, then kill at once (no cleanup runs).
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    const std::uintmax_t want = 200000 + 150000 * trial;
    while (std::chrono::steady_clock::now() < deadline) {
      std::error_code ec;
      if (fs::exists(out + ".partial") && fs::file_size(out + ".partial", ec) > want) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    ::kill(pid, SIGKILL);
    int st = 0;
    ::waitpid(pid, &st, 0);
    if (WIFSIGNALED(st)) {
      ++killed_with_progress;
      EXPECT_FALSE(fs::exists(out)) << "a killed bake left a final file";
    }
    r = zhskin::test::run_command(cli + " bake " + tube_file() + common + "--resume -o " + out);
    ASSERT_EQ(r.status, 0) << r.output;
    EXPECT_EQ(file_bytes(out), file_bytes(dir + "/full.zhbake")) << "trial " << trial;
    EXPECT_FALSE(fs::exists(out + ".partial"));
  }
  EXPECT_GT(killed_with_progress, 0) << "no bake was killed part-way (machine too fast?)";

  // Resuming with other settings is refused with a clear message.
  const std::string out = dir + "/mismatch.zhbake";
  const pid_t pid = zhskin::test::spawn_quiet({cli, "bake", tube_file(), "--frames", "40", "--rays", "2048", "--augment", "none", "-o", out});
  while (!fs::exists(out + ".partial")) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  ::kill(pid, SIGKILL);
  ::waitpid(pid, nullptr, 0);
  r = zhskin::test::run_command(cli + " bake " + tube_file() + " --frames 40 --rays 1024 --augment none --resume -o " + out);
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.output.find("other settings"), std::string::npos) << r.output;
}

TEST(BakeCli, FitAndBadInput) {
  const std::string cli = zhskin::test::cli_path(), dir = zhskin::test::temp_dir();
  auto r = zhskin::test::run_command(cli + " bake " + tube_file() + " --frames 8 --rays 128 --augment none -o " + dir + "/small.zhbake");
  ASSERT_EQ(r.status, 0) << r.output;
  r = zhskin::test::run_command(cli + " fit " + dir + "/small.zhbake --holdout every:4 -o " + dir + "/small.zhmodel");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("held-out visibility error"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(dir + "/small.zhmodel"));
  // Another pose feature encoding, computed from the bake's poses; eval and shade follow the model's.
  r = zhskin::test::run_command(cli + " fit " + dir + "/small.zhbake --holdout every:4 --features geometric -o " + dir +
                                "/geo.zhmodel");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("13 geometric features"), std::string::npos) << r.output;
  r = zhskin::test::run_command(cli + " fit " + dir + "/small.zhbake --holdout every:4 --refine-sh 2 -o " + dir +
                                "/refined.zhmodel");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(fs::exists(dir + "/refined.zhmodel"));
  r = zhskin::test::run_command(cli + " eval " + dir + "/geo.zhmodel --bake " + dir + "/small.zhbake --rays 64 --frames 1");
  ASSERT_EQ(r.status, 0) << r.output;
  r = zhskin::test::run_command(cli + " shade " + dir + "/geo.zhmodel --time 0.5 -o " + dir + "/geo.csv");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_GT(fs::file_size(dir + "/geo.csv"), 100u);

  struct Case {
    std::string args, needle;
    int status = 1;  // 2: a usage error (an option's value out of its range)
  };
  const std::vector<Case> cases = {
      {"bake " + dir + "/nothing.x -o " + dir + "/o.zhbake", "nothing.x"},
      {"bake " + tube_file() + " --animation walk -o " + dir + "/o.zhbake", "bend"},
      {"bake " + tube_file() + " --rays 7 -o " + dir + "/o.zhbake", "--rays"},
      {"fit " + dir + "/small.zhbake --holdout sometimes -o " + dir + "/o.zhmodel", "unknown hold-out"},
      {"fit " + dir + "/small.zhbake --holdout blocks:50 -o " + dir + "/o.zhmodel", "holds out no frame"},
      {"fit " + tube_file() + " -o " + dir + "/o.zhmodel", "not a zhskin bake file"},
      {"fit " + dir + "/small.zhbake --encoding polar -o " + dir + "/o.zhmodel", "unknown lobe encoding"},
      {"fit " + dir + "/small.zhbake --refine-sh -1 -o " + dir + "/o.zhmodel", "fit: refine_sh (--refine-sh): -1 is outside [0, 100]", 1},
      {"fit " + dir + "/small.zhbake --features euler -o " + dir + "/o.zhmodel", "unknown pose feature encoding 'euler'"},
  };
  for (const Case& c : cases) {
    r = zhskin::test::run_command(cli + " " + c.args);
    EXPECT_EQ(r.status, c.status) << c.args << "\n" << r.output;
    EXPECT_NE(r.output.find(c.needle), std::string::npos) << c.args << "\n" << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << "not one line: " << r.output;
  }
  EXPECT_FALSE(fs::exists(dir + "/o.zhbake"));
  EXPECT_FALSE(fs::exists(dir + "/o.zhmodel"));
}
