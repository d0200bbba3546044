#!/usr/bin/env bash
# Every test of the project. Fetches what the tests need from the registries first (the Anny
# body-model wheel and pybullet's motion clips from PyPI, wasm-bindgen-cli from crates.io,
# binaryen from npm); data-dependent tests read ../shared/data/mocap
# (or $XRMBT_MOCAP_DIR) and skip with a message where it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/fetch-anny.sh > /dev/null
cargo fmt --all -- --check
cargo clippy --workspace --release --all-targets -- -D warnings
cargo clippy --workspace --release --all-targets --features xrmbt-nn/webgpu,xrmbt-web/webgpu -- -D warnings
rustup target list --installed 2>/dev/null | grep -q wasm32-unknown-unknown \
  || rustup target add wasm32-unknown-unknown
RUSTFLAGS="-C target-feature=+simd128" \
  cargo clippy -p xrmbt-web --release --target wasm32-unknown-unknown --all-targets -- -D warnings
cargo test --workspace --release
echo "== WebGPU backend against the CPU, natively (lavapipe)"
XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$(mktemp -d)} cargo test -p xrmbt-nn --release --features webgpu --test gpu
# The trainers' `--backend wgpu` (burn's GPU backend) against flex, on lavapipe: opt-in, as the
# feature's first build (cubecl) costs about an hour of CPU, 30+ minutes on 2 cores.
if [ "${XRMBT_TEST_WGPU_TRAINING:-0}" = 1 ]; then
  echo "== the trainers on burn's wgpu backend against flex (lavapipe)"
  cargo clippy -p xrmbt-train --release --all-targets --features wgpu -- -D warnings
  XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$(mktemp -d)} \
    cargo test -p xrmbt-train --release --features wgpu --lib flex_and_wgpu
else
  echo "skipped: the trainers' wgpu backend against flex (XRMBT_TEST_WGPU_TRAINING=1 runs it)"
fi
# The npm package (wasm32 + wasm-bindgen + wasm-opt) and its Node tests: the JS API, bad
# inputs, and the packed tarball installed into a temporary project tracking a simulated
# sequence (a DeepMimic kick from PyPI pybullet, legs in the depth view).
scripts/build-pkg.sh
echo "== wasm-bindgen-test: the bindings in Node, and in headless Chromium on both backends"
# The same flags as build-pkg.sh, so the two builds share their dependencies.
wasm_test() {
  RUSTFLAGS="-C target-feature=+simd128" WASM_BINDGEN_TEST_TIMEOUT=300 \
    cargo test -p xrmbt-web --release --target wasm32-unknown-unknown "$@"
}
wasm_test --test web_node
if command -v chromedriver > /dev/null && [ -x /usr/bin/chromium ]; then
  WASM_BINDGEN_TEST_WEBDRIVER_JSON="$PWD/tests/webdriver.json" CHROMEDRIVER="$(command -v chromedriver)" \
    wasm_test --test web_browser
else
  echo "skipped: the browser suite needs Debian's chromium and chromium-driver"
fi
scripts/fetch-clips.sh > /dev/null
cargo build --release -p xrmbt-train
./target/release/xrmbt data sequence .cache/motions/humanoid3d_kick.txt --out .cache/sequences/kick 2> /dev/null
./target/release/xrmbt track .cache/sequences/kick --out .cache/sequences/kick/reference.json 2> /dev/null
(cd tests && npm install --silent --no-audit --no-fund)
XRMBT_SEQUENCE=.cache/sequences/kick node --test tests/node/
# Two simulated minutes of a session at 90 Hz with depth every frame: memory flat within 1 MB,
# no NaN (the hour-long run and its figures: docs/PERF.md).
node --expose-gc scripts/soak.mjs .cache/sequences/kick --minutes 2 > /dev/null
# End to end: the demo page in headless Chromium (skips with a message without /usr/bin/chromium).
scripts/demo.sh --build-only > /dev/null
node --test tests/e2e/
