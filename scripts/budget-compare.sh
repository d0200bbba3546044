#!/usr/bin/env bash
# The models issue's equal-budget comparison: the realtime, paper and regression synthesis
# configurations, each trained for the same wall-clock minutes from scratch, then evaluated
# on the held-out subjects (synthesis row; the SPC + MPE beside it are one-step placeholders
# only so that the runtime can load the directory).
# usage: scripts/budget-compare.sh [MINUTES=20] [MAX_FRAMES=120]
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=${1:-20}
frames=${2:-120}
x=./target/release/xrmbt
spc=(--mpe-latent 96 --mpe-blocks 3 --spc-encoder 32,64,128 --spc-decoder 64,32 --spc-feature 64)
declare -A sizes=(
  [realtime]="--preset realtime --latent 96 --blocks 4 --window 31 --sampling-steps 2"
  [paper]="--preset paper"
  [regression]="--preset regression --latent 96 --blocks 4 --window 31"
)
for r in realtime paper regression; do
  run=runs/budget$minutes-$r
  # shellcheck disable=SC2086
  $x train synthesis --data out/dataset --out "$run" ${sizes[$r]} --iters 1000000 --minutes "$minutes"
  $x train spc-mpe --data out/dataset --synthesis "$run" --out "$run-mpe1" --iters 1 --batch 2 "${spc[@]}"
  scripts/ship-weights.sh "$run" "$run-mpe1" "out/models/budget$minutes-$r"
done
for r in realtime regression paper; do
  $x eval --weights "out/models/budget$minutes-$r" --mocap ../shared/data/mocap --split validation \
    --out "out/budget$minutes-$r.json" --max-frames "$frames"
done
