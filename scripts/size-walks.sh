#!/usr/bin/env bash
# The runtime path as a user gets it, for people of four sizes: the test subjects' walks
# through the simulated headset (`xrmbt data sequence --height`), tracked by the SDK's tracker
# (`xrmbt track`: estimated skeleton, foot lock), one summary line per walk and height (the
# estimated height, the lower foot's median height, floor penetration, skating) — the table
# in docs/RESULTS.md ("The user's size and planted feet").
# Usage: scripts/size-walks.sh [MOCAP_DIR] [OUT_DIR] [TRACK_OPTION…] (e.g. `--size true`:
# the body's own size, as an app that sets it). WALKS=validation: the validation subjects'
# walks instead (cmu_08, cmu_10), where the foot lock's settings are chosen; WALKS=train: 8 of
# the training subjects' walks; the test walks are reported only.
set -euo pipefail
cd "$(dirname "$0")/.."
mocap=${1:-${XRMBT_MOCAP_DIR:-../shared/data/mocap}}
out=${2:-out/size-walks}
shift $(($# < 2 ? $# : 2))
cargo build --release -p xrmbt-train > /dev/null 2>&1
case ${WALKS:-test} in
  test) clips="cmu_asfamc/02/02_01.amc cmu_bvh_iclone/007/007_02.bvh cmu_bvh_iclone/007/007_04.bvh cmu_bvh_iclone/007/007_08.bvh" ;;
  validation) clips="$(printf 'cmu_bvh_daz/08/08_%02d.bvh ' $(seq 1 11)) cmu_bvh_daz/10/10_04.bvh" ;;
  # Training subjects' walks, some of whose arms swing well ahead of their feet (the cue's lead).
  train) clips="cmu_bvh_iclone/005/005_01.bvh cmu_bvh_iclone/006/006_01.bvh cmu_asfamc/03/03_01.amc cmu_asfamc/03/03_02.amc cmu_bvh_daz/09/09_12.bvh $(printf 'cmu_bvh_daz/12/12_%02d.bvh ' 1 2 3)" ;;
  *) echo "WALKS must be test, validation or train, not '$WALKS'" >&2; exit 2 ;;
esac
for clip in $clips; do
  for height in 1.45 1.65 1.85 2.0; do
    dir="$out/$(basename "$clip" | cut -d. -f1)_$height"
    ./target/release/xrmbt data sequence "$mocap/$clip" --out "$dir" --height "$height" > /dev/null 2>&1
    echo "$(basename "$dir"): $(./target/release/xrmbt track "$dir" --out "$dir/track.json" "$@" 2>&1 | tail -n 1)"
    rm -f "$dir/depth.f32"
  done
done
