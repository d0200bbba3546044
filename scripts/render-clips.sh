#!/usr/bin/env bash
# Pictures of what the simulator sees: fetch registry clips and the
# body model, build the CLI, and render what the simulator sees (body, skeleton, headset
# frustum, labelled points, headset depth image) for a few clips into out/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/fetch-anny.sh > /dev/null
clips=$(scripts/fetch-clips.sh)
cargo build --release -p xrmbt-train
mkdir -p out/demo
for name in walk kick dance_a crawl; do
  ./target/release/xrmbt data inspect "$clips/humanoid3d_$name.txt" > "out/demo/$name.json"
  ./target/release/xrmbt data render "$clips/humanoid3d_$name.txt" --frame legs --body-seed 3 --out "out/demo/$name.png"
done
echo "Pictures and clip checks are in out/demo/ (open the PNGs)."
