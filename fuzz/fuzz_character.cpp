// Runtime character file reader (docs/formats.md "Runtime character file"), as load_character
// reads it: read_character over the bytes, then no trailing bytes.
#include "fuzz_support.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/character_file.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  zhskin::fuzz::expect_only_zhskin_errors([&] {
    zhskin::BinaryReader r(data, size, "fuzz.zhchar");
    const zhskin::Character c = zhskin::read_character(r);
    if (r.remaining() != 0) r.corrupt("trailing bytes");
  });
  return 0;
}
