#include "zhskin/runtime/output_file.hpp"

#include <fcntl.h>
#include <poll.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <climits>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"

namespace zhskin {
namespace {

namespace fs = std::filesystem;

[[noreturn]] void refuse(const std::string& path, const std::string& problem) { fail(ErrorKind::io, path, problem); }

std::string errno_text(int e) { return std::strerror(e); }

// The directory a file name lives in ("." for a bare name).
std::string directory_of(const std::string& file) {
  const std::string dir = fs::path(file).parent_path().string();
  return dir.empty() ? "." : dir;
}

// /dev/stdout, /dev/stderr, /dev/fd/N, /proc/self/fd/N: a descriptor of this process, written
// through with dup() so that a shell's `>>` appends and its `>` file is never renamed over.
int descriptor_alias(const std::string& path) {
  if (path == "/dev/stdout") return 1;
  if (path == "/dev/stderr") return 2;
  for (const char* prefix : {"/dev/fd/", "/proc/self/fd/"}) {
    const std::size_t n = std::strlen(prefix);
    if (path.size() > n && path.compare(0, n, prefix) == 0) {
      const std::string digits = path.substr(n);
      if (digits.size() > 6 || digits.find_first_not_of("0123456789") != std::string::npos) return -1;
      return std::atoi(digits.c_str());
    }
  }
  return -1;
}

// A missing output: its directory must exist.
void check_directory_exists(const std::string& path, const std::string& file) {
  const std::string dir = directory_of(file);
  struct stat st;
  if (::stat(dir.c_str(), &st) != 0) {
    const int e = errno;
    if (e == ENOENT) refuse(path, "cannot write: directory " + dir + " does not exist");
    refuse(path, "cannot write in directory " + dir + ": " + errno_text(e));
  }
  if (!S_ISDIR(st.st_mode)) refuse(path, "cannot write: " + dir + " is not a directory");
}

// The verdict for an existing node of this type (after following links).
void refuse_type(const std::string& path, mode_t mode, const std::string& via_link) {
  const std::string what = via_link.empty() ? "" : " (a symbolic link to " + via_link + ")";
  if (S_ISDIR(mode)) refuse(path, "is a directory" + what + "; give a file name");
  if (S_ISSOCK(mode)) refuse(path, "cannot write: a socket" + what);
  if (S_ISBLK(mode)) refuse(path, "cannot write: a block device" + what + " (zhskin never writes to one)");
}

// What a symbolic link says it points to ("?" when it cannot be read).
std::string link_text(const std::string& path) {
  char buf[PATH_MAX];
  const ssize_t n = ::readlink(path.c_str(), buf, sizeof buf - 1);
  return n > 0 ? std::string(buf, static_cast<std::size_t>(n)) : "?";
}

std::string random_suffix() {
  unsigned char raw[8];
  if (::getrandom(raw, sizeof raw, 0) != static_cast<ssize_t>(sizeof raw)) {
    // getrandom can only fail before the pool is seeded or on a kernel without it: mix what
    // varies instead (the exclusive create still refuses any planted name).
    const auto t = static_cast<std::uint64_t>(::clock()) ^ (std::uint64_t(::getpid()) << 32) ^
                   reinterpret_cast<std::uintptr_t>(&raw);
    std::memcpy(raw, &t, sizeof raw);
  }
  static const char hex[] = "0123456789abcdef";
  std::string s;
  for (unsigned char b : raw) s += hex[b >> 4], s += hex[b & 15];
  return s;
}

// An exclusive new file beside target: O_EXCL refuses any name that exists, a planted
// symbolic link included (O_NOFOLLOW says so twice). Returns its descriptor; tmp gets its name.
int create_temporary(const std::string& path, const std::string& target, std::string& tmp,
                     const std::string& suffix = "") {
  for (int attempt = 0; attempt < 32; ++attempt) {
    tmp = target + ".tmp." + random_suffix() + suffix;
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0666);
    if (fd >= 0) return fd;
    if (errno == EEXIST || errno == EINTR) continue;
    refuse(path, "cannot write in directory " + directory_of(target) + ": " + errno_text(errno));
  }
  refuse(path, "cannot create a temporary file in " + directory_of(target) + " (32 names taken)");
}

// Whether a temporary beside target can be made (the directory exists and may be written).
void probe_temporary(const std::string& path, const std::string& target) {
  std::string tmp;
  ::close(create_temporary(path, target, tmp));
  ::unlink(tmp.c_str());
}

}  // namespace

OutputTarget resolve_output_file(const std::string& path) {
  OutputTarget out;
  out.path = path;
  out.target = path;
  if (path.empty()) refuse(path, "no output file given (an empty path)");
  if (path.back() == '/') refuse(path, "is a directory name; give a file name");
  if ((out.descriptor = descriptor_alias(path)) >= 0) {
    if (::fcntl(out.descriptor, F_GETFD) < 0) refuse(path, "cannot write: descriptor " + std::to_string(out.descriptor) + " is not open");
    out.kind = OutputTarget::Kind::write_through;
    return out;
  }
  struct stat ls;
  if (::lstat(path.c_str(), &ls) != 0) {
    const int e = errno;
    if (e != ENOENT) refuse(path, "cannot write: " + errno_text(e));
    check_directory_exists(path, path);
    return out;  // a new file
  }
  std::string link_target;
  struct stat st = ls;
  if (S_ISLNK(ls.st_mode)) {
    link_target = link_text(path);
    if (::stat(path.c_str(), &st) != 0) {
      const int e = errno;
      if (e == ELOOP) refuse(path, "cannot write: a symbolic link loop");
      if (e == ENOENT || e == ENOTDIR)
        refuse(path, "a dangling symbolic link (to " + link_target + "); zhskin writes through a link only to an existing file");
      refuse(path, "cannot write: " + errno_text(e));
    }
  }
  refuse_type(path, st.st_mode, link_target);
  if (S_ISCHR(st.st_mode) || S_ISFIFO(st.st_mode)) {
    out.kind = OutputTarget::Kind::write_through;
    return out;
  }
  if (!S_ISREG(st.st_mode)) refuse(path, "cannot write: not a regular file");
  if (!link_target.empty()) {  // the final target, so that the temporary goes beside it
    char* real = ::realpath(path.c_str(), nullptr);
    if (real == nullptr) refuse(path, "cannot resolve the symbolic link (to " + link_target + "): " + errno_text(errno));
    out.target = real;
    std::free(real);
  }
  return out;
}

void check_output_file(const std::string& path) {
  const OutputTarget out = resolve_output_file(path);
  if (out.kind == OutputTarget::Kind::replace) probe_temporary(path, out.target);
}

void prepare_output_directory(const std::string& path) {
  if (path.empty()) refuse(path, "no output directory given (an empty path)");
  struct stat ls;
  if (::lstat(path.c_str(), &ls) == 0 && S_ISLNK(ls.st_mode)) {
    struct stat st;
    if (::stat(path.c_str(), &st) != 0) {
      if (errno == ELOOP) refuse(path, "cannot write: a symbolic link loop");
      refuse(path, "a dangling symbolic link (to " + link_text(path) + "); zhskin does not create a link's target");
    }
  }
  std::error_code ec;
  if (fs::exists(path, ec)) {
    if (!fs::is_directory(path, ec)) refuse(path, "not a directory (an output directory is needed here)");
  } else {
    fs::create_directories(path, ec);
    if (ec) refuse(path, "cannot create the output directory: " + ec.message());
  }
  probe_temporary(path, (fs::path(path) / ".zhskin-probe").string());
}

std::string exclusive_temporary(const std::string& target, const std::string& suffix) {
  std::string tmp;
  ::close(create_temporary(target, target, tmp, suffix));
  return tmp;
}

void commit_temporary(const std::string& tmp, const std::string& target) {
  std::vector<std::uint8_t> bytes;
  try {
    bytes = read_file(tmp);
  } catch (...) {
    ::unlink(tmp.c_str());
    throw;
  }
  ::unlink(tmp.c_str());
  write_file_atomic(target, bytes);
}

OutputFileWriter::OutputFileWriter(const std::string& path) : out_(resolve_output_file(path)) {
  if (out_.kind == OutputTarget::Kind::replace) {
    struct stat before;
    if (::lstat(out_.target.c_str(), &before) == 0 && S_ISREG(before.st_mode)) mode_ = before.st_mode & 0777;
    fd_ = create_temporary(out_.path, out_.target, tmp_);
    if (mode_ >= 0) (void)::fchmod(fd_, mode_t(mode_));  // keep the replaced file's permissions
    return;
  }
  if (out_.descriptor >= 0) fd_ = ::fcntl(out_.descriptor, F_DUPFD_CLOEXEC, 0);
  else
    do fd_ = ::open(out_.target.c_str(), O_WRONLY | O_NOCTTY | O_CLOEXEC);  // no O_CREAT: it exists
    while (fd_ < 0 && errno == EINTR);
  if (fd_ < 0) refuse(out_.path, "cannot write: " + errno_text(errno));
  struct stat st;
  if (::fstat(fd_, &st) == 0 && (S_ISDIR(st.st_mode) || S_ISBLK(st.st_mode))) {  // swapped since resolved
    ::close(fd_);
    fd_ = -1;
    refuse_type(out_.path, st.st_mode, "");
  }
}

OutputFileWriter::~OutputFileWriter() {
  if (fd_ >= 0) ::close(fd_);
  discard_temporary();  // not committed
}

void OutputFileWriter::discard_temporary() {
  if (!tmp_.empty()) ::unlink(tmp_.c_str());
  tmp_.clear();
}

void OutputFileWriter::fail_write(int e) {
  ::close(fd_);
  fd_ = -1;
  discard_temporary();
  refuse(out_.path, "write failed: " + errno_text(e));
}

void OutputFileWriter::write(const void* data, std::size_t n) {
  if (fd_ < 0) refuse(out_.path, "write after the file was committed");
  const auto* p = static_cast<const std::uint8_t*>(data);
  std::size_t done = 0;
  while (done < n) {
    const ssize_t w = ::write(fd_, p + done, std::min<std::size_t>(n - done, std::size_t(1) << 30));
    if (w < 0) {
      if (errno == EINTR) continue;
      if (errno == EAGAIN) {  // a non-blocking descriptor (an inherited standard output)
        pollfd pf{fd_, POLLOUT, 0};
        (void)::poll(&pf, 1, -1);
        continue;
      }
      fail_write(errno);
    }
    done += static_cast<std::size_t>(w);
  }
}

void OutputFileWriter::commit() {
  if (fd_ < 0) refuse(out_.path, "committed twice");
  if (tmp_.empty()) {  // written through
    const int fd = fd_;
    fd_ = -1;
    if (::close(fd) != 0 && errno != EINTR) refuse(out_.path, "write failed: " + errno_text(errno));
    return;
  }
  if (::fsync(fd_) != 0 && errno != EINVAL) fail_write(errno);
  const int fd = fd_;
  fd_ = -1;
  if (::close(fd) != 0 && errno != EINTR) {
    const int e = errno;
    discard_temporary();
    refuse(out_.path, "write failed: " + errno_text(e));
  }
  // The target may have changed since it was resolved: never rename over what is not a file.
  struct stat now;
  if (::lstat(out_.target.c_str(), &now) == 0 && !S_ISREG(now.st_mode)) {
    discard_temporary();
    if (S_ISLNK(now.st_mode)) refuse(out_.path, "cannot write: " + out_.target + " became a symbolic link");
    refuse_type(out_.path, now.st_mode, "");
    refuse(out_.path, "cannot write: " + out_.target + " is no longer a regular file");
  }
  if (::rename(tmp_.c_str(), out_.target.c_str()) != 0) {
    const int e = errno;
    discard_temporary();
    refuse(out_.path, "cannot rename temporary file into place: " + errno_text(e));
  }
  tmp_.clear();
  // The rename itself survives a power cut only once the directory is synced.
  const int dfd = ::open(directory_of(out_.target).c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    (void)::fsync(dfd);  // best effort: some file systems refuse fsync on directories
    ::close(dfd);
  }
}

void write_file_atomic(const std::string& path, const std::vector<std::uint8_t>& bytes) {
  OutputFileWriter out(path);
  out.write(bytes.data(), bytes.size());
  out.commit();
}

bool writes_through(const std::string& path) {
  if (descriptor_alias(path) >= 0) return true;
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 && (S_ISCHR(st.st_mode) || S_ISFIFO(st.st_mode));
}

bool output_is_standard_output(const std::string& path) {
  struct stat a, b;
  if (::fstat(1, &b) != 0) return false;
  const int fd = descriptor_alias(path);
  if (fd >= 0) return ::fstat(fd, &a) == 0 && a.st_dev == b.st_dev && a.st_ino == b.st_ino;
  return ::stat(path.c_str(), &a) == 0 && !S_ISREG(a.st_mode) && a.st_dev == b.st_dev && a.st_ino == b.st_ino &&
         a.st_rdev == b.st_rdev;
}

}  // namespace zhskin
