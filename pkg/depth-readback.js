// Reads WebXR `gpu-optimized` depth (an XRWebGLDepthInformation texture, or one layer of a
// texture array as Quest Browser gives it) back to the CPU, downsampled, without stalling the
// frame: a small WebGL2 pass converts depth to millimetres packed in RGBA8, `readPixels` goes
// into a pixel-pack buffer behind a fence, and the result is picked up one frame later.
// The app's GL state that the pass touches is saved and restored.
//
// Every texture a device gives is read with `texelFetch` (no filtering, so an integer texture
// reads as well as a float one):
// - `float32`: a float texture (R32F), metres × rawValueToMeters;
// - `luminance-alpha`: the two bytes of a 16-bit value in L and A;
// - `unsigned-short`: an R16UI integer texture (Quest Browser since v68), read with a
//   `usampler`, or a normalised 16-bit one (a DEPTH_COMPONENT16 texture) read as float × 65535.
//   WebGL cannot say which a texture is: the integer read is tried first and a texture that
//   refuses it (GL_INVALID_OPERATION) is read as normalised from then on.
// Where the depth information has `depthNear`/`depthFar` (Quest), the value is non-linear
// (window-space) depth between those planes (an infinite or zero far plane too), not metres.

const MAX_SIZE = 160;

const VERTEX = `#version 300 es
void main() {
  vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}`;

/** The fragment shader for a 2D texture or an array layer, read as float or as integer. */
function fragment(array, integer) {
  const sampler = `${integer ? 'u' : ''}sampler2D${array ? 'Array' : ''}`;
  const fetch = array ? 'texelFetch(u_depth, ivec3(p, u_layer), 0)' : 'texelFetch(u_depth, p, 0)';
  const raw = integer
    ? `float(${fetch}.r)`
    : `u_format == 0 ? t.r : u_format == 1 ? t.r * 65535.0 : (t.r + t.a * 256.0) * 255.0`;
  // A 16-bit value between near/far planes is window depth × 65535.
  const sixteenBit = integer ? 'true' : 'u_format != 0';
  return `#version 300 es
precision highp float;
precision highp int;
uniform highp ${sampler} u_depth;
uniform int u_layer;
uniform vec2 u_size;
uniform int u_format;      // float textures: 0 float, 1 16-bit normalised, 2 luminance-alpha bytes
uniform float u_scale;     // raw value → metres
uniform vec2 u_nearFar;    // > 0: non-linear depth between these planes (Quest)
out vec4 o;
void main() {
  ivec2 size = textureSize(u_depth, 0).xy;
  ivec2 p = min(ivec2(gl_FragCoord.xy / u_size * vec2(size)), size - 1);
  ${integer ? '' : `vec4 t = ${fetch};`}
  float raw = ${raw};
  float m;
  if (u_nearFar.x > 0.0) {
    if (${sixteenBit}) raw /= 65535.0;
    float n = u_nearFar.x, f = u_nearFar.y, z = raw * 2.0 - 1.0;
    m = isinf(f) || f <= 0.0 ? 2.0 * n / (1.0 - z) : 2.0 * n * f / (f + n - z * (f - n));
  } else {
    m = raw * u_scale;
  }
  uint mm = uint(clamp(m * 1000.0 + 0.5, 0.0, 16777215.0));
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

const FORMATS = { float32: 0, 'unsigned-short': 1, 'luminance-alpha': 2 };

function glErrorName(gl, code) {
  for (const name of ['INVALID_ENUM', 'INVALID_VALUE', 'INVALID_OPERATION', 'INVALID_FRAMEBUFFER_OPERATION', 'OUT_OF_MEMORY', 'CONTEXT_LOST_WEBGL']) {
    if (gl[name] === code) return `GL_${name}`;
  }
  return `GL error 0x${code.toString(16)}`;
}

export class DepthReadback {
  /**
   * @param {WebGL2RenderingContext} gl
   * @param {XRSession} [session]
   * @param {{ getDepthInformation(view: XRView): XRWebGLDepthInformation | null }} [binding]
   *   where the depth information comes from (default: an XRWebGLBinding of the session)
   */
  constructor(gl, session, binding) {
    if (typeof WebGL2RenderingContext === 'undefined' || !(gl instanceof WebGL2RenderingContext)) {
      throw new Error('xr-mbt: gpu-optimized depth needs options.gl to be a WebGL2 context');
    }
    this.gl = gl;
    this.session = session ?? null;
    this.binding = binding ?? (session && typeof XRWebGLBinding !== 'undefined' ? new XRWebGLBinding(session, gl) : null);
    this.programs = new Map(); // `${array} ${integer}` → program, made when first needed
    this.vao = gl.createVertexArray();
    this.target = gl.createTexture();
    this.framebuffer = gl.createFramebuffer();
    this.pack = gl.createBuffer();
    this.size = [0, 0];
    this.pending = null; // { fence, width, height, meta }
    this.bytes = new Uint8Array(0);
    this.metres = new Float32Array(0);
    /** Kinds of texture (layout and format) that have read back without a GL error. */
    this.verified = new Set();
    /** `unsigned-short` textures: null until the first draw says integer (true) or not. */
    this.integerShort = null;
    /** 'ok', 'waiting' (the first read-back is on its way), or why there is no depth. */
    this.status = 'waiting';
    this.statusDetail = 'the first read-back is on its way';
  }

  /** Depth of `view` as a float32 depth frame of the previous call (null on the first). */
  read(view, format) {
    let info = null;
    let threw = null;
    try {
      info = this.binding?.getDepthInformation(view) ?? null;
    } catch (e) {
      threw = e;
    }
    const result = this.#collect();
    if (!this.binding) {
      this.#fail('no-depth-information', 'no XRWebGLBinding in this browser');
    } else if (threw) {
      this.#fail('no-depth-information', `getDepthInformation threw: ${threw?.message ?? String(threw)}`);
    } else if (!info?.texture) {
      this.#fail('no-depth-information', 'the session gave no depth texture for this view');
    } else if (!(format in FORMATS)) {
      this.#fail('unsupported-format', `depth data format '${String(format)}' is not one of ${Object.keys(FORMATS).join(', ')}`);
    } else if (this.#submit(info, view, format) && !result) {
      this.#fail('waiting', 'the read-back is one frame behind: this one is on its way');
    }
    if (result) this.#fail('ok', `read back ${result.width} × ${result.height}`);
    return result;
  }

  #fail(status, detail) {
    this.status = status;
    this.statusDetail = detail;
  }

  #program(array, integer) {
    const key = `${array} ${integer}`;
    if (!this.programs.has(key)) this.programs.set(key, compile(this.gl, VERTEX, fragment(array, integer)));
    return this.programs.get(key);
  }

  /** Queue the read-back of `info`; false when the GL refused it (the status says why). */
  #submit(info, view, format) {
    const gl = this.gl;
    const scale = Math.min(1, MAX_SIZE / Math.max(info.width, info.height));
    const width = Math.max(1, Math.round(info.width * scale));
    const height = Math.max(1, Math.round(info.height * scale));
    const array = info.textureType === 'texture-array';
    const textureTarget = array ? gl.TEXTURE_2D_ARRAY : gl.TEXTURE_2D;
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
    // GL errors are asked for only until a kind of texture has read back once (getError
    // waits for the GPU process); the first ask drops an error the app left pending.
    const key = `${array} ${format}`;
    const verify = !this.verified.has(key);
    if (verify) gl.getError();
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
      gl.bindFramebuffer(gl.FRAMEBUFFER, this.framebuffer);
      gl.viewport(0, 0, width, height);
      for (const c of [gl.SCISSOR_TEST, gl.BLEND, gl.DEPTH_TEST, gl.CULL_FACE, gl.STENCIL_TEST]) gl.disable(c);
      gl.colorMask(true, true, true, true);
      gl.bindVertexArray(this.vao);
      gl.bindTexture(textureTarget, info.texture);
      // texelFetch still needs a complete texture: no mipmap filter (an integer or depth
      // texture is complete only with NEAREST). The texture's own filters are put back.
      const filters = [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER].map((p) => [p, gl.getTexParameter(textureTarget, p)]);
      for (const [p] of filters) gl.texParameteri(textureTarget, p, gl.NEAREST);
      // An opaque texture may refuse new filters; it is then complete as it is.
      if (verify) gl.getError();
      const short = format === 'unsigned-short';
      let integer = short && this.integerShort !== false;
      this.#draw(array, integer, info, width, height, format);
      let error = verify ? gl.getError() : gl.NO_ERROR;
      if (short && this.integerShort === null) {
        // The first unsigned-short texture says which it is.
        this.integerShort = error !== gl.INVALID_OPERATION;
        if (!this.integerShort) {
          integer = false;
          this.#draw(array, integer, info, width, height, format);
          error = gl.getError();
        }
      }
      for (const [p, v] of filters) if (typeof v === 'number') gl.texParameteri(textureTarget, p, v);
      if (error !== gl.NO_ERROR) {
        this.#fail('readback-failed', `${glErrorName(gl, error)} reading a ${format} ${array ? 'texture array' : '2D texture'}${integer ? ' as integer' : ''}`);
        return false;
      }
      this.verified.add(key);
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
      return true;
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

  /** One conversion pass. */
  #draw(array, integer, info, width, height, format) {
    const gl = this.gl;
    const program = this.#program(array, integer);
    gl.useProgram(program);
    gl.uniform1i(gl.getUniformLocation(program, 'u_depth'), 0);
    gl.uniform1i(gl.getUniformLocation(program, 'u_layer'), info.imageIndex ?? 0);
    gl.uniform2f(gl.getUniformLocation(program, 'u_size'), width, height);
    gl.uniform1i(gl.getUniformLocation(program, 'u_format'), FORMATS[format]);
    gl.uniform1f(gl.getUniformLocation(program, 'u_scale'), info.rawValueToMeters ?? 1);
    const quest = typeof info.depthNear === 'number' && info.depthNear > 0;
    gl.uniform2f(gl.getUniformLocation(program, 'u_nearFar'), quest ? info.depthNear : 0, quest ? info.depthFar : 0);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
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
    for (const program of this.programs.values()) gl.deleteProgram(program);
    gl.deleteVertexArray(this.vao);
    gl.deleteTexture(this.target);
    gl.deleteFramebuffer(this.framebuffer);
    gl.deleteBuffer(this.pack);
  }
}
