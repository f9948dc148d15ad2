#!/usr/bin/env bash
# Whole-network speed, ours and PyTorch's side by side in one run (docs/benchmarks.md, "Whole networks"):
# FairMOT DLA-34 forward at 1088x608, FairMOT forward+backward at 576x320 batch 2, DepthMOT's forward at
# 1088x608 (ours only) and DepthMOT's whole training step at 576x320 batch 2, each followed by the PyTorch
# anchors of the same network: DCN replaced by plain 3x3 convolutions (compute-bound) and torchvision's DCN
# (the training step in PyTorch is tools/fixtures/train_step.py's restatement of the released objective).
# Writes one JSON per measurement and summary.txt into OUT (default output/bench_networks); about 20
# minutes on 2 cores (torchvision's DCN takes 9 s per forward and 26 s per forward+backward here).
# Environment: THREADS (default 2), RUNS (ours and the conv3x3 anchor, default 7), TV_RUNS (torchvision's
# DCN, default 3), PROFILE=1 adds ours' per-op profiles to ours_*.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${OUT:-output/bench_networks}
threads=${THREADS:-2}
runs=${RUNS:-7}
tv_runs=${TV_RUNS:-3}
mkdir -p "$out"
BUILD_TARGETS=depthmot-bench bash scripts/build.sh
bench=build/apps/depthmot-bench
torch=(/usr/bin/python3 tools/bench_torch.py model)
: >"$out/summary.txt"

ours() {  # name, then depthmot-bench model arguments
  local name=$1
  shift
  local profile=()
  [ "${PROFILE:-0}" = 1 ] && profile=(--profile)
  echo "== ours: $name" >&2
  "$bench" model "$@" --threads "$threads" --runs "$runs" --json "$out/ours_$name.json" "${profile[@]}" \
    2>/dev/null >"$out/ours_$name.txt"
  head -1 "$out/ours_$name.txt" | tee -a "$out/summary.txt"
}
theirs() {  # name, dcn variant, runs, then bench_torch.py model arguments
  local name=$1 dcn=$2 n=$3
  shift 3
  echo "== pytorch ($dcn): $name" >&2
  "${torch[@]}" "$@" --dcn "$dcn" --threads "$threads" --runs "$n" --json "$out/torch_${dcn}_$name.json" \
    2>/dev/null | tee -a "$out/summary.txt"
}

fwd=(--arch fairmot-dla34 --input-size 1088x608)
train=(--arch fairmot-dla34 --input-size 576x320 --batch 2 --backward)
ours fairmot_fwd "${fwd[@]}"
theirs fairmot_fwd conv3x3 "$runs" "${fwd[@]}"
ours fairmot_fwdbwd "${train[@]}"
theirs fairmot_fwdbwd conv3x3 "$runs" "${train[@]}"
ours depthmot_fwd --arch depthmot-dla34 --input-size 1088x608
step=(--arch depthmot-dla34 --input-size 576x320 --batch 2 --train-step)
ours depthmot_step "${step[@]}"
theirs depthmot_step conv3x3 "$runs" "${step[@]}"
theirs fairmot_fwd torchvision "$tv_runs" "${fwd[@]}"
theirs fairmot_fwdbwd torchvision "$tv_runs" "${train[@]}"
theirs depthmot_step torchvision "$tv_runs" "${step[@]}"
echo "wrote $out/summary.txt" >&2
