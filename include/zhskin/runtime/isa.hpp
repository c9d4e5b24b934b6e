// Run-time instruction-set dispatch of the fast CPU paths (skinning, ShadeEngine; docs/runtime.md,
// "Run-time ISA dispatch"). The kernels are compiled once per ISA (CMakeLists.txt) and the best one
// the CPU supports runs, unless the environment variable ZHSKIN_ISA names one (auto, scalar, avx2,
// avx512, amx). The rest of the library keeps the build's baseline (x86-64-v3 by default).
#pragma once

#include <optional>
#include <string_view>
#include <vector>

namespace zhskin {

enum class Isa : int {
  scalar = 0,  // portable C++, no vector code (the fallback; the baseline's scalar instructions)
  avx2 = 1,    // AVX2 + FMA + F16C (x86-64-v3): 16 lanes as two 8-float registers
  avx512 = 2,  // AVX-512 F/BW/DQ/VL (x86-64-v4): 16 lanes as one register
  amx = 3,     // avx512, and a crowd's int8 step 1 on AMX-BF16 tiles (needs Linux to grant the
               // process the tile state; docs/runtime.md, "AMX tiles")
};

const char* isa_name(Isa isa);               // "scalar", "avx2", "avx512", "amx"
std::optional<Isa> parse_isa(std::string_view name);  // those names; nullopt otherwise ("auto" too)
bool isa_compiled(Isa isa);                  // kernels for it are in this build
bool isa_supported(Isa isa);                 // compiled in and this CPU runs it
std::vector<Isa> available_isas();           // compiled and supported, best last
// ZHSKIN_ISA when set (Error naming it when it is unknown or this CPU cannot run it), else the
// best available ISA. Read once per call.
Isa default_isa();

}  // namespace zhskin
