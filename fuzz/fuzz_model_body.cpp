// Model file body parser: header and checksum added by the harness (see fuzz_bake_body).
#include "fuzz_support.hpp"
#include "zhskin/runtime/model.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = zhskin::fuzz::scratch_path(".zhmodel");
  const auto file = zhskin::fuzz::with_header_and_checksum(zhskin::kModelMagic, zhskin::kModelVersion, data, size);
  zhskin::fuzz::write_bytes(path, file.data(), file.size());
  zhskin::fuzz::expect_only_zhskin_errors([&] { (void)zhskin::load_model(path); });
  return 0;
}
