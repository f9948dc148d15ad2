#!/usr/bin/env bash
# Installs the Debian 12 packages depthmot builds against. Idempotent: does nothing when all are present.
set -euo pipefail
# clang-14 with its sanitizer runtimes and libFuzzer (libclang-rt-14-dev, only recommended by clang-14), LLVM's
# OpenMP runtime with its Archer tool (libomp-14-dev) and llvm-symbolizer (llvm-14): scripts/test_tsan.sh and
# scripts/fuzz.sh. OpenMPI (libopenmpi-dev, openmpi-bin): depthmot-train under mpirun / srun.
packages=(build-essential cmake ninja-build libeigen3-dev libopencv-dev catch2
  clang-14 libclang-rt-14-dev libomp-14-dev llvm-14 libopenmpi-dev openmpi-bin)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
echo "install-deps: installing ${missing[*]}"
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
