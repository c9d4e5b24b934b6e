// Append-only checkpoint of a running bake: a header with the settings fingerprint, then
// one self-checksummed record per finished frame. A killed bake resumes from every
// complete record; a torn last record is cut off. docs/formats.md describes it.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin {

// The settings block of the bake file (docs/formats.md), shared by save_bake and the
// checkpoint fingerprint so that both describe a bake by the same fields.
void write_bake_settings(BinaryWriter& w, const BakeSettings& s);

// Hash of everything that determines a bake's numbers: settings, the bake kernel
// (kBakeKernelVersion), the character, the frame list and the feature definition.
std::uint64_t bake_fingerprint(const Bake& bake);

class BakeCheckpoint {
 public:
  BakeCheckpoint(std::string path, std::uint64_t fingerprint, std::size_t frames, std::size_t vertices,
                 std::size_t feature_width);
  ~BakeCheckpoint();
  void start();  // a fresh checkpoint holding only the header
  // Loads the finished frames into bake (features and visibility), marks them in done,
  // returns their number. A missing file starts afresh. Throws Error when the file was
  // made with other settings or is not a checkpoint.
  std::size_t resume(Bake& bake, std::vector<bool>& done);
  void append(const Bake& bake, std::size_t frame);  // written and fsync'd
  void remove();                                     // after the bake file is in place

 private:
  std::size_t record_bytes(bool with_cos) const;  // a frame's record: with its cosine-weighted block or not
  std::string path_;
  std::uint64_t fingerprint_;
  std::size_t frames_, vertices_, feature_width_;
  int fd_ = -1;
};

}  // namespace zhskin
