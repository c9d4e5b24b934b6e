#include "zhskin/io.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <filesystem>
#include <fstream>

namespace zhskin {

void fail(const std::string& path, const std::string& problem) {
  throw Error(path.empty() ? problem : path + ": " + problem);
}

void write_file_atomic(const std::string& path, const std::vector<std::uint8_t>& bytes) {
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail(path, std::string("cannot write: ") + std::strerror(errno));
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t w = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (w < 0) {
      if (errno == EINTR) continue;
      const int e = errno;
      ::close(fd);
      ::unlink(tmp.c_str());
      fail(path, std::string("write failed: ") + std::strerror(e));
    }
    done += static_cast<std::size_t>(w);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    fail(path, std::string("write failed: ") + std::strerror(e));
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    fail(path, std::string("cannot rename temporary file into place: ") + std::strerror(e));
  }
  // The rename itself survives a power cut only once the directory is synced.
  const std::string dir = std::filesystem::path(path).parent_path().string();
  const int dfd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    (void)::fsync(dfd);  // best effort: some file systems refuse fsync on directories
    ::close(dfd);
  }
}

std::vector<std::uint8_t> read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) fail(path, std::string("cannot open: ") + std::strerror(errno));
  const auto end = in.tellg();
  if (end < 0) fail(path, "cannot read (not a regular file?)");
  std::vector<std::uint8_t> bytes(static_cast<std::size_t>(end));
  in.seekg(0);
  if (!bytes.empty() && !in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size())))
    fail(path, "read failed");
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

void write_checksummed_file_atomic(const std::string& path, BinaryWriter& w) {
  w.put(fnv1a64(w.bytes().data(), w.bytes().size()));
  write_file_atomic(path, w.bytes());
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

std::uint64_t fnv1a64(const void* data, std::size_t n, std::uint64_t h) {
  const auto* p = static_cast<const std::uint8_t*>(data);
  for (std::size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
  return h;
}

}  // namespace zhskin
