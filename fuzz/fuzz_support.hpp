// Shared by the libFuzzer targets (docs/robustness.md): a scratch file for readers that take a
// path, the checksum fix-up for the body fuzzers, and the one rule of every target: a
// zhskin::Error is the expected answer to bad bytes; anything else (a crash, a sanitizer
// report, another exception, a hang, a huge allocation) is a bug libFuzzer reports.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"

namespace zhskin::fuzz {

// A per-process file on tmpfs (/dev/shm when it exists) with the given extension.
inline std::string scratch_path(const std::string& ext) {
  const char* dir = std::getenv("ZHSKIN_FUZZ_TMP");
  std::string d = dir ? dir : (access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp");
  return d + "/zhskin_fuzz_" + std::to_string(::getpid()) + ext;
}

inline void write_bytes(const std::string& path, const std::uint8_t* data, std::size_t size) {
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) std::abort();
  if (size && std::fwrite(data, 1, size, f) != size) std::abort();
  std::fclose(f);
}

// header (8-byte magic, u32 version) + body + FNV-1a 64 of both: the file a checksummed
// reader accepts as undamaged, so the fuzzer reaches the body parser.
inline std::vector<std::uint8_t> with_header_and_checksum(const char (&magic)[9], std::uint32_t version,
                                                          const std::uint8_t* body, std::size_t size) {
  BinaryWriter w;
  w.put_header(magic, version);
  w.put_array(body, size);
  w.put(fnv1a64(w.bytes().data(), w.bytes().size()));
  return w.bytes();
}

template <class F>
void expect_only_zhskin_errors(F&& f) {
  try {
    f();
  } catch (const zhskin::Error&) {
    // bad input refused with a message: the right answer
  }
}

}  // namespace zhskin::fuzz
