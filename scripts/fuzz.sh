#!/usr/bin/env bash
# Builds the libFuzzer targets of the readers (CMake preset "fuzz", clang-14, ASan + UBSan, into build-fuzz/)
# and runs each one on a corpus outside the repository (build-fuzz/corpus/<target>, seeded from
# tests/fuzz/seeds/<target>). Exits non-zero on any finding: a crash, sanitizer report, uncaught exception,
# leak, timeout (10 s) or out-of-memory (2 GB); libFuzzer leaves the input in build-fuzz/findings/.
#
#   scripts/fuzz.sh                 CI mode: every target for FUZZ_SECONDS (default 5) seconds
#   scripts/fuzz.sh long            the campaign of docs/reliability.md: FUZZ_RUNS (default 10000000)
#                                   executions per target, one target at a time, under nice; with
#                                   FUZZ_MAX_SECONDS, a target also stops after that many seconds
#   scripts/fuzz.sh MODE t1 t2 ...  only these targets (names as in tests/fuzz/CMakeLists.txt: json, pth, ...)
# Each run's libFuzzer log goes to build-fuzz/logs/<target>.log.
set -euo pipefail
cd "$(dirname "$0")/.."
mode=${1:-ci}
shift || true
case "$mode" in
  ci | long) ;;
  *) echo "usage: scripts/fuzz.sh [ci|long] [target ...]" >&2; exit 2 ;;
esac
cmake --preset fuzz >/dev/null
cmake --build --preset fuzz --parallel "$(nproc)"
build=build-fuzz
read -r -a targets <<<"$(tr ';' ' ' <"$build/fuzz_targets.txt")"
[ $# -gt 0 ] && targets=("$@")
mkdir -p "$build/findings" "$build/logs"
# Sanitizer reports are fatal; leaks are checked after every input (libFuzzer's -detect_leaks).
# A 16 MB quarantine instead of 256 MB: a freed block is reused sooner, so fewer inputs touch fresh pages
# (about 10 us each here): safetensors runs 1.6x faster, with a third of the memory.
export ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:abort_on_error=1:allocator_may_return_null=0:quarantine_size_mb=16"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
# Longest input per target: text rows and small configs 4 kB, checkpoints and images 64 kB.
max_len() {
  case "$1" in
    pth | zip | pickle | safetensors | image) echo 65536 ;;
    *) echo 4096 ;;
  esac
}
status=0
for t in "${targets[@]}"; do
  exe="$build/tests/fuzz/fuzz_$t"
  [ -x "$exe" ] || { echo "fuzz: no target '$t'" >&2; exit 2; }
  corpus="$build/corpus/$t"
  mkdir -p "$corpus"
  limits=(-rss_limit_mb=2048 -malloc_limit_mb=2048 -timeout=10 -max_len="$(max_len "$t")"
          -artifact_prefix="$build/findings/$t-" -print_final_stats=1)
  if [ "$mode" = ci ]; then
    run=(-max_total_time="${FUZZ_SECONDS:-5}")
    prefix=()
  else
    run=(-runs="${FUZZ_RUNS:-10000000}" ${FUZZ_MAX_SECONDS:+-max_total_time=$FUZZ_MAX_SECONDS})
    prefix=(nice -n 10)
  fi
  start=$(date +%s)
  if "${prefix[@]}" "$exe" "${limits[@]}" "${run[@]}" "$corpus" "tests/fuzz/seeds/$t" \
      >"$build/logs/$t.log" 2>&1; then
    result=ok
  else
    result=FINDING
    status=1
  fi
  # The last status line: executions, coverage, features, corpus, exec/s, RSS.
  last=$(grep -E '^#[0-9]+' "$build/logs/$t.log" | tail -n 1 || true)
  execs=$(sed -n "s/^stat::number_of_executed_units: *//p" "$build/logs/$t.log" | tail -n 1)
  rss=$(sed -n "s/^stat::peak_rss_mb: *//p" "$build/logs/$t.log" | tail -n 1)
  printf 'fuzz %-12s %-7s %6ss  %s execs, peak %s MB  [%s]\n' "$t" "$result" "$(($(date +%s) - start))" \
    "${execs:-?}" "${rss:-?}" "$last"
  if [ "$result" = FINDING ]; then
    grep -E 'ERROR|SUMMARY|artifact|Test unit written' "$build/logs/$t.log" | head -n 10 >&2 || true
  fi
done
exit $status
