#!/usr/bin/env bash
# Fetch the Anny body model wheel (PyPI anny 0.6.2, Apache-2.0 code, CC0 assets) into .cache/anny.
set -euo pipefail
cd "$(dirname "$0")/.."
wheel=.cache/anny/anny-0.6.2-py3-none-any.whl
if [ ! -f "$wheel" ]; then
  mkdir -p .cache/anny
  python3 -m pip download --quiet --no-deps anny==0.6.2 -d .cache/anny
fi
echo "$wheel"
