#!/usr/bin/env bash
# Configures (once) and builds depthmot in Release into build/. Incremental on later runs.
# Environment: BUILD_DIR (default build), DEPTHMOT_NATIVE (ON/OFF, default ON), BUILD_TARGETS (default:
# everything, the tests included).
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=${BUILD_DIR:-build}
generator=()
command -v ninja >/dev/null && [ ! -f "$build_dir/CMakeCache.txt" ] && generator=(-G Ninja)
cmake -S . -B "$build_dir" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release \
  -DDEPTHMOT_NATIVE="${DEPTHMOT_NATIVE:-ON}" >/dev/null
# shellcheck disable=SC2086
cmake --build "$build_dir" --parallel "$(nproc)" ${BUILD_TARGETS:+--target $BUILD_TARGETS}
