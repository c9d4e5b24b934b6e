// BRDF kernel table text reader (docs/brdf.md), then the kernel's SH operator from it.
#include <sstream>

#include "fuzz_support.hpp"
#include "zhskin/runtime/brdf.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  zhskin::fuzz::expect_only_zhskin_errors([&] {
    std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
    const zhskin::KernelTable table = zhskin::parse_kernel_table(in, "fuzz.kernel");
    if (table.values.size() > 4096) return;  // the operator is O(samples): keep executions fast
    (void)zhskin::kernel_operator(table);
    (void)zhskin::normalize_kernel(table);
  });
  return 0;
}
