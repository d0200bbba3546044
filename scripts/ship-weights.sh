#!/usr/bin/env bash
# Copy trained networks into the directory the runtime loads by default, with a manifest.
# usage: scripts/ship-weights.sh SYNTHESIS_RUN SPC_MPE_RUN [OUT=pkg/models/default]
set -euo pipefail
cd "$(dirname "$0")/.."
synth=${1:?synthesis run dir}
spcmpe=${2:?spc-mpe run dir}
out=${3:-pkg/models/default}
mkdir -p "$out"
# The synthesis may already be the shipped one (`--synthesis pkg/models/default`).
if [ "$(realpath "$synth")" != "$(realpath "$out")" ]; then
  cp "$synth"/synthesis.json "$synth"/synthesis.safetensors "$out"/
fi
# The proportions map ships with the weights; a new directory takes the shipped one.
if [ ! -f "$out"/proportions.json ]; then
  cp "${PROPORTIONS:-pkg/models/default/proportions.json}" "$out"/
fi
cp "$spcmpe"/spc.json "$spcmpe"/spc.safetensors "$spcmpe"/mpe.json "$spcmpe"/mpe.safetensors "$out"/
python3 - "$out" "$synth" "$spcmpe" <<'PY'
import json, os, sys
out, synth, spcmpe = sys.argv[1:4]
def state(run):
    p = os.path.join(run, "checkpoint", "state.json")
    return json.load(open(p)) if os.path.exists(p) else {}
def steps(run, key):
    """A run's steps plus those of the weights it continued (`--init`); a shipped directory's
    from its manifest."""
    if run is None:
        return 0
    done = state(run).get("step")
    if done is None:
        p = os.path.join(run, "model.json")
        return json.load(open(p)).get("trained", {}).get(key) if os.path.exists(p) else None
    p = os.path.join(run, "run.json")
    before = steps(json.load(open(p)).get("init") if os.path.exists(p) else None, key)
    return done + before if before is not None else None
# Re-shipping into a directory keeps its counts where the runs no longer have theirs.
old = os.path.join(out, "model.json")
old = json.load(open(old)).get("trained", {}) if os.path.exists(old) else {}
manifest = {
    "format": "xr-mbt model",
    "version": 1,
    "networks": {n: {"config": f"{n}.json", "weights": f"{n}.safetensors"} for n in ("synthesis", "spc", "mpe")},
    "skeleton": "canonical 22-joint SMPL order (xrmbt-core JOINT_NAMES), T-pose rest, Y up, facing -Z",
    "rotations": "6D (first two matrix columns) per joint; pelvis in the heading frame of the window's last frame",
    "trained": {
        key: n if n is not None else old.get(key)
        for key, n in (("synthesis_steps", steps(synth, "synthesis_steps")),
                       ("spc_mpe_steps", steps(spcmpe, "spc_mpe_steps")))
    },
}
json.dump(manifest, open(os.path.join(out, "model.json"), "w"), indent=2)
PY
du -ch "$out"/*.safetensors | tail -n 1
