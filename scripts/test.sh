#!/usr/bin/env bash
# Every test of the project. Fetches what the tests need from the registries first
# (the Anny body-model wheel from PyPI); data-dependent tests read ../shared/data/mocap
# (or $XRMBT_MOCAP_DIR) and skip with a message where it is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/fetch-anny.sh > /dev/null
cargo fmt --all -- --check
cargo clippy --workspace --release --all-targets -- -D warnings
cargo test --workspace --release
# The runtime crates must keep building for the browser.
if rustup target list --installed 2>/dev/null | grep -q wasm32-unknown-unknown || rustup target add wasm32-unknown-unknown > /dev/null 2>&1; then
  cargo build --release --target wasm32-unknown-unknown -p xrmbt-core -p xrmbt-nn
else
  echo "SKIPPED: wasm32 build (the wasm32-unknown-unknown target cannot be installed here)"
fi
