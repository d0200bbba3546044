//! CPU kernels on row-major f32 slices. The matrix product is written here rather than taken
//! from a crate: matrixmultiply and gemm allocate packing buffers on every call, and the
//! runtime must not allocate per frame. Our products are small (≤ 41 rows, ≤ 512 wide), so
//! the operands stay in cache and a register-blocked kernel needs no packing.

/// Rows of `c` a block works on at once; with two 4-lane column vectors per row that is eight
/// accumulators, two loads and a broadcast: eleven of the sixteen SIMD registers V8 and x86-64
/// give, so nothing spills.
const BLOCK_ROWS: usize = 4;
/// Columns of `c` a block works on at once (two SIMD vectors).
const BLOCK_COLS: usize = 8;

/// c[m × n] += a[m × k] · b[k × n], row-major with the given row strides.
///
/// # Safety
/// The pointers must address the `m × k`, `k × n` and `m × n` elements the strides describe,
/// and `c` must not overlap `a` or `b`.
#[allow(clippy::too_many_arguments)]
unsafe fn matmul_acc(
    m: usize,
    k: usize,
    n: usize,
    a: *const f32,
    a_rs: usize,
    b: *const f32,
    b_rs: usize,
    c: *mut f32,
    c_rs: usize,
) {
    // Natively, the same kernel compiled for AVX2 + FMA where the CPU has them (twice the
    // speed of the SSE2 baseline build); the detection is cached, so this costs a load.
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        // SAFETY: the features were detected; the caller's contract is passed on.
        return unsafe { matmul_acc_avx2(m, k, n, a, a_rs, b, b_rs, c, c_rs) };
    }
    // SAFETY: the caller's contract is passed on.
    unsafe { blocked::<false>(m, k, n, a, a_rs, b, b_rs, c, c_rs) }
}

/// # Safety
/// As `matmul_acc`, on a CPU with AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn matmul_acc_avx2(
    m: usize,
    k: usize,
    n: usize,
    a: *const f32,
    a_rs: usize,
    b: *const f32,
    b_rs: usize,
    c: *mut f32,
    c_rs: usize,
) {
    // SAFETY: the caller's contract is passed on.
    unsafe { blocked::<true>(m, k, n, a, a_rs, b, b_rs, c, c_rs) }
}

/// The product in `BLOCK_ROWS × BLOCK_COLS` blocks plus a scalar column tail; `FMA` fuses the
/// multiply-adds (only where the caller is compiled with FMA: otherwise `mul_add` is a libm
/// call).
///
/// # Safety
/// As `matmul_acc`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn blocked<const FMA: bool>(
    m: usize,
    k: usize,
    n: usize,
    a: *const f32,
    a_rs: usize,
    b: *const f32,
    b_rs: usize,
    c: *mut f32,
    c_rs: usize,
) {
    let full_cols = n / BLOCK_COLS * BLOCK_COLS;
    let mut i = 0;
    while i < m {
        let rows = BLOCK_ROWS.min(m - i);
        // SAFETY (all calls below): rows i..i + rows and the columns named stay inside the
        // operands the caller described.
        unsafe {
            let (a, c) = (a.add(i * a_rs), c.add(i * c_rs));
            let mut j = 0;
            while j < full_cols {
                match rows {
                    4 => block::<4, FMA>(k, a, a_rs, b.add(j), b_rs, c.add(j), c_rs),
                    3 => block::<3, FMA>(k, a, a_rs, b.add(j), b_rs, c.add(j), c_rs),
                    2 => block::<2, FMA>(k, a, a_rs, b.add(j), b_rs, c.add(j), c_rs),
                    _ => block::<1, FMA>(k, a, a_rs, b.add(j), b_rs, c.add(j), c_rs),
                }
                j += BLOCK_COLS;
            }
            // The last columns (n is not always a multiple of 8: 23 classes, 3-d outputs).
            for r in 0..rows {
                for jj in full_cols..n {
                    let mut sum = 0.0;
                    for p in 0..k {
                        sum += *a.add(r * a_rs + p) * *b.add(p * b_rs + jj);
                    }
                    *c.add(r * c_rs + jj) += sum;
                }
            }
        }
        i += rows;
    }
}

/// One `R × 8` block of `c` += `a[R × k] · b[k × 8]`, with SIMD128 in wasm.
///
/// # Safety
/// As `matmul_acc`, for the block's rows and eight columns.
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
#[inline(always)]
unsafe fn block<const R: usize, const FMA: bool>(
    k: usize,
    a: *const f32,
    a_rs: usize,
    b: *const f32,
    b_rs: usize,
    c: *mut f32,
    c_rs: usize,
) {
    use core::arch::wasm32::*;
    let mut acc = [[f32x4_splat(0.0); 2]; R];
    // SAFETY: the caller's contract; unaligned loads and stores are allowed in wasm.
    unsafe {
        for p in 0..k {
            let row = b.add(p * b_rs);
            let b0 = v128_load(row as *const v128);
            let b1 = v128_load(row.add(4) as *const v128);
            for (r, acc) in acc.iter_mut().enumerate() {
                let x = f32x4_splat(*a.add(r * a_rs + p));
                acc[0] = f32x4_add(acc[0], f32x4_mul(x, b0));
                acc[1] = f32x4_add(acc[1], f32x4_mul(x, b1));
            }
        }
        for (r, acc) in acc.iter().enumerate() {
            let out = c.add(r * c_rs);
            v128_store(
                out as *mut v128,
                f32x4_add(v128_load(out as *const v128), acc[0]),
            );
            let out = out.add(4);
            v128_store(
                out as *mut v128,
                f32x4_add(v128_load(out as *const v128), acc[1]),
            );
        }
    }
}

/// One `R × 8` block of `c` += `a[R × k] · b[k × 8]`; plain arrays that the compiler
/// vectorises (SSE natively).
///
/// # Safety
/// As `matmul_acc`, for the block's rows and eight columns.
#[cfg(not(all(target_arch = "wasm32", target_feature = "simd128")))]
#[inline(always)]
unsafe fn block<const R: usize, const FMA: bool>(
    k: usize,
    a: *const f32,
    a_rs: usize,
    b: *const f32,
    b_rs: usize,
    c: *mut f32,
    c_rs: usize,
) {
    let mut acc = [[0.0f32; BLOCK_COLS]; R];
    // SAFETY: the caller's contract.
    unsafe {
        for p in 0..k {
            let row = &*(b.add(p * b_rs) as *const [f32; BLOCK_COLS]);
            for (r, acc) in acc.iter_mut().enumerate() {
                let x = *a.add(r * a_rs + p);
                for (acc, w) in acc.iter_mut().zip(row) {
                    *acc = if FMA {
                        x.mul_add(*w, *acc)
                    } else {
                        *acc + x * w
                    };
                }
            }
        }
        for (r, acc) in acc.iter().enumerate() {
            let out = &mut *(c.add(r * c_rs) as *mut [f32; BLOCK_COLS]);
            for (out, acc) in out.iter_mut().zip(acc) {
                *out += acc;
            }
        }
    }
}

/// y[rows × out] = x[rows × inp] · w[inp × out] + b[out].
pub fn linear(x: &[f32], rows: usize, w: &[f32], b: &[f32], inp: usize, out: usize, y: &mut [f32]) {
    debug_assert!(
        x.len() >= rows * inp && w.len() == inp * out && b.len() == out && y.len() >= rows * out
    );
    for r in 0..rows {
        y[r * out..(r + 1) * out].copy_from_slice(b);
    }
    // SAFETY: the slices are at least as long as the strides and sizes passed describe
    // (checked above in debug builds, guaranteed by every caller's buffer sizing).
    unsafe {
        matmul_acc(
            rows,
            inp,
            out,
            x.as_ptr(),
            inp,
            w.as_ptr(),
            out,
            y.as_mut_ptr(),
            out,
        );
    }
}

/// Mixing over time: y[wo × d] = m[wo × wi] · x[wi × d] + b[wo] (broadcast along d).
pub fn time_mix(m: &[f32], b: &[f32], x: &[f32], wo: usize, wi: usize, d: usize, y: &mut [f32]) {
    debug_assert!(m.len() == wo * wi && b.len() == wo && x.len() >= wi * d && y.len() >= wo * d);
    for r in 0..wo {
        y[r * d..(r + 1) * d].fill(b[r]);
    }
    // SAFETY: as in `linear`.
    unsafe {
        matmul_acc(wo, wi, d, m.as_ptr(), wi, x.as_ptr(), d, y.as_mut_ptr(), d);
    }
}

/// Layer norm's ε (PyTorch's and burn's default); the WGSL kernel reads it from here.
pub const LAYER_NORM_EPSILON: f32 = 1e-5;

/// Layer norm over the last dimension.
pub fn layer_norm(x: &[f32], rows: usize, dim: usize, gamma: &[f32], beta: &[f32], y: &mut [f32]) {
    for r in 0..rows {
        let row = &x[r * dim..(r + 1) * dim];
        let mean = row.iter().sum::<f32>() / dim as f32;
        let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / dim as f32;
        let inv = 1.0 / (var + LAYER_NORM_EPSILON).sqrt();
        for (k, out) in y[r * dim..(r + 1) * dim].iter_mut().enumerate() {
            *out = (row[k] - mean) * inv * gamma[k] + beta[k];
        }
    }
}

/// eˣ in f32 to about 2 ulp, branch-free so that loops over it vectorise (wasm has no exp
/// instruction; libm's `expf` made SiLU a third of the synthesis time there).
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    let x = x.clamp(-87.0, 88.0);
    let n = (x * std::f32::consts::LOG2_E).round();
    // Cody–Waite: ln 2 split in two so that r = x − n·ln 2 keeps its precision.
    let r = x - n * 0.693_145_75 - n * 1.428_606_8e-6;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (0.166_666_57 + r * (0.041_666_93 + r * (0.008_333_79 + r * 0.001_388_9)))));
    p * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

pub fn silu(v: f32) -> f32 {
    v / (1.0 + exp(-v))
}

pub fn silu_inplace(x: &mut [f32]) {
    x.iter_mut().for_each(|v| *v = silu(*v));
}

pub fn relu_inplace(x: &mut [f32]) {
    x.iter_mut().for_each(|v| *v = v.max(0.0));
}

/// a += b.
pub fn add_inplace(a: &mut [f32], b: &[f32]) {
    a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_match_hand_computed_values() {
        // [1 2; 3 4] · [1 0 1; 0 1 1] + [0.5 0 0]
        let mut y = vec![0.0; 6];
        linear(
            &[1.0, 2.0, 3.0, 4.0],
            2,
            &[1.0, 0.0, 1.0, 0.0, 1.0, 1.0],
            &[0.5, 0.0, 0.0],
            2,
            3,
            &mut y,
        );
        assert_eq!(y, vec![1.5, 2.0, 3.0, 3.5, 4.0, 7.0]);
        let mut t = vec![0.0; 2];
        time_mix(
            &[1.0, 1.0, 0.0, 2.0],
            &[0.0, 1.0],
            &[3.0, 4.0],
            2,
            2,
            1,
            &mut t,
        );
        assert_eq!(t, vec![7.0, 9.0]);
        let mut n = vec![0.0; 2];
        layer_norm(&[1.0, 3.0], 1, 2, &[1.0, 2.0], &[0.0, 1.0], &mut n);
        assert!((n[0] + 1.0).abs() < 1e-4 && (n[1] - 3.0).abs() < 1e-4);
        assert!((silu(1.0) - 0.7310586).abs() < 1e-6);
    }

    /// The blocked product against the textbook triple loop, on sizes that exercise every
    /// row-block height, the column tail and strides wider than the operands.
    #[test]
    fn matmul_matches_the_triple_loop() {
        let mut seed = 1u32;
        let mut next = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        };
        for &(m, k, n) in &[
            (1, 1, 1),
            (7, 5, 23),
            (31, 96, 96),
            (4, 3, 8),
            (9, 17, 41),
            (2, 0, 9),
        ] {
            let (a_rs, b_rs, c_rs) = (k + 2, n + 3, n + 1);
            let a: Vec<f32> = (0..m * a_rs).map(|_| next()).collect();
            let b: Vec<f32> = (0..k * b_rs).map(|_| next()).collect();
            let c0: Vec<f32> = (0..m * c_rs).map(|_| next()).collect();
            let mut c = c0.clone();
            // SAFETY: the vectors hold exactly what the strides describe.
            unsafe {
                matmul_acc(
                    m,
                    k,
                    n,
                    a.as_ptr(),
                    a_rs,
                    b.as_ptr(),
                    b_rs,
                    c.as_mut_ptr(),
                    c_rs,
                )
            };
            for i in 0..m {
                for j in 0..c_rs {
                    let want = if j < n {
                        c0[i * c_rs + j]
                            + (0..k)
                                .map(|p| a[i * a_rs + p] * b[p * b_rs + j])
                                .sum::<f32>()
                    } else {
                        c0[i * c_rs + j] // the stride's padding is left alone
                    };
                    let got = c[i * c_rs + j];
                    assert!(
                        (got - want).abs() < 1e-5,
                        "{m}×{k}×{n} at ({i}, {j}): {got} vs {want}"
                    );
                }
            }
        }
    }
}
