#!/usr/bin/env bash
# Runs every fuzz target for a fixed budget (make fuzz; docs/robustness.md).
# Usage: fuzz/run_fuzzers.sh ZHSKIN_CLI FUZZ_BUILD_DIR SECONDS [TARGET...]
# SECONDS = 0 replays instead (make fuzz-replay, CI): every seed and every input kept in
# tests/data/bad/fuzz/<target>/ runs once under ASan + UBSan, no new inputs.
# The corpus of each target grows in FUZZ_BUILD_DIR/corpus/<target> (seeded by
# make_corpus.sh on first use); crashes, hangs (> 10 s) and allocations over 1 GB land in
# FUZZ_BUILD_DIR/crashes/<target>/; the log of each run in FUZZ_BUILD_DIR/logs/. Exits 1
# when any target found something.
set -uo pipefail
cli=$1
build=$2
seconds=$3
shift 3
here=$(cd "$(dirname "$0")" && pwd)
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  targets=(fuzz_character fuzz_bake fuzz_bake_body fuzz_model fuzz_model_body fuzz_checkpoint
           fuzz_kernel_table fuzz_environment fuzz_import)
fi
corpus=$build/corpus
[ -d "$corpus" ] || "$here/make_corpus.sh" "$cli" "$corpus" || exit 1
mkdir -p "$build/logs"
export ZHSKIN_FUZZ_TMP=${ZHSKIN_FUZZ_TMP:-/dev/shm}
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:allocator_may_return_null=0}
FUZZ_FLAGS=${FUZZ_FLAGS:-}  # extra libFuzzer flags, e.g. -fork=1 -ignore_crashes=1
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
status=0
printf '%-20s %8s %12s %10s %8s  %s\n' target seconds executions exec/s corpus result
for t in "${targets[@]}"; do
  mkdir -p "$corpus/$t" "$build/crashes/$t"
  log=$build/logs/$t.log
  if [ "$seconds" = 0 ]; then
    found=$here/../tests/data/bad/fuzz/$t
    [ -d "$found" ] || found=
    "$build/fuzz/$t" -runs=0 -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=1024 -print_final_stats=1 \
      -artifact_prefix="$build/crashes/$t/" "$corpus/$t" $found > "$log" 2>&1
  else
    "$build/fuzz/$t" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=1024 \
      -max_len=65536 -print_final_stats=1 -artifact_prefix="$build/crashes/$t/" $FUZZ_FLAGS "$corpus/$t" > "$log" 2>&1
  fi
  rc=$?
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)
  rate=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)
  n=$(find "$corpus/$t" -type f | wc -l)
  result=ok
  if [ $rc -ne 0 ]; then
    result="FOUND (exit $rc): $(ls "$build/crashes/$t" | head -3 | tr '\n' ' ')see $log"
    status=1
  fi
  printf '%-20s %8s %12s %10s %8s  %s\n' "$t" "$seconds" "${execs:-?}" "${rate:-?}" "$n" "$result"
done
exit $status
