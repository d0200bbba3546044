#!/usr/bin/env bash
# Paper Table 3 with ground truth: fine-tune SPC + MPE on unlabeled quest3 recordings of the
# training subjects (`xrmbt data record --mocap … --split train --sensor quest3`), starting
# from a simulated-depth-only model, then evaluate on the validation subjects through the same
# quest3 sensor (choose there; `--split test` once chosen).
# usage: scripts/finetune-quest3.sh INIT_MODEL_DIR TAG [STEPS=300] [FLAG…]
set -euo pipefail
cd "$(dirname "$0")/.."
init=${1:?a model directory (scripts/ship-weights.sh output)}
tag=${2:?a run name}
steps=${3:-300}
shift $(($# < 3 ? $# : 3))
x=${XRMBT:-./target/release/xrmbt}
recordings=${RECORDINGS:-out/recordings/quest3-train}
if [ ! -d "$recordings" ]; then
  $x data record --mocap ../shared/data/mocap --split train --sensor quest3 --out "$recordings"
fi
# The base recipe's loss weights (scripts/pos-weight.sh 10 …, the eleventh round).
$x train spc-mpe "$@" --data "${DATA:-out/dataset}" --synthesis "$init" --init "$init" \
  --unlabeled "$recordings" --out "runs/$tag" --batch 16 --iters "$steps" --lr 1e-4 \
  --balance 0.5 --pos-weight 10 --spc-weight 0.01 --eval-every 50
scripts/ship-weights.sh "$init" "runs/$tag" "out/models/$tag"
$x eval --weights "out/models/$tag" --mocap ../shared/data/mocap --split validation \
  --sensor quest3 --out "out/$tag-quest3-val.json" --action-table --max-frames 600
