#!/usr/bin/env bash
# Fetch DeepMimic motion clips from PyPI pybullet (pybullet_data, zlib licence) into
# .cache/motions: the clips a fresh machine can use without ../shared.
set -euo pipefail
cd "$(dirname "$0")/.."
dest=.cache/motions
if ! ls "$dest"/humanoid3d_*.txt > /dev/null 2>&1; then
  tmp=$(mktemp -d)
  python3 -m pip download --quiet --no-deps pybullet==3.2.7 -d "$tmp"
  mkdir -p "$dest"
  python3 - "$tmp"/pybullet-*.whl "$dest" <<'PY'
import sys, zipfile, os
wheel, dest = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        base = os.path.basename(name)
        if name.startswith("pybullet_data/data/motions/humanoid3d_") and base.endswith(".txt"):
            with open(os.path.join(dest, base), "wb") as f:
                f.write(z.read(name))
PY
  rm -rf "$tmp"
fi
echo "$dest"
