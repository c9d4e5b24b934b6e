// No lost work (docs/robustness.md): one `zhskin bake` killed with SIGKILL at 5 random
// moments in a row, each run resuming the checkpoint the previous one left, ends with a bake
// file bit-identical to an uninterrupted bake, and no killed run ever leaves a final file
// that differs from it. Each moment is uniform over the time the run should need (the
// uninterrupted bake's wall time times the share of frames not yet in the checkpoint), so
// kills land anywhere: before the first frame, mid-frame, mid-record, during the final
// write. Every resumed run must take exactly the complete records of the checkpoint it
// found. ZHSKIN_KILL_SEED=N replays a sequence.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>

#include "test_support.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

std::string file_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

// Starts args[0] with stdout and stderr into log.
pid_t spawn(const std::vector<std::string>& args, const std::string& log) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  return pid;
}

// Waits for pid until deadline; kills it with SIGKILL then. Returns true when it was killed.
bool kill_at(pid_t pid, Clock::time_point when) {
  while (Clock::now() < when) {
    int st = 0;
    if (::waitpid(pid, &st, WNOHANG) == pid) return false;  // finished first
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  ::kill(pid, SIGKILL);
  int st = 0;
  ::waitpid(pid, &st, 0);
  return WIFSIGNALED(st) && WTERMSIG(st) == SIGKILL;
}

}  // namespace

TEST(KillResume, FiveRandomKillsInARowEndBitIdentical) {
  const std::string cli = zhskin::test::cli_path(), dir = zhskin::test::temp_dir() + "/kill";
  ASSERT_FALSE(cli.empty());
  fs::create_directories(dir);
  TubeParams p;
  p.segments = 20;
  p.rings = 15;
  p.clip_keys = 8;
  const std::string character = dir + "/tube.zhchar";
  save_character(character, make_bending_tube(p).character);
  const std::vector<std::string> bake = {cli, "bake", character, "--frames", "40", "--rays", "1024", "--augment", "none", "--threads", "2"};

  // The uninterrupted bake, timed: the kill moments are drawn over its wall time.
  auto args = bake;
  args.insert(args.end(), {"-o", dir + "/full.zhbake"});
  const auto t0 = Clock::now();
  const pid_t ref = spawn(args, dir + "/full.log");
  int st = 0;
  ::waitpid(ref, &st, 0);
  const double full_s = std::chrono::duration<double>(Clock::now() - t0).count();
  ASSERT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << file_bytes(dir + "/full.log");
  const std::string reference = file_bytes(dir + "/full.zhbake");
  ASSERT_FALSE(reference.empty());

  // Record size of the checkpoint (docs/formats.md): frame index, features, two SH blocks, checksum.
  const Bake full = load_bake(dir + "/full.zhbake");
  const std::uintmax_t header = 44, record = 4 + 8 * full.feature_spec.size() + 2 * 4 * kShCoeffs * full.vertex_count() + 8;
  const std::size_t frames = full.frame_count();
  auto records_in = [&](const std::string& partial) -> std::size_t {
    std::error_code ec;
    const auto n = fs::file_size(partial, ec);
    return ec || n < header ? 0 : static_cast<std::size_t>((n - header) / record);
  };

  std::uint64_t seed = std::random_device{}();
  if (const char* s = std::getenv("ZHSKIN_KILL_SEED")) seed = std::strtoull(s, nullptr, 10);
  std::mt19937_64 rng(seed);
  SCOPED_TRACE("ZHSKIN_KILL_SEED=" + std::to_string(seed) + ", uninterrupted bake " + std::to_string(full_s) + " s");

  const std::string out = dir + "/killed.zhbake", partial = out + ".partial";
  int killed = 0;
  auto resumed_frames = [](const std::string& log) -> long {
    const std::string text = file_bytes(log);
    const auto at = text.find(" resumed)");
    if (at == std::string::npos) return -1;
    const auto open = text.rfind('(', at);
    return std::strtol(text.c_str() + open + 1, nullptr, 10);
  };
  for (int trial = 0; trial <= 5; ++trial) {
    const bool last = trial == 5;  // the sixth run is not killed
    const std::size_t before = records_in(partial);
    args = bake;
    if (trial > 0) args.push_back("--resume");
    args.insert(args.end(), {"-o", out});
    const double left = full_s * double(frames - std::min(before, frames)) / double(frames);
    const double at = std::uniform_real_distribution<double>(0.0, std::max(left, 0.05))(rng);
    const std::string log = dir + "/trial" + std::to_string(trial) + ".log";
    const auto start = Clock::now();
    const pid_t pid = spawn(args, log);
    bool was_killed = false;
    if (last) {
      ::waitpid(pid, &st, 0);
      ASSERT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << file_bytes(log);
    } else {
      was_killed = kill_at(pid, start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(at)));
      killed += was_killed;
    }
    std::printf("run %d: checkpoint held %zu of %zu frames; %s\n", trial, before, frames,
                last ? "not killed" : ((was_killed ? "killed at " : "finished before ") + std::to_string(at) + " s").c_str());
    // A resumed run that got as far as its summary took every complete record it found.
    if (trial > 0 && resumed_frames(log) >= 0) {
      EXPECT_EQ(resumed_frames(log), long(before)) << file_bytes(log);
    }
    // A final file, when there is one, is never a partial or different one.
    if (fs::exists(out)) {
      EXPECT_EQ(file_bytes(out), reference) << "run " << trial;
    }
    if (!was_killed && !last) fs::remove(out);
  }
  EXPECT_EQ(file_bytes(out), reference) << "the resumed bake differs from the uninterrupted one";
  EXPECT_FALSE(fs::exists(partial)) << "the checkpoint outlived the bake";
  EXPECT_GE(killed, 3) << "most kills should land mid-bake";
  std::printf("%d of 5 runs killed mid-bake\n", killed);
}
