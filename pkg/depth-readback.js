// Reads WebXR `gpu-optimized` depth (an XRWebGLDepthInformation texture, or one layer of a
// texture array as Quest Browser gives it) back to the CPU, downsampled, without stalling the
// frame: a small WebGL2 pass converts depth to millimetres packed in RGBA8, `readPixels` goes
// into a pixel-pack buffer behind a fence, and the result is picked up one frame later.
// The app's GL state that the pass touches is saved and restored.

const MAX_SIZE = 160;

const VERTEX = `#version 300 es
void main() {
  vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}`;

function fragment(array) {
  return `#version 300 es
precision highp float;
precision highp int;
uniform highp ${array ? 'sampler2DArray' : 'sampler2D'} u_depth;
uniform int u_layer;
uniform vec2 u_size;
uniform int u_format;      // 0 float, 1 16-bit normalised, 2 luminance-alpha bytes
uniform float u_scale;     // raw value → metres
uniform vec2 u_nearFar;    // > 0: non-linear (NDC) depth between these planes (Quest)
out vec4 o;
void main() {
  vec2 uv = gl_FragCoord.xy / u_size;
  vec4 t = ${array ? 'texture(u_depth, vec3(uv, float(u_layer)))' : 'texture(u_depth, uv)'};
  float raw = u_format == 0 ? t.r : u_format == 1 ? t.r * 65535.0 : (t.r + t.a * 256.0) * 255.0;
  float m;
  if (u_nearFar.x > 0.0) {
    float n = u_nearFar.x, f = u_nearFar.y, z = raw * 2.0 - 1.0;
    m = isinf(f) || f <= 0.0 ? 2.0 * n / (1.0 - z) : 2.0 * n * f / (f + n - z * (f - n));
  } else {
    m = raw * u_scale;
  }
  uint mm = uint(clamp(m * 1000.0, 0.0, 16777215.0));
  o = vec4(float(mm & 255u), float((mm >> 8) & 255u), float((mm >> 16) & 255u), 255.0) / 255.0;
}`;
}

function compile(gl, vertex, fragment) {
  const program = gl.createProgram();
  for (const [type, source] of [[gl.VERTEX_SHADER, vertex], [gl.FRAGMENT_SHADER, fragment]]) {
    const shader = gl.createShader(type);
    gl.shaderSource(shader, source);
    gl.compileShader(shader);
    if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) {
      throw new Error(`xr-mbt: depth read-back shader: ${gl.getShaderInfoLog(shader)}`);
    }
    gl.attachShader(program, shader);
    gl.deleteShader(shader);
  }
  gl.linkProgram(program);
  if (!gl.getProgramParameter(program, gl.LINK_STATUS)) {
    throw new Error(`xr-mbt: depth read-back program: ${gl.getProgramInfoLog(program)}`);
  }
  return program;
}

export class DepthReadback {
  /** @param {WebGL2RenderingContext} gl @param {XRSession} [session] */
  constructor(gl, session) {
    if (typeof WebGL2RenderingContext === 'undefined' || !(gl instanceof WebGL2RenderingContext)) {
      throw new Error('xr-mbt: gpu-optimized depth needs options.gl to be a WebGL2 context');
    }
    this.gl = gl;
    this.binding = session && typeof XRWebGLBinding !== 'undefined' ? new XRWebGLBinding(session, gl) : null;
    this.programs = { false: compile(gl, VERTEX, fragment(false)), true: compile(gl, VERTEX, fragment(true)) };
    this.vao = gl.createVertexArray();
    this.target = gl.createTexture();
    this.framebuffer = gl.createFramebuffer();
    this.pack = gl.createBuffer();
    this.size = [0, 0];
    this.pending = null; // { fence, width, height, meta }
    this.bytes = new Uint8Array(0);
    this.metres = new Float32Array(0);
  }

  /** Depth of `view` as a float32 depth frame of the previous call (null on the first). */
  read(view, format) {
    const info = this.binding?.getDepthInformation(view);
    const result = this.#collect();
    if (info?.texture) this.#submit(info, view, format);
    return result;
  }

  #submit(info, view, format) {
    const gl = this.gl;
    const scale = Math.min(1, MAX_SIZE / Math.max(info.width, info.height));
    const width = Math.max(1, Math.round(info.width * scale));
    const height = Math.max(1, Math.round(info.height * scale));
    const saved = {
      framebuffer: gl.getParameter(gl.FRAMEBUFFER_BINDING),
      viewport: gl.getParameter(gl.VIEWPORT),
      program: gl.getParameter(gl.CURRENT_PROGRAM),
      vao: gl.getParameter(gl.VERTEX_ARRAY_BINDING),
      active: gl.getParameter(gl.ACTIVE_TEXTURE),
      pack: gl.getParameter(gl.PIXEL_PACK_BUFFER_BINDING),
      enabled: [gl.SCISSOR_TEST, gl.BLEND, gl.DEPTH_TEST, gl.CULL_FACE, gl.STENCIL_TEST].map((c) => [c, gl.isEnabled(c)]),
      mask: gl.getParameter(gl.COLOR_WRITEMASK),
    };
    gl.activeTexture(gl.TEXTURE0);
    const saved2d = gl.getParameter(gl.TEXTURE_BINDING_2D);
    const savedArray = gl.getParameter(gl.TEXTURE_BINDING_2D_ARRAY);
    try {
      if (this.size[0] !== width || this.size[1] !== height) {
        gl.bindTexture(gl.TEXTURE_2D, this.target);
        gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA8, width, height, 0, gl.RGBA, gl.UNSIGNED_BYTE, null);
        gl.bindFramebuffer(gl.FRAMEBUFFER, this.framebuffer);
        gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, this.target, 0);
        gl.bindBuffer(gl.PIXEL_PACK_BUFFER, this.pack);
        gl.bufferData(gl.PIXEL_PACK_BUFFER, width * height * 4, gl.STREAM_READ);
        this.size = [width, height];
        this.bytes = new Uint8Array(width * height * 4);
        this.metres = new Float32Array(width * height);
      }
      const array = info.textureType === 'texture-array';
      const program = this.programs[array];
      gl.bindFramebuffer(gl.FRAMEBUFFER, this.framebuffer);
      gl.viewport(0, 0, width, height);
      for (const c of [gl.SCISSOR_TEST, gl.BLEND, gl.DEPTH_TEST, gl.CULL_FACE, gl.STENCIL_TEST]) gl.disable(c);
      gl.colorMask(true, true, true, true);
      gl.useProgram(program);
      gl.bindVertexArray(this.vao);
      gl.bindTexture(array ? gl.TEXTURE_2D_ARRAY : gl.TEXTURE_2D, info.texture);
      gl.uniform1i(gl.getUniformLocation(program, 'u_depth'), 0);
      gl.uniform1i(gl.getUniformLocation(program, 'u_layer'), info.imageIndex ?? 0);
      gl.uniform2f(gl.getUniformLocation(program, 'u_size'), width, height);
      gl.uniform1i(gl.getUniformLocation(program, 'u_format'), format === 'float32' ? 0 : format === 'unsigned-short' ? 1 : 2);
      gl.uniform1f(gl.getUniformLocation(program, 'u_scale'), info.rawValueToMeters ?? 1);
      const quest = typeof info.depthNear === 'number' && info.depthNear > 0;
      gl.uniform2f(gl.getUniformLocation(program, 'u_nearFar'), quest ? info.depthNear : 0, quest ? info.depthFar : 0);
      gl.drawArrays(gl.TRIANGLES, 0, 3);
      gl.bindBuffer(gl.PIXEL_PACK_BUFFER, this.pack);
      gl.readPixels(0, 0, width, height, gl.RGBA, gl.UNSIGNED_BYTE, 0);
      if (this.pending) gl.deleteSync(this.pending.fence);
      this.pending = {
        fence: gl.fenceSync(gl.SYNC_GPU_COMMANDS_COMPLETE, 0),
        width,
        height,
        normDepthBufferFromNormView: Float32Array.from(info.normDepthBufferFromNormView.matrix),
        projectionMatrix: Float32Array.from(info.projectionMatrix ?? view.projectionMatrix),
        transform: Float32Array.from((info.transform ?? view.transform).matrix),
      };
      gl.flush();
    } finally {
      gl.bindTexture(gl.TEXTURE_2D_ARRAY, savedArray);
      gl.bindTexture(gl.TEXTURE_2D, saved2d);
      gl.activeTexture(saved.active);
      gl.bindBuffer(gl.PIXEL_PACK_BUFFER, saved.pack);
      gl.bindVertexArray(saved.vao);
      gl.useProgram(saved.program);
      gl.bindFramebuffer(gl.FRAMEBUFFER, saved.framebuffer);
      gl.viewport(...saved.viewport);
      gl.colorMask(...saved.mask);
      for (const [c, on] of saved.enabled) (on ? gl.enable(c) : gl.disable(c));
    }
  }

  /** The last queued read-back if the GPU has finished it (never waits). */
  #collect() {
    const gl = this.gl;
    const p = this.pending;
    if (!p) return null;
    const status = gl.clientWaitSync(p.fence, 0, 0);
    if (status !== gl.ALREADY_SIGNALED && status !== gl.CONDITION_SATISFIED) return null;
    gl.deleteSync(p.fence);
    this.pending = null;
    const saved = gl.getParameter(gl.PIXEL_PACK_BUFFER_BINDING);
    gl.bindBuffer(gl.PIXEL_PACK_BUFFER, this.pack);
    gl.getBufferSubData(gl.PIXEL_PACK_BUFFER, 0, this.bytes);
    gl.bindBuffer(gl.PIXEL_PACK_BUFFER, saved);
    // Texture row 0 is the bottom of the depth image (GL convention, as IWER and Quest upload
    // it); the CPU buffer the tracker takes has row 0 at the top.
    const b = this.bytes;
    const { width: w, height: h } = p;
    for (let r = 0; r < h; r++) {
      const src = (h - 1 - r) * w;
      for (let c = 0; c < w; c++) {
        const i = 4 * (src + c);
        this.metres[r * w + c] = (b[i] | (b[i + 1] << 8) | (b[i + 2] << 16)) / 1000;
      }
    }
    return {
      data: this.metres,
      width: p.width,
      height: p.height,
      format: 'float32',
      rawValueToMeters: 1,
      normDepthBufferFromNormView: p.normDepthBufferFromNormView,
      projectionMatrix: p.projectionMatrix,
      transform: p.transform,
    };
  }

  dispose() {
    const gl = this.gl;
    if (this.pending) gl.deleteSync(this.pending.fence);
    gl.deleteProgram(this.programs.false);
    gl.deleteProgram(this.programs.true);
    gl.deleteVertexArray(this.vao);
    gl.deleteTexture(this.target);
    gl.deleteFramebuffer(this.framebuffer);
    gl.deleteBuffer(this.pack);
  }
}
