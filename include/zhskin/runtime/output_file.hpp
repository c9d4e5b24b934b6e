// Every file zhskin writes goes through this header (docs/formats.md, "Outputs";
// docs/robustness.md, "Outputs that are not files"). An output path is one of:
//   absent, or a regular file     replaced atomically: a temporary beside it (created with
//                                 O_CREAT | O_EXCL | O_NOFOLLOW under an unpredictable name) is
//                                 written, fsync'd and renamed onto it; removed on any failure
//   a symbolic link to a file     the same, onto the link's final target (the link stays a link)
//   a character device, a FIFO,   written through, never replaced: -o /dev/null discards,
//   /dev/stdout, /dev/fd/N        -o /dev/stdout writes standard output, a FIFO streams to its
//                                 reader (opening one waits for that reader)
//   refused, in one line naming it: a directory (or a link to one), a dangling symbolic link
//   (naming its target), a symbolic link loop, a socket, a block device, a missing or
//   unwritable directory.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace zhskin {

struct OutputTarget {
  enum class Kind { replace, write_through };
  Kind kind = Kind::replace;
  std::string path;    // as given: errors name it
  std::string target;  // what is written: path, a symbolic link's final target, or the device
  int descriptor = -1; // write_through to /dev/stdout, /dev/stderr, /dev/fd/N: that descriptor
};

// What writing to path would do; throws Error (kind io) naming path when it is refused.
OutputTarget resolve_output_file(const std::string& path);

// resolve_output_file plus, for a file to replace, a probe of its directory (an exclusive
// temporary is created there and removed): for commands to call before their long work.
void check_output_file(const std::string& path);

// An output directory (render's sequences, eval's plots, the demo's folder): created with
// its parents when absent, refused when it is something else (a file, a FIFO, a dangling
// link) or not writable (probed with an exclusive temporary).
void prepare_output_directory(const std::string& path);

// The same, written in pieces (a bake's arrays straight from where they are): the output is
// resolved and its temporary created (or the device opened) at construction; commit() makes it
// the file; destroyed without commit, the temporary is removed and nothing is replaced.
class OutputFileWriter {
 public:
  explicit OutputFileWriter(const std::string& path);  // throws Error naming path
  ~OutputFileWriter();
  OutputFileWriter(const OutputFileWriter&) = delete;
  OutputFileWriter& operator=(const OutputFileWriter&) = delete;
  void write(const void* data, std::size_t n);  // throws Error (the temporary removed) on failure
  void commit();

 private:
  void discard_temporary();
  [[noreturn]] void fail_write(int e);
  OutputTarget out_;
  std::string tmp_;  // the temporary while not committed ("" when written through)
  int fd_ = -1;
  int mode_ = -1;    // the replaced file's permission bits
};

// Writes bytes to path as described above. Throws Error naming path on any failure, a full
// disk (ENOSPC, EFBIG) and a closed reader (EPIPE) included; no partial file is left behind.
void write_file_atomic(const std::string& path, const std::vector<std::uint8_t>& bytes);

// For a tool that writes a file by its name (ffmpeg): an empty file made exclusively beside
// target under an unpredictable name ending in suffix, for the tool to write and the caller
// to rename onto target. Throws Error naming target.
std::string exclusive_temporary(const std::string& target, const std::string& suffix);
// Moves what the tool wrote in tmp to target by write_file_atomic's rules (so a link, a device
// or a FIFO there is treated as for any output), and removes tmp, also when that fails.
void commit_temporary(const std::string& tmp, const std::string& target);

// True when path exists and is written through (a device, a FIFO, a descriptor alias, or a
// link to one); never throws.
bool writes_through(const std::string& path);

// True when path writes through to this process's standard output (so a command prints its
// summary on standard error instead).
bool output_is_standard_output(const std::string& path);

}  // namespace zhskin
