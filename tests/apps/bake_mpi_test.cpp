// zhskin bake --mpi and --batch through the CLI. The reference is always the plain
// single-process `zhskin bake` of the same character and settings:
//  - 2- and 3-rank bakes (mpirun --oversubscribe) of FBX/animation_with_skeleton.fbx and of
//    the procedural bending tube give the same bytes;
//  - a rank killed with SIGKILL mid-bake, then a --resume (with another rank count), gives
//    the same bytes and reuses the frames the part files hold;
//  - a batch bakes every job to the same bytes as single bakes, then skips what is done
//    (with and without MPI, jobs over all ranks or whole jobs per rank) and re-bakes a job
//    whose settings changed or whose output is damaged;
//  - bad batch files give one-line errors naming the file.
// Without MPI (ZHSKIN_MPIEXEC unset) the MPI cases are skipped and `--mpi` must say so.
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

using namespace zhskin;
namespace fs = std::filesystem;

namespace {

#ifdef ZHSKIN_MPIEXEC
constexpr const char* kMpiexec = ZHSKIN_MPIEXEC;
#else
constexpr const char* kMpiexec = "";
#endif

void write_text(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
}

const std::string& fbx() {
  static const std::string p = zhskin::test::assimp_model("FBX/animation_with_skeleton.fbx");
  return p;
}

using zhskin::test::file_bytes;

// The procedural character (src/runtime/procedural.cpp) as a character file.
const std::string& tube() { return zhskin::test::tube_character_file(); }

// mpirun may run as root here (containers); -q keeps its banners out of the output.
void allow_root() {
  ::setenv("OMPI_ALLOW_RUN_AS_ROOT", "1", 1);
  ::setenv("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1", 1);
}

std::string mpirun(int ranks) {
  return std::string(kMpiexec) + " -q --oversubscribe -np " + std::to_string(ranks) + " ";
}

zhskin::test::CommandResult run(const std::string& args) {
  return zhskin::test::run_command(zhskin::test::cli_path() + " " + args);
}
zhskin::test::CommandResult run_mpi(int ranks, const std::string& args) {
  allow_root();
  return zhskin::test::run_command(mpirun(ranks) + zhskin::test::cli_path() + " " + args);
}

#define REQUIRE_MPI()                                                    \
  do {                                                                   \
    if (std::string(kMpiexec).empty()) GTEST_SKIP() << "built without MPI"; \
  } while (0)

// The pid of the process of MPI rank `rank` that mpirun `launcher` started on this node.
pid_t find_rank(pid_t launcher, int rank) {
  const std::string want = "OMPI_COMM_WORLD_RANK=" + std::to_string(rank);
  for (const auto& e : fs::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream stat(e.path() / "stat");
    std::string line;
    std::getline(stat, line);
    const auto close = line.rfind(')');
    if (close == std::string::npos) continue;
    char state;
    int ppid = 0;
    if (std::sscanf(line.c_str() + close + 1, " %c %d", &state, &ppid) != 2 || ppid != launcher) continue;
    const std::string env = file_bytes((e.path() / "environ").string());
    std::size_t at = 0;
    while (at < env.size()) {
      const std::size_t end = env.find('\0', at);
      if (env.compare(at, end - at, want) == 0) return std::stoi(name);
      if (end == std::string::npos) break;
      at = end + 1;
    }
  }
  return -1;
}

}  // namespace

TEST(BakeMpi, RanksGiveTheSingleProcessBytes) {
  REQUIRE_MPI();
  const std::string dir = zhskin::test::temp_dir();
  struct Case {
    std::string name, character, settings;
  };
  const std::vector<Case> cases = {
      {"fbx", fbx(), " --frames 5 --rays 128 --augment none --threads 1 "},
      {"tube", tube(), " --frames 7 --rays 256 --augment none --threads 1 --seed 5 "},
  };
  for (const Case& c : cases) {
    const std::string single = dir + "/" + c.name + "_single.zhbake";
    auto r = run("bake " + c.character + c.settings + "-o " + single);
    ASSERT_EQ(r.status, 0) << r.output;
    const Bake b = load_bake(single);
    ASSERT_GT(b.frame_count(), 2u);
    // (The FBX file's mesh faces inwards in the file itself; the importer turns it outward,
    // so both characters have non-zero visibility.)
    EXPECT_TRUE(std::any_of(b.visibility.begin(), b.visibility.end(), [](float v) { return v != 0; })) << c.name;
    for (int ranks : {2, 3}) {
      const std::string out = dir + "/" + c.name + "_np" + std::to_string(ranks) + ".zhbake";
      r = run_mpi(ranks, "bake " + c.character + c.settings + "--mpi -o " + out);
      ASSERT_EQ(r.status, 0) << r.output;
      EXPECT_NE(r.output.find("over " + std::to_string(ranks) + " ranks"), std::string::npos) << r.output;
      EXPECT_EQ(file_bytes(out), file_bytes(single)) << c.name << " on " << ranks << " ranks";
      EXPECT_FALSE(fs::exists(out + ".partial.r0")) << "part files left behind";
      EXPECT_FALSE(fs::exists(out + ".partial.r1"));
    }
  }
}

TEST(BakeMpi, KilledRankThenResumeGivesTheSameBytes) {
  REQUIRE_MPI();
  allow_root();
  const std::string dir = zhskin::test::temp_dir(), cli = zhskin::test::cli_path();
  const std::vector<std::string> settings = {"--frames", "24", "--rays", "2048", "--augment", "none", "--threads", "1"};
  std::string flat;
  for (const auto& s : settings) flat += " " + s;
  const std::string single = dir + "/single.zhbake";
  auto r = run("bake " + tube() + flat + " -o " + single);
  ASSERT_EQ(r.status, 0) << r.output;

  const std::size_t vertices = load_character(tube()).vertex_count();
  int killed = 0;
  for (int trial = 0; trial < 2 && killed == 0; ++trial) {
    const std::string out = dir + "/killed" + std::to_string(trial) + ".zhbake";
    std::vector<std::string> args = {kMpiexec, "-q", "--oversubscribe", "-np", "2", cli, "bake", tube()};
    args.insert(args.end(), settings.begin(), settings.end());
    args.insert(args.end(), {"--mpi", "-o", out});
    const pid_t launcher = zhskin::test::spawn_quiet(args);
    // Once rank 1's part file holds two frames, SIGKILL rank 1 (mpirun then ends the job).
    const std::string part = out + ".partial.r1";
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    pid_t victim = -1;
    while (std::chrono::steady_clock::now() < deadline) {
      std::error_code ec;
      if (victim < 0) victim = find_rank(launcher, 1);
      if (victim > 0 && fs::exists(part) && fs::file_size(part, ec) > 2 * vertices * 128 + 64) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    ASSERT_GT(victim, 0) << "rank 1 not found";
    ::kill(victim, SIGKILL);
    int st = 0;
    ::waitpid(launcher, &st, 0);
    if (WIFEXITED(st) && WEXITSTATUS(st) == 0) continue;  // it finished first: try again
    ++killed;
    EXPECT_FALSE(fs::exists(out)) << "a killed bake left a final file";
    EXPECT_TRUE(fs::exists(part));

    // Resuming with other settings is refused in one line (from rank 0) and keeps the parts.
    const auto part_bytes = fs::file_size(part);
    r = run_mpi(2, "bake " + tube() + " --frames 24 --rays 1024 --augment none --threads 1 --mpi --resume -o " + out);
    EXPECT_NE(r.status, 0);
    EXPECT_NE(r.output.find("other settings"), std::string::npos) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
    EXPECT_EQ(fs::file_size(part), part_bytes);

    // Resume on 3 ranks: the part files of both old ranks are reused.
    r = run_mpi(3, "bake " + tube() + flat + " --mpi --resume -o " + out);
    ASSERT_EQ(r.status, 0) << r.output;
    EXPECT_EQ(r.output.find("(0 resumed)"), std::string::npos) << "nothing reused:\n" << r.output;
    EXPECT_EQ(file_bytes(out), file_bytes(single));
    EXPECT_FALSE(fs::exists(part));
  }
  EXPECT_EQ(killed, 1) << "no bake was killed part-way (machine too fast?)";

}

TEST(BakeBatch, BakesThenSkipsWhatIsDone) {
  const std::string dir = zhskin::test::temp_dir();
  fs::create_directories(dir + "/batch");
  // Relative paths are resolved against the job file's directory.
  const std::string jobs = dir + "/batch/jobs.json";
  auto job_file = [&](int tube_rays) {
    write_text(jobs, R"({
  "comment": "two small jobs",
  "settings": {"frames": 4, "rays": 128, "seed": 3},
  "jobs": [
    {"character": ")" + fbx() + R"(", "output": "out/fbx.zhbake"},
    {"character": "../tube.zhchar", "output": "out/tube.zhbake", "rays": )" +
                         std::to_string(tube_rays) + R"(, "frames": 5}
  ]
})");
  };
  ASSERT_EQ(fs::path(tube()).parent_path().string(), dir);
  job_file(256);
  auto r = run("bake --batch " + jobs + " --augment none" + " --threads 1");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("2 baked, 0 skipped, 0 failed"), std::string::npos) << r.output;
  const std::string fbx_out = dir + "/batch/out/fbx.zhbake", tube_out = dir + "/batch/out/tube.zhbake";
  r = run("bake " + fbx() + " --frames 4 --rays 128 --seed 3 --augment none --threads 1 -o " + dir + "/fbx_ref.zhbake");
  ASSERT_EQ(r.status, 0) << r.output;
  r = run("bake " + tube() + " --frames 5 --rays 256 --seed 3 --augment none --threads 1 -o " + dir + "/tube_ref.zhbake");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(file_bytes(fbx_out), file_bytes(dir + "/fbx_ref.zhbake"));
  EXPECT_EQ(file_bytes(tube_out), file_bytes(dir + "/tube_ref.zhbake"));

  // Again: nothing to do, files untouched.
  const auto fbx_time = fs::last_write_time(fbx_out), tube_time = fs::last_write_time(tube_out);
  r = run("bake --batch " + jobs + " --augment none");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("0 baked, 2 skipped"), std::string::npos) << r.output;
  EXPECT_EQ(fs::last_write_time(fbx_out), fbx_time);
  EXPECT_EQ(fs::last_write_time(tube_out), tube_time);

  // One job's settings change: only it is baked again.
  job_file(512);
  r = run("bake --batch " + jobs + " --augment none" + " --threads 1");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("1 baked, 1 skipped"), std::string::npos) << r.output;
  EXPECT_EQ(fs::last_write_time(fbx_out), fbx_time);
  EXPECT_EQ(load_bake(tube_out).settings.rays, 512);

  // A damaged output counts as not baked.
  {
    std::fstream f(fbx_out, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(100);
    f.put('\x5a');
  }
  r = run("bake --batch " + jobs + " --augment none" + " --threads 1");
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("1 baked, 1 skipped"), std::string::npos) << r.output;
  EXPECT_EQ(file_bytes(fbx_out), file_bytes(dir + "/fbx_ref.zhbake"));

  if (!std::string(kMpiexec).empty()) {
    // Under MPI, each job over all ranks (--mpi-unit frame): skips the same job, bakes the
    // missing one across the ranks, same bytes.
    r = run("bake " + tube() + " --frames 5 --rays 512 --seed 3 --augment none --threads 1 -o " + dir + "/tube_ref.zhbake");
    ASSERT_EQ(r.status, 0) << r.output;
    fs::remove(tube_out);
    r = run_mpi(2, "bake --batch " + jobs + " --augment none" + " --mpi --mpi-unit frame --threads 1");
    ASSERT_EQ(r.status, 0) << r.output;
    EXPECT_NE(r.output.find("1 baked, 1 skipped"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("over 2 ranks"), std::string::npos) << r.output;
    EXPECT_EQ(file_bytes(tube_out), file_bytes(dir + "/tube_ref.zhbake"));
    // Whole jobs per rank (auto: 2 jobs, 2 ranks): job 2 on rank 1, same bytes; then all skipped.
    fs::remove(tube_out);
    r = run_mpi(2, "bake --batch " + jobs + " --augment none" + " --mpi --threads 1");
    ASSERT_EQ(r.status, 0) << r.output;
    EXPECT_NE(r.output.find("[2/2] rank 1: baking"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("1 baked, 1 skipped"), std::string::npos) << r.output;
    EXPECT_EQ(file_bytes(tube_out), file_bytes(dir + "/tube_ref.zhbake"));
    r = run_mpi(3, "bake --batch " + jobs + " --augment none" + " --mpi --mpi-unit job");
    ASSERT_EQ(r.status, 0) << r.output;
    EXPECT_NE(r.output.find("0 baked, 2 skipped"), std::string::npos) << r.output;
  }
}

TEST(BakeBatch, BadInputOneLineErrors) {
  const std::string dir = zhskin::test::temp_dir();
  struct Case {
    std::string text, needle;
  };
  const std::vector<Case> cases = {
      {"{\"jobs\": [", "not a valid JSON"},
      {"[1, 2]", "\"jobs\" array"},
      {"{\"jobs\": []}", "non-empty"},
      {"{\"jobs\": [{\"character\": \"a.x\"}]}", "needs \"character\" and \"output\""},
      {"{\"jobs\": [{\"character\": \"a.x\", \"output\": \"o\", \"rayz\": 3}]}", "unknown key \"rayz\""},
      {"{\"jobs\": [{\"character\": \"a.x\", \"output\": \"o\", \"rays\": \"many\"}]}", "\"rays\" must be an integer"},
      {"{\"settings\": {\"seed\": -1}, \"jobs\": [{\"character\": \"a.x\", \"output\": \"o\"}]}", "\"seed\""},
      {"{\"jobs\": [{\"character\": \"a.x\", \"output\": \"o\"}, {\"character\": \"b.x\", \"output\": \"o\"}]}",
       "already written"},
      {"{\"jobz\": 1, \"jobs\": [{\"character\": \"a.x\", \"output\": \"o\"}]}", "unknown top-level key"},
  };
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const std::string f = dir + "/bad" + std::to_string(i) + ".json";
    write_text(f, cases[i].text);
    const auto r = run("bake --batch " + f + " --augment none");
    EXPECT_EQ(r.status, 1) << cases[i].text << "\n" << r.output;
    EXPECT_NE(r.output.find(f), std::string::npos) << r.output;
    EXPECT_NE(r.output.find(cases[i].needle), std::string::npos) << cases[i].text << "\n" << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << "not one line: " << r.output;
  }
  // A job that fails (missing character) is reported; the others still run; exit status 1.
  const std::string f = dir + "/partly.json";
  write_text(f, "{\"settings\": {\"frames\": 2, \"rays\": 64}, \"jobs\": [{\"character\": \"missing.x\", \"output\": "
                "\"m.zhbake\"}, {\"character\": \"" + tube() + "\", \"output\": \"t.zhbake\"}]}");
  auto r = run("bake --batch " + f + " --augment none --threads 1");
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_NE(r.output.find("missing.x"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("1 baked, 0 skipped, 1 failed"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(dir + "/t.zhbake"));
  EXPECT_FALSE(fs::exists(dir + "/m.zhbake"));

  r = run("bake --batch " + f + " " + tube() + " -o x.zhbake");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.output.find("give no FILE or -o"), std::string::npos) << r.output;
  r = run("bake " + tube());
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.output.find("-o OUTPUT are required"), std::string::npos) << r.output;
  if (std::string(kMpiexec).empty()) {
    r = run("bake " + tube() + " --mpi -o " + dir + "/x.zhbake");
    EXPECT_EQ(r.status, 1);
    EXPECT_NE(r.output.find("built without MPI"), std::string::npos) << r.output;
  } else {
    // Under mpirun without --mpi every rank would bake everything: refused.
    r = run_mpi(2, "bake " + tube() + " --frames 2 --rays 64 --augment none -o " + dir + "/x.zhbake");
    EXPECT_NE(r.status, 0);
    EXPECT_NE(r.output.find("without --mpi"), std::string::npos) << r.output;
    // A bad character under --mpi: one error line, from rank 0 only.
    r = run_mpi(3, "bake " + dir + "/nothing.x --mpi -o " + dir + "/x.zhbake");
    EXPECT_NE(r.status, 0);
    EXPECT_NE(r.output.find("nothing.x"), std::string::npos) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
    // An output directory that does not exist: refused before baking, in one line.
    r = run_mpi(2, "bake " + tube() + " --frames 2 --rays 64 --augment none --mpi -o " + dir + "/no/such/x.zhbake");
    EXPECT_NE(r.status, 0);
    EXPECT_NE(r.output.find("cannot write: directory " + dir + "/no/such does not exist"), std::string::npos) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  }
  EXPECT_FALSE(fs::exists(dir + "/x.zhbake"));
}
