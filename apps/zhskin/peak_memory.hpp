// The process's peak resident memory, per stage of a long command (zhskin demo's summary):
// Linux keeps one high-water mark (VmHWM) that writing "5" to /proc/self/clear_refs resets.
#pragma once

#include <cstdint>

namespace zhskin::cli {

// Resets the high-water mark to the memory resident now; false where the kernel does not
// allow it (then peak_resident_bytes() is the process's peak since it started).
bool reset_peak_resident();
// The peak resident memory since the last reset (VmHWM; getrusage's ru_maxrss where there is
// no /proc), in bytes.
std::uint64_t peak_resident_bytes();

}  // namespace zhskin::cli
