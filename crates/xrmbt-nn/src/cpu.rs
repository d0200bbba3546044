//! CPU kernels on row-major f32 slices. Matrix products: matrixmultiply natively (its AVX/FMA
//! kernels), gemm with SIMD128 in wasm.

/// c[m × n] += a[m × k] · b[k × n], row-major with the given row strides.
///
/// # Safety
/// The slices must hold the `m × k`, `k × n` and `m × n` elements the strides describe.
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
    #[cfg(target_arch = "wasm32")]
    gemm::gemm(
        m,
        n,
        k,
        c,
        1,
        c_rs as isize,
        true,
        a,
        1,
        a_rs as isize,
        b,
        1,
        b_rs as isize,
        1.0f32,
        1.0f32,
        false,
        false,
        false,
        gemm::Parallelism::None,
    );
    #[cfg(not(target_arch = "wasm32"))]
    matrixmultiply::sgemm(
        m,
        k,
        n,
        1.0,
        a,
        a_rs as isize,
        1,
        b,
        b_rs as isize,
        1,
        1.0,
        c,
        c_rs as isize,
        1,
    );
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

/// Layer norm over the last dimension (ε = 1e-5, PyTorch's and burn's default).
pub fn layer_norm(x: &[f32], rows: usize, dim: usize, gamma: &[f32], beta: &[f32], y: &mut [f32]) {
    for r in 0..rows {
        let row = &x[r * dim..(r + 1) * dim];
        let mean = row.iter().sum::<f32>() / dim as f32;
        let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / dim as f32;
        let inv = 1.0 / (var + 1e-5).sqrt();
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
}
