// Every output of every command that writes one (bake, fit, ambient, shade, render, light,
// demo), given what is not a plain new file (issue 33; docs/robustness.md, "Outputs that are
// not files"): a FIFO (read by the test while the command runs), /dev/null and /dev/full, a
// symbolic link to a file, to a directory and a dangling one, an existing directory, a
// read-only directory, a symbolic link planted at the temporary name the old scheme used, and
// a file-size limit. Each is written through, written atomically onto the link's target, or
// refused in one line naming the path with exit status 1; the node is left as it was. Each run
// is killed after 120 s (`timeout`), so a command that waits on a FIFO fails instead of hanging.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "small_pipeline.hpp"
#include "test_support.hpp"

namespace fs = std::filesystem;
using zhskin::test::small_pipeline;

namespace {

struct Outcome {
  int status;
  std::string output;
};

std::string dir_for(const std::string& name) {
  const std::string d = zhskin::test::temp_dir() + "/" + name;
  fs::create_directories(d);
  return d;
}

Outcome cli(const std::string& args, const std::string& prefix = "") {
  const auto r = zhskin::test::run_command(prefix + "timeout -k 2 120 " + zhskin::test::cli_path() + " " + args);
  return {r.status, r.output};
}

std::string substitute(std::string args, const std::string& file) {
  const auto at = args.find("{}");
  return args.replace(at, 2, file);
}

std::string last_line(const std::string& s) {
  std::string t = s;
  while (!t.empty() && t.back() == '\n') t.pop_back();
  const auto at = t.rfind('\n');
  return at == std::string::npos ? t : t.substr(at + 1);
}

// Refused before any work: one line, exit 1, naming the path and saying `problem`.
void expect_refused(const Outcome& o, const std::string& path, const std::string& problem) {
  EXPECT_EQ(o.status, 1) << o.output;
  EXPECT_EQ(std::count(o.output.begin(), o.output.end(), '\n'), 1) << "not one line: " << o.output;
  EXPECT_NE(o.output.find(path), std::string::npos) << "path not named: " << o.output;
  EXPECT_NE(o.output.find(problem), std::string::npos) << "expected '" << problem << "' in: " << o.output;
}

// Failed while writing, after the work (which may have printed progress): exit 1 and a last
// line naming the path and the problem.
void expect_failed_write(const Outcome& o, const std::string& path, const std::string& problem) {
  EXPECT_EQ(o.status, 1) << o.output;
  const std::string line = last_line(o.output);
  EXPECT_EQ(line.rfind("zhskin: error: " + path + ": ", 0), 0u) << o.output;
  EXPECT_NE(line.find(problem), std::string::npos) << "expected '" << problem << "' in: " << o.output;
}

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void write_text(const std::string& path, const std::string& text) { std::ofstream(path, std::ios::binary) << text; }

void expect_no_temporaries(const std::string& dir) {
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << "temporary left: " << e.path();
}

// A system device must stay one. Should a regression have replaced it, it is put back (as
// root) before the test fails, so that a broken build cannot leave the machine broken.
void expect_device_intact(const char* path, unsigned major_no, unsigned minor_no) {
  struct stat st;
  const bool intact = ::lstat(path, &st) == 0 && S_ISCHR(st.st_mode) && st.st_rdev == makedev(major_no, minor_no);
  if (intact) return;
  if (::geteuid() == 0) {
    ::unlink(path);
    ::mknod(path, S_IFCHR | 0666, makedev(major_no, minor_no));
    ::chmod(path, 0666);
  }
  ADD_FAILURE() << path << " is no longer the character device " << major_no << "," << minor_no
                << (::geteuid() == 0 ? " (put back)" : "");
}

// Reads a FIFO to its end on a thread while a command writes it.
class FifoReader {
 public:
  explicit FifoReader(std::string path) : path_(std::move(path)) {
    thread_ = std::thread([this] {
      const int fd = ::open(path_.c_str(), O_RDONLY);
      if (fd < 0) return;
      char buf[1 << 16];
      ssize_t n;
      while ((n = ::read(fd, buf, sizeof buf)) > 0) bytes_.append(buf, static_cast<std::size_t>(n));
      ::close(fd);
    });
  }
  // Once the command has ended: a reader still waiting for a writer is let go.
  std::string finish() {
    const int fd = ::open(path_.c_str(), O_WRONLY | O_NONBLOCK);
    if (fd >= 0) ::close(fd);
    thread_.join();
    return bytes_;
  }

 private:
  std::string path_, bytes_;
  std::thread thread_;
};

// One command that writes one file: {} is where the output goes; `magic` starts what it writes.
struct OutputCommand {
  std::string name, args, ext, magic;
};

std::vector<OutputCommand> output_commands() {
  const auto& g = small_pipeline();
  std::vector<OutputCommand> v = {
      {"bake", "bake " + g.character + " --frames 4 --rays 32 --augment none --threads 1 -o {}", ".zhbake", "ZHSKBAKE"},
      {"fit", "fit " + g.bake + " --model linear --holdout every:4 --threads 1 -o {}", ".zhmodel", "ZHSKMODL"},
      {"ambient", "ambient " + g.bake + " --size 64 -o {}", ".png", "\x89PNG"},
      {"shade", "shade " + g.model + " --time 0 -o {}", ".csv", "r,g,b"},
      {"render", "render " + g.model + " --software --width 64 --height 64 -o {}", ".png", "\x89PNG"},
  };
  if (fs::exists(zhskin::test::blender_world("forest.exr")))
    v.push_back({"light", "light " + zhskin::test::blender_world("forest.exr") + " --width 64 -o {}", ".png", "\x89PNG"});
  return v;
}

// The demo's output is a directory; its other options keep a refused run short.
std::string demo_args(const std::string& out) {
  return "demo --character " + small_pipeline().character + " --frames 4 --rays 32 --augment none --out " + out;
}

bool starts_with(const std::string& s, const std::string& prefix) { return s.rfind(prefix, 0) == 0; }

}  // namespace

TEST(Output, FifoIsWrittenThroughToItsReader) {
  const std::string dir = dir_for("fifo");
  for (const auto& c : output_commands()) {
    SCOPED_TRACE(c.name);
    const std::string fifo = dir + "/" + c.name + c.ext;
    ASSERT_EQ(::mkfifo(fifo.c_str(), 0644), 0);
    FifoReader reader(fifo);
    const Outcome o = cli(substitute(c.args, fifo));
    const std::string bytes = reader.finish();
    EXPECT_EQ(o.status, 0) << o.output;
    EXPECT_TRUE(starts_with(bytes, c.magic)) << bytes.size() << " bytes read";
    struct stat st;
    ASSERT_EQ(::lstat(fifo.c_str(), &st), 0);
    EXPECT_TRUE(S_ISFIFO(st.st_mode)) << "the FIFO was replaced";
  }
  expect_no_temporaries(dir);
  // The demo needs a directory: a FIFO is refused, and never opened (no reader is needed).
  const std::string fifo = dir + "/demo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0644), 0);
  expect_refused(cli(demo_args(fifo)), fifo, "not a directory");
}

TEST(Output, DevNullDiscardsAndStaysADevice) {
  for (const auto& c : output_commands()) {
    SCOPED_TRACE(c.name);
    const Outcome o = cli(substitute(c.args, "/dev/null"));
    EXPECT_EQ(o.status, 0) << o.output;
    expect_device_intact("/dev/null", 1, 3);
  }
  expect_refused(cli(demo_args("/dev/null")), "/dev/null", "not a directory");
  expect_device_intact("/dev/null", 1, 3);
}

TEST(Output, DevFullIsAClearErrorAndStaysADevice) {
  for (const auto& c : output_commands()) {
    SCOPED_TRACE(c.name);
    expect_failed_write(cli(substitute(c.args, "/dev/full")), "/dev/full", "write failed: No space left on device");
    expect_device_intact("/dev/full", 1, 7);
  }
}

TEST(Output, DevStdoutWritesStandardOutput) {
  // The summary goes to standard error, so that standard output is the CSV alone.
  const auto r = zhskin::test::run_command("sh -c 'timeout 120 " + zhskin::test::cli_path() + " shade " +
                                           small_pipeline().model + " --time 0 -o /dev/stdout 2>/dev/null'");
  EXPECT_EQ(r.status, 0);
  EXPECT_TRUE(starts_with(r.output, "r,g,b\n")) << r.output.substr(0, 200);
  EXPECT_EQ(r.output.find("wrote"), std::string::npos) << "the summary is in the CSV";
  EXPECT_GT(std::count(r.output.begin(), r.output.end(), '\n'), 10);
}

TEST(Output, SymbolicLinkToAFileWritesItsTargetAndStaysALink) {
  const std::string links = dir_for("links"), targets = dir_for("targets");
  for (const auto& c : output_commands()) {
    SCOPED_TRACE(c.name);
    const std::string real = targets + "/" + c.name + c.ext, link = links + "/" + c.name + c.ext;
    const std::string relative = "../targets/" + c.name + c.ext;
    write_text(real, "old contents");
    fs::create_symlink(relative, link);
    const Outcome o = cli(substitute(c.args, link));
    EXPECT_EQ(o.status, 0) << o.output;
    EXPECT_TRUE(fs::is_symlink(link)) << "the link was replaced";
    EXPECT_EQ(fs::read_symlink(link).string(), relative);
    EXPECT_TRUE(starts_with(read_text(real), c.magic)) << "the target was not written";
  }
  expect_no_temporaries(links);
  expect_no_temporaries(targets);
}

TEST(Output, SymbolicLinkToADirectoryIsRefused) {
  const std::string dir = dir_for("link_to_dir");
  fs::create_directories(dir + "/somewhere");
  for (const auto& c : output_commands()) {
    SCOPED_TRACE(c.name);
    const std::string link = dir + "/" + c.name + c.ext;
    fs::create_symlink(dir + "/somewhere", link);
    expect_refused(cli(substitute(c.args, link)), link, "is a directory (a symbolic link to " + dir + "/somewhere)");
    EXPECT_TRUE(fs::is_symlink(link));
  }
  EXPECT_TRUE(fs::is_empty(dir + "/somewhere"));
}

TEST(Output, DanglingSymbolicLinkIsRefusedNamingBothPaths) {
  const std::string dir = dir_for("dangling");
  for (const auto& c : output_commands()) {
    SCOPED_TRACE(c.name);
    const std::string link = dir + "/" + c.name + c.ext, to = dir + "/nowhere_" + c.name + c.ext;
    fs::create_symlink(to, link);
    expect_refused(cli(substitute(c.args, link)), link, "a dangling symbolic link (to " + to + ")");
    EXPECT_TRUE(fs::is_symlink(link));
    EXPECT_FALSE(fs::exists(to)) << "the link's target was created";
  }
  const std::string link = dir + "/demo", to = dir + "/nowhere_demo";
  fs::create_symlink(to, link);
  expect_refused(cli(demo_args(link)), link, "a dangling symbolic link (to " + to + ")");
  EXPECT_FALSE(fs::exists(to));
}

TEST(Output, ExistingDirectoryIsRefusedBeforeAnyWork) {
  const std::string dir = dir_for("existing_dir");
  for (const auto& c : output_commands()) {
    SCOPED_TRACE(c.name);
    // render writes a sequence into a directory it is given: its directory is a .png one.
    const std::string out = dir + "/" + c.name + c.ext;
    fs::create_directories(out);
    const Outcome o = cli(substitute(c.args, out));
    expect_refused(o, out, "is a directory");
    EXPECT_TRUE(fs::is_empty(out));
  }
  // The demo refuses a file where its directory should be.
  const std::string file = dir + "/demo_file";
  write_text(file, "x");
  expect_refused(cli(demo_args(file)), file, "not a directory");
  EXPECT_EQ(read_text(file), "x");
}

TEST(Output, ReadOnlyDirectoryIsRefusedBeforeAnyWork) {
  // root writes anywhere: the commands then run as nobody (setpriv), as a user would.
  std::string prefix;
  if (::geteuid() == 0) {
    if (zhskin::test::run_command("command -v setpriv >/dev/null").status != 0) GTEST_SKIP() << "root, and no setpriv";
    prefix = "setpriv --reuid=65534 --regid=65534 --clear-groups ";
  }
  const std::string dir = dir_for("read_only");
  ::chmod(zhskin::test::temp_dir().c_str(), 0755);
  ASSERT_EQ(::chmod(dir.c_str(), 0555), 0);
  for (const auto& c : output_commands()) {
    SCOPED_TRACE(c.name);
    const std::string out = dir + "/" + c.name + c.ext;
    expect_refused(cli(substitute(c.args, out), prefix), out, "cannot write in directory " + dir + ": Permission denied");
  }
  expect_refused(cli(demo_args(dir + "/demo"), prefix), dir + "/demo", "Permission denied");
  EXPECT_TRUE(fs::is_empty(dir));
  ::chmod(dir.c_str(), 0755);
}

TEST(Output, PlantedLinkAtTheOldTemporaryNameIsNeverWrittenThrough) {
  // The old scheme wrote PATH.tmp.<pid>, a name anyone could plant a link at. The command is
  // forked, the link planted at that name for its pid, then the command runs: the victim must
  // stay as it was, and the output be written.
  const std::string dir = dir_for("planted");
  for (const auto& c : output_commands()) {
    SCOPED_TRACE(c.name);
    const std::string out = dir + "/" + c.name + c.ext, victim = dir + "/victim_" + c.name;
    write_text(victim, "precious");
    std::vector<std::string> words = {zhskin::test::cli_path()};
    std::istringstream ss(substitute(c.args, out));
    for (std::string w; ss >> w;) words.push_back(w);
    std::vector<char*> argv;  // made before the fork: the child only reads, waits and execs
    for (auto& w : words) argv.push_back(w.data());
    argv.push_back(nullptr);
    int go[2];
    ASSERT_EQ(::pipe(go), 0);
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      ::close(go[1]);
      char b;
      if (::read(go[0], &b, 1) != 1) ::_exit(99);
      const int null = ::open("/dev/null", O_WRONLY);
      ::dup2(null, 1), ::dup2(null, 2);
      ::execv(argv[0], argv.data());
      ::_exit(98);
    }
    ::close(go[0]);
    const std::string planted = out + ".tmp." + std::to_string(pid);
    fs::create_symlink(victim, planted);
    ASSERT_EQ(::write(go[1], "x", 1), 1);
    ::close(go[1]);
    int st = 0;
    ASSERT_EQ(::waitpid(pid, &st, 0), pid);
    EXPECT_TRUE(WIFEXITED(st) && WEXITSTATUS(st) == 0) << "status " << st;
    EXPECT_EQ(read_text(victim), "precious") << "the planted link was written through";
    EXPECT_TRUE(fs::is_symlink(planted));
    EXPECT_TRUE(starts_with(read_text(out), c.magic));
    fs::remove(planted);
  }
  expect_no_temporaries(dir);
}

TEST(Output, FileSizeLimitLeavesNoPartialFile) {
  // RLIMIT_FSIZE (ulimit -f, 512-byte blocks) as a full disk: write() fails with EFBIG. zhskin
  // ignores SIGXFSZ itself; the shell does not have to.
  const std::string dir = dir_for("fsize");
  for (const auto& c : output_commands()) {
    SCOPED_TRACE(c.name);
    const std::string out = dir + "/" + c.name + c.ext;
    const auto r = zhskin::test::run_command("sh -c 'ulimit -f 1; exec timeout 120 " + zhskin::test::cli_path() + " " +
                                             substitute(c.args, out) + "'");
    // A bake's checkpoint is written first; it stays for --resume once there is room.
    if (c.name == "bake") expect_failed_write({r.status, r.output}, out + ".partial", "File too large");
    else expect_failed_write({r.status, r.output}, out, "write failed: File too large");
    EXPECT_FALSE(fs::exists(out));
    fs::remove(out + ".partial");
  }
  expect_no_temporaries(dir);
}
