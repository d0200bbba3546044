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
