#include "zhskin/runtime/io.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <filesystem>

namespace zhskin {

const char* error_kind_name(ErrorKind k) {
  switch (k) {
    case ErrorKind::bad_input: return "bad input";
    case ErrorKind::bad_argument: return "bad argument";
    case ErrorKind::io: return "I/O";
    case ErrorKind::internal: return "internal";
  }
  return "?";
}

void fail(ErrorKind kind, const std::string& path, const std::string& problem) {
  throw Error(path.empty() ? problem : path + ": " + problem, kind);
}

void fail(const std::string& path, const std::string& problem) {
  fail(path.empty() ? ErrorKind::bad_argument : ErrorKind::bad_input, path, problem);
}

void fail(const std::string& problem) { throw Error(problem, ErrorKind::bad_argument); }

namespace {

const char* file_type_name(mode_t mode) {
  if (S_ISDIR(mode)) return "a directory";
  if (S_ISFIFO(mode)) return "a named pipe";
  if (S_ISSOCK(mode)) return "a socket";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  if (S_ISLNK(mode)) return "a symbolic link";
  return "not a file";
}

[[noreturn]] void not_regular(const std::string& path, mode_t mode) {
  fail(ErrorKind::io, path, std::string("not a regular file (") + file_type_name(mode) + ")");
}

// Why stat() failed, in the words of InputFile's contract.
[[noreturn]] void cannot_stat(const std::string& path, int e) {
  if (e == ELOOP) fail(ErrorKind::io, path, std::string("cannot open: a symbolic link loop (") + std::strerror(e) + ")");
  if (e == ENOENT || e == ENOTDIR) {
    struct stat ls;
    if (::lstat(path.c_str(), &ls) == 0 && S_ISLNK(ls.st_mode)) fail(ErrorKind::io, path, "does not exist (a dangling symbolic link)");
    fail(ErrorKind::io, path, "does not exist");
  }
  fail(ErrorKind::io, path, std::string("cannot open: ") + std::strerror(e));
}

}  // namespace

InputFile::InputFile(const std::string& path) : path_(path) {
  struct stat st;
  if (path.empty()) fail(ErrorKind::io, path, "no file name given (an empty path)");
  if (::stat(path.c_str(), &st) != 0) cannot_stat(path, errno);
  if (!S_ISREG(st.st_mode)) not_regular(path, st.st_mode);
  // O_NONBLOCK: should the path have become a named pipe since the stat, open() returns at
  // once instead of waiting for a writer, and the fstat below refuses it.
  do fd_ = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_NOCTTY | O_CLOEXEC);
  while (fd_ < 0 && errno == EINTR);
  if (fd_ < 0) {
    const int e = errno;
    if (e == ELOOP || e == ENOENT || e == ENOTDIR) cannot_stat(path, e);
    fail(ErrorKind::io, path, std::string("cannot open: ") + std::strerror(e));
  }
  if (::fstat(fd_, &st) != 0 || !S_ISREG(st.st_mode)) {
    const mode_t mode = st.st_mode;
    ::close(fd_);
    fd_ = -1;
    not_regular(path, mode);
  }
  const int flags = ::fcntl(fd_, F_GETFL);
  if (flags >= 0) (void)::fcntl(fd_, F_SETFL, flags & ~O_NONBLOCK);
  size_ = static_cast<std::uint64_t>(st.st_size);
}

InputFile::~InputFile() {
  if (fd_ >= 0) ::close(fd_);
}

std::size_t InputFile::read_some(void* out, std::size_t n) {
  auto* p = static_cast<std::uint8_t*>(out);
  std::size_t done = 0;
  while (done < n) {
    const ssize_t k = ::read(fd_, p + done, n - done);
    if (k < 0 && errno == EINTR) continue;
    if (k < 0) fail(ErrorKind::io, path_, std::string("read failed: ") + std::strerror(errno));
    if (k == 0) break;
    done += static_cast<std::size_t>(k);
  }
  return done;
}

std::vector<std::uint8_t> InputFile::read_all() {
  // The size from fstat; a file that grows meanwhile is read to its end all the same.
  std::vector<std::uint8_t> bytes;
  std::size_t used = 0;
  bytes.resize(static_cast<std::size_t>(size_) + 1);
  for (;;) {
    used += read_some(bytes.data() + used, bytes.size() - used);
    if (used < bytes.size()) break;
    bytes.resize(bytes.size() * 2);
  }
  bytes.resize(used);
  return bytes;
}

void check_input_file(const std::string& path) { InputFile f(path); }

std::vector<std::uint8_t> read_file(const std::string& path) { return InputFile(path).read_all(); }

std::vector<std::uint8_t> read_file_prefix(const std::string& path, std::size_t n) {
  InputFile f(path);
  std::vector<std::uint8_t> bytes(n);
  bytes.resize(f.read_some(bytes.data(), n));
  return bytes;
}

std::uint32_t BinaryReader::expect_header(const char (&magic)[9], const char* what) {
  if (size_ - pos_ < 12) fail(path_, std::string("not a ") + what + " (file too short for a header)");
  if (std::memcmp(data_ + pos_, magic, 8) != 0) fail(path_, std::string("not a ") + what + " (wrong magic)");
  pos_ += 8;
  return get<std::uint32_t>();
}

void BinaryReader::expect_version(std::uint32_t version, std::uint32_t min_version, std::uint32_t max_version,
                                  const char* what) const {
  if (version < min_version || version > max_version)
    fail(path_, std::string(what) + " version " + std::to_string(version) + " is not supported (this zhskin reads " +
                    std::to_string(min_version) + ".." + std::to_string(max_version) + ")");
}

std::uint64_t write_checksummed_file_atomic(const std::string& path, const BinaryWriter& w) {
  ChecksummedOutput out(path);
  out.write(w);
  out.commit();
  return w.bytes().size() + 8;
}

std::vector<std::uint8_t> read_checksummed_file(const std::string& path, const char (&magic)[9], const char* what,
                                                std::uint32_t min_version, std::uint32_t max_version) {
  std::vector<std::uint8_t> bytes = read_file(path);
  BinaryReader r(bytes, path);
  const std::uint32_t version = r.expect_header(magic, what);
  r.expect_version(version, min_version, max_version, what);
  if (bytes.size() < 20) r.truncated();
  std::uint64_t stored;
  std::memcpy(&stored, bytes.data() + bytes.size() - 8, 8);
  if (stored != fnv1a64(bytes.data(), bytes.size() - 8)) r.corrupt("checksum mismatch (the file is truncated or damaged)");
  return bytes;
}

BinaryReader open_checksummed_body(const std::vector<std::uint8_t>& bytes, const std::string& path) {
  BinaryReader body(bytes.data(), bytes.size() - 8, path);
  body.need(12);
  (void)body.get<std::uint64_t>();  // magic, checked by read_checksummed_file
  (void)body.get<std::uint32_t>();  // version
  return body;
}

void ChecksummedOutput::write(const void* data, std::size_t n) {
  hash_ = fnv1a64(data, n, hash_);
  out_.write(data, n);
}

void ChecksummedOutput::commit() {
  out_.write(&hash_, 8);
  out_.commit();
}

namespace {

// n bytes at offset, all of them (a file that shrank meanwhile reads short: false).
bool read_at(int fd, void* out, std::size_t n, std::uint64_t offset) {
  auto* p = static_cast<std::uint8_t*>(out);
  while (n > 0) {
    const ssize_t k = ::pread(fd, p, std::min<std::size_t>(n, std::size_t(1) << 30), off_t(offset));
    if (k < 0 && errno == EINTR) continue;
    if (k <= 0) return false;
    p += k, n -= std::size_t(k), offset += std::uint64_t(k);
  }
  return true;
}

}  // namespace

void ChecksummedInput::changed() const { fail(ErrorKind::io, file_.path(), "read failed (the file changed while read)"); }

ChecksummedInput::ChecksummedInput(const std::string& path, const char (&magic)[9], const char* what,
                                   std::uint32_t min_version, std::uint32_t max_version)
    : file_(path) {
  const std::uint64_t size = file_.size();
  std::uint8_t header[12] = {};
  const std::size_t got = size >= 12 && read_at(file_.fd(), header, 12, 0) ? 12 : 0;
  BinaryReader r(header, got, path);
  version_ = r.expect_header(magic, what);
  r.expect_version(version_, min_version, max_version, what);
  if (size < 20) r.truncated();
  body_ = size - 8;
}

BinaryReader ChecksummedInput::head(std::size_t n) {
  n = std::size_t(std::min<std::uint64_t>(n, body_));
  head_.resize(n);
  if (!read_at(file_.fd(), head_.data(), n, 0)) changed();
  hash_ = fnv1a64(head_.data(), n);
  pos_ = n;
  BinaryReader r(head_.data(), n, file_.path());
  (void)r.get<std::uint64_t>();  // magic and version, checked at construction
  (void)r.get<std::uint32_t>();
  return r;
}

void ChecksummedInput::continue_at(std::size_t at) { pos_ = std::min<std::uint64_t>(at, head_.size()); }

void ChecksummedInput::read(void* out, std::size_t n) {
  if (n > body_ - pos_) fail(file_.path(), "truncated file (at byte " + std::to_string(pos_) + " of " + std::to_string(body_) + ")");
  auto* p = static_cast<std::uint8_t*>(out);
  if (pos_ < head_.size()) {  // what the head holds already (hashed with it)
    const std::size_t k = std::min<std::size_t>(n, head_.size() - pos_);
    std::memcpy(p, head_.data() + pos_, k);
    p += k, n -= k, pos_ += k;
  }
  if (n == 0) return;
  if (!read_at(file_.fd(), p, n, pos_)) changed();
  hash_ = fnv1a64(p, n, hash_);  // past the head, in file order: bytes [pos_, pos_ + n)
  pos_ += n;
}

void ChecksummedInput::finish() {
  if (pos_ != body_) fail(file_.path(), "corrupt file: trailing bytes");
  std::uint64_t stored = 0;
  if (!read_at(file_.fd(), &stored, 8, body_)) changed();
  if (stored != hash_) fail(file_.path(), "corrupt file: checksum mismatch (the file is truncated or damaged)");
}

bool ChecksummedInput::checksum_matches() {
  std::vector<std::uint8_t> chunk(std::size_t(8) << 20);
  std::uint64_t h = kFnvOffsetBasis, at = 0, stored = 0;
  while (at < body_) {
    const std::size_t k = std::size_t(std::min<std::uint64_t>(chunk.size(), body_ - at));
    if (!read_at(file_.fd(), chunk.data(), k, at)) return false;
    h = fnv1a64(chunk.data(), k, h);
    at += k;
  }
  return read_at(file_.fd(), &stored, 8, body_) && stored == h;
}

std::uint64_t fnv1a64(const void* data, std::size_t n, std::uint64_t h) {
  const auto* p = static_cast<const std::uint8_t*>(data);
  for (std::size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
  return h;
}

}  // namespace zhskin
