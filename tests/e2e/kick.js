// A simulated sequence (from `xrmbt data sequence`) as track() inputs: frame k at `rateHz`,
// the clip looping; with `loseControllers`, each controller drops out for a second every 40 s
// (the two 20 s apart). `depth` holds every frame's depth (Float32Array or Uint16Array, in the
// sequence's `depthFormat`). For the browser test pages and scripts/soak.mjs.
export function sequenceInputs(seq, depth, { rateHz = 60, loseControllers = false } = {}) {
  const pixels = seq.width * seq.height;
  return (k) => {
    const i = k % seq.frames.length;
    const f = seq.frames[i];
    const second = Math.floor(k / rateHz);
    return {
      time: k / rateHz,
      head: f.head,
      left: loseControllers && second % 40 === 7 ? null : f.left,
      right: loseControllers && second % 40 === 27 ? null : f.right,
      depth: {
        data: depth.subarray(i * pixels, (i + 1) * pixels), width: seq.width, height: seq.height,
        format: seq.depthFormat, rawValueToMeters: seq.rawValueToMeters,
        normDepthBufferFromNormView: seq.normDepthBufferFromNormView, projectionMatrix: seq.projectionMatrix,
        transform: f.transform,
      },
    };
  };
}

/** The demo's kick (web/assets/sequences/kick: headset-rendered u16 depth), in a page. */
export async function loadKick(options) {
  const dir = '/assets/sequences/kick';
  const seq = await (await fetch(`${dir}/sequence.json`)).json();
  const depth = new Uint16Array(await (await fetch(`${dir}/depth.u16`)).arrayBuffer());
  return sequenceInputs(seq, depth, options);
}
