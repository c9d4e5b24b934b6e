// Bake file reader (docs/formats.md "Bake file") on whole files: magic, version, checksum,
// then the body. Most mutations stop at the checksum; fuzz_bake_body gets past it.
#include "fuzz_support.hpp"
#include "zhskin/offline/bake.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = zhskin::fuzz::scratch_path(".zhbake");
  zhskin::fuzz::write_bytes(path, data, size);
  zhskin::fuzz::expect_only_zhskin_errors([&] { (void)zhskin::load_bake(path); });
  return 0;
}
