// Bake file body parser: the input is the body (after magic and version, before the
// checksum); the harness adds the header and a correct checksum so that every input
// reaches the parser. Seeds: real bake files without their first 12 and last 8 bytes.
#include "fuzz_support.hpp"
#include "zhskin/offline/bake.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = zhskin::fuzz::scratch_path(".zhbake");
  const auto file = zhskin::fuzz::with_header_and_checksum(zhskin::kBakeMagic, zhskin::kBakeVersion, data, size);
  zhskin::fuzz::write_bytes(path, file.data(), file.size());
  zhskin::fuzz::expect_only_zhskin_errors([&] { (void)zhskin::load_bake(path); });
  return 0;
}
