#!/usr/bin/env bash
# Builds the npm package in pkg/: the tracker for wasm32 (SIMD128) → wasm-bindgen (ES module
# glue, `--target web`, which also runs in Node) → wasm-opt from npm `binaryen` (never
# Debian's binaryen 108: its output fails at start-up). Tools are fetched on first use.
set -euo pipefail
cd "$(dirname "$0")/.."
WASM_BINDGEN_VERSION=0.2.130
BINARYEN_VERSION=132.0.0
TOOLS=.cache/npm-tools

rustup target list --installed 2>/dev/null | grep -q wasm32-unknown-unknown \
  || rustup target add wasm32-unknown-unknown
if ! wasm-bindgen --version 2>/dev/null | grep -q "$WASM_BINDGEN_VERSION"; then
  echo "== installing wasm-bindgen-cli $WASM_BINDGEN_VERSION (about 5 min, once)"
  # Not --locked: its lock file pins a webpki-roots release the registry does not have.
  cargo install wasm-bindgen-cli --version "$WASM_BINDGEN_VERSION"
fi
if [ ! -x "$TOOLS/node_modules/.bin/wasm-opt" ]; then
  echo "== installing binaryen $BINARYEN_VERSION from npm"
  mkdir -p "$TOOLS"
  npm install --silent --no-audit --no-fund --prefix "$TOOLS" "binaryen@$BINARYEN_VERSION"
fi

echo "== cargo build xrmbt-web (wasm32, simd128)"
RUSTFLAGS="-C target-feature=+simd128" \
  cargo build -p xrmbt-web --target wasm32-unknown-unknown --release
rm -rf pkg/wasm
wasm-bindgen --target web --out-dir pkg/wasm --out-name xrmbt_web \
  target/wasm32-unknown-unknown/release/xrmbt_web.wasm
"$TOOLS/node_modules/.bin/wasm-opt" -O3 \
  --enable-simd --enable-bulk-memory --enable-nontrapping-float-to-int --enable-sign-ext \
  --enable-mutable-globals --enable-reference-types --enable-multivalue \
  pkg/wasm/xrmbt_web_bg.wasm -o pkg/wasm/xrmbt_web_bg.wasm
raw=$(stat -c %s pkg/wasm/xrmbt_web_bg.wasm)
gz=$(gzip -9 -c pkg/wasm/xrmbt_web_bg.wasm | wc -c)
echo "== pkg/wasm/xrmbt_web_bg.wasm: $raw bytes, $gz gzipped"
if [ "$gz" -gt 1048576 ]; then
  echo "error: the wasm module is over the 1 MB gzipped budget" >&2
  exit 1
fi
