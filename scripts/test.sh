#!/usr/bin/env bash
# The full test suite: install dependencies, build, run every test, then the same suite under
# AddressSanitizer + UndefinedBehaviorSanitizer (scripts/test_sanitize.sh; SANITIZE=0 skips it), the OpenMP
# kernels, optimisers, autograd engine and data loader under ThreadSanitizer (scripts/test_tsan.sh; TSAN=0
# skips it), then every libFuzzer target of the readers for a few seconds (scripts/fuzz.sh; FUZZ=0 skips it).
# Exits non-zero on any failure.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
ctest --test-dir "${BUILD_DIR:-build}" --output-on-failure --parallel "$(nproc)"
if [ "${SANITIZE:-1}" != 0 ]; then bash scripts/test_sanitize.sh; fi
if [ "${TSAN:-1}" != 0 ]; then bash scripts/test_tsan.sh; fi
if [ "${FUZZ:-1}" != 0 ]; then bash scripts/fuzz.sh ci; fi
