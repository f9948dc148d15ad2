#!/usr/bin/env bash
# The real-video comparison of docs/real-data.md: OpenCV's HOG people detector + ByteTrack against the
# network depthmot-train trains here, in FairMOT mode (--no-depth) and in DepthMOT mode (the
# self-supervised depth on the same frames), on MOT15 video read in place from DATA:
#   - training: PETS09-S2L1 frames 1-600, pedestrians; FairMOT mode from scratch, DepthMOT mode from the
#     FairMOT-mode weights; validation (the learning curve) on PETS09-S2L1 frames 601-795 and all of
#     TUD-Campus, never trained on;
#   - test: PETS09-S2L1 frames 601-795 (the trackers start at frame 601) and TUD-Campus 1-71, tracked with
#     ByteTrack's defaults (DepthMOT mode: DepthMOT's tracker at its defaults) and scored with
#     depthmot-eval (MOTChallenge protocol);
#   - pictures: frames 620, 700 and 780 of both trackers side by side.
# Usage: bash scripts/real_data.sh [--minutes M]   (training minutes per mode, default 20)
# Environment: DATA (default ../shared/data/mot15), OUT (default output/real_data), SIZE (default 384x288).
# Outputs in OUT: summary.md (the table), fairmot/ and depthmot/ (the training runs: val_curves.png,
# loss_curves.png, log.csv, val.csv, checkpoints/), hog/, eval_*.json, side_by_side_*.jpg.
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=20
while [ $# -gt 0 ]; do
  case "$1" in
    --minutes) minutes="$2"; shift 2 ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "real_data.sh: unknown argument '$1' (expected --minutes M)" >&2; exit 2 ;;
  esac
done
[[ "$minutes" =~ ^[0-9]+([.][0-9]+)?$ ]] || { echo "real_data.sh: --minutes: expected a number, got '$minutes'" >&2; exit 2; }
data=${DATA:-../shared/data/mot15}
out=${OUT:-output/real_data}
size=${SIZE:-384x288}
pets="$data/PETS09-S2L1"
tud="$data/TUD-Campus"
for f in "$pets/seqinfo.ini" "$pets/gt/gt.txt" "$tud/seqinfo.ini" "$tud/gt/gt.txt"; do
  [ -f "$f" ] || { echo "real_data.sh: $f: no such file (set DATA to the MOT15 folder)" >&2; exit 1; }
done
# About 2 min of HOG, tracking and pictures besides the two trainings and their validations (about a
# fifth of the training time).
total=$(awk -v m="$minutes" 'BEGIN { printf "%.0f", 2 * m * 1.2 + 4 }')
echo "real_data.sh: about $total min on 2 cores (2 x $minutes min of training); started $(date +%H:%M), done about $(date -d "+$total min" +%H:%M)"
t_start=$(date +%s)
stage=0
stages=6
step() {
  stage=$((stage + 1))
  local el=$(( $(date +%s) - t_start ))
  echo
  echo "== [$stage/$stages] $1 (elapsed $((el / 60)) min $((el % 60)) s)"
}

step "build"
BUILD_TARGETS="depthmot-train depthmot-track depthmot-eval depthmot-hog depthmot-montage" bash scripts/build.sh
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
    --input-size "$size" --batch-size 2 --lr 2e-4 --epochs 1000 --max-minutes "$minutes" \
    --val-sequences PETS09-S2L1,TUD-Campus --val-frames PETS09-S2L1:601-795 --val-every-steps 300 \
    --out "$out/$mode" "$@"
}
step "depthmot-train, FairMOT mode (DLA-34, detection loss only), $minutes min"
train fairmot fairmot-dla34 --no-depth
# As the released DepthMOT starts from a detection checkpoint, DepthMOT mode starts from the FairMOT-mode
# weights (the shared layers load by name; the depth decoder and PoseNet start fresh) and is validated
# with DepthMOT's own tracker.
step "depthmot-train, DepthMOT mode (+ depth decoder, PoseNet, self-supervised depth loss), $minutes min"
train depthmot depthmot-dla34 --init "$out/fairmot/checkpoints/last.safetensors" --val-tracker depthmot

step "the trained networks + ByteTrack on the test frames; pictures"
for mode in fairmot depthmot; do
  net=(--arch fairmot-dla34)
  [ "$mode" = depthmot ] && net=(--arch depthmot-dla34 --tracker depthmot)
  for seq in PETS09-S2L1 TUD-Campus; do
    track_and_score "$mode" "$seq" "${test_frames[$seq]}" --weights "$out/$mode/checkpoints/last.safetensors" \
      "${net[@]}" --input-size "$size"
  done
done
rm -rf "$out/render_hog" "$out/render_fairmot"
"$bin/depthmot-track" "$pets" --frames 601-795 --detections "$out/hog/PETS09-S2L1_tight.txt" --render "$out/render_hog" --quiet --out "$out/render_hog.txt"
"$bin/depthmot-track" "$pets" --frames 601-795 --weights "$out/fairmot/checkpoints/last.safetensors" \
  --arch fairmot-dla34 --input-size "$size" --render "$out/render_fairmot" --quiet --out "$out/render_fairmot.txt"
for f in 620 700 780; do
  n=$(printf '%06d.jpg' $((f - 600)))
  "$bin/depthmot-montage" "$out/render_hog/$n" "$out/render_fairmot/$n" \
    --labels "HOG (tightened) + ByteTrack: frame $f,depthmot-train FairMOT mode + ByteTrack: frame $f" \
    --scale 0.6 --out "$out/side_by_side_$f.jpg"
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
