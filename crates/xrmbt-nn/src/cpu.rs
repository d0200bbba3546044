//! CPU kernels on row-major f32 slices (matrixmultiply's sgemm for the products).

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
        matrixmultiply::sgemm(
            rows,
            inp,
            out,
            1.0,
            x.as_ptr(),
            inp as isize,
            1,
            w.as_ptr(),
            out as isize,
            1,
            1.0,
            y.as_mut_ptr(),
            out as isize,
            1,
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
        matrixmultiply::sgemm(
            wo,
            wi,
            d,
            1.0,
            m.as_ptr(),
            wi as isize,
            1,
            x.as_ptr(),
            d as isize,
            1,
            1.0,
            y.as_mut_ptr(),
            d as isize,
            1,
        );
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

pub fn silu(v: f32) -> f32 {
    v / (1.0 + (-v).exp())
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
