#!/usr/bin/env bash
# L_pos weight sweep: the fourth-round recipe (SPC-loss, shipped sizes, on the shipped synthesis) with
# the FK position term weighted W instead of the paper's 0.01, trained STEPS Adam steps, then
# the validation eval (choose on it; test with `xrmbt eval --split test` once chosen). TAG names a variant whose extra training flags follow it (e.g.
# `decoder --spc-weight 0`); DATA picks the dataset (default out/dataset), SYNTH the synthesis
# (default pkg/models/default, the shipped one; runs/synthesis-rt3 holds the same weights).
# usage: scripts/pos-weight.sh W [STEPS=1000] [TAG FLAG…]
set -euo pipefail
cd "$(dirname "$0")/.."
w=$1
steps=${2:-1000}
tag=${3:+-$3}
shift $(($# < 3 ? $# : 3))
x=./target/release/xrmbt
synth=${SYNTH:-pkg/models/default}
name=pos$w-$steps$tag
# The variant's flags first: a flag's first occurrence wins, so they override the defaults.
$x train spc-mpe "$@" --data "${DATA:-out/dataset}" --synthesis "$synth" \
  --out "runs/$name" --batch 16 --iters "$steps" --mpe-latent 96 --mpe-blocks 3 \
  --spc-encoder 32,64,128 --spc-decoder 64,32 --spc-feature 64 --pos-weight "$w"
scripts/ship-weights.sh "$synth" "runs/$name" "out/models/$name"
$x eval --weights "out/models/$name" --mocap ../shared/data/mocap --split validation \
  --out "out/$name.json" --action-table --max-frames 600
