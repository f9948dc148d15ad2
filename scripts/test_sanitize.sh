#!/usr/bin/env bash
# The test suite built with AddressSanitizer + UndefinedBehaviorSanitizer (CMake preset "sanitize",
# RelWithDebInfo, into build-sanitize/): any memory error, leak or undefined behaviour makes its test fail.
# Incremental on later runs. About 20 minutes on 2 cores from scratch.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake --preset sanitize >/dev/null
cmake --build --preset sanitize --parallel "$(nproc)"
# Reports go to stderr and abort the test (halt_on_error); leaks are checked at exit.
export ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:abort_on_error=1:strict_string_checks=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
ctest --preset sanitize --parallel "$(nproc)"
