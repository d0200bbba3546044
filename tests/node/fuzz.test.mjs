// Hostile input through the npm package in Node (CPU backend), by volume and deterministic (a
// fixed seed): 5,000 generated inputs with NaN / ±Infinity / 1e30 in every numeric field,
// wrong lengths and types (strings, objects, undefined, every kind of typed array), zero and
// non-unit quaternions, times repeating, going back and jumping, controllers dropping in and
// out, depth images from 0 × 0 up to 4096 × 4096 with odd strides and formats, point arrays
// of every length up to 2,000,000 points. No wasm trap; every rejection an Error whose message
// names a field; after each, the next valid frame gives a finite body.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { createBodyTracker } from '../../pkg/index.js';

const CASES = 5000;

// xorshift64*: the same inputs every run.
function generator(seed) {
  let s = BigInt(seed);
  return () => {
    s ^= s >> 12n; s ^= (s << 25n) & 0xffffffffffffffffn; s ^= s >> 27n;
    return Number(((s * 0x2545f4914f6cdd1dn) & 0xffffffffffffffffn) >> 11n) / 2 ** 53;
  };
}
const random = generator(0x5eedf022);
const below = (n) => Math.floor(random() * n);
const pick = (items) => items[below(items.length)];

const HOSTILE_NUMBERS = [NaN, Infinity, -Infinity, 1e30, -1e30, 0, -0, Number.MIN_VALUE, 1e308, 2 ** 53];
const WRONG_VALUES = () => [undefined, null, 'soon', '1.5', {}, [], true, () => 1, Symbol('x'), 12n, new Date(0)];
const TYPED = [Float32Array, Float64Array, Int8Array, Uint8Array, Uint8ClampedArray, Int16Array, Uint16Array, Int32Array, Uint32Array, BigInt64Array];

const number = (good) => (below(4) === 0 ? pick(HOSTILE_NUMBERS) : good);
const identity = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1];
const projection = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -1.002, -1, 0, 0, -0.2002, 0];
const down = [1, 0, 0, 0, 0, 0, -1, 0, 0, 1, 0, 0, 0, 1.6, 0, 1];

/** An array-like of `n` values: sometimes hostile numbers, a typed array, the wrong length or type. */
function vector(good) {
  switch (below(8)) {
    case 0: return good.map(number);
    case 1: { const T = pick(TYPED); try { return T === BigInt64Array ? new T(good.length) : T.from(good); } catch { return good; } }
    case 2: return good.slice(0, below(good.length));
    case 3: return [...good, 1];
    case 4: return pick(WRONG_VALUES());
    case 5: return good.map((v) => (below(3) === 0 ? pick(WRONG_VALUES()) : v));
    default: return good;
  }
}

function pose(position, hostile) {
  if (!hostile) return { position, orientation: [0, 0, 0, 1] };
  switch (below(6)) {
    case 0: return { position: vector(position), orientation: [0, 0, 0, 1] };
    case 1: return { position, orientation: vector([0, 0, 0, 1]) };
    case 2: return { position, orientation: [0, 0, 0, 0] };
    case 3: return { position, orientation: [0.1, 0.2, 0.3, 4] };
    case 4: return { x: 1, y: 2, z: 3 };
    default: return pick(WRONG_VALUES());
  }
}

function depth() {
  switch (below(7)) {
    case 0: return null;
    case 1: return pick(WRONG_VALUES());
    case 2: {
      const n = pick([0, 1, 2, 7, 300, 1000, 2_000_000]);
      const points = below(2) ? new Float32Array(3 * n + below(3)) : Array.from({ length: Math.min(3 * n, 3000) }, () => number(random()));
      if (points instanceof Float32Array) for (let i = 0; i < Math.min(points.length, 3000); i++) points[i] = number(random());
      return { points: below(8) === 0 ? pick(WRONG_VALUES()) : points };
    }
    default: {
      const [width, height] = pick([[0, 0], [1, 1], [4096, 4096], [160, 90], [3, 5000], [64, 48]]);
      const format = below(6) === 0 ? pick(['rgb', 'FLOAT32', '', 7]) : pick(['float32', 'luminance-alpha', 'unsigned-short']);
      const bytes = format === 'float32' ? 4 : 2;
      const size = width * height * bytes + pick([0, 0, 0, 1, -1, 2]);
      const buffer = new ArrayBuffer(Math.max(0, size) + 1);
      // Odd strides: a view that starts one byte in.
      const data = below(3) === 0 ? new Uint8Array(buffer, 1, Math.max(0, size)) : buffer.slice(0, Math.max(0, size));
      return {
        data: below(10) === 0 ? pick(WRONG_VALUES()) : data,
        width: number(width), height: below(10) === 0 ? pick(WRONG_VALUES()) : height, format,
        rawValueToMeters: number(0.001),
        normDepthBufferFromNormView: vector(identity), projectionMatrix: vector(projection), transform: vector(down),
      };
    }
  }
}

function time(previous) {
  return pick([NaN, Infinity, previous, previous - 0.01, previous - 10, previous + 1e12, previous + 1e7, previous + 3, -1e300, 'now', undefined, previous + 1 / 90]);
}

const finite = (body) => [body.rotations, body.root, body.joints, body.evidence].every((a) => a.every(Number.isFinite));

test(`${CASES} hostile inputs: no trap, errors that name a field, and the next frame always tracks`, async () => {
  const tracker = await createBodyTracker({ backend: 'cpu' });
  let t = 0;
  let rejected = 0;
  for (let k = 0; k < CASES; k++) {
    const input = {
      time: below(4) === 0 ? time(t) : t + 1 / 90,
      head: pose([0, 1.65, 0], below(6) === 0),
      left: below(5) === 0 ? null : pose([-0.3, 1.1, -0.3], below(6) === 0),
      right: below(5) === 0 ? undefined : pose([0.3, 1.1, -0.3], below(6) === 0),
      depth: depth(),
    };
    const hostile = below(30) === 0 ? pick(WRONG_VALUES()) : input;
    try {
      const body = tracker.track(hostile);
      assert.ok(finite(body), `case ${k}: an accepted input gave a non-finite body`);
      t = input.time;
    } catch (e) {
      if (e instanceof assert.AssertionError) throw e;
      rejected++;
      assert.ok(!(e instanceof WebAssembly.RuntimeError), `case ${k}: wasm trap: ${e.stack}`);
      assert.ok(e instanceof Error && e.message.startsWith('xr-mbt: '), `case ${k}: ${e}`);
      assert.match(e.message, /time|head|left|right|depth|input/, `case ${k}: the error names no field: ${e.message}`);
    }
    t += 1 / 90;
    const body = tracker.track({ time: t, head: pose([0, 1.65, 0]), left: pose([-0.3, 1.1, -0.3]), right: pose([0.3, 1.1, -0.3]) });
    assert.ok(finite(body), `case ${k}: non-finite body after it`);
  }
  console.log(`${CASES} hostile inputs: ${rejected} rejected, the tracker usable after every one`);
  tracker.dispose();
});
