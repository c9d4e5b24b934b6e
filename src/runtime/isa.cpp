// Run-time ISA selection (zhskin/runtime/isa.hpp).
#include "zhskin/runtime/isa.hpp"

#include <cstdlib>
#include <string>
#if defined(__linux__)
#include <sys/syscall.h>
#include <unistd.h>
#endif

#include "zhskin/runtime/error.hpp"

namespace zhskin {

const char* isa_name(Isa isa) {
  switch (isa) {
    case Isa::scalar: return "scalar";
    case Isa::avx2: return "avx2";
    case Isa::avx512: return "avx512";
    case Isa::amx: return "amx";
  }
  return "unknown";
}

std::optional<Isa> parse_isa(std::string_view name) {
  for (Isa isa : {Isa::scalar, Isa::avx2, Isa::avx512, Isa::amx})
    if (name == isa_name(isa)) return isa;
  return std::nullopt;
}

bool isa_compiled(Isa isa) {
  switch (isa) {
    case Isa::scalar:
    case Isa::avx2: return true;
    case Isa::avx512:
#ifdef ZHSKIN_HAVE_AVX512_KERNELS
      return true;
#else
      return false;
#endif
    case Isa::amx:
#ifdef ZHSKIN_HAVE_AMX_KERNELS
      return true;
#else
      return false;
#endif
  }
  return false;
}

#ifdef ZHSKIN_HAVE_AMX_KERNELS
namespace {

// Linux keeps the AMX tile data out of a process's state until it asks (arch_prctl
// ARCH_REQ_XCOMP_PERM for XFEATURE_XTILEDATA); a tile instruction before that raises SIGILL. Asked
// once, for the whole process (its threads included).
bool tile_state_granted() {
#if defined(__linux__) && defined(SYS_arch_prctl)
  static const bool granted = [] {
    constexpr long kReqXcompPerm = 0x1023, kXtileData = 18;
    return syscall(SYS_arch_prctl, kReqXcompPerm, kXtileData) == 0;
  }();
  return granted;
#else
  return false;
#endif
}

}  // namespace
#endif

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
    case Isa::amx:
#ifdef ZHSKIN_HAVE_AMX_KERNELS
      return isa_supported(Isa::avx512) && __builtin_cpu_supports("amx-tile") && __builtin_cpu_supports("amx-bf16") &&
             __builtin_cpu_supports("avx512bf16") && tile_state_granted();
#else
      return false;
#endif
  }
  return false;
}

std::vector<Isa> available_isas() {
  std::vector<Isa> out;
  for (Isa isa : {Isa::scalar, Isa::avx2, Isa::avx512, Isa::amx})
    if (isa_supported(isa)) out.push_back(isa);
  return out;
}

Isa default_isa() {
  const char* env = std::getenv("ZHSKIN_ISA");
  if (env != nullptr && *env != '\0' && std::string_view(env) != "auto") {
    const std::optional<Isa> isa = parse_isa(env);
    if (!isa) fail(ErrorKind::bad_argument, "ZHSKIN_ISA", std::string("unknown ISA '") + env + "' (expected auto, scalar, avx2, avx512 or amx)");
    if (!isa_supported(*isa))
      fail(ErrorKind::bad_argument, "ZHSKIN_ISA", std::string(env) + (isa_compiled(*isa) ? ": this CPU cannot run it" : ": not compiled into this build"));
    return *isa;
  }
  return available_isas().back();
}

}  // namespace zhskin
