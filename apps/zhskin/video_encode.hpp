// The .mp4 of `zhskin render --frames N`: ffmpeg (when it is on PATH) encodes the directory's
// frame_NNNN.png sequence into DIR/animation.mp4.
#pragma once

#include <optional>
#include <string>

namespace zhskin::cli {

// The first executable `ffmpeg` in a PATH directory, if any.
std::optional<std::string> find_ffmpeg();

// `s` quoted for /bin/sh (single quotes, embedded ones escaped).
std::string shell_quote(const std::string& s);

// Encodes dir/frame_%04d.png at `fps` frames per second into dir/animation.mp4 (through a
// temporary file, renamed when ffmpeg succeeded) and prints "wrote DIR/animation.mp4"; without
// ffmpeg prints that no .mp4 was written. Throws Error when ffmpeg fails or the rename does.
void encode_frames_to_mp4(const std::string& dir, double fps);

}  // namespace zhskin::cli
