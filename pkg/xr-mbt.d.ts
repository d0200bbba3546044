// Hand-written types of the xr-mbt public API (index.js).

/** [x, y, z] in metres, in the reference space (`local-floor`: y up, floor at 0). */
export type Vec3Like = ArrayLike<number> | { x: number; y: number; z: number };
/** Quaternion [x, y, z, w]. */
export type QuatLike = ArrayLike<number> | { x: number; y: number; z: number; w: number };
/** 16 numbers, column-major (WebXR), or an XRRigidTransform. */
export type Mat4Like = ArrayLike<number> | { matrix: ArrayLike<number> };

export interface PoseInput {
  position: Vec3Like;
  orientation: QuatLike;
}

/** Reference-space points (N × 3), already back-projected. */
export interface DepthPoints {
  points: Float32Array | number[];
}

/** An XRCPUDepthInformation-shaped depth frame. */
export interface DepthImage {
  data: ArrayBuffer | ArrayBufferView;
  width: number;
  height: number;
  /** Default 'float32'. 'luminance-alpha' is read as one little-endian u16 per pixel. */
  format?: 'float32' | 'luminance-alpha' | 'unsigned-short';
  /** Default 1. */
  rawValueToMeters?: number;
  normDepthBufferFromNormView: Mat4Like;
  /** The depth view's projection matrix. */
  projectionMatrix: Mat4Like;
  /** The depth view's pose in the reference space. */
  transform: Mat4Like;
}

export interface TrackInput {
  /** Seconds, increasing (e.g. XRFrame.predictedDisplayTime / 1000). */
  time: number;
  /** Viewer (headset) pose. */
  head: PoseInput;
  /** Controller grip poses; null while a controller is not tracked. */
  left?: PoseInput | null;
  right?: PoseInput | null;
  depth?: DepthPoints | DepthImage | null;
}

export interface StageMilliseconds {
  depth: number;
  features: number;
  synthesis: number;
  spc: number;
  mpe: number;
  /** WebGPU: the three networks, submit to read-back (synthesis, spc, mpe are then 0). */
  gpu: number;
  /** The mirror twin's frame, its networks on the CPU (0 with `mirrorTwin: 'off'`). */
  twin: number;
  total: number;
}

export interface Body {
  time: number;
  /** 22 × (x, y, z, w): local joint rotations of the canonical skeleton (JOINT_NAMES order;
   * the pelvis's is its world rotation). Rest pose: T-pose facing −Z, frames world-aligned. */
  rotations: Float32Array;
  /** Pelvis world position. */
  root: Float32Array;
  /** 22 × 3 world joint positions. */
  joints: Float32Array;
  /** 22 values: 0 = synthesised … 1 = seen in this frame's depth. */
  evidence: Float32Array;
  /** The sampled body points the networks used this frame (N × 3, world). */
  points: Float32Array;
  /** Their most likely SPC class: joint index, or BACKGROUND_LABEL. */
  labels: Int8Array;
  /** Model frames (60 Hz) run by this call: 0 when the display runs faster than the model. */
  modelFrames: number;
  /** Depth readings back-projected this call (0 without depth): is depth reaching the tracker? */
  depthSamples: number;
  /** Whether this call started a new session, and why: the first frame (or the first after
   * `reset()`), a pause of more than 0.5 s, or a time more than 0.5 s before the previous
   * frame's (a new clock); null while the session goes on. */
  sessionStart: null | 'first-frame' | 'time-gap' | 'time-went-back';
  /** 'ok' when depth reached the networks in this frame, else why not (`depthStatusDetail`). */
  depthStatus: DepthStatus;
  /** 22 × (x, y, z): the skeleton this frame is posed on (rest offsets of each joint from its
   * parent, metres, T-pose facing −Z): the user's size, estimated or set. */
  offsets: Float32Array;
  size: BodySize;
  /** Whether each foot (left, right) is locked on the floor in this frame. A locked foot is
   * held, not seen: `evidence` says what the depth saw. */
  planted: [boolean, boolean];
  milliseconds: StageMilliseconds;
}

/** The user's size the avatar is posed on. */
export interface BodySize {
  /** Floor to the top of the head, metres. */
  height: number;
  /** Fingertip to fingertip, arms out, metres. */
  armSpan: number;
  /** 0: a first guess from the first frames … 1: settled (3 s of standing seen), calibrated
   * or set by the app. */
  confidence: number;
  /** The arm span was seen (a T-pose or a wide reach), not inferred from the height. */
  armSpanSeen: boolean;
}

/**
 * Why a frame had no depth, or 'ok':
 * - 'model-without-depth': the model is 3-point only (or `depth: false`);
 * - 'no-depth-given': `track()` got no depth;
 * - 'not-granted': the XR session has no depth sensing (not requested, or refused);
 * - 'unsupported-usage': the session's depth usage cannot be read here (no
 *   `getDepthInformation` / `XRWebGLBinding`);
 * - 'unsupported-format': the session's depth data format is unknown;
 * - 'no-gl': gpu-optimized depth without `options.gl` (a WebGPU-rendered app cannot read it:
 *   today's WebXR spec has no XRGPUBinding depth);
 * - 'no-depth-information': the session gave no depth for the view this frame;
 * - 'waiting': the first gpu-optimized read-back is on its way (one frame);
 * - 'readback-failed': the WebGL2 read-back raised a GL error (named in the detail);
 * - 'no-depth-samples': no reading within 0.1–4 m of the sensor;
 * - 'no-body-points': readings, but none of the user's body after filtering.
 */
export type DepthStatus =
  | 'ok' | 'model-without-depth' | 'no-depth-given' | 'not-granted' | 'unsupported-usage'
  | 'unsupported-format' | 'no-gl' | 'no-depth-information' | 'waiting' | 'readback-failed'
  | 'no-depth-samples' | 'no-body-points';

/** What the mirror twin runs again on the mirrored user (`TrackerOptions.mirrorTwin`). */
export type MirrorTwin = 'off' | 'depth' | 'all';

export interface TrackerOptions {
  /** 'auto' (default): WebGPU where the browser gives an adapter and the kernels build, else
   * the CPU (see `fallbackReason`); 'webgpu' fails instead of falling back. */
  backend?: 'auto' | 'webgpu' | 'cpu';
  /** A model directory URL (default: the bundled models/default/). */
  model?: string | URL;
  /** Seed of the session's diffusion noise (default 1). */
  seed?: number;
  /** false: the 3-point synthesis only, ignoring depth (default true). */
  depth?: boolean;
  /** The user's height in metres (1–2.4): the avatar is posed on it instead of the estimate
   * from the headset. */
  height?: number;
  /** The user's arm span in metres (0.9–2.6; default: the height). Needs `height`. */
  armSpan?: number;
  /** Planted feet (default: both true); see `BodyTracker.setFootLock`. */
  footLock?: FootLockOptions;
  /** Which networks also run on the mirrored user, the two poses averaged: 'all' (the
   * default: every network), 'depth' (SPC + MPE only; nothing with `depth: false`, whose model
   * has no depth networks) or 'off'; true is 'all', false 'off'. See `BodyTracker.setMirrorTwin`. */
  mirrorTwin?: MirrorTwin | boolean;
  /** false: the legs stay the networks' where the depth sees them (default true: fitted to
   * the points below the hips); see `BodyTracker.setDepthLegs`. */
  depthLegs?: boolean;
}

export interface FootLockOptions {
  /** false: no foot is locked; the legs keep the networks' pose, lifted out of the floor. */
  enabled?: boolean;
  /** false: the arms' swing does not say which foot stands while walking (users who carry
   * something or hold their arms still would get the wrong foot planted). */
  armsCue?: boolean;
}

export interface XRFrameOptions {
  /** The session's WebGL2 context: needed for 'gpu-optimized' depth (Quest Browser). */
  gl?: WebGL2RenderingContext;
}

export interface BodyTracker {
  readonly backend: 'webgpu' | 'cpu';
  /** With backend 'auto' on the CPU: why WebGPU was not used; null otherwise. */
  readonly fallbackReason: string | null;
  /** The GPU adapter the networks run on; null on the CPU. */
  readonly adapter: string | null;
  readonly usesDepth: boolean;
  /** The last frame's depth status ('ok' or why there was no depth) and its reason in words. */
  readonly depthStatus: DepthStatus;
  readonly depthStatusDetail: string;
  readonly modelRate: number;
  readonly restOffsets: number[];
  readonly macsPerFrame: { synthesis: number; spc: number; mpe: number };
  /** Throws (CPU) or rejects (WebGPU) with an Error naming the field on malformed input; the
   * tracker stays usable. On WebGPU the body comes as a promise and the call never blocks: a
   * call while a frame is on the GPU keeps a copy of its input and runs next (the newest of
   * such calls wins). */
  track(input: TrackInput): Body | Promise<Body>;
  /** Reads the viewer, controller grips and depth itself. Null before the first pose. A
   * promise on WebGPU, like `track`. */
  trackXRFrame(
    frame: XRFrame,
    referenceSpace: XRReferenceSpace,
    options?: XRFrameOptions,
  ): Body | null | Promise<Body | null>;
  /** Forget the session and the estimated size (a new user); a size set or calibrated stays. */
  reset(): void;
  /** Pose on this size from the next frame (`armSpan` defaults to `height`); null: estimate
   * it from the headset and controllers again (the default). Throws outside 1–2.4 m height,
   * 0.9–2.6 m arm span. */
  setBodySize(size: { height: number; armSpan?: number } | null): void;
  /** Take the next `seconds` (0.2–10, default 1.5) as the user standing straight, arms out
   * to the sides for the arm span, and fix the size from them. */
  calibrate(seconds?: number): void;
  /** Planted feet from the next frame (omitted fields: true). Throws on a non-boolean. */
  setFootLock(footLock: FootLockOptions): void;
  /** From the next frame, the networks that also run on the mirrored user, the two poses
   * averaged: 'all' (the default; about +1 ms a frame in wasm), 'depth' (about +0.5 ms) or
   * 'off'; true is 'all', false 'off'. Throws on anything else. */
  setMirrorTwin(runs: MirrorTwin | boolean): void;
  /** From the next frame, fit the legs to the depth points below the hips (true, the default)
   * or leave them to the networks. Throws on a non-boolean. */
  setDepthLegs(on: boolean): void;
  /** The size the last frame was posed on (null on WebGPU before the first frame is back). */
  readonly bodySize: BodySize | null;
  /** The skeleton the last frame was posed on: 22 × (x, y, z) rest offsets. */
  readonly skeleton: Float32Array | null;
  dispose(): void;
}

export function createBodyTracker(options?: TrackerOptions): Promise<BodyTracker>;

export const JOINT_NAMES: readonly string[];
export const JOINT_PARENTS: readonly number[];
export const BACKGROUND_LABEL: number;

export interface RetargetOptions {
  /** The rig's forward at rest: '+z' (default: glTF, VRM 1.0, Mixamo) or '-z'. */
  facing?: '+z' | '-z';
  /** true (default): put the hips at body.root, scaled by the rig's hip height over the
   * user's (from `body.offsets`), so the rig's feet land where the user's are. */
  moveRoot?: boolean;
}

/** Canonical joint name → rig bone name. */
export type BoneMap = Readonly<Record<string, string>>;
export const MIXAMO_BONE_MAP: BoneMap;
export const VRM_BONE_MAP: BoneMap;

/** Pose a three.js Skeleton; call it the first time with the rig in its bind pose. */
export function applyToSkeleton(skeleton: unknown, body: Body, boneMap?: BoneMap, options?: RetargetOptions): void;
/** Pose a three-vrm VRM through its normalised humanoid bones (then call vrm.update(dt)). */
export function applyToVRM(vrm: unknown, body: Body, options?: RetargetOptions): void;
