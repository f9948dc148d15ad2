#!/usr/bin/env bash
# The main job: install dependencies, build, and run end to end on built-in data.
# Until depthmot-train exists (then: synthesize, train, track, evaluate) it runs
#   1. the engine self-check (gradient checks and a tiny MLP trained on a synthetic problem);
#   2. depthmot-synth: two synthetic drone sequences with sudden camera jerks, their ground truth and a
#      simulated detector's output;
#   3. depthmot-track (ByteTrack) on those detections without and with camera-motion compensation
#      (BoT-SORT's sparse-flow GMC), rendering one tracked video;
#   4. depthmot-eval (VisDrone protocol, TrackEval's HOTA / CLEAR / Identity) on both.
# Outputs go to OUT (default output/main): synth/ (with preview/*.jpg), track_none/, track_gmc/,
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

for cmc in none gmc; do
  echo
  echo "== depthmot-track: ByteTrack on the simulated detections, --cmc $cmc"
  mkdir -p "$out/track_$cmc"
  for seq in synth_0000 synth_0001; do
    render=()
    [ "$cmc" = gmc ] && [ "$seq" = synth_0000 ] && render=(--render "$out/tracked_$seq.mp4")
    "$bin/depthmot-track" "$out/synth/sequences/$seq" --detections "$out/synth/detections/$seq.txt" \
      --cmc "$cmc" --out "$out/track_$cmc/$seq.txt" "${render[@]}"
  done
  echo
  echo "== depthmot-eval: --cmc $cmc"
  "$bin/depthmot-eval" --gt-root "$out/synth" --res-root "$out/track_$cmc" --protocol visdrone \
    --json "$out/eval_$cmc.json"
done
echo
echo "Pictures: $out/synth/preview/*.jpg (frames, boxes, depth), $out/tracked_synth_0000.mp4 (tracks)."
