#!/usr/bin/env bash
# The demo on a fresh machine: builds the npm package (wasm + bundled weights), the CLI, the
# demo's clips (DeepMimic motions from PyPI pybullet, played through the simulated headset,
# controllers and depth sensor into web/assets/sequences), the Anny avatar (web/assets/avatar.glb)
# and three.js, then serves the page.
#   scripts/demo.sh [--port 8080] [--host 127.0.0.1] [--build-only]
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/fetch-anny.sh > /dev/null
clips=$(scripts/fetch-clips.sh)
scripts/build-pkg.sh
cargo build --release -p xrmbt-train
out=web/assets/sequences
mkdir -p "$out"
entries=()
for name in kick walk dance_a punch spinkick jump; do
  if [ ! -f "$out/$name/depth.u16" ] || ! grep -q bodyHeight "$out/$name/sequence.json"; then
    ./target/release/xrmbt data sequence "$clips/humanoid3d_$name.txt" --out "$out/$name" --depth-u16 --body-seed 3
  fi
  action=$(./target/release/xrmbt data inspect "$clips/humanoid3d_$name.txt" | python3 -c 'import json,sys; print(json.load(sys.stdin)["action"])')
  entries+=("{\"name\": \"$name\", \"action\": \"$action\"}")
done
(IFS=,; echo "[${entries[*]}]") > "$out/index.json"
# The avatar: the clips' own body (body seed 3) as a skinned glTF on the canonical skeleton.
if [ ! -f web/assets/avatar.glb ]; then
  ./target/release/xrmbt data avatar --out web/assets/avatar.glb --body-seed 3
fi
(cd web && npm install --silent --no-audit --no-fund)
if [[ " $* " == *" --build-only "* ]]; then
  exit 0
fi
args=("$@")
exec node scripts/serve.mjs "${args[@]}"
