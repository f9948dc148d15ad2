#!/usr/bin/env bash
# The real-video comparison of docs/real-data.md: OpenCV's HOG people detector + ByteTrack against the
# network depthmot-train trains here, in FairMOT mode (--no-depth) and in DepthMOT mode (the
# self-supervised depth on the same frames), on MOT15 video read in place from DATA:
#   - the start: none (--start scratch, the default), or with --start synthetic the main job's checkpoint
#     (scripts/main.sh, built-in drone world; run into OUT/main unless its checkpoint is there already)
#     followed by 900 steps of detection training on depthmot-synth's street-level world (--street:
#     walking bodies at eye height); no real image is used before PETS09-S2L1 either way;
#   - training: PETS09-S2L1 frames 1-600, pedestrians; FairMOT mode from the start, DepthMOT mode from the
#     FairMOT-mode weights; validation (the learning curve) on PETS09-S2L1 frames 601-795 and all of
#     TUD-Campus, never trained on;
#   - test: PETS09-S2L1 frames 601-795 (the trackers start at frame 601) and TUD-Campus 1-71, tracked with
#     ByteTrack's defaults (DepthMOT mode: DepthMOT's tracker at its defaults) and scored with
#     depthmot-eval (MOTChallenge protocol);
#   - pictures: frames 620, 700 and 780 of HOG and both modes side by side.
# Usage: bash scripts/real_data.sh [--epochs E] [--depth-epochs D] [--start synthetic|scratch]
#   FairMOT mode trains E epochs of frames 1-600 (default 10; the lr drops x0.1 for the last two), DepthMOT
#   mode D more from its weights (default 3; the detector at the lower lr, depth and pose at 1e-4).
# Environment: DATA (default ../shared/data/mot15), OUT (default output/real_data), SIZE (default 384x288).
# Outputs in OUT: summary.md (the table), fairmot/ and depthmot/ (the training runs: val_curves.png,
# loss_curves.png, log.csv, val.csv, checkpoints/), main/ and street/ (the synthetic start), hog/,
# eval_*.json, side_by_side_*.jpg.
set -euo pipefail
cd "$(dirname "$0")/.."
epochs=10
depth_epochs=3
start=scratch
while [ $# -gt 0 ]; do
  case "$1" in
    --epochs) epochs="${2:-}"; shift 2 || shift ;;
    --depth-epochs) depth_epochs="${2:-}"; shift 2 || shift ;;
    --start) start="${2:-}"; shift 2 || shift ;;
    -h|--help) sed -n '2,22p' "$0"; exit 0 ;;
    *) echo "real_data.sh: unknown argument '$1' (expected --epochs E, --depth-epochs D or --start S)" >&2; exit 2 ;;
  esac
done
[[ "$start" =~ ^(synthetic|scratch)$ ]] || { echo "real_data.sh: --start: expected synthetic or scratch, got '$start'" >&2; exit 2; }
for v in "$epochs" "$depth_epochs"; do
  [[ "$v" =~ ^[1-9][0-9]?$ ]] || { echo "real_data.sh: expected epochs in 1-99, got '$v'" >&2; exit 2; }
done
data=${DATA:-../shared/data/mot15}
out=${OUT:-output/real_data}
size=${SIZE:-384x288}
pets="$data/PETS09-S2L1"
tud="$data/TUD-Campus"
for f in "$pets/seqinfo.ini" "$pets/gt/gt.txt" "$tud/seqinfo.ini" "$tud/gt/gt.txt"; do
  [ -f "$f" ] || { echo "real_data.sh: $f: no such file (set DATA to the MOT15 folder)" >&2; exit 1; }
done
# Measured here (2 cores, Zen 5): an epoch (299 steps of batch 2) with its share of validation takes
# FAIR_EPOCH_MIN minutes in FairMOT mode, DEPTH_EPOCH_MIN in DepthMOT mode; HOG, tracking and pictures
# about 4 minutes; the synthetic start 11 (the main job, unless its checkpoint is there) + 9 minutes.
FAIR_EPOCH_MIN=2.9
DEPTH_EPOCH_MIN=5.8
main_ckpt="$out/main/train/checkpoints/last.safetensors"
start_min=0
stages=6
if [ "$start" = synthetic ]; then
  start_min=9 stages=7
  [ -f "$main_ckpt" ] || start_min=20
fi
total=$(awk -v e="$epochs" -v d="$depth_epochs" -v f=$FAIR_EPOCH_MIN -v g=$DEPTH_EPOCH_MIN -v s=$start_min \
  'BEGIN { printf "%.0f", e * f + d * g + 4 + s }')
echo "real_data.sh: about $total min on 2 cores ($start start, $epochs + $depth_epochs epochs of training); started $(date +%H:%M), done about $(date -d "+$total min" +%H:%M)"
t_start=$(date +%s)
stage=0
step() {
  stage=$((stage + 1))
  local el=$(( $(date +%s) - t_start ))
  echo
  echo "== [$stage/$stages] $1 (elapsed $((el / 60)) min $((el % 60)) s)"
}

step "build"
BUILD_TARGETS="depthmot-synth depthmot-train depthmot-track depthmot-eval depthmot-hog depthmot-montage" bash scripts/build.sh
bin="${BUILD_DIR:-build}/apps"
mkdir -p "$out"

# track NAME SEQ FRAMES [depthmot-track options]: results, then the score as eval_NAME_SEQ.json.
track_and_score() {
  local name=$1 seq=$2 frames=$3
  shift 3
  local dir="$data/$seq"
  "$bin/depthmot-track" "$dir" --frames "$frames" --out "$out/res_${name}_$seq.txt" --quiet "$@"
  "$bin/depthmot-eval" --gt "$dir/gt/gt.txt" --res "$out/res_${name}_$seq.txt" --frames "$frames" \
    --json "$out/eval_${name}_$seq.json" --quiet
}
declare -A test_frames=([PETS09-S2L1]=601-795 [TUD-Campus]=1-71)

step "HOG people detector + ByteTrack (raw boxes, and tightened as OpenCV's sample)"
mkdir -p "$out/hog"
for seq in PETS09-S2L1 TUD-Campus; do
  for kind in raw tight; do
    extra=()
    [ "$kind" = tight ] && extra=(--tighten)
    "$bin/depthmot-hog" "$data/$seq" --frames "${test_frames[$seq]}" "${extra[@]}" --out "$out/hog/${seq}_$kind.txt" --quiet
    track_and_score "hog_$kind" "$seq" "${test_frames[$seq]}" --detections "$out/hog/${seq}_$kind.txt"
  done
done

# train MODE ARCH [options]: a run folder written fresh (the previous one moved to MODE.previous/).
train() {
  local mode=$1 arch=$2
  shift 2
  if [ -d "$out/$mode" ]; then rm -rf "$out/$mode.previous"; mv "$out/$mode" "$out/$mode.previous"; fi
  "$bin/depthmot-train" --data "$data" --layout mot --sequences PETS09-S2L1 --frames 1-600 --arch "$arch" \
    --input-size "$size" --batch-size 2 --ema 0.999 --val-sequences PETS09-S2L1,TUD-Campus \
    --val-frames PETS09-S2L1:601-795 --val-every-steps 598 --out "$out/$mode" "$@"
}
init=()
if [ "$start" = synthetic ]; then
  step "the synthetic start: the main job's checkpoint, then the street-level synthetic world"
  if [ -f "$main_ckpt" ]; then
    echo "real_data.sh: the main job's checkpoint $main_ckpt is there (delete $out/main to train it again)"
  else
    OUT="$out/main" bash scripts/main.sh
  fi
  # Pedestrians at eye height, 2-40 m away, as MOTChallenge's street scenes show them (the drone world
  # shows them from above): detection only, at the PETS recipe's input size, lr and weight average.
  "$bin/depthmot-synth" --overwrite --out "$out/street_synth" --seed 21 --sequences 6 --frames 150 --size 640x480 \
    --street --altitude 1.7 --pitch 5 --speed 0.5 --hfov 60 --yaw-amplitude 10 --objects 30 --pedestrians 0.85
  if [ -d "$out/street" ]; then rm -rf "$out/street.previous"; mv "$out/street" "$out/street.previous"; fi
  "$bin/depthmot-train" --data "$out/street_synth" --out "$out/street" --arch fairmot-dla34 --no-depth \
    --input-size "$size" --batch-size 2 --lr 2e-4 --ema 0.999 --zoom 2 --zoom-prob 0.3 --epochs 100 \
    --lr-step 100 --seed 1 --max-steps 900 --init "$main_ckpt"
  init=(--init "$out/street/checkpoints/last.safetensors")
fi
step "depthmot-train, FairMOT mode (DLA-34, detection loss only), $epochs epochs"
train fairmot fairmot-dla34 "${init[@]}" --no-depth --zoom 3 --zoom-prob 0.3 --lr 2e-4 --epochs "$epochs" \
  --lr-step "$((epochs > 2 ? epochs - 2 : epochs))"
# As the released DepthMOT starts from a detection checkpoint, DepthMOT mode starts from the FairMOT-mode
# weights (the shared layers load by name; the depth decoder and PoseNet start fresh): the detector goes
# on at FairMOT mode's last lr, depth and pose learn at monodepth2's 1e-4. Validated with DepthMOT's own
# tracker.
step "depthmot-train, DepthMOT mode (+ depth decoder, PoseNet, self-supervised depth loss), $depth_epochs epochs"
train depthmot depthmot-dla34 --init "$out/fairmot/checkpoints/last.safetensors" --val-tracker depthmot \
  --zoom 3 --zoom-prob 0.3 --lr 2e-5 --depth-lr 1e-4 --epochs "$depth_epochs" --lr-step "$depth_epochs"

step "the trained networks + ByteTrack on the test frames; pictures"
for mode in fairmot depthmot; do
  net=(--arch fairmot-dla34)
  [ "$mode" = depthmot ] && net=(--arch depthmot-dla34 --tracker depthmot)
  for seq in PETS09-S2L1 TUD-Campus; do
    track_and_score "$mode" "$seq" "${test_frames[$seq]}" --weights "$out/$mode/checkpoints/last.safetensors" \
      "${net[@]}" --input-size "$size"
  done
done
rm -rf "$out/render_hog" "$out/render_fairmot" "$out/render_depthmot"
"$bin/depthmot-track" "$pets" --frames 601-795 --detections "$out/hog/PETS09-S2L1_tight.txt" --render "$out/render_hog" --quiet --out "$out/render_hog.txt"
"$bin/depthmot-track" "$pets" --frames 601-795 --weights "$out/fairmot/checkpoints/last.safetensors" \
  --arch fairmot-dla34 --input-size "$size" --render "$out/render_fairmot" --quiet --out "$out/render_fairmot.txt"
"$bin/depthmot-track" "$pets" --frames 601-795 --weights "$out/depthmot/checkpoints/last.safetensors" \
  --arch depthmot-dla34 --tracker depthmot --input-size "$size" --render "$out/render_depthmot" --quiet \
  --out "$out/render_depthmot.txt"
for f in 620 700 780; do
  n=$(printf '%06d.jpg' $((f - 600)))
  "$bin/depthmot-montage" "$out/render_hog/$n" "$out/render_fairmot/$n" "$out/render_depthmot/$n" \
    --labels "HOG (tightened) + ByteTrack: frame $f,FairMOT mode + ByteTrack,DepthMOT mode + its tracker (depth drawn)" \
    --scale 0.5 --out "$out/side_by_side_$f.jpg"
done

step "summary"
# A COMBINED field of an eval JSON (one "key": value per line).
field() { awk -v k="\"$2\":" '/"COMBINED"/ { c = 1 } c && index($1, k) == 1 { gsub(/,/, "", $2); print $2; exit }' "$1"; }
{
  echo "| detector | sequence (test frames) | HOTA | MOTA | IDF1 | IDSW |"
  echo "|---|---|---:|---:|---:|---:|"
  for name in hog_raw hog_tight fairmot depthmot; do
    for seq in PETS09-S2L1 TUD-Campus; do
      j="$out/eval_${name}_$seq.json"
      printf '| %s | %s %s | %.3f | %.3f | %.3f | %s |\n' "$name" "$seq" "${test_frames[$seq]}" \
        "$(field "$j" HOTA)" "$(field "$j" MOTA)" "$(field "$j" IDF1)" "$(field "$j" IDSW)"
    done
  done
} | tee "$out/summary.md"
el=$(( $(date +%s) - t_start ))
echo "real_data.sh: done in $((el / 60)) min $((el % 60)) s; $out/summary.md, $out/*/val_curves.png, $out/side_by_side_*.jpg"
