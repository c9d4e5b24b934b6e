// Binary file primitives shared by every zhskin file format (docs/formats.md):
// little-endian, 8-byte magic + u32 version header, length-checked reads; the writes
// through zhskin/runtime/output_file.hpp, so that no reader ever sees a half-written file.
#pragma once

#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>
#include <vector>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/output_file.hpp"

namespace zhskin {

// write_file_atomic (every output: atomic replacement, write-through to devices and FIFOs,
// refusals) is declared in zhskin/runtime/output_file.hpp.

// ---- reading: every reader opens its input through InputFile -------------------------
//
// InputFile refuses, before reading a byte, anything that is not a regular file, with one
// line naming the path (docs/robustness.md, "Inputs that are not files"):
//   <path>: does not exist
//   <path>: does not exist (a dangling symbolic link)
//   <path>: cannot open: a symbolic link loop (Too many levels of symbolic links)
//   <path>: cannot open: Permission denied (any other open error: its strerror)
//   <path>: not a regular file (a directory | a named pipe | a socket | a character device | a block device)
// The path is stat()ed first (following symbolic links), so that a named pipe is never
// opened (opening one blocks until a writer comes); the open itself is O_NONBLOCK and the
// descriptor is fstat()ed again, so a path swapped for a pipe between the two is refused
// too instead of blocking. No zhskin command reads standard input ("-" is a file name).
class InputFile {
 public:
  explicit InputFile(const std::string& path);
  InputFile(const InputFile&) = delete;
  InputFile& operator=(const InputFile&) = delete;
  ~InputFile();
  const std::string& path() const { return path_; }
  int fd() const { return fd_; }
  std::uint64_t size() const { return size_; }  // at open
  // Up to n bytes from the current position (fewer only at the end of the file).
  std::size_t read_some(void* out, std::size_t n);
  // Everything from the current position to the end of the file.
  std::vector<std::uint8_t> read_all();

 private:
  std::string path_;
  int fd_ = -1;
  std::uint64_t size_ = 0;
};

// The same checks (the file is opened and closed) for libraries that open a file by its
// name themselves (assimp, which also opens the files a model refers to).
void check_input_file(const std::string& path);

// Reads a whole file through InputFile; throws Error naming path.
std::vector<std::uint8_t> read_file(const std::string& path);
// Its first n bytes at most (a magic number to sniff).
std::vector<std::uint8_t> read_file_prefix(const std::string& path, std::size_t n);

// Appends plain little-endian values to a byte buffer.
class BinaryWriter {
 public:
  template <class T>
  void put(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    const auto* p = reinterpret_cast<const std::uint8_t*>(&v);
    bytes_.insert(bytes_.end(), p, p + sizeof(T));
  }
  template <class T>
  void put_array(const T* v, std::size_t n) {
    static_assert(std::is_trivially_copyable_v<T>);
    const auto* p = reinterpret_cast<const std::uint8_t*>(v);
    bytes_.insert(bytes_.end(), p, p + sizeof(T) * n);
  }
  template <class T>
  void put_vector(const std::vector<T>& v) {
    put<std::uint64_t>(v.size());
    put_array(v.data(), v.size());
  }
  void put_string(const std::string& s) {
    put<std::uint64_t>(s.size());
    put_array(s.data(), s.size());
  }
  // Magic is exactly 8 bytes, e.g. "ZHSKBAKE".
  void put_header(const char (&magic)[9], std::uint32_t version) {
    put_array(magic, 8);
    put(version);
  }
  const std::vector<std::uint8_t>& bytes() const { return bytes_; }
  std::vector<std::uint8_t>& bytes() { return bytes_; }

 private:
  std::vector<std::uint8_t> bytes_;
};

// Bounds-checked reader over a byte buffer: every failure is an Error naming the
// file, and no count read from the file is trusted before it is checked against the
// bytes that remain (so an allocation bomb is refused before allocating).
class BinaryReader {
 public:
  BinaryReader(const std::uint8_t* data, std::size_t size, std::string path)
      : data_(data), size_(size), path_(std::move(path)) {}
  explicit BinaryReader(const std::vector<std::uint8_t>& bytes, std::string path)
      : BinaryReader(bytes.data(), bytes.size(), std::move(path)) {}

  template <class T>
  T get() {
    static_assert(std::is_trivially_copyable_v<T>);
    need(sizeof(T));
    T v;
    std::memcpy(&v, data_ + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  template <class T>
  void get_array(T* out, std::size_t n) {
    static_assert(std::is_trivially_copyable_v<T>);
    if (n == 0) return;  // an empty vector's data() may be null: memcpy(nullptr, ..., 0) is UB
    if (n > (size_ - pos_) / sizeof(T)) truncated();
    std::memcpy(out, data_ + pos_, sizeof(T) * n);
    pos_ += sizeof(T) * n;
  }
  // Reads a u64 count then that many elements; refuses counts above max_count or
  // beyond the remaining bytes.
  template <class T>
  std::vector<T> get_vector(std::uint64_t max_count = UINT64_MAX) {
    const auto n = get<std::uint64_t>();
    if (n > max_count) fail(path_, "corrupt file: array of " + std::to_string(n) + " elements exceeds limit " + std::to_string(max_count));
    if (n > (size_ - pos_) / sizeof(T)) truncated();
    std::vector<T> v(n);
    get_array(v.data(), n);
    return v;
  }
  std::string get_string(std::uint64_t max_len = 1 << 20) {
    auto v = get_vector<char>(max_len);
    return std::string(v.begin(), v.end());
  }
  // Checks the 8-byte magic and returns the version; throws on mismatch.
  std::uint32_t expect_header(const char (&magic)[9], const char* what);
  // Throws unless version is in [min_version, max_version].
  void expect_version(std::uint32_t version, std::uint32_t min_version, std::uint32_t max_version,
                      const char* what) const;
  std::size_t remaining() const { return size_ - pos_; }
  std::size_t position() const { return pos_; }
  const std::string& path() const { return path_; }
  [[noreturn]] void corrupt(const std::string& why) const { fail(path_, "corrupt file: " + why); }
  [[noreturn]] void truncated() const { fail(path_, "truncated file (at byte " + std::to_string(pos_) + " of " + std::to_string(size_) + ")"); }
  void need(std::size_t n) const {
    if (n > size_ - pos_) truncated();
  }

 private:
  const std::uint8_t* data_;
  std::size_t size_;
  std::size_t pos_ = 0;
  std::string path_;
};

// Checksummed files (bake, model): the writer's bytes followed by their u64 FNV-1a,
// written atomically (ChecksummedOutput). Returns the bytes written, the checksum included.
std::uint64_t write_checksummed_file_atomic(const std::string& path, const BinaryWriter& w);

// Reads a checksummed file: checks the magic, that the version is in [min, max], and the
// trailing checksum (so a truncated or bit-flipped file is refused as such), then returns
// the bytes. open_checksummed_body() gives a reader over them, past the header and
// without the checksum.
std::vector<std::uint8_t> read_checksummed_file(const std::string& path, const char (&magic)[9], const char* what,
                                                std::uint32_t min_version, std::uint32_t max_version);
BinaryReader open_checksummed_body(const std::vector<std::uint8_t>& bytes, const std::string& path);

// Large checksummed files (a bake of today's characters) without a second copy in memory:
// ChecksummedOutput writes the head (a BinaryWriter's bytes, magic and version first) and then
// arrays straight from their vectors, hashing as it goes, and commits with the FNV-1a trailer;
// ChecksummedInput reads the head into memory to parse with a BinaryReader and then arrays
// straight into their vectors, in file order, and finish() checks the trailer. The bytes are
// those of write_checksummed_file_atomic / read_checksummed_file.
// FNV-1a's offset basis: the hash of no bytes, where every running hash starts.
inline constexpr std::uint64_t kFnvOffsetBasis = 1469598103934665603ull;

class ChecksummedOutput {
 public:
  explicit ChecksummedOutput(const std::string& path) : out_(path) {}
  void write(const void* data, std::size_t n);
  void write(const BinaryWriter& w) { write(w.bytes().data(), w.bytes().size()); }
  template <class T>
  void write_vector(const std::vector<T>& v) {  // u64 count, then the elements (BinaryWriter::put_vector)
    static_assert(std::is_trivially_copyable_v<T>);
    const std::uint64_t n = v.size();
    write(&n, 8);
    write(v.data(), v.size() * sizeof(T));
  }
  void commit();

 private:
  OutputFileWriter out_;
  std::uint64_t hash_ = kFnvOffsetBasis;
};

class ChecksummedInput {
 public:
  // Opens path and checks its magic, its version and that it can hold a checksum.
  ChecksummedInput(const std::string& path, const char (&magic)[9], const char* what, std::uint32_t min_version,
                   std::uint32_t max_version);
  std::uint32_t version() const { return version_; }
  std::uint64_t body_bytes() const { return body_; }  // the file less its 8-byte trailer
  // A reader over the file's first min(n, body_bytes()) bytes, past the magic and version.
  BinaryReader head(std::size_t n);
  // The arrays after the head: reading continues at byte `at` (a head reader's position).
  void continue_at(std::size_t at);
  template <class T>
  std::vector<T> get_vector(std::uint64_t expected) {  // a u64 count that must be `expected`, then the elements
    static_assert(std::is_trivially_copyable_v<T>);
    std::uint64_t n = 0;
    read(&n, 8);
    if (n > expected)  // BinaryReader::get_vector's words
      fail(file_.path(), "corrupt file: array of " + std::to_string(n) + " elements exceeds limit " + std::to_string(expected));
    if (n < expected) fail(file_.path(), "corrupt file: array sizes disagree with frames x vertices");
    if (n > (body_ - pos_) / sizeof(T)) fail(file_.path(), "truncated file (at byte " + std::to_string(pos_) + " of " + std::to_string(body_) + ")");
    std::vector<T> v(n);
    read(v.data(), n * sizeof(T));
    return v;
  }
  // Every byte read, and it matches the trailer; else the Error a damaged file gets.
  void finish();
  // Whether the whole file's FNV-1a matches its trailer (read again, in pieces): for telling a
  // damaged file from a bad one when parsing failed.
  bool checksum_matches();

 private:
  void read(void* out, std::size_t n);
  [[noreturn]] void changed() const;  // a short read: the file changed while it was read
  InputFile file_;
  std::uint32_t version_ = 0;
  // pos_: the next byte. Reads are in file order, so hash_ holds bytes [0, max(pos_, head_'s size)).
  std::uint64_t body_ = 0, pos_ = 0;
  std::uint64_t hash_ = kFnvOffsetBasis;
  std::vector<std::uint8_t> head_;
};

// 64-bit FNV-1a, used for settings fingerprints and cache keys.
std::uint64_t fnv1a64(const void* data, std::size_t n, std::uint64_t seed = kFnvOffsetBasis);

}  // namespace zhskin
