// Tracks a simulated sequence (from `xrmbt data sequence`) through the public API of the
// installed package and prints per-method errors as JSON. Used by package.test.mjs from a
// temporary project that installed the packed tarball, so it imports 'xr-mbt' by name.
import { existsSync, readFileSync } from 'node:fs';
import { createBodyTracker, JOINT_NAMES } from 'xr-mbt';
import { loadSequence } from './sequence.mjs';

const dir = process.argv[2];
const { seq, frameInput } = loadSequence(dir);
const lower = ['l_hip', 'r_hip', 'l_knee', 'r_knee', 'l_ankle', 'r_ankle', 'l_foot', 'r_foot'].map((n) => JOINT_NAMES.indexOf(n));

// The native tracker's joints on the same sequence (`xrmbt track`), for the wasm ≡ native check.
const reference = existsSync(`${dir}/reference.json`) ? JSON.parse(readFileSync(`${dir}/reference.json`, 'utf8')).joints : null;

async function run(withDepth) {
  const tracker = await createBodyTracker({ backend: 'cpu', depth: withDepth });
  const sums = { mpjpe: 0, lower: 0, head: 0, wrist: 0, frames: 0, nan: 0, withPoints: 0, vsNative: 0 };
  seq.frames.forEach((f, t) => {
    const body = tracker.track(frameInput(t));
    const err = (j) => Math.hypot(...[0, 1, 2].map((k) => body.joints[3 * j + k] - f.joints[3 * j + k]));
    if (![...body.joints, ...body.rotations, ...body.evidence].every(Number.isFinite)) sums.nan++;
    let all = 0;
    for (let j = 0; j < 22; j++) all += err(j);
    sums.mpjpe += all / 22;
    sums.lower += lower.reduce((s, j) => s + err(j), 0) / lower.length;
    sums.head += err(15);
    sums.wrist += (err(20) + err(21)) / 2;
    sums.withPoints += body.points.length > 0 ? 1 : 0;
    if (withDepth && reference) {
      for (let k = 0; k < 66; k++) sums.vsNative = Math.max(sums.vsNative, Math.abs(body.joints[k] - reference[t][k]));
    }
    sums.frames++;
  });
  tracker.dispose();
  const cm = (v) => (100 * v) / sums.frames;
  return {
    mpjpe_cm: cm(sums.mpjpe), lower_cm: cm(sums.lower), head_cm: cm(sums.head), wrist_cm: cm(sums.wrist),
    frames: sums.frames, nan_frames: sums.nan, frames_with_points: sums.withPoints,
    max_joint_difference_vs_native_m: withDepth && reference ? sums.vsNative : null,
  };
}

console.log(JSON.stringify({ clip: seq.clip, xrmbt: await run(true), synthesis: await run(false) }));
