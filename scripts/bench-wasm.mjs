// Benchmark of the npm package in Node (wasm, CPU backend, one thread): per-stage and
// whole-frame milliseconds over a simulated sequence with depth, and memory over a long run.
//   node scripts/bench-wasm.mjs SEQUENCE_DIR [--frames N] [--long N] [--model DIR] [--mirror-twin off|depth|all] [--no-depth-legs]
// SEQUENCE_DIR from `xrmbt data sequence`; the sequence is replayed in a loop at 60 Hz.
import { readFileSync } from 'node:fs';
import { resolve } from 'node:path';
import { pathToFileURL } from 'node:url';
import { createBodyTracker } from '../pkg/index.js';

const args = process.argv.slice(2);
const dir = args[0];
if (!dir) throw new Error('usage: node scripts/bench-wasm.mjs SEQUENCE_DIR [--frames N] [--long N]');
const option = (name, fallback) => {
  const i = args.indexOf(name);
  return i < 0 ? fallback : Number(args[i + 1]);
};
const measured = option('--frames', 2000);
const long = option('--long', 0);
const modelAt = args.indexOf('--model');
const model = modelAt < 0 ? undefined : pathToFileURL(`${resolve(args[modelAt + 1])}/`);
const twinAt = args.indexOf('--mirror-twin');
const mirrorTwin = twinAt < 0 ? undefined : args[twinAt + 1];
const seq = JSON.parse(readFileSync(`${dir}/sequence.json`, 'utf8'));
const depth = readFileSync(`${dir}/depth.f32`);
const pixels = seq.width * seq.height;
const inputs = seq.frames.map((f, t) => ({
  head: f.head, left: f.left, right: f.right,
  depth: {
    data: new Float32Array(depth.buffer, depth.byteOffset + t * pixels * 4, pixels),
    width: seq.width, height: seq.height, format: 'float32', rawValueToMeters: 1,
    normDepthBufferFromNormView: seq.normDepthBufferFromNormView,
    projectionMatrix: seq.projectionMatrix, transform: f.transform,
  },
}));

const tracker = await createBodyTracker({
  backend: 'cpu', model, mirrorTwin, depthLegs: !args.includes('--no-depth-legs'),
});
let frame = 0;
const step = () => {
  const input = inputs[frame % inputs.length];
  return tracker.track({ ...input, time: frame++ / 60 });
};
const median = (v) => [...v].sort((a, b) => a - b)[Math.floor(v.length / 2)];
for (let i = 0; i < 200; i++) step();
const stages = { depth: [], features: [], synthesis: [], spc: [], mpe: [], twin: [] };
const whole = [];
for (let i = 0; i < measured; i++) {
  const t0 = performance.now();
  const body = step();
  whole.push(performance.now() - t0);
  for (const k of Object.keys(stages)) stages[k].push(body.milliseconds[k]);
}
const result = {
  node: process.version,
  frames: measured,
  median_ms: Object.fromEntries(Object.entries(stages).map(([k, v]) => [k, +median(v).toFixed(3)])),
  whole_frame_median_ms: +median(whole).toFixed(3),
  whole_frame_p90_ms: +[...whole].sort((a, b) => a - b)[Math.floor(whole.length * 0.9)].toFixed(3),
  mflop_per_frame: Object.fromEntries(Object.entries(tracker.macsPerFrame).map(([k, v]) => [k, +(2 * v / 1e6).toFixed(2)])),
};
if (long > 0) {
  // The module's linear memory too (init returns the instance index.js already started).
  const glue = await import(new URL('../pkg/wasm/xrmbt_web.js', import.meta.url));
  const instance = await glue.default();
  const memory = () => {
    globalThis.gc?.();
    const m = process.memoryUsage();
    return {
      rss_mb: +(m.rss / 2 ** 20).toFixed(1), heap_mb: +(m.heapUsed / 2 ** 20).toFixed(1),
      array_buffers_mb: +(m.arrayBuffers / 2 ** 20).toFixed(1), wasm_mb: +(instance.memory.buffer.byteLength / 2 ** 20).toFixed(1),
    };
  };
  const start = memory();
  const marks = [];
  for (let i = 1; i <= long; i++) {
    step();
    if (i % (long / 10) === 0) marks.push({ frame: i, ...memory() });
  }
  result.long_run = { frames: long, start, marks };
}
console.log(JSON.stringify(result, null, 1));
