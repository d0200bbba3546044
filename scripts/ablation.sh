#!/usr/bin/env bash
# The models issue's ablation (paper Table 2) at an equal number of Adam steps: SPC + MPE
# trained on the shipped synthesis with the shipped sizes, each row adding or swapping one part —
#   encoder        MPE on the PointNet encoder's feature only (no label or SPC loss)
#   decoder        + the SPC decoder's cross-entropy on the point labels
#   pc-loss        + the PC-loss baseline (point to predicted default-shape surface) instead of
#                  the SPC-loss, at the SPC-loss's weight
#   spc-loss       + the SPC-loss (the shipped recipe)
#   surface-depth  the recipe trained on surface-sampled depth (the paper's simulation) instead
#                  of headset-rendered depth; builds out/dataset-surface first
# then each evaluated on the held-out subjects with headset-rendered depth. SYNTH picks the
# synthesis (default pkg/models/default, the shipped one).
# usage: scripts/ablation.sh [STEPS=1500] [ROW …]   (rows default to all five)
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-1500}
shift || true
rows=("$@")
[ ${#rows[@]} -gt 0 ] || rows=(encoder decoder pc-loss spc-loss surface-depth)
x=./target/release/xrmbt
synth=${SYNTH:-pkg/models/default}
sizes=(--mpe-latent 96 --mpe-blocks 3 --spc-encoder 32,64,128 --spc-decoder 64,32 --spc-feature 64)
declare -A weights=(
  [encoder]="--ce-weight 0 --spc-weight 0"
  [decoder]="--spc-weight 0"
  [pc-loss]="--spc-weight 0 --pc-weight 0.01"
  [spc-loss]=""
  [surface-depth]=""
)
for row in "${rows[@]}"; do
  [ -n "${weights[$row]+set}" ] || { echo "unknown row $row" >&2; exit 2; }
  data=out/dataset
  if [ "$row" = surface-depth ]; then
    data=out/dataset-surface
    [ -f $data/train.bin ] || $x data build ../shared/data/mocap --out $data --depth surface
  fi
  run=runs/ablation$steps-$row
  # shellcheck disable=SC2086
  $x train spc-mpe --data $data --synthesis "$synth" --out "$run" --batch 16 \
    --iters "$steps" "${sizes[@]}" ${weights[$row]}
  scripts/ship-weights.sh "$synth" "$run" "out/models/ablation$steps-$row"
done
for row in "${rows[@]}"; do
  $x eval --weights "out/models/ablation$steps-$row" --mocap ../shared/data/mocap --split validation \
    --out "out/ablation$steps-$row.json" --action-table --max-frames 600
done
