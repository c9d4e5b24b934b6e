// The import path: mesh bytes through assimp (ReadFileFromMemory, format sniffed from the
// content) into our character layer (src/offline/import.cpp), then the runtime character
// file written and read back.
#include "fuzz_support.hpp"
#include "zhskin/offline/import.hpp"
#include "zhskin/runtime/character_file.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  zhskin::fuzz::expect_only_zhskin_errors([&] {
    zhskin::ImportOptions options;
    options.isolate = false;  // crashes inside assimp must reach libFuzzer (and its coverage the fuzzer)
    const auto imported = zhskin::import_character_from_memory(data, size, "fuzz-mesh", options);
    zhskin::BinaryWriter w;
    zhskin::write_character(w, imported.character);
    zhskin::BinaryReader r(w.bytes(), "fuzz-mesh.zhchar");
    (void)zhskin::read_character(r);
  });
  return 0;
}
