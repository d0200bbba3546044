// Records a WebXR session for fine-tuning on real data later: per frame the time, the viewer
// and grip poses and the body points the tracker sampled from the depth. Versioned binary,
// little-endian:
//   header  "XRMBTREC" (8 bytes), u32 version = 1, u32 frame count
//   frame   f64 time (s), u8 flags (bit 0: left grip tracked, bit 1: right),
//           21 × f32 (head, left, right: position xyz + orientation xyzw; zeros if untracked),
//           u16 point count N, N × 3 f32 points (reference space)
export const RECORDING_MAGIC = 'XRMBTREC';
export const RECORDING_VERSION = 1;

export class Recorder {
  constructor() {
    this.recording = false;
    this.chunks = [];
    this.frames = 0;
  }

  start() {
    this.recording = true;
    this.chunks = [];
    this.frames = 0;
  }

  /** Append one frame: the tracker's body (for its points) and the XR frame's poses. */
  add(body, frame, space) {
    this.addCaptured(this.capture(frame, space), body);
  }

  /** The frame's 3-point poses, read during its XR callback (WebXR poses are only valid there),
   * for `addCaptured` once the body is known (on WebGPU it arrives later). */
  capture(frame, space) {
    if (!this.recording) return null;
    const viewer = frame.getViewerPose(space);
    if (!viewer) return null;
    const poses = new Float32Array(21);
    const put = (k, t) => {
      poses.set([t.position.x, t.position.y, t.position.z], 7 * k);
      poses.set([t.orientation.x, t.orientation.y, t.orientation.z, t.orientation.w], 7 * k + 3);
    };
    put(0, viewer.transform);
    let flags = 0;
    for (const source of frame.session.inputSources) {
      const k = source.handedness === 'left' ? 1 : source.handedness === 'right' ? 2 : 0;
      const grip = k && source.gripSpace ? frame.getPose(source.gripSpace, space) : null;
      if (grip) { put(k, grip.transform); flags |= k; }
    }
    return { poses, flags };
  }

  addCaptured(captured, body) {
    if (!this.recording || !captured || !body) return;
    this.chunks.push(encodeFrame(body.time, captured.flags, captured.poses, body.points));
    this.frames++;
  }

  /** The recording as a Blob. */
  blob() {
    const header = new ArrayBuffer(16);
    const v = new DataView(header);
    [...RECORDING_MAGIC].forEach((c, i) => v.setUint8(i, c.charCodeAt(0)));
    v.setUint32(8, RECORDING_VERSION, true);
    v.setUint32(12, this.frames, true);
    return new Blob([header, ...this.chunks], { type: 'application/octet-stream' });
  }

  download(name = `xrmbt-${new Date().toISOString().replace(/[:.]/g, '-')}.xrmbtrec`) {
    this.recording = false;
    const a = document.createElement('a');
    a.href = URL.createObjectURL(this.blob());
    a.download = name;
    a.click();
    setTimeout(() => URL.revokeObjectURL(a.href), 10_000);
  }
}

export function encodeFrame(time, flags, poses, points) {
  const n = Math.min(points.length / 3, 65535);
  const buffer = new ArrayBuffer(8 + 1 + 84 + 2 + 12 * n);
  const v = new DataView(buffer);
  v.setFloat64(0, time, true);
  v.setUint8(8, flags);
  for (let i = 0; i < 21; i++) v.setFloat32(9 + 4 * i, poses[i], true);
  v.setUint16(93, n, true);
  for (let i = 0; i < 3 * n; i++) v.setFloat32(95 + 4 * i, points[i], true);
  return buffer;
}
