// A simulated sequence from `xrmbt data sequence` (DIR/sequence.json, DIR/depth.f32) and each
// frame as `tracker.track()` takes it; shared by the Node tests that track one.
import { readFileSync } from 'node:fs';

export function loadSequence(dir) {
  const seq = JSON.parse(readFileSync(`${dir}/sequence.json`, 'utf8'));
  const depth = readFileSync(`${dir}/depth.f32`);
  const pixels = seq.width * seq.height;
  const frameInput = (t) => {
    const f = seq.frames[t];
    const data = new Float32Array(depth.buffer, depth.byteOffset + t * pixels * 4, pixels);
    return {
      time: f.time, head: f.head, left: f.left, right: f.right,
      depth: {
        data, width: seq.width, height: seq.height, format: 'float32', rawValueToMeters: 1,
        normDepthBufferFromNormView: seq.normDepthBufferFromNormView,
        projectionMatrix: seq.projectionMatrix, transform: f.transform,
      },
    };
  };
  return { seq, frameInput };
}
