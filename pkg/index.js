// xr-mbt: full-body tracking for WebXR. The public API; the wasm module (generated into
// ./wasm/ by scripts/build-pkg.sh) does the work. See README.md and xr-mbt.d.ts.

import init, {
  ModelFiles,
  WasmTracker,
  checkBodySize,
  checkCalibration,
  createWebGpuTracker,
  jointNames,
  jointParents,
  modelFileNames,
  outputFieldNames,
  outputLayout,
  restOffsets,
} from './wasm/xrmbt_web.js';
import { DepthReadback } from './depth-readback.js';
import { JOINT_COUNT, JOINT_NAMES, JOINT_PARENTS } from './joints.js';

export { applyToSkeleton, applyToVRM, MIXAMO_BONE_MAP, VRM_BONE_MAP } from './retarget.js';
export { BACKGROUND_LABEL, JOINT_NAMES, JOINT_PARENTS } from './joints.js';

/** The fields of the wasm output record this file reads. */
const OUTPUT_FIELDS = ['rotations', 'root', 'joints', 'evidence', 'points', 'labels', 'pointCount', 'stageMs', 'modelFrames', 'depthSamples', 'sessionStart', 'offsets', 'size', 'planted', 'length'];

/** `body.sessionStart` by the record's code (tracker.rs `SessionStart`). */
const SESSION_STARTS = [null, 'first-frame', 'time-gap', 'time-went-back'];

/** The output record's offsets by name, from the module. */
function namedOutputLayout() {
  const offsets = outputLayout();
  const layout = Object.fromEntries(outputFieldNames().map((name, i) => [name, offsets[i]]));
  const missing = OUTPUT_FIELDS.filter((name) => !Number.isInteger(layout[name]));
  if (missing.length) throw new Error(`xr-mbt: the wasm module's output record has no ${missing.join(', ')}`);
  return Object.freeze(layout);
}

const DEFAULT_MODEL = new URL('./models/default/', import.meta.url);
const isNode = typeof process !== 'undefined' && !!process.versions?.node;

let modulePromise = null;

async function readBytes(url) {
  if (isNode && url.protocol === 'file:') {
    const fs = await import(/* @vite-ignore */ 'node:fs/promises');
    try {
      return new Uint8Array(await fs.readFile(url));
    } catch (e) {
      if (e.code === 'ENOENT') return null;
      throw e;
    }
  }
  const response = await fetch(url);
  if (response.status === 404) return null;
  if (!response.ok) throw new Error(`xr-mbt: could not load ${url}: HTTP ${response.status}`);
  return new Uint8Array(await response.arrayBuffer());
}

function loadModule() {
  if (!modulePromise) {
    modulePromise = (async () => {
      const url = new URL('./wasm/xrmbt_web_bg.wasm', import.meta.url);
      const wasm = await init({ module_or_path: isNode ? await readBytes(url) : url });
      // Sanity check: the JS joint table (joints.js) mirrors the Rust one.
      if (jointNames().join() !== JOINT_NAMES.join() || jointParents().join() !== JOINT_PARENTS.join()) {
        throw new Error('xr-mbt: JS joint tables differ from the wasm module');
      }
      return wasm;
    })();
    modulePromise.catch(() => { modulePromise = null; });
  }
  return modulePromise;
}

async function webgpuAdapter() {
  const gpu = globalThis.navigator?.gpu;
  if (!gpu) return null;
  try {
    return await gpu.requestAdapter();
  } catch {
    return null;
  }
}

/** The record's size field as an object. */
function sizeOf(all, at) {
  return { height: all[at], armSpan: all[at + 1], confidence: all[at + 2], armSpanSeen: all[at + 3] === 1 };
}

/** `options.height` / `options.armSpan` (metres) as a size, or null to estimate it. */
function bodySizeOption(options) {
  const { height, armSpan } = options;
  if (height === undefined && armSpan === undefined) return null;
  if (height === undefined) throw new Error('xr-mbt: options.armSpan needs options.height too');
  return { height, armSpan: armSpan ?? height };
}

/** `options.footLock` checked: `{ enabled, armsCue }`, each true unless given false. */
function footLockOption(footLock = {}, where = 'options.footLock') {
  if (footLock === null || typeof footLock !== 'object') {
    throw new Error(`xr-mbt: ${where} is ${show(footLock)}, expected { enabled?, armsCue? }`);
  }
  const { enabled = true, armsCue = true } = footLock;
  for (const [name, value] of [['enabled', enabled], ['armsCue', armsCue]]) {
    if (typeof value !== 'boolean') throw new Error(`xr-mbt: ${where}.${name} is ${show(value)}, expected true or false`);
  }
  return { enabled, armsCue };
}

/** A switch (`options.depthLegs`, `setDepthLegs`'s argument) checked: a boolean, `fallback`
 * when not given. */
function switchOption(on, fallback, where) {
  const value = on === undefined ? fallback : on;
  if (typeof value !== 'boolean') throw new Error(`xr-mbt: ${where} is ${show(on)}, expected true or false`);
  return value;
}

/** `options.mirrorTwin` / `setMirrorTwin`'s argument checked: 'off', 'depth' or 'all' (true is
 * 'all', false 'off'); undefined stays undefined (the tracker's default). */
function mirrorTwinOption(runs, where) {
  if (runs === undefined) return undefined;
  if (typeof runs === 'boolean') return runs ? 'all' : 'off';
  if (!['off', 'depth', 'all'].includes(runs)) {
    throw new Error(`xr-mbt: ${where} is ${show(runs)}, expected 'off', 'depth' or 'all'`);
  }
  return runs;
}

function configured(tracker, size, footLock, switches) {
  if (size) tracker.setBodySize(size);
  tracker.setFootLock(footLock);
  if (switches.mirrorTwin !== undefined) tracker.setMirrorTwin(switches.mirrorTwin);
  if (!switches.depthLegs) tracker.setDepthLegs(false);
  return tracker;
}

/**
 * Create a tracker with the bundled default model (or `options.model`, a directory URL).
 * @param {import('./xr-mbt').TrackerOptions} [options]
 */
export async function createBodyTracker(options = {}) {
  const { backend = 'auto', model = DEFAULT_MODEL, seed = 1, depth = true } = options;
  const size = bodySizeOption(options);
  const footLock = footLockOption(options.footLock);
  const switches = {
    mirrorTwin: mirrorTwinOption(options.mirrorTwin, 'options.mirrorTwin'),
    depthLegs: switchOption(options.depthLegs, true, 'options.depthLegs'),
  };
  if (!['auto', 'webgpu', 'cpu'].includes(backend)) {
    throw new Error(`xr-mbt: options.backend is '${show(backend)}', expected 'auto', 'webgpu' or 'cpu'`);
  }
  if (!Number.isInteger(seed) || seed < 0 || seed > 0xffffffff) {
    throw new Error(`xr-mbt: options.seed is ${show(seed)}, expected an integer in [0, 2^32)`);
  }
  const wasm = await loadModule();
  const base = new URL(model, typeof location !== 'undefined' ? location.href : undefined);
  const dir = base.href.endsWith('/') ? base : new URL(base.href + '/');
  const load = async () => {
    const files = new ModelFiles();
    try {
      for (const name of modelFileNames()) {
        const bytes = await readBytes(new URL(name, dir));
        if (bytes) files.add(name, bytes);
      }
    } catch (e) {
      files.free();
      throw new Error(`xr-mbt: could not load the model from ${dir}: ${e.message ?? e}`);
    }
    return files;
  };
  let fallbackReason = null;
  if (backend !== 'cpu') {
    const adapter = await webgpuAdapter();
    if (adapter) {
      try {
        // Takes ownership of the files.
        const tracker = await createWebGpuTracker(await load(), depth, seed);
        return configured(new BodyTracker(wasm, tracker, 'webgpu', null), size, footLock, switches);
      } catch (e) {
        const message = `xr-mbt: the WebGPU backend could not start: ${e.message ?? e}`;
        if (backend === 'webgpu') throw new Error(message);
        fallbackReason = message;
      }
    } else if (backend === 'webgpu') {
      throw new Error("xr-mbt: backend 'webgpu' was asked for but this browser gives no WebGPU adapter");
    } else {
      fallbackReason = globalThis.navigator?.gpu ? 'no WebGPU adapter' : 'no WebGPU in this environment';
    }
  }
  const files = await load();
  try {
    return configured(new BodyTracker(wasm, new WasmTracker(files, depth, seed), 'cpu', fallbackReason), size, footLock, switches);
  } catch (e) {
    throw new Error(`xr-mbt: could not load the model from ${dir}: ${e.message ?? e}`);
  } finally {
    files.free();
  }
}

/** A copy of a track() input whose buffers the caller may reuse (WebXR's depth buffers are
 * only valid during their frame callback). */
function copyInput(input) {
  const copy = (v) => (v == null ? v : ArrayBuffer.isView(v) ? v.slice() : Array.isArray(v) ? v.slice() : v);
  const pose = (p) => (p == null ? p : { position: copy(xyz(p.position)), orientation: copy(xyzw(p.orientation)) });
  const depth = input.depth == null || typeof input.depth !== 'object'
    ? input.depth
    : Object.fromEntries(Object.entries(input.depth).map(([k, v]) => [k, v instanceof ArrayBuffer ? v.slice(0) : copy(v)]));
  return { ...input, head: pose(input.head), left: pose(input.left), right: pose(input.right), depth };
}

const FORMATS = ['float32', 'luminance-alpha', 'unsigned-short'];

/** A caller's value in an error message (a Symbol or BigInt cannot be interpolated). */
// String() throws for an object without a prototype (Object.create(null)): name its kind.
const show = (v) => {
  if (typeof v === 'string') return v;
  if (typeof v === 'bigint') return `${v}n`;
  try {
    return String(v);
  } catch {
    return Object.prototype.toString.call(v);
  }
};

function vector(value, length, field) {
  if (value == null || typeof value.length !== 'number') {
    throw new Error(`xr-mbt: ${field} must be an array of ${length} numbers, got ${value === null ? 'null' : typeof value}`);
  }
  if (value.length !== length) {
    throw new Error(`xr-mbt: ${field} has ${value.length} values, expected ${length}`);
  }
  for (let i = 0; i < length; i++) {
    if (typeof value[i] !== 'number') {
      throw new Error(`xr-mbt: ${field}[${i}] is ${typeof value[i]}, expected a number`);
    }
  }
  return value;
}

/** A DOMPointReadOnly (WebXR) or an array → array of numbers. */
function xyz(p) {
  return p && typeof p === 'object' && typeof p.length !== 'number' && 'x' in p ? [p.x, p.y, p.z] : p;
}
function xyzw(q) {
  return q && typeof q === 'object' && typeof q.length !== 'number' && 'w' in q ? [q.x, q.y, q.z, q.w] : q;
}
/** An XRRigidTransform (`.matrix`) or a 16-element array. */
function matrix16(m, field) {
  return vector(m && typeof m === 'object' && typeof m.length !== 'number' && m.matrix ? m.matrix : m, 16, field);
}

function packPose(pose, field, out, offset) {
  if (pose == null || typeof pose !== 'object') {
    throw new Error(`xr-mbt: ${field} must be { position, orientation }`);
  }
  out.set(vector(xyz(pose.position), 3, `${field}.position`), offset);
  out.set(vector(xyzw(pose.orientation), 4, `${field}.orientation`), offset + 3);
}

function bytesOf(data, field) {
  if (data instanceof ArrayBuffer) return new Uint8Array(data);
  if (ArrayBuffer.isView(data)) return new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  throw new Error(`xr-mbt: ${field} must be an ArrayBuffer or a typed array`);
}

/** View (or, when misaligned, copy) raw bytes as the typed array a format needs. */
function typedDepth(data, format, field) {
  const bytes = bytesOf(data, field);
  const Type = format === 'float32' ? Float32Array : Uint16Array;
  if (bytes.byteLength % Type.BYTES_PER_ELEMENT !== 0) {
    throw new Error(`xr-mbt: ${field} has ${bytes.byteLength} bytes, not a whole number of ${format} values`);
  }
  if (bytes.byteOffset % Type.BYTES_PER_ELEMENT === 0) {
    return new Type(bytes.buffer, bytes.byteOffset, bytes.byteLength / Type.BYTES_PER_ELEMENT);
  }
  return new Type(bytes.slice().buffer);
}

class BodyTracker {
  #wasm;
  #tracker;
  #layout = namedOutputLayout();
  #poses = new Float32Array(21);
  #matrices = new Float32Array(48);
  #readback = null;
  #body = null;
  #disposed = false;
  /** WebGPU: the frame on the GPU, and the newest input that arrived meanwhile. */
  #inflight = null;
  #waiting = null;
  #resetRequested = false;
  /** setBodySize/calibrate/setFootLock calls waiting for the frame on the GPU, in order. */
  #pending = [];
  /** Why the last frame had no depth, or 'ok' (see xr-mbt.d.ts `DepthStatus`). */
  #depthStatus = 'no-depth-given';
  #depthStatusDetail = 'no frame tracked yet';
  /** trackXRFrame: why it found no depth for the frame it hands to track(). */
  #xrNoDepth = null;
  /** Why the frame handed to the wasm tracker had no depth; null when it had some. */
  #noDepth = null;

  constructor(wasm, tracker, backend, fallbackReason) {
    this.#wasm = wasm;
    this.#tracker = tracker;
    /** The backend really in use: 'webgpu' or 'cpu'. */
    this.backend = backend;
    /** With backend 'auto' on the CPU: why WebGPU was not used (null otherwise). */
    this.fallbackReason = fallbackReason;
    /** The GPU adapter the networks run on (null on the CPU). */
    this.adapter = tracker.gpuAdapter() ?? null;
    /** Whether the model uses depth (SPC + MPE) or the 3 points only. */
    this.usesDepth = tracker.usesDepth();
    /** The canonical skeleton's rest offsets (joint from parent, metres, T-pose facing −Z). */
    this.restOffsets = restOffsets();
    const [synthesis, spc, mpe] = tracker.macsPerFrame();
    /** Multiply-adds per model frame of each network (a FLOP is two). */
    this.macsPerFrame = { synthesis, spc, mpe };
    /** The model's frame rate; display frames are resampled to it. */
    this.modelRate = 60;
    if (!this.usesDepth) this.#setDepthStatus('model-without-depth', 'the model is 3-point only (no SPC + MPE)');
  }

  /** 'ok' when depth reached the networks in the last frame, else why it did not. */
  get depthStatus() {
    return this.#depthStatus;
  }

  /** The reason behind `depthStatus`, in words a developer can act on. */
  get depthStatusDetail() {
    return this.#depthStatusDetail;
  }

  #setDepthStatus(status, detail) {
    if (!this.usesDepth && status !== 'model-without-depth') return;
    this.#depthStatus = status;
    this.#depthStatusDetail = detail;
  }

  /**
   * Track one frame from plain arrays / typed arrays. On the CPU backend returns the body; on
   * WebGPU a promise of it (a call while a frame is on the GPU keeps a copy of its input and
   * runs after it; of several such calls only the newest runs, and all of them get its body).
   * @param {import('./xr-mbt').TrackInput} input
   * @returns {import('./xr-mbt').Body | Promise<import('./xr-mbt').Body>}
   */
  track(input) {
    if (this.#disposed) throw new Error('xr-mbt: the tracker was disposed');
    if (this.backend === 'webgpu') return this.#trackGpu(input);
    this.#submit(input);
    return (this.#body = this.#read(input.time));
  }

  #trackGpu(input) {
    if (this.#inflight) {
      const copy = copyInput(input);
      if (!this.#waiting) {
        let resolve, reject;
        const promise = new Promise((res, rej) => { resolve = res; reject = rej; });
        this.#waiting = { input: copy, promise, resolve, reject };
      } else {
        this.#waiting.input = copy;
      }
      return this.#waiting.promise;
    }
    // Validation and depth → points now, while the caller's buffers are valid.
    try {
      this.#submit(input);
    } catch (e) {
      return Promise.reject(e);
    }
    const run = async () => {
      try {
        await this.#tracker.finishGpu();
        return (this.#body = this.#read(input.time));
      } catch (e) {
        const message = e?.message ?? String(e);
        throw new Error(message.startsWith('xr-mbt:') ? message : `xr-mbt: ${message}`);
      } finally {
        this.#inflight = null;
        if (this.#resetRequested && !this.#disposed) this.#tracker.reset();
        this.#resetRequested = false;
        const pending = this.#pending;
        this.#pending = [];
        if (!this.#disposed) for (const apply of pending) apply();
        const next = this.#waiting;
        this.#waiting = null;
        if (next && !this.#disposed) this.#trackGpu(next.input).then(next.resolve, next.reject);
        else next?.reject(new Error('xr-mbt: the tracker was disposed'));
      }
    };
    return (this.#inflight = run());
  }

  /** Validate and hand one frame to the wasm tracker (on WebGPU: up to the GPU work). */
  #submit(input) {
    // trackXRFrame's reason for a frame without depth holds for this call only.
    const xrNoDepth = this.#xrNoDepth;
    this.#xrNoDepth = null;
    if (input == null || typeof input !== 'object') throw new Error('xr-mbt: track() needs an input object');
    const { time, head, left = null, right = null, depth = null } = input;
    if (typeof time !== 'number') throw new Error(`xr-mbt: time is ${typeof time}, expected seconds`);
    packPose(head, 'head', this.#poses, 0);
    let mask = 0;
    if (left != null) { packPose(left, 'left', this.#poses, 7); mask |= 1; }
    if (right != null) { packPose(right, 'right', this.#poses, 14); mask |= 2; }
    const t = this.#tracker;
    this.#noDepth = depth == null ? (xrNoDepth ?? ['no-depth-given', 'track() got no depth with this frame']) : null;
    try {
      if (depth == null) {
        t.track(time, this.#poses, mask);
      } else if (typeof depth !== 'object') {
        throw new Error(`xr-mbt: depth must be null, { points } or a depth image, got ${typeof depth}`);
      } else if ('points' in depth) {
        const p = depth.points;
        if (!(p instanceof Float32Array) && !Array.isArray(p)) {
          throw new Error('xr-mbt: depth.points must be a Float32Array (N × 3)');
        }
        t.trackPoints(time, this.#poses, mask, p instanceof Float32Array ? p : Float32Array.from(p));
      } else {
        const { data, width, height, format = 'float32', rawValueToMeters = 1 } = depth;
        if (!FORMATS.includes(format)) {
          throw new Error(`xr-mbt: depth.format '${show(format)}' is unknown, expected one of ${FORMATS.join(', ')}`);
        }
        for (const [name, v] of [['width', width], ['height', height]]) {
          if (!Number.isInteger(v) || v < 0) throw new Error(`xr-mbt: depth.${name} is ${show(v)}, expected a whole number`);
        }
        if (typeof rawValueToMeters !== 'number') throw new Error('xr-mbt: depth.rawValueToMeters must be a number');
        this.#matrices.set(matrix16(depth.normDepthBufferFromNormView, 'depth.normDepthBufferFromNormView'), 0);
        this.#matrices.set(matrix16(depth.projectionMatrix, 'depth.projectionMatrix'), 16);
        this.#matrices.set(matrix16(depth.transform, 'depth.transform'), 32);
        const values = typedDepth(data, format, 'depth.data');
        if (format === 'float32') {
          t.trackDepthFloat32(time, this.#poses, mask, values, width, height, rawValueToMeters, this.#matrices);
        } else {
          t.trackDepthUint16(time, this.#poses, mask, values, width, height, rawValueToMeters, this.#matrices);
        }
      }
    } catch (e) {
      const message = e?.message ?? String(e);
      throw new Error(message.startsWith('xr-mbt:') ? message : `xr-mbt: ${message}`);
    }
  }

  /**
   * Track from a WebXR frame: reads the viewer pose, the controllers' grip poses and, where the
   * session has depth sensing, the depth of the first view (CPU or GPU-optimised usage; the
   * latter needs `options.gl`, the session's WebGL2 context). Returns the last body when the
   * viewer pose is not available this frame (null before the first).
   */
  trackXRFrame(frame, referenceSpace, options = {}) {
    const viewer = frame.getViewerPose(referenceSpace);
    if (!viewer) return this.#body;
    const pose = (t) => ({ position: xyz(t.position), orientation: xyzw(t.orientation) });
    const input = { time: frame.predictedDisplayTime / 1000, head: pose(viewer.transform), left: null, right: null, depth: null };
    for (const source of frame.session.inputSources) {
      if (!source.gripSpace || (source.handedness !== 'left' && source.handedness !== 'right')) continue;
      const grip = frame.getPose(source.gripSpace, referenceSpace);
      if (grip) input[source.handedness] = pose(grip.transform);
    }
    this.#xrNoDepth = null;
    if (this.usesDepth && viewer.views.length > 0) {
      input.depth = this.#xrDepth(frame, viewer.views[0], options) ?? null;
    }
    return this.track(input);
  }

  /** The depth of `view` for this frame, or null with the reason in #xrNoDepth. */
  #xrDepth(frame, view, options) {
    const session = frame.session;
    const usage = session.depthUsage;
    const format = session.depthDataFormat ?? 'float32';
    const none = (status, detail) => {
      this.#xrNoDepth = [status, detail];
      return null;
    };
    if (usage == null) {
      return none('not-granted', "the session has no depth sensing: request the 'depth-sensing' feature (the browser or the user may refuse it)");
    }
    if (!FORMATS.includes(format)) {
      return none('unsupported-format', `the session's depth data format '${show(format)}' is not one of ${FORMATS.join(', ')}`);
    }
    if (usage === 'cpu-optimized') {
      if (typeof frame.getDepthInformation !== 'function') return none('unsupported-usage', 'cpu-optimized depth, but this XRFrame has no getDepthInformation');
      let info;
      try {
        info = frame.getDepthInformation(view);
      } catch (e) {
        return none('no-depth-information', `getDepthInformation threw: ${e?.message ?? show(e)}`);
      }
      if (!info) return none('no-depth-information', 'the session gave no depth for this view this frame');
      return {
        data: info.data, width: info.width, height: info.height, format,
        rawValueToMeters: info.rawValueToMeters,
        normDepthBufferFromNormView: info.normDepthBufferFromNormView.matrix,
        projectionMatrix: info.projectionMatrix ?? view.projectionMatrix,
        transform: (info.transform ?? view.transform).matrix,
      };
    }
    if (usage === 'gpu-optimized') {
      if (typeof XRWebGLBinding === 'undefined') return none('unsupported-usage', 'gpu-optimized depth, but this browser has no XRWebGLBinding');
      if (!options.gl) {
        return none('no-gl', 'gpu-optimized depth needs options.gl, the session\'s WebGL2 context (a WebGPU-rendered app cannot read it: today\'s WebXR spec has no XRGPUBinding depth)');
      }
      if (this.#readback?.session !== session || this.#readback?.gl !== options.gl) {
        this.#readback?.dispose();
        try {
          this.#readback = new DepthReadback(options.gl, session);
        } catch (e) {
          this.#readback = null;
          return none('no-gl', e.message);
        }
      }
      const depth = this.#readback.read(view, format);
      return depth ?? none(this.#readback.status, this.#readback.statusDetail);
    }
    return none('unsupported-usage', `depth usage '${show(usage)}' is neither cpu-optimized nor gpu-optimized`);
  }

  #read(time) {
    const L = this.#layout;
    const all = this.#record();
    const n = all[L.pointCount];
    const field = (at, length) => all.slice(at, at + length);
    const s = L.stageMs;
    const ms = { depth: all[s], features: all[s + 1], synthesis: all[s + 2], spc: all[s + 3], mpe: all[s + 4], gpu: all[s + 5], twin: all[s + 6] };
    ms.total = ms.depth + ms.features + ms.synthesis + ms.spc + ms.mpe + ms.gpu + ms.twin;
    return {
      time,
      rotations: field(L.rotations, 4 * JOINT_COUNT),
      root: field(L.root, 3),
      joints: field(L.joints, 3 * JOINT_COUNT),
      evidence: field(L.evidence, JOINT_COUNT),
      points: field(L.points, 3 * n),
      labels: Int8Array.from(all.subarray(L.labels, L.labels + n)),
      modelFrames: all[L.modelFrames],
      depthSamples: all[L.depthSamples],
      sessionStart: SESSION_STARTS[all[L.sessionStart]] ?? null,
      offsets: field(L.offsets, 3 * JOINT_COUNT),
      size: sizeOf(all, L.size),
      planted: [all[L.planted] === 1, all[L.planted + 1] === 1],
      depthStatus: this.#updateDepthStatus(all[L.depthSamples], n),
      milliseconds: ms,
    };
  }

  /** The depth status of the frame just read (its input had depth or not). */
  #updateDepthStatus(samples, points) {
    if (this.#noDepth) {
      this.#setDepthStatus(...this.#noDepth);
    } else if (samples === 0) {
      this.#setDepthStatus('no-depth-samples', 'no depth reading in this frame was within 0.1–4 m of the sensor');
    } else if (points === 0) {
      this.#setDepthStatus('no-body-points', `${samples} depth readings, but none left after filtering for the body (is the user in the sensor's view?)`);
    } else {
      this.#setDepthStatus('ok', `${points} body points from ${samples} depth readings`);
    }
    return this.#depthStatus;
  }

  /**
   * Pose the avatar on this size from the next frame: `{ height, armSpan }` in metres (arm
   * span fingertip to fingertip, about the height for most adults; it defaults to it), or
   * null to estimate the size from the headset and controllers again (the default).
   */
  setBodySize(size) {
    if (this.#disposed) throw new Error('xr-mbt: the tracker was disposed');
    if (size === null) {
      this.#whenIdle(() => this.#tracker.estimateBodySize());
      return;
    }
    const { height, armSpan = size?.height } = size ?? {};
    if (typeof height !== 'number' || typeof armSpan !== 'number') {
      throw new Error(`xr-mbt: setBodySize expects { height, armSpan } in metres or null, got ${show(size)}`);
    }
    this.#whenIdle(() => this.#tracker.setBodySize(height, armSpan), () => checkBodySize(height, armSpan));
  }

  /**
   * Take the next `seconds` (default 1.5) as the user standing straight — arms out to the
   * sides for the arm span — and fix the size from them (`bodySize.confidence` becomes 1).
   */
  calibrate(seconds = 1.5) {
    if (this.#disposed) throw new Error('xr-mbt: the tracker was disposed');
    if (typeof seconds !== 'number') {
      throw new Error(`xr-mbt: calibrate: ${show(seconds)} s, expected 0.2 to 10 seconds`);
    }
    this.#whenIdle(() => this.#tracker.calibrate(seconds), () => checkCalibration(seconds));
  }

  /**
   * Planted feet from the next frame: `enabled` false lets the legs keep the networks' pose
   * (lifted out of the floor only); `armsCue` false stops the arms' swing from saying which
   * foot stands while walking (for users who carry something or hold their arms still).
   * Omitted fields are true.
   */
  setFootLock(footLock) {
    if (this.#disposed) throw new Error('xr-mbt: the tracker was disposed');
    const { enabled, armsCue } = footLockOption(footLock, 'setFootLock');
    this.#whenIdle(() => this.#tracker.setFootLock(enabled, armsCue));
  }

  /**
   * From the next frame, the networks that also run on the mirrored user (on the CPU, on
   * either backend), the two poses averaged: 'all' (the default: every network, about 1 ms
   * more per frame in wasm), 'depth' (SPC + MPE only, about 0.5 ms) or 'off'; true is 'all',
   * false 'off'. Validation MPJPE 7.94 (off) → 7.76 ('depth') → 7.68 cm ('all'),
   * docs/RESULTS.md.
   */
  setMirrorTwin(runs) {
    if (this.#disposed) throw new Error('xr-mbt: the tracker was disposed');
    const value = mirrorTwinOption(runs, 'setMirrorTwin');
    if (value === undefined) throw new Error("xr-mbt: setMirrorTwin needs 'off', 'depth' or 'all'");
    this.#whenIdle(() => this.#tracker.setMirrorTwin(value));
  }

  /**
   * From the next frame, fit the legs to the depth points below the hips (and beside the
   * body, for a raised leg) where the depth sees them, or leave them to the networks (false).
   * On by default: validation lower body 15.21 → 14.74 cm (docs/RESULTS.md).
   */
  setDepthLegs(on) {
    if (this.#disposed) throw new Error('xr-mbt: the tracker was disposed');
    const value = switchOption(on, undefined, 'setDepthLegs');
    this.#whenIdle(() => this.#tracker.setDepthLegs(value));
  }

  /** The user's size as the last frame was posed on it: `{ height, armSpan, confidence,
   * armSpanSeen }` (confidence 0: a first guess, 1: settled, calibrated or set). */
  get bodySize() {
    if (this.#disposed) throw new Error('xr-mbt: the tracker was disposed');
    if (this.#inflight) return this.#body?.size ?? null; // the record is the GPU frame's
    return sizeOf(this.#record(), this.#layout.size);
  }

  /** The skeleton the last frame was posed on: rest offsets of each joint from its parent
   * (metres, T-pose facing −Z), 22 × (x, y, z). */
  get skeleton() {
    if (this.#disposed) throw new Error('xr-mbt: the tracker was disposed');
    if (this.#inflight) return this.#body?.offsets ?? null;
    const at = this.#layout.offsets;
    return this.#record().slice(at, at + 3 * JOINT_COUNT);
  }

  /** The wasm output record, viewed in place. */
  #record() {
    return new Float32Array(this.#wasm.memory.buffer, this.#tracker.outputPtr(), this.#layout.length);
  }

  /** Run `apply` now, or after the frame on the GPU when one is in flight (`check` first,
   * the wasm's own rule, so a bad argument throws at the call either way). */
  #whenIdle(apply, check = () => {}) {
    try {
      check();
    } catch (e) {
      throw new Error(`xr-mbt: ${e.message ?? e}`);
    }
    if (this.#inflight) {
      this.#pending.push(apply);
    } else {
      apply();
    }
  }

  /** Forget the session: the next frame starts a new one (on WebGPU, once the frame on the
   * GPU is done; inputs queued meanwhile belong to the new session). */
  reset() {
    if (this.#disposed) throw new Error('xr-mbt: the tracker was disposed');
    if (this.#inflight) {
      this.#resetRequested = true;
    } else {
      this.#tracker.reset();
    }
    this.#body = null;
  }

  /** Free the wasm memory and GPU resources of this tracker. */
  dispose() {
    if (this.#disposed) return;
    this.#disposed = true;
    this.#readback?.dispose();
    this.#tracker.free();
  }
}
