// A long session through the npm package in Node (CPU backend, one thread): display frames at
// 90 Hz with depth in every frame (the simulated kick's float32 depth, replayed in a loop),
// each controller lost for a second now and then, and now and then a frame the tracker must
// reject. Reports wasm linear memory and the JS heap after warm-up (each must stay flat
// within 1 MB), NaN, and the whole track() call's p50 / p99 / max latency.
//   node --expose-gc scripts/soak.mjs SEQUENCE_DIR [--minutes M] [--json OUT]
// SEQUENCE_DIR from `xrmbt data sequence`. --minutes is simulated time (default 60: 324,000
// frames); the run goes as fast as the CPU allows. Exits 1 when a check fails.
import { readFileSync, writeFileSync } from 'node:fs';
import { createBodyTracker } from '../pkg/index.js';
import { sequenceInputs } from '../tests/e2e/kick.js';

const args = process.argv.slice(2);
const dir = args[0];
if (!dir) throw new Error('usage: node --expose-gc scripts/soak.mjs SEQUENCE_DIR [--minutes M] [--json OUT]');
const option = (name, fallback) => {
  const i = args.indexOf(name);
  return i < 0 ? fallback : args[i + 1];
};
const minutes = Number(option('--minutes', 60));
const RATE_HZ = 90;
const frames = Math.round(minutes * 60 * RATE_HZ);
const WARM_UP = Math.min(5000, Math.floor(frames / 10));
const seq = JSON.parse(readFileSync(`${dir}/sequence.json`, 'utf8'));
const file = readFileSync(`${dir}/depth.f32`);
const input = sequenceInputs(seq, new Float32Array(file.buffer, file.byteOffset, file.byteLength / 4), { rateHz: RATE_HZ, loseControllers: true });

const tracker = await createBodyTracker({ backend: 'cpu' });
const glue = await import(new URL('../pkg/wasm/xrmbt_web.js', import.meta.url));
const instance = await glue.default();
const memory = () => {
  globalThis.gc?.();
  return { wasm: instance.memory.buffer.byteLength, heap: process.memoryUsage().heapUsed };
};
const latencies = new Float64Array(frames);
let nan = 0;
let rejected = 0;
let baseline = null;
const marks = [];
const started = performance.now();
for (let k = 0; k < frames; k++) {
  if (k === WARM_UP) baseline = memory();
  // Every 10,000th frame is garbage the tracker must reject and survive.
  if (k % 10_000 === 5_000) {
    try { tracker.track({ ...input(k), time: NaN }); } catch { rejected++; }
  }
  const t0 = performance.now();
  const body = tracker.track(input(k));
  latencies[k] = performance.now() - t0;
  if (!body.joints.every(Number.isFinite) || !body.rotations.every(Number.isFinite)) nan++;
  if (k > WARM_UP && (k % Math.floor(frames / 12) === 0 || k === frames - 1)) {
    const m = memory();
    marks.push({ frame: k, wasm_mb: +(m.wasm / 2 ** 20).toFixed(3), heap_mb: +(m.heap / 2 ** 20).toFixed(3) });
    process.stderr.write(`frame ${k}/${frames}: wasm ${marks.at(-1).wasm_mb} MB, heap ${marks.at(-1).heap_mb} MB, ${((performance.now() - started) / 1000).toFixed(0)} s\n`);
  }
}
const sorted = Array.from(latencies.subarray(WARM_UP)).sort((a, b) => a - b);
const quantile = (q) => +sorted[Math.min(sorted.length - 1, Math.floor(q * sorted.length))].toFixed(3);
const growth = (key) => Math.max(...marks.map((m) => m[`${key}_mb`])) - (baseline[key] / 2 ** 20);
const result = {
  node: process.version,
  simulated_minutes: minutes,
  frames,
  wall_s: +((performance.now() - started) / 1000).toFixed(1),
  gc: typeof globalThis.gc === 'function',
  latency_ms: { p50: quantile(0.5), p99: quantile(0.99), max: +sorted.at(-1).toFixed(3) },
  after_warm_up: { wasm_mb: +(baseline.wasm / 2 ** 20).toFixed(3), heap_mb: +(baseline.heap / 2 ** 20).toFixed(3) },
  growth_mb: { wasm: +growth('wasm').toFixed(3), heap: +growth('heap').toFixed(3) },
  non_finite_bodies: nan,
  garbage_frames_rejected: rejected,
  marks,
};
console.log(JSON.stringify(result, null, 1));
const out = option('--json', null);
if (out) writeFileSync(out, JSON.stringify(result, null, 1));
const failures = [];
if (nan > 0) failures.push(`${nan} bodies with NaN`);
if (result.growth_mb.wasm > 1) failures.push(`wasm memory grew ${result.growth_mb.wasm} MB`);
if (result.gc && result.growth_mb.heap > 1) failures.push(`JS heap grew ${result.growth_mb.heap} MB`);
if (failures.length) {
  console.error(`soak: ${failures.join('; ')}`);
  process.exit(1);
}
