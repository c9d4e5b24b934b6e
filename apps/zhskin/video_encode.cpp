// ffmpeg for the image sequences (video_encode.hpp).
#include "video_encode.hpp"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/output_file.hpp"

namespace zhskin::cli {

namespace fs = std::filesystem;

std::optional<std::string> find_ffmpeg() {
  const char* path = std::getenv("PATH");
  std::stringstream ss(path ? path : "");
  std::string dir;
  while (std::getline(ss, dir, ':'))
    if (!dir.empty() && ::access((dir + "/ffmpeg").c_str(), X_OK) == 0) return dir + "/ffmpeg";
  return std::nullopt;
}

std::string shell_quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

void encode_frames_to_mp4(const std::string& dir, double fps) {
  const auto ffmpeg = find_ffmpeg();
  if (!ffmpeg) {
    std::printf("ffmpeg not found: no .mp4 (the PNG frames are written)\n");
    return;
  }
  const std::string mp4 = (fs::path(dir) / "animation.mp4").string();
  // ffmpeg writes over a file made exclusively under an unpredictable name, renamed into place.
  const std::string tmp = exclusive_temporary(mp4, ".mp4");
  const std::string cmd = shell_quote(*ffmpeg) + " -y -loglevel error -framerate " + std::to_string(fps) + " -i " +
                          shell_quote((fs::path(dir) / "frame_%04d.png").string()) +
                          " -vf 'pad=ceil(iw/2)*2:ceil(ih/2)*2' -c:v libx264 -pix_fmt yuv420p " + shell_quote(tmp);
  if (std::system(cmd.c_str()) != 0) {
    std::remove(tmp.c_str());
    fail(mp4, "ffmpeg failed to encode the image sequence (the PNG frames are written)");
  }
  commit_temporary(tmp, mp4);
  std::printf("wrote %s\n", mp4.c_str());
}

}  // namespace zhskin::cli
