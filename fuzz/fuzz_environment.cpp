// Environment map reader (zhskin/runtime/lighting.hpp): the first byte picks the file name's
// extension (.exr: OpenEXR, .hdr: stb_image, none: sniffed), the rest is the file.
#include "fuzz_support.hpp"
#include "zhskin/runtime/lighting.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  static const char* const kExt[3] = {".exr", ".hdr", ".env"};
  static const std::string paths[3] = {zhskin::fuzz::scratch_path(kExt[0]), zhskin::fuzz::scratch_path(kExt[1]),
                                       zhskin::fuzz::scratch_path(kExt[2])};
  const std::string& path = paths[data[0] % 3];
  zhskin::fuzz::write_bytes(path, data + 1, size - 1);
  zhskin::fuzz::expect_only_zhskin_errors([&] { (void)zhskin::load_environment(path); });
  return 0;
}
