// The procedural bending tube (zhskin/runtime/character.hpp) in the sizes several tests share, and the
// pieces of a CLI test that runs zhskin as a child process.
#pragma once

#include <fcntl.h>
#include <sys/types.h>
#include <unistd.h>

#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "test_support.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/procedural.hpp"

namespace zhskin::test {

// 12 segments (by default) x 9 rings, 5 clip keys: small enough for exact checks of the offline
// steps.
inline Tube small_tube(int segments = 12) {
  TubeParams p;
  p.segments = segments;
  p.rings = 9;
  p.clip_keys = 5;
  return make_bending_tube(p);
}

// The tube of 20 segments x 15 rings and 8 clip keys as a character file, written once per test
// process: the CLI bakes' input.
inline const std::string& tube_character_file() {
  static const std::string path = [] {
    TubeParams p;
    p.segments = 20;
    p.rings = 15;
    p.clip_keys = 8;
    const std::string f = temp_dir() + "/tube.zhchar";
    save_character(f, make_bending_tube(p).character);
    return f;
  }();
  return path;
}

// A file's bytes ("" when it cannot be read).
inline std::string file_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

// Starts args[0] (a path) with args as its argv, its output sent to /dev/null; its pid.
inline pid_t spawn_quiet(const std::vector<std::string>& args) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    const int devnull = ::open("/dev/null", O_WRONLY);
    ::dup2(devnull, 1);
    ::dup2(devnull, 2);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  return pid;
}

}  // namespace zhskin::test
