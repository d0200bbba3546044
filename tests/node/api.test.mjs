// The JS API in Node (CPU backend): bodies for every kind of odd-but-valid input, clear
// errors for malformed input, and a tracker that stays usable after an error.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { createBodyTracker, JOINT_NAMES } from '../../pkg/index.js';
import { loadSequence } from './sequence.mjs';

const pose = (position, orientation = [0, 0, 0, 1]) => ({ position, orientation });
const frame = (time, extra = {}) => ({
  time,
  head: pose([0, 1.65, 0], [-0.26, 0, 0, 0.966]),
  left: pose([-0.25, 1.1, -0.25]),
  right: pose([0.25, 1.1, -0.25]),
  ...extra,
});
const identity = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1];
// 90° field of view, looking straight down from 1.6 m.
const projection = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -1.002, -1, 0, 0, -0.2002, 0];
const down = [1, 0, 0, 0, 0, 0, -1, 0, 0, 1, 0, 0, 0, 1.6, 0, 1];
const image = (width, height, data, format = 'float32', rawValueToMeters = 1) => ({
  data, width, height, format, rawValueToMeters,
  normDepthBufferFromNormView: identity, projectionMatrix: projection, transform: down,
});
const finite = (body) => [body.rotations, body.root, body.joints, body.evidence].every((a) => a.every(Number.isFinite));

test('the body has the documented shape', async () => {
  const tracker = await createBodyTracker({ backend: 'cpu' });
  assert.equal(tracker.backend, 'cpu');
  assert.equal(JOINT_NAMES.length, 22);
  const body = tracker.track(frame(0));
  assert.equal(body.rotations.length, 88);
  assert.equal(body.root.length, 3);
  assert.equal(body.joints.length, 66);
  assert.equal(body.evidence.length, 22);
  assert.ok(finite(body));
  tracker.dispose();
  assert.throws(() => tracker.track(frame(1)), /disposed/);
});

test('odd but valid input gives a plausible body without error', async () => {
  const tracker = await createBodyTracker({ backend: 'auto' });
  assert.equal(tracker.backend, 'cpu'); // Node has no WebGPU
  const huge = new Float32Array(1000 * 1000).fill(1.5);
  const u16 = new Uint16Array(64 * 64).fill(1500);
  const la = new Uint8Array(u16.buffer); // luminance-alpha: two bytes per pixel
  const inputs = [
    { depth: null },
    { left: null }, // lost controller
    { left: null, right: null },
    { depth: { points: new Float32Array(0) } }, // empty frame
    { depth: image(0, 0, new Float32Array(0)) },
    { depth: image(1000, 1000, huge) }, // 1 000 000 pixels
    { depth: image(64, 64, u16, 'unsigned-short', 0.001) },
    { depth: image(64, 64, la, 'luminance-alpha', 0.001) },
    { depth: image(64, 64, huge.buffer.slice(0, 64 * 64 * 4)) }, // an ArrayBuffer
  ];
  let t = 0;
  for (const extra of inputs) {
    for (let k = 0; k < 10; k++) {
      const body = tracker.track(frame((t += 1 / 72), extra));
      assert.ok(finite(body), JSON.stringify(Object.keys(extra)));
    }
  }
  // The floor patch under the user reads as body points, in every depth format.
  const body = tracker.track(frame((t += 1 / 60), { depth: image(64, 64, la, 'luminance-alpha', 0.001) }));
  assert.equal(body.points.length, 300);
  assert.ok(body.points.every(Number.isFinite));
  // The wrists follow the controllers (a lost one stays where it was).
  const wrist = (b, j) => [0, 1, 2].map((k) => b.joints[3 * j + k]);
  const moved = tracker.track(frame((t += 1 / 60), { left: pose([-0.3, 1.3, -0.3]) }));
  assert.ok(wrist(moved, 20)[1] > 1.2, `left wrist ${wrist(moved, 20)}`);
});

test('malformed input throws an Error naming the field; the tracker goes on', async () => {
  const tracker = await createBodyTracker({ backend: 'cpu' });
  tracker.track(frame(1));
  const cases = [
    [frame(2, { head: pose([0, NaN, 0]) }), /head\.position\[1\].*NaN/],
    [frame(2, { left: pose([0, 1]) }), /left\.position has 2 values, expected 3/],
    [frame(2, { right: pose([0, 1, 0], [0, 0, 0, 0]) }), /right\.orientation has length 0/],
    [frame(0.5), /time 0\.5 is before the previous frame's 1: time must increase/],
    [frame(2, { time: 'soon' }), /time is string/],
    [frame(2, { head: undefined }), /head must be/],
    [frame(2, { depth: { points: new Float32Array(7) } }), /depth\.points has 7 values/],
    [frame(2, { depth: image(4, 4, new Float32Array(15)) }), /depth\.data has 15 values/],
    [frame(2, { depth: image(4, 4, new Float32Array(16), 'rgb') }), /depth\.format 'rgb' is unknown/],
    [frame(2, { depth: image(4, 4, new Uint8Array(31), 'unsigned-short') }), /depth\.data has 31 bytes/],
    [frame(2, { depth: { ...image(4, 4, new Float32Array(16)), projectionMatrix: new Array(16).fill(0) } }), /projectionMatrix is not invertible/],
    [frame(2, { depth: { ...image(4, 4, new Float32Array(16)), transform: [1, 2] } }), /depth\.transform has 2 values/],
    [frame(2, { depth: image(4, 4, new Float32Array(16), 'float32', -1) }), /rawValueToMeters is -1/],
  ];
  for (const [input, pattern] of cases) {
    assert.throws(() => tracker.track(input), (e) => e instanceof Error && pattern.test(e.message), String(pattern));
  }
  assert.ok(finite(tracker.track(frame(2))));
  tracker.reset();
  assert.ok(finite(tracker.track(frame(0)))); // after reset time starts over
  await assert.rejects(createBodyTracker({ backend: 'tpu' }), /options\.backend is 'tpu'/);
  await assert.rejects(createBodyTracker({ backend: 'webgpu' }), /WebGPU/);
  // A value String() cannot print is still named, not a TypeError from the message itself.
  await assert.rejects(createBodyTracker({ backend: Object.create(null) }), /options\.backend is '\[object Object\]'/);
  await assert.rejects(createBodyTracker({ seed: Object.create(null) }), /options\.seed is \[object Object\]/);
  await assert.rejects(createBodyTracker({ model: new URL('file:///nonexistent/') }), /synthesis/);
});

test('a wild time is rejected or starts a new session, and the body says which', async () => {
  const tracker = await createBodyTracker({ backend: 'cpu' });
  assert.equal(tracker.track(frame(1)).sessionStart, 'first-frame');
  assert.equal(tracker.track(frame(1 + 1 / 60)).sessionStart, null);
  // No clock gives 1e12 s: rejected, and the session goes on (it once rejected every later frame).
  assert.throws(() => tracker.track(frame(1e12)), /time is 1000000000000 s, beyond/);
  assert.equal(tracker.track(frame(1 + 2 / 60)).sessionStart, null);
  assert.equal(tracker.track(frame(1e6)).sessionStart, 'time-gap');
  assert.equal(tracker.track(frame(2)).sessionStart, 'time-went-back');
  assert.ok(finite(tracker.track(frame(2 + 1 / 60))));
});

// Stand-ins for the WebXR objects trackXRFrame reads: a viewer pose, no controllers, and the
// session's depth settings.
function xrFrame(session, extra = {}) {
  const view = { projectionMatrix: projection, transform: { matrix: down } };
  return {
    session: { inputSources: [], ...session },
    predictedDisplayTime: (xrFrame.time += 1000 / 72),
    getViewerPose: () => ({ transform: { position: { x: 0, y: 1.65, z: 0 }, orientation: { x: 0, y: 0, z: 0, w: 1 } }, views: [view] }),
    ...extra,
  };
}
xrFrame.time = 10_000; // ms, after the plain frames below

test('tracker.depthStatus says why a frame had no depth, for every reason', async () => {
  const tracker = await createBodyTracker({ backend: 'cpu' });
  const status = (body) => [body.depthStatus, tracker.depthStatus, tracker.depthStatusDetail];
  let t = 0;
  const track = (extra) => tracker.track(frame((t += 1 / 72), extra));
  assert.equal(track({}).depthStatus, 'no-depth-given');
  // A floor 1.6 m below a downward view: readings, but no body in them.
  const floor = new Float32Array(64 * 64).fill(1.6);
  const [code, same, detail] = status(track({ depth: image(64, 64, floor) }));
  assert.equal(code, 'no-body-points');
  assert.equal(same, code);
  assert.match(detail, /depth readings, but none left after filtering/);
  assert.equal(track({ depth: image(64, 64, new Float32Array(64 * 64).fill(9)) }).depthStatus, 'no-depth-samples');
  // Points around the user's legs reach the networks.
  const legs = new Float32Array(3 * 400);
  for (let i = 0; i < 400; i++) legs.set([0.1 * Math.sin(i), 0.2 + (0.8 * i) / 400, -0.05 + 0.1 * Math.cos(i)], 3 * i);
  const seen = track({ depth: { points: legs } });
  assert.equal(seen.depthStatus, 'ok', tracker.depthStatusDetail);

  const reasons = [
    [{ depthUsage: undefined }, {}, 'not-granted', /request the 'depth-sensing' feature/],
    [{ depthUsage: 'cpu-optimized', depthDataFormat: 'rgba' }, {}, 'unsupported-format', /'rgba' is not one of/],
    [{ depthUsage: 'cpu-optimized' }, {}, 'unsupported-usage', /no getDepthInformation/],
    [{ depthUsage: 'cpu-optimized' }, { getDepthInformation: () => null }, 'no-depth-information', /no depth for this view/],
    [{ depthUsage: 'cpu-optimized' }, { getDepthInformation: () => { throw new Error('not active'); } }, 'no-depth-information', /threw: not active/],
    [{ depthUsage: 'gpu-optimized' }, {}, 'unsupported-usage', /no XRWebGLBinding/],
    [{ depthUsage: 'cpu-optimized' }, { getDepthInformation: () => ({ data: floor.buffer, width: 64, height: 64, rawValueToMeters: 1, normDepthBufferFromNormView: { matrix: identity } }) }, 'no-body-points', /none left after filtering/],
  ];
  for (const [session, extra, code, detail] of reasons) {
    const body = tracker.trackXRFrame(xrFrame(session, extra), {});
    assert.equal(body.depthStatus, code, JSON.stringify(session));
    assert.match(tracker.depthStatusDetail, detail);
  }
  // gpu-optimized without options.gl (a WebGPU-rendered app): said, not silent.
  globalThis.XRWebGLBinding = class {};
  try {
    tracker.trackXRFrame(xrFrame({ depthUsage: 'gpu-optimized' }), {});
    assert.equal(tracker.depthStatus, 'no-gl');
    assert.match(tracker.depthStatusDetail, /needs options\.gl.*XRGPUBinding/);
  } finally {
    delete globalThis.XRWebGLBinding;
  }
  // trackXRFrame's reason holds for its own frame only.
  tracker.trackXRFrame(xrFrame({ depthUsage: undefined }), {});
  assert.equal(tracker.depthStatus, 'not-granted');
  assert.equal(tracker.track(frame(xrFrame.time / 1000 + 0.01)).depthStatus, 'no-depth-given');
  const threePoint = await createBodyTracker({ backend: 'cpu', depth: false });
  assert.equal(threePoint.track(frame(0, { depth: image(64, 64, floor) })).depthStatus, 'model-without-depth');
});

test('planted feet can be turned off, or told not to read the arms', async () => {
  const standing = (time, x) => frame(time, {
    head: pose([x, 1.6, 0]), left: pose([x - 0.25, 1.0, -0.2]), right: pose([x + 0.25, 1.0, -0.2]),
  });
  const run = async (options, change) => {
    const tracker = await createBodyTracker({ backend: 'cpu', depth: false, ...options });
    const planted = [];
    for (let k = 0; k < 90; k++) {
      if (k === 45 && change) tracker.setFootLock(change);
      planted.push(tracker.track(standing(k / 60, 0)).planted);
    }
    tracker.dispose();
    return planted;
  };
  // A user standing still: the feet are planted, unless the lock is off (from the start, or
  // from the frame the app turns it off).
  const on = await run({});
  assert.ok(on.slice(30).every(([l, r]) => l && r), 'standing still, both feet planted');
  const off = await run({ footLock: { enabled: false } });
  assert.ok(off.every(([l, r]) => !l && !r), 'footLock.enabled false: nothing planted');
  const turnedOff = await run({}, { enabled: false });
  assert.ok(turnedOff[44][0] && turnedOff.slice(45).every(([l, r]) => !l && !r), 'setFootLock({ enabled: false })');
  const back = await run({ footLock: { enabled: false } }, {});
  assert.ok(back.slice(60).every(([l, r]) => l && r), 'setFootLock({}) turns it back on');
  assert.deepEqual(await run({ footLock: { armsCue: false } }), on, 'no arm swing: the arms cue changes nothing');
  const tracker = await createBodyTracker({ backend: 'cpu', depth: false });
  for (const bad of [null, 1, 'off', { enabled: 'no' }, { armsCue: 0 }]) {
    assert.throws(() => tracker.setFootLock(bad), /xr-mbt: setFootLock/, JSON.stringify(bad));
    await assert.rejects(createBodyTracker({ backend: 'cpu', footLock: bad }), /xr-mbt: options\.footLock/);
  }
  tracker.dispose();
});

test('the mirror twin: all networks by default, the depth networks or off, each a valid pose, changed between frames', async () => {
  const walking = (k) => frame(k / 60, {
    head: pose([0.3 * Math.sin(k / 20), 1.62, -k * 0.01], [-0.1, 0.05, 0, 0.99]),
    left: pose([-0.25, 1.0 + 0.05 * Math.sin(k / 10), -0.2 - k * 0.01]),
    right: pose([0.27, 1.02, -0.25 - k * 0.01]),
  });
  const run = async (options, change) => {
    const tracker = await createBodyTracker({ backend: 'cpu', ...options });
    const rotations = [];
    for (let k = 0; k < 60; k++) {
      if (k === 30 && change !== undefined) tracker.setMirrorTwin(change);
      const body = tracker.track(walking(k));
      assert.ok(finite(body), `frame ${k}`);
      rotations.push(Array.from(body.rotations));
    }
    tracker.dispose();
    return rotations;
  };
  const plain = await run({ mirrorTwin: 'off' });
  const depth = await run({ mirrorTwin: 'depth' });
  const all = await run({ mirrorTwin: 'all' });
  assert.deepEqual(await run({}), all, "the default twin is 'all'");
  assert.notDeepEqual(depth[40], plain[40], 'the depth twin changes the pose');
  assert.notDeepEqual(all[40], depth[40], 'the whole twin runs its own synthesis');
  assert.deepEqual(await run({ mirrorTwin: true }), all, "true is 'all'");
  assert.deepEqual(await run({ mirrorTwin: false }), plain, "false is 'off'");
  assert.deepEqual(await run({ mirrorTwin: 'off' }, 'off'), plain, "setMirrorTwin('off') without a twin changes nothing");
  const later = await run({ mirrorTwin: 'off' }, 'all');
  assert.deepEqual(later.slice(0, 30), plain.slice(0, 30), "before setMirrorTwin('all') the pose is the plain one");
  assert.notDeepEqual(later[40], plain[40], 'after it, the twin takes part');
  // The twin's time is its own stage, and part of the total.
  const timed = async (mirrorTwin) => {
    const tracker = await createBodyTracker({ backend: 'cpu', mirrorTwin });
    let body;
    for (let k = 0; k < 10; k++) body = tracker.track(walking(k));
    tracker.dispose();
    return body.milliseconds;
  };
  for (const runs of ['depth', 'all']) {
    const withTwin = await timed(runs);
    assert.ok(withTwin.twin > 0, `milliseconds.twin ${withTwin.twin} with the ${runs} twin`);
    assert.ok(withTwin.total >= withTwin.twin + withTwin.synthesis, 'the total counts the twin');
  }
  assert.equal((await timed('off')).twin, 0, 'milliseconds.twin without the twin');
  const tracker = await createBodyTracker({ backend: 'cpu' });
  assert.throws(() => tracker.setMirrorTwin(), /xr-mbt: setMirrorTwin/, 'no argument');
  for (const bad of [null, 1, 'on', 'full', {}]) {
    assert.throws(() => tracker.setMirrorTwin(bad), /xr-mbt: setMirrorTwin/, JSON.stringify(bad));
    await assert.rejects(createBodyTracker({ backend: 'cpu', mirrorTwin: bad }), /xr-mbt: options\.mirrorTwin/);
  }
  tracker.dispose();
});

test("the avatar takes the user's size: estimated from the headset, set, or calibrated", async () => {
  const tracker = await createBodyTracker({ backend: 'cpu' });
  const standing = (time, y) => frame(time, {
    head: pose([0, y, 0]),
    left: pose([-0.25, y - 0.6, -0.2]),
    right: pose([0.25, y - 0.6, -0.2]),
  });
  const legLength = (offsets) => -[1, 4, 7, 10].reduce((sum, j) => sum + offsets[3 * j + 1], 0);
  const heights = {};
  for (const y of [1.45, 1.85]) {
    tracker.reset();
    let body;
    for (let k = 0; k < 120; k++) body = tracker.track(standing(k / 60, y));
    heights[y] = body.size.height;
    assert.equal(body.offsets.length, 66);
    assert.deepEqual(Array.from(tracker.skeleton), Array.from(body.offsets));
    assert.ok(body.size.confidence > 0.5 && body.size.confidence <= 1, `confidence ${body.size.confidence}`);
    assert.equal(body.planted.length, 2);
  }
  assert.ok(heights[1.85] - heights[1.45] > 0.3, `estimated ${JSON.stringify(heights)}`);

  tracker.setBodySize({ height: 1.6 });
  assert.equal(tracker.bodySize.confidence, 1);
  assert.ok(Math.abs(tracker.bodySize.height - 1.6) < 1e-6 && Math.abs(tracker.bodySize.armSpan - 1.6) < 1e-6);
  const short = legLength(tracker.skeleton);
  tracker.setBodySize({ height: 2.0, armSpan: 2.1 });
  assert.ok(legLength(tracker.skeleton) > short + 0.1, 'a taller user has longer legs');
  const near = (a, b) => Math.abs(a - b) < 1e-6;
  assert.ok(near(tracker.track(standing(10, 1.5)).size.height, 2.0), 'a set size wins over the headset');
  tracker.reset();
  assert.ok(near(tracker.bodySize.height, 2.0), 'reset() keeps a size the app set');
  for (const bad of [{ height: 0.3 }, { height: 1.7, armSpan: 9 }, { height: NaN }, { height: '1.7' }, {}, 1.7]) {
    assert.throws(() => tracker.setBodySize(bad), /xr-mbt: .*(body size|setBodySize)/, JSON.stringify(bad));
  }
  assert.ok(near(tracker.bodySize.height, 2.0), 'a rejected size changes nothing');

  tracker.setBodySize(null);
  for (const bad of [0, -1, 11, NaN, '1']) assert.throws(() => tracker.calibrate(bad), /calibrate/);
  tracker.calibrate(0.5);
  let body;
  // Half a second standing straight at 1.75 m with the arms out to the sides.
  for (let k = 0; k <= 40; k++) {
    body = tracker.track(frame(20 + k / 60, {
      head: pose([0, 1.62, 0]), left: pose([-0.72, 1.38, 0]), right: pose([0.72, 1.38, 0]),
    }));
  }
  assert.equal(body.size.confidence, 1);
  assert.ok(body.size.armSpanSeen);
  assert.ok(body.size.height > 1.6 && body.size.height < 1.9, `calibrated ${body.size.height}`);
  tracker.dispose();

  const set = await createBodyTracker({ backend: 'cpu', height: 1.7 });
  assert.ok(Math.abs(set.bodySize.height - 1.7) < 1e-6);
  set.dispose();
  await assert.rejects(createBodyTracker({ backend: 'cpu', armSpan: 1.7 }), /armSpan needs options.height/);
  await assert.rejects(createBodyTracker({ backend: 'cpu', height: 3 }), /body size height 3/);
});

test('depthLegs: the legs move onto the depth points where they are seen, and can be turned off', async (t) => {
  const dir = process.env.XRMBT_SEQUENCE;
  if (!dir) return t.skip('XRMBT_SEQUENCE is not set (scripts/test.sh makes one)');
  const { seq, frameInput } = loadSequence(dir);
  const lower = ['l_hip', 'r_hip', 'l_knee', 'r_knee', 'l_ankle', 'r_ankle', 'l_foot', 'r_foot'].map((n) => JOINT_NAMES.indexOf(n));
  const run = async (options, change) => {
    const tracker = await createBodyTracker({ backend: 'cpu', ...options });
    const joints = [];
    let error = 0;
    seq.frames.forEach((f, k) => {
      if (k === 30 && change !== undefined) tracker.setDepthLegs(change);
      const body = tracker.track(frameInput(k));
      assert.ok(finite(body), `frame ${k}`);
      joints.push(Array.from(body.joints));
      const err = (j) => Math.hypot(...[0, 1, 2].map((i) => body.joints[3 * j + i] - f.joints[3 * j + i]));
      error += lower.reduce((s, j) => s + err(j), 0) / lower.length / seq.frames.length;
    });
    tracker.dispose();
    return { joints, error };
  };
  const on = await run({});
  const off = await run({ depthLegs: false });
  const moved = on.joints.filter((j, k) => j.some((v, i) => Math.abs(v - off.joints[k][i]) > 1e-4)).length;
  assert.ok(moved > 0, 'on the kick, the depth sees a leg in some frame and moves it');
  // The kick's lower body with the legs fitted is no worse than the networks' (measured: better).
  assert.ok(on.error <= off.error + 0.002, `lower body ${on.error} m with, ${off.error} m without`);
  assert.deepEqual((await run({ depthLegs: true })).joints, on.joints, 'true is the default');
  const later = await run({ depthLegs: false }, true);
  assert.deepEqual(later.joints.slice(0, 30), off.joints.slice(0, 30), 'before setDepthLegs(true) the legs are the networks\'');
  const tracker = await createBodyTracker({ backend: 'cpu' });
  for (const bad of [null, 1, 'on', {}]) {
    assert.throws(() => tracker.setDepthLegs(bad), /xr-mbt: setDepthLegs/, JSON.stringify(bad));
    await assert.rejects(createBodyTracker({ backend: 'cpu', depthLegs: bad }), /xr-mbt: options\.depthLegs/);
  }
  tracker.dispose();
});
