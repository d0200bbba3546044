// The WebGPU backend's compute kernels. Every kernel has the same bindings (one bind-group
// layout for all): a uniform of sizes, offsets and constants, three read-only inputs and one
// output. Matrices are row-major f32, as in the CPU kernels (`cpu.rs`). `program.rs` puts the
// numbers shared with Rust in front of this file: WORKGROUP_SIZE, the flag bits (ACTIVATION_MASK,
// SILU, RELU, ACCUMULATE), LAYER_NORM_EPSILON and `struct Params`.

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> w: array<f32>;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> y: array<f32>;

fn activate(v: f32) -> f32 {
    switch p.flags & ACTIVATION_MASK {
        case SILU: { return v / (1.0 + exp(-v)); }
        case RELU: { return max(v, 0.0); }
        default: { return v; }
    }
}

fn store(i: u32, v: f32) {
    let a = activate(v);
    if (p.flags & ACCUMULATE) != 0u {
        y[i] = y[i] + a;
    } else {
        y[i] = a;
    }
}

// y[r, o] = act(x[r, :] · W[:, o] + b[o]); W at `w_offset`, [inp × out].
@compute @workgroup_size(WORKGROUP_SIZE)
fn linear(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= p.rows * p.out {
        return;
    }
    let r = i / p.out;
    let o = i % p.out;
    var acc = bias[o];
    let xr = p.x_offset + r * p.inp;
    for (var k = 0u; k < p.inp; k++) {
        acc += x[xr + k] * w[p.w_offset + k * p.out + o];
    }
    store(p.y_offset + i, acc);
}

// Mixing over frames: y[t, j] = act(Σ_k M[t, k] · x[k, j] + b[t]); `rows` frames out, `inp`
// frames in, `out` channels.
@compute @workgroup_size(WORKGROUP_SIZE)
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

// Layer norm of each of `rows` rows of width `out` (ε = LAYER_NORM_EPSILON); γ in `w`, β in `bias`.
@compute @workgroup_size(WORKGROUP_SIZE)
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
    let inv = 1.0 / sqrt(variance / f32(p.out) + LAYER_NORM_EPSILON);
    for (var k = 0u; k < p.out; k++) {
        y[base + k] = (x[base + k] - mean) * inv * w[k] + bias[k];
    }
}

// y[r, j] += x[x_offset + j] for every row: a per-block timestep embedding.
@compute @workgroup_size(WORKGROUP_SIZE)
fn add_rows(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= p.rows * p.out {
        return;
    }
    y[i] = y[i] + x[p.x_offset + i % p.out];
}

// One DDIM (η = 0) update in place: x_t → x_{t'} from the predicted clean motion x0 in `x`.
// c0 = √ᾱ', c1 = √(1 − ᾱ'), c2 = √ᾱ, c3 = √(1 − ᾱ).
@compute @workgroup_size(WORKGROUP_SIZE)
fn ddim(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= p.out {
        return;
    }
    let x0 = x[i];
    let eps = (y[i] - p.c2 * x0) / p.c3;
    y[i] = p.c0 * x0 + p.c1 * eps;
}

// PointNet's max-pool: y[y_offset + j] = max over `rows` points of x[k, j], `out` channels.
@compute @workgroup_size(WORKGROUP_SIZE)
fn max_pool(@builtin(global_invocation_id) id: vec3<u32>) {
    let j = id.x;
    if j >= p.out {
        return;
    }
    var m = x[j];
    for (var k = 1u; k < p.rows; k++) {
        m = max(m, x[k * p.out + j]);
    }
    y[p.y_offset + j] = m;
}

// The temporal mean of the global features: the `inp` newest of a ring of `rows` slots of
// width `out`, the newest at slot `ring_slot`.
@compute @workgroup_size(WORKGROUP_SIZE)
fn ring_mean(@builtin(global_invocation_id) id: vec3<u32>) {
    let j = id.x;
    if j >= p.out {
        return;
    }
    var acc = 0.0;
    for (var back = 0u; back < p.inp; back++) {
        let slot = (p.ring_slot + p.rows - back) % p.rows;
        acc += x[slot * p.out + j];
    }
    y[j] = acc / f32(p.inp);
}

// MPE's input rows for `rows` frames: [measured (3-point features [‖ IK legs], `inp` wide) ‖
// synthesis pose (`out` wide) ‖ ring slot (SPC feature [‖ label centroids] ‖ depth flag,
// `ring_width` wide)];
// frame k reads ring slot (ring_slot + k) % rows.
@compute @workgroup_size(WORKGROUP_SIZE)
fn mpe_input(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    let measured = p.inp;
    let pose = p.out;
    let width = measured + pose + p.ring_width;
    if i >= p.rows * width {
        return;
    }
    let k = i / width;
    let c = i % width;
    if c < measured {
        y[i] = x[k * measured + c];
    } else if c < measured + pose {
        y[i] = w[k * pose + c - measured];
    } else {
        let slot = (p.ring_slot + k) % p.rows;
        y[i] = bias[slot * p.ring_width + c - measured - pose];
    }
}

// Where the point labels put each joint (`xrmbt_core::points::label_centroids`): for joint j,
// from `rows` points' logits in `x` (`out` = 23 classes wide) and the points in `w`
// ([rows × 3]), p the softmaxed label and s = Σ p, writes [s, Σ p·point] / (s + 1) into ring
// slot `ring_slot` of `y` (slots `ring_width` wide) from column `inp` + 4j.
@compute @workgroup_size(WORKGROUP_SIZE)
fn label_centroids(@builtin(global_invocation_id) id: vec3<u32>) {
    let j = id.x;
    if j + 1u >= p.out {
        return;
    }
    var acc = vec4<f32>(0.0);
    for (var k = 0u; k < p.rows; k++) {
        let base = k * p.out;
        var m = x[base];
        for (var c = 1u; c < p.out; c++) {
            m = max(m, x[base + c]);
        }
        var sum = 0.0;
        for (var c = 0u; c < p.out; c++) {
            sum += exp(x[base + c] - m);
        }
        let prob = exp(x[base + j] - m) / sum;
        acc += prob * vec4<f32>(1.0, w[3u * k], w[3u * k + 1u], w[3u * k + 2u]);
    }
    let placed = acc / (acc.x + 1.0);
    let at = p.ring_slot * p.ring_width + p.inp + 4u * j;
    y[at] = placed.x;
    y[at + 1u] = placed.y;
    y[at + 2u] = placed.z;
    y[at + 3u] = placed.w;
}
