// Bake checkpoint reader (docs/formats.md "Bake checkpoint"): BakeCheckpoint::resume on a
// bake of 5 frames x 3 vertices x feature width 4. First input byte: 0 = the rest is the
// whole file as is; otherwise the harness writes a matching header and cuts the rest into
// records whose checksums it recomputes (so the record parser, not the checksum, is tested;
// the frame index and the payload stay the fuzzer's).
#include <cstring>

#include "../src/offline/bake_checkpoint.hpp"
#include "fuzz_support.hpp"

namespace {
constexpr std::size_t kFrames = 5, kVertices = 3, kWidth = 4;
constexpr std::uint64_t kFingerprint = 0x5a48534b50415254ull;
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  static const std::string path = zhskin::fuzz::scratch_path(".partial");
  std::vector<std::uint8_t> file;
  if (data[0] == 0) {
    file.assign(data + 1, data + size);
  } else {
    zhskin::BinaryWriter w;
    w.put_header("ZHSKPART", 1);
    w.put(kFingerprint);
    w.put<std::uint64_t>(kFrames);
    w.put<std::uint64_t>(kVertices);
    w.put<std::uint64_t>(kWidth);
    const std::size_t rb = 4 + kWidth * 8 + kVertices * zhskin::kShCoeffs * 4 * 2 + 8;
    std::size_t at = 1;
    for (; at + rb <= size; at += rb) {
      const std::size_t start = w.bytes().size();
      w.put_array(data + at, rb - 8);
      w.put(zhskin::fnv1a64(w.bytes().data() + start, rb - 8));
    }
    w.put_array(data + at, size - at);  // a torn tail
    file = w.bytes();
  }
  zhskin::fuzz::write_bytes(path, file.data(), file.size());
  zhskin::fuzz::expect_only_zhskin_errors([&] {
    zhskin::Bake bake;
    bake.features.assign(kFrames * kWidth, 0.0);
    bake.visibility.assign(kFrames * kVertices * zhskin::kShCoeffs, 0.0f);
    bake.visibility_cos.assign(kFrames * kVertices * zhskin::kShCoeffs, 0.0f);
    std::vector<bool> done(kFrames, false);
    zhskin::BakeCheckpoint cp(path, kFingerprint, kFrames, kVertices, kWidth);
    (void)cp.resume(bake, done);
  });
  return 0;
}
