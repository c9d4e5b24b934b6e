// Run-time ISA selection (zhskin/runtime/isa.hpp).
#include "zhskin/runtime/isa.hpp"

#include <cstdlib>
#include <string>

#include "zhskin/runtime/error.hpp"

namespace zhskin {

const char* isa_name(Isa isa) {
  switch (isa) {
    case Isa::scalar: return "scalar";
    case Isa::avx2: return "avx2";
    case Isa::avx512: return "avx512";
  }
  return "unknown";
}

std::optional<Isa> parse_isa(std::string_view name) {
  for (Isa isa : {Isa::scalar, Isa::avx2, Isa::avx512})
    if (name == isa_name(isa)) return isa;
  return std::nullopt;
}

bool isa_compiled(Isa isa) {
#ifdef ZHSKIN_HAVE_AVX512_KERNELS
  return true;
#else
  return isa != Isa::avx512;
#endif
}

bool isa_supported(Isa isa) {
  if (!isa_compiled(isa)) return false;
  __builtin_cpu_init();
  switch (isa) {
    case Isa::scalar: return true;
    case Isa::avx2:
      return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") && __builtin_cpu_supports("f16c");
    case Isa::avx512:
      return isa_supported(Isa::avx2) && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
             __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl");
  }
  return false;
}

std::vector<Isa> available_isas() {
  std::vector<Isa> out;
  for (Isa isa : {Isa::scalar, Isa::avx2, Isa::avx512})
    if (isa_supported(isa)) out.push_back(isa);
  return out;
}

Isa default_isa() {
  const char* env = std::getenv("ZHSKIN_ISA");
  if (env != nullptr && *env != '\0' && std::string_view(env) != "auto") {
    const std::optional<Isa> isa = parse_isa(env);
    if (!isa) fail("ZHSKIN_ISA", std::string("unknown ISA '") + env + "' (expected auto, scalar, avx2 or avx512)");
    if (!isa_supported(*isa))
      fail("ZHSKIN_ISA", std::string(env) + (isa_compiled(*isa) ? ": this CPU cannot run it" : ": not compiled into this build"));
    return *isa;
  }
  return available_isas().back();
}

}  // namespace zhskin
