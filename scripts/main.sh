#!/usr/bin/env bash
# The main job: install dependencies, build, and run end to end on built-in data.
# Until depthmot-train exists (then: synthesize, train, track, evaluate) it runs
#   1. the engine self-check (gradient checks and a tiny MLP trained on a synthetic problem);
#   2. depthmot-synth: two synthetic drone sequences with sudden camera jerks, their ground truth and a
#      simulated detector's output;
#   3. depthmot-track (ByteTrack) on those detections without camera-motion compensation, with BoT-SORT's
#      sparse-flow GMC, and with DepthMOT's pose compensation fed the true depth and poses (paper and
#      released forms), rendering one tracked video;
#   4. depthmot-eval (VisDrone protocol, TrackEval's HOTA / CLEAR / Identity) on both.
# Outputs go to OUT (default output/main): synth/ (with preview/*.jpg), track_<mode>/,
# tracked_synth_0000.mp4, eval_*.json. Arguments are passed to depthmot-selfcheck.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
bin="${BUILD_DIR:-build}/apps"
out="${OUT:-output/main}"

"$bin/depthmot-selfcheck" "$@"

echo
echo "== depthmot-synth: 2 sequences x 150 frames, 960x540, camera jerks up to 4 degrees"
"$bin/depthmot-synth" --out "$out/synth" --seed 1 --sequences 2 --frames 150 --size 960x540 --jerk 4 --detections

# Camera-motion compensation: none; BoT-SORT's sparse-flow GMC; DepthMOT's depth + pose compensation fed
# with the ground-truth depth and poses, in the paper's form (box height kept) and as the released code
# does it (top edge kept).
declare -A cmc_args=([none]="--cmc none" [gmc]="--cmc gmc" [truth]="--cmc truth --pose-keep-height"
                     [truth_released]="--cmc truth")
for mode in none gmc truth truth_released; do
  echo
  echo "== depthmot-track: ByteTrack on the simulated detections, ${cmc_args[$mode]}"
  mkdir -p "$out/track_$mode"
  for seq in synth_0000 synth_0001; do
    render=()
    [ "$mode" = gmc ] && [ "$seq" = synth_0000 ] && render=(--render "$out/tracked_$seq.mp4")
    # shellcheck disable=SC2086
    "$bin/depthmot-track" "$out/synth/sequences/$seq" --detections "$out/synth/detections/$seq.txt" \
      ${cmc_args[$mode]} --out "$out/track_$mode/$seq.txt" "${render[@]}"
  done
  echo
  echo "== depthmot-eval: ${cmc_args[$mode]}"
  "$bin/depthmot-eval" --gt-root "$out/synth" --res-root "$out/track_$mode" --protocol visdrone \
    --json "$out/eval_$mode.json"
done
echo
echo "Pictures: $out/synth/preview/*.jpg (frames, boxes, depth), $out/tracked_synth_0000.mp4 (tracks)."
