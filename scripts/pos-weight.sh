#!/usr/bin/env bash
# L_pos weight sweep: the shipped recipe (SPC-loss, shipped sizes, on runs/synthesis-rt3) with
# the FK position term weighted W instead of the paper's 0.01, trained STEPS Adam steps, then
# the held-out eval.
# usage: scripts/pos-weight.sh W [STEPS=1000]
set -euo pipefail
cd "$(dirname "$0")/.."
w=$1
steps=${2:-1000}
x=./target/release/xrmbt
run=runs/pos$w-$steps
$x train spc-mpe --data out/dataset --synthesis runs/synthesis-rt3 --out "$run" --batch 16 \
  --iters "$steps" --mpe-latent 96 --mpe-blocks 3 --spc-encoder 32,64,128 --spc-decoder 64,32 \
  --spc-feature 64 --pos-weight "$w"
scripts/ship-weights.sh runs/synthesis-rt3 "$run" "out/models/pos$w-$steps"
$x eval --weights "out/models/pos$w-$steps" --mocap ../shared/data/mocap --subjects cmu_02,cmu_07 \
  --out "out/pos$w-$steps.json" --action-table --max-frames 600
