// Model file reader (docs/formats.md "Model file") on whole files; fuzz_model_body gets
// past the checksum.
#include "fuzz_support.hpp"
#include "zhskin/runtime/model.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = zhskin::fuzz::scratch_path(".zhmodel");
  zhskin::fuzz::write_bytes(path, data, size);
  zhskin::fuzz::expect_only_zhskin_errors([&] { (void)zhskin::load_model(path); });
  return 0;
}
