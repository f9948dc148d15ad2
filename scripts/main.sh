#!/usr/bin/env bash
# The main job: install dependencies, build, then on built-in synthetic data
#   1. depthmot-synth: a small drone dataset (training sequences and differently seeded held-out test
#      sequences; camera jerks, crowds; true depth and poses);
#   2. depthmot-train: the full DepthMOT network (DLA-34 + depth decoder + PoseNet) from scratch with the
#      detection loss and the self-supervised depth / pose loss, for a bounded training time; the test
#      sequences are scored at the end (and, with --minutes >= 30, along the way for the learning curve);
#   3. depthmot-track with the trained network on the test sequences: ByteTrack without camera-motion
#      compensation, with BoT-SORT's GMC, with DepthMOT's pose compensation fed the network's own depth and
#      pose, and fed the true depth and poses (the upper bound);
#   4. depthmot-eval (VisDrone protocol: TrackEval's HOTA / CLEAR / Identity) of each.
# Usage: bash scripts/main.sh [--minutes M]   (training minutes, default 9; the README states the figures)
# Outputs in OUT (default output/main): summary.json, tracked_synth_0000.mp4, depth/*.png (frame | predicted
# | true depth), train/ (loss_curves.png, val_curves.png, tensorboard/, log.csv, checkpoints/), eval_*.json;
# the previous run's train/ is moved to train.previous/.
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=9
while [ $# -gt 0 ]; do
  case "$1" in
    --minutes) minutes="$2"; shift 2 ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "main.sh: unknown argument '$1' (expected --minutes M)" >&2; exit 2 ;;
  esac
done
[[ "$minutes" =~ ^[0-9]+([.][0-9]+)?$ ]] || { echo "main.sh: --minutes: expected a number, got '$minutes'" >&2; exit 2; }
t_start=$(date +%s)

bash scripts/install-deps.sh
BUILD_TARGETS="depthmot-synth depthmot-train depthmot-track depthmot-eval" bash scripts/build.sh
bin="${BUILD_DIR:-build}/apps"
out="${OUT:-output/main}"
mkdir -p "$out"
size=384x224
arch=depthmot-dla34
seqs=(synth_0000 synth_0001)

echo
echo "== depthmot-synth: 4 training sequences x 200 frames, 2 test sequences x 150 frames, 960x540"
"$bin/depthmot-synth" --overwrite --out "$out/synth_train" --seed 1 --sequences 4 --frames 200 --size 960x540 --jerk 3
"$bin/depthmot-synth" --overwrite --out "$out/synth_test" --seed 2 --sequences 2 --frames 150 --size 960x540 --jerk 4

echo
echo "== depthmot-train: $arch from scratch at $size, batch 2, Adam 4e-4 (depth and pose 1e-4), $minutes minutes"
val_every=()
awk "BEGIN { exit !($minutes >= 30) }" && val_every=(--val-every-steps 250)
# A fresh run each time (depthmot-train refuses to overwrite one); the previous run is kept beside it.
if [ -d "$out/train" ]; then rm -rf "$out/train.previous" && mv "$out/train" "$out/train.previous"; fi
"$bin/depthmot-train" --data "$out/synth_train" --out "$out/train" --arch "$arch" --input-size "$size" \
  --batch-size 2 --lr 4e-4 --depth-lr 1e-4 --warmup-steps 50 --epochs 100000 --lr-step 100000 --seed 1 \
  --max-minutes "$minutes" --checkpoint-every 200 --val-data "$out/synth_test" --val-cmc gmc "${val_every[@]}"
weights="$out/train/checkpoints/last.safetensors"
rm -rf "$out/depth" && cp -r "$out/train/val/depth" "$out/depth"

# One network pass per sequence tracks with the pose compensation and saves the detections, which the
# other variants track again (the same boxes without a second network pass).
declare -A cmc_args=([none]="--cmc none" [gmc]="--cmc gmc" [pose]="--cmc pose --pose-keep-height"
                     [truth]="--cmc truth --pose-keep-height")
for mode in pose none gmc truth; do
  echo
  echo "== depthmot-track: the trained network, ByteTrack, ${cmc_args[$mode]}"
  mkdir -p "$out/track_$mode" "$out/detections"
  for seq in "${seqs[@]}"; do
    src=(--detections "$out/detections/$seq.txt")
    [ "$mode" = pose ] && src=(--weights "$weights" --arch "$arch" --input-size "$size" \
                                --save-detections "$out/detections/$seq.txt")
    render=()
    [ "$mode" = gmc ] && [ "$seq" = synth_0000 ] && render=(--render "$out/tracked_$seq.mp4")
    # shellcheck disable=SC2086
    "$bin/depthmot-track" "$out/synth_test/sequences/$seq" "${src[@]}" ${cmc_args[$mode]} \
      --out "$out/track_$mode/$seq.txt" "${render[@]}"
  done
  "$bin/depthmot-eval" --gt-root "$out/synth_test" --res-root "$out/track_$mode" --protocol visdrone \
    --json "$out/eval_$mode.json" --csv "$out/eval_$mode.csv"
done

# summary.json from the evaluation CSVs (COMBINED rows) and the last validation row of the training run.
column() {  # column FILE ROW_KEY NAME: the value of column NAME in the row whose first cell is ROW_KEY
  awk -F, -v key="$2" -v name="$3" 'NR == 1 { for (i = 1; i <= NF; ++i) if ($i == name) c = i; next }
    $1 == key { print (c ? $c : "null") }' "$1"
}
val="$out/train/val.csv"
last_step=$(tail -n 1 "$val" | cut -d, -f1)
{
  echo "{"
  echo "  \"checkpoint\": \"$weights\","
  echo "  \"arch\": \"$arch\","
  echo "  \"input_size\": \"$size\","
  echo "  \"training_minutes\": $(column "$val" "$last_step" train_minutes),"
  echo "  \"training_steps\": $last_step,"
  echo "  \"test_depth_abs_rel\": $(column "$val" "$last_step" depth_abs_rel),"
  echo "  \"test_depth_abs_rel_flat\": $(column "$val" "$last_step" depth_abs_rel_flat),"
  echo "  \"test_depth_a1\": $(column "$val" "$last_step" depth_a1),"
  echo "  \"test_pose_ate\": $(column "$val" "$last_step" pose_ate),"
  echo "  \"variants\": ["
  sep=""
  for mode in none gmc pose truth; do
    c="$out/eval_$mode.csv"
    printf '%s    {"name": "%s", "detector": "network", "cmc": "%s", "HOTA": %s, "MOTA": %s, "IDF1": %s, "IDSW": %s}' \
      "$sep" "$mode" "${cmc_args[$mode]}" "$(column "$c" COMBINED HOTA)" "$(column "$c" COMBINED MOTA)" \
      "$(column "$c" COMBINED IDF1)" "$(column "$c" COMBINED IDSW)"
    sep=$',\n'
  done
  echo
  echo "  ],"
  echo "  \"total_minutes\": $(awk -v s="$(($(date +%s) - t_start))" 'BEGIN { printf "%.1f", s / 60 }')"
  echo "}"
} > "$out/summary.json.tmp"
mv "$out/summary.json.tmp" "$out/summary.json"
echo
cat "$out/summary.json"
echo
echo "Pictures: $out/tracked_synth_0000.mp4 (tracks), $out/depth/*.png (frame | predicted | true depth),"
echo "$out/train/loss_curves.png, $out/train/val_curves.png; tensorboard --logdir $out/train/tensorboard"
