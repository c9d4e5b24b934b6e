# ctest shade_kernels_symbols: fails when a per-ISA kernel object (src/runtime/kernels) defines a weak
# symbol, i.e. a header's inline function compiled out of line with that ISA's flags: the linker
# would keep one copy for every caller, whatever their ISA (docs/runtime.md, "Run-time ISA dispatch").
# -DNM=... -DOBJECTS="a.o|b.o|..."
string(REPLACE "|" ";" objects "${OBJECTS}")
foreach(o IN LISTS objects)
  execute_process(COMMAND ${NM} -C ${o} OUTPUT_VARIABLE out RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "${NM} failed on ${o}")
  endif()
  string(REGEX MATCHALL "[^\n]* [WVu] [^\n]*" weak "${out}")
  if(weak)
    message(FATAL_ERROR "${o} defines weak symbols (inline functions of another ISA's callers):\n${weak}")
  endif()
  message(STATUS "${o}: no weak symbols")
endforeach()
