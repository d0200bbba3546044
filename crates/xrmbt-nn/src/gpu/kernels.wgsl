// The WebGPU backend's compute kernels. Every kernel has the same bindings (one bind-group
// layout for all): a uniform of sizes, offsets and constants, three read-only inputs and one
// output. Matrices are row-major f32, as in the CPU kernels (`cpu.rs`).

struct Params {
    rows: u32,
    inp: u32,
    out: u32,
    // Bits 0–1: activation (0 none, 1 SiLU, 2 ReLU); bit 2: add to the output instead of
    // overwriting it.
    flags: u32,
    x_off: u32,
    w_off: u32,
    y_off: u32,
    extra: u32,
    c0: f32,
    c1: f32,
    c2: f32,
    c3: f32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> w: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> y: array<f32>;

fn activate(v: f32) -> f32 {
    switch p.flags & 3u {
        case 1u: { return v / (1.0 + exp(-v)); }
        case 2u: { return max(v, 0.0); }
        default: { return v; }
    }
}

fn store(i: u32, v: f32) {
    let a = activate(v);
    if (p.flags & 4u) != 0u {
        y[i] = y[i] + a;
    } else {
        y[i] = a;
    }
}

// y[r, o] = act(x[r, :] · W[:, o] + b[o]); W at `w_off`, [inp × out].
@compute @workgroup_size(64)
fn linear(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= p.rows * p.out {
        return;
    }
    let r = i / p.out;
    let o = i % p.out;
    var acc = bias[o];
    let xr = p.x_off + r * p.inp;
    for (var k = 0u; k < p.inp; k++) {
        acc += x[xr + k] * w[p.w_off + k * p.out + o];
    }
    store(p.y_off + i, acc);
}

// Mixing over frames: y[t, j] = act(Σ_k M[t, k] · x[k, j] + b[t]); `rows` frames out, `inp`
// frames in, `out` channels.
@compute @workgroup_size(64)
fn time_mix(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= p.rows * p.out {
        return;
    }
    let t = i / p.out;
    let j = i % p.out;
    var acc = bias[t];
    for (var k = 0u; k < p.inp; k++) {
        acc += w[t * p.inp + k] * x[k * p.out + j];
    }
    store(i, acc);
}

// Layer norm of each of `rows` rows of width `out` (ε = 1e-5); γ in `w`, β in `bias`.
@compute @workgroup_size(64)
fn layer_norm(@builtin(global_invocation_id) id: vec3<u32>) {
    let r = id.x;
    if r >= p.rows {
        return;
    }
    let base = r * p.out;
    var mean = 0.0;
    for (var k = 0u; k < p.out; k++) {
        mean += x[base + k];
    }
    mean /= f32(p.out);
    var variance = 0.0;
    for (var k = 0u; k < p.out; k++) {
        let d = x[base + k] - mean;
        variance += d * d;
    }
    let inv = 1.0 / sqrt(variance / f32(p.out) + 1e-5);
    for (var k = 0u; k < p.out; k++) {
        y[base + k] = (x[base + k] - mean) * inv * w[k] + bias[k];
    }
}

// y[r, j] += x[x_off + j] for every row: a per-block timestep embedding.
@compute @workgroup_size(64)
fn add_rows(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= p.rows * p.out {
        return;
    }
    y[i] = y[i] + x[p.x_off + i % p.out];
}

// One DDIM (η = 0) update in place: x_t → x_{t'} from the predicted clean motion x0 in `x`.
// c0 = √ᾱ', c1 = √(1 − ᾱ'), c2 = √ᾱ, c3 = √(1 − ᾱ).
@compute @workgroup_size(64)
fn ddim(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= p.out {
        return;
    }
    let x0 = x[i];
    let eps = (y[i] - p.c2 * x0) / p.c3;
    y[i] = p.c0 * x0 + p.c1 * eps;
}

// PointNet's max-pool: y[y_off + j] = max over `rows` points of x[k, j], `out` channels.
@compute @workgroup_size(64)
fn max_pool(@builtin(global_invocation_id) id: vec3<u32>) {
    let j = id.x;
    if j >= p.out {
        return;
    }
    var m = x[j];
    for (var k = 1u; k < p.rows; k++) {
        m = max(m, x[k * p.out + j]);
    }
    y[p.y_off + j] = m;
}

// The temporal mean of the global features: the `inp` newest of a ring of `rows` slots of
// width `out`, the newest at slot `extra`.
@compute @workgroup_size(64)
fn ring_mean(@builtin(global_invocation_id) id: vec3<u32>) {
    let j = id.x;
    if j >= p.out {
        return;
    }
    var acc = 0.0;
    for (var back = 0u; back < p.inp; back++) {
        let slot = (p.extra + p.rows - back) % p.rows;
        acc += x[slot * p.out + j];
    }
    y[j] = acc / f32(p.inp);
}

// MPE's input rows: [measured: 3-point features [‖ IK legs] (x_off wide) ‖ synthesis pose (w_off wide) ‖ ring slot (feature ‖
// depth flag, inp wide)] for `rows` frames; frame k reads ring slot (extra + k) % rows.
@compute @workgroup_size(64)
fn mpe_input(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    let ns = p.x_off;
    let np = p.w_off;
    let width = ns + np + p.inp;
    if i >= p.rows * width {
        return;
    }
    let k = i / width;
    let c = i % width;
    if c < ns {
        y[i] = x[k * ns + c];
    } else if c < ns + np {
        y[i] = w[k * np + c - ns];
    } else {
        let slot = (p.extra + k) % p.rows;
        y[i] = bias[slot * p.inp + c - ns - np];
    }
}
