#!/usr/bin/env bash
# ThreadSanitizer on the OpenMP kernels, the optimisers, the autograd engine and the data loader's worker
# threads (CMake preset "tsan": clang-14 with LLVM's OpenMP runtime, -O1, into build-tsan/). Builds only the
# subset binary depthmot_tsan_tests and the self-test, proves that the setup reports an OpenMP race (and only
# that), then runs the subset; any report fails its test. Incremental on later runs. From scratch: 8 minutes
# on 2 cores shared with other builds, 5.5 minutes of CPU. docs/reliability.md "ThreadSanitizer".
set -euo pipefail
cd "$(dirname "$0")/.."
archer=/usr/lib/llvm-14/lib/libarcher.so
symbolizer=/usr/lib/llvm-14/bin/llvm-symbolizer
fail() {
  echo "test_tsan: $*" >&2
  exit 1
}
[ -f "$archer" ] || fail "$archer is missing (Debian package libomp-14-dev, scripts/install-deps.sh)"
[ -x "$symbolizer" ] || fail "$symbolizer is missing (Debian package llvm-14, scripts/install-deps.sh)"
cmake --preset tsan >/dev/null
cmake --build --preset tsan --parallel "$(nproc)"
bin=build-tsan/tests

# One OpenMP runtime, LLVM's: GCC's libgomp is not instrumented and Archer cannot see its barriers.
libs=$(ldd "$bin/depthmot_tsan_tests")
grep -q "libomp\.so" <<<"$libs" || fail "depthmot_tsan_tests does not link libomp"
if grep -q "libgomp" <<<"$libs"; then fail "depthmot_tsan_tests loads libgomp: $(grep libgomp <<<"$libs")"; fi

# Archer, LLVM's OMPT tool for TSan, tells it about libomp's fork / join, barriers, reductions, locks and
# tasks; TSan ignores the accesses of uninstrumented libraries (libomp, OpenCV, TBB, libstdc++'s compiled
# parts).
# The first report ends the process with exit code 66 (so its test fails).
export OMP_TOOL_LIBRARIES="$archer"
export TSAN_OPTIONS="halt_on_error=1:ignore_noninstrumented_modules=1:second_deadlock_stack=1"
TSAN_OPTIONS+=":external_symbolizer_path=$symbolizer"
export OMP_NUM_THREADS=4        # more threads than CI's 2 cores: more interleavings
# OpenCV's own thread pool (TBB) is uninstrumented too: its accesses are not checked, so it cannot report.
# No suppressions file: nothing needed one (uninstrumented libraries are ignored above, not suppressed).

# Self-test: Archer is loaded, the deliberately racy loop is reported, the correctly synchronised ones are not.
out=$(ARCHER_OPTIONS=verbose=1 "$bin/depthmot_tsan_selftest" clean 2>&1) || fail "self-test 'clean' failed:
$out"
grep -q "Archer detected OpenMP application with TSan" <<<"$out" || fail "Archer is not active:
$out"
if grep -q "ThreadSanitizer" <<<"$out"; then fail "a report on the correctly synchronised loops:
$out"; fi
if out=$("$bin/depthmot_tsan_selftest" race 2>&1); then fail "the deliberate race was not reported:
$out"; fi
grep -q "WARNING: ThreadSanitizer: data race" <<<"$out" && grep -q "tsan_selftest.cpp" <<<"$out" ||
  fail "the deliberate race was not reported as one:
$out"
echo "test_tsan: self-test passed (Archer active, the deliberate race reported, the synchronised loops clean)"

ctest --preset tsan --parallel "$(nproc)"
