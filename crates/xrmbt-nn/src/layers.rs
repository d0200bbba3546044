//! Layers shared by the networks, loaded from [`Weights`] by name.

use crate::cpu;
use crate::weights::{Weights, WeightsError};

/// `y = x · W + b`, W stored `[in, out]`.
#[derive(Clone, Debug)]
pub struct Linear {
    pub w: Vec<f32>,
    pub b: Vec<f32>,
    pub inp: usize,
    pub out: usize,
}

impl Linear {
    pub fn shapes(name: &str, inp: usize, out: usize) -> Vec<(String, Vec<usize>)> {
        vec![
            (format!("{name}.weight"), vec![inp, out]),
            (format!("{name}.bias"), vec![out]),
        ]
    }

    pub fn load(w: &Weights, name: &str, inp: usize, out: usize) -> Result<Self, WeightsError> {
        Ok(Self {
            w: w.get(&format!("{name}.weight"), &[inp, out])?,
            b: w.get(&format!("{name}.bias"), &[out])?,
            inp,
            out,
        })
    }

    pub fn forward(&self, x: &[f32], rows: usize, y: &mut [f32]) {
        cpu::linear(x, rows, &self.w, &self.b, self.inp, self.out, y);
    }
}

#[derive(Clone, Debug)]
pub struct LayerNorm {
    pub gamma: Vec<f32>,
    pub beta: Vec<f32>,
    pub dim: usize,
}

impl LayerNorm {
    pub fn shapes(name: &str, dim: usize) -> Vec<(String, Vec<usize>)> {
        vec![
            (format!("{name}.gamma"), vec![dim]),
            (format!("{name}.beta"), vec![dim]),
        ]
    }

    pub fn load(w: &Weights, name: &str, dim: usize) -> Result<Self, WeightsError> {
        Ok(Self {
            gamma: w.get(&format!("{name}.gamma"), &[dim])?,
            beta: w.get(&format!("{name}.beta"), &[dim])?,
            dim,
        })
    }

    pub fn forward(&self, x: &[f32], rows: usize, y: &mut [f32]) {
        cpu::layer_norm(x, rows, self.dim, &self.gamma, &self.beta, y);
    }
}

/// Mixing across the frames of a window (AGRoL's `Conv1d(W, W, 1)`), stored `[W_out, W_in]`.
#[derive(Clone, Debug)]
pub struct TimeMix {
    pub m: Vec<f32>,
    pub b: Vec<f32>,
    pub frames: usize,
}

impl TimeMix {
    pub fn shapes(name: &str, frames: usize) -> Vec<(String, Vec<usize>)> {
        vec![
            (format!("{name}.weight"), vec![frames, frames]),
            (format!("{name}.bias"), vec![frames]),
        ]
    }

    pub fn load(w: &Weights, name: &str, frames: usize) -> Result<Self, WeightsError> {
        Ok(Self {
            m: w.get(&format!("{name}.weight"), &[frames, frames])?,
            b: w.get(&format!("{name}.bias"), &[frames])?,
            frames,
        })
    }

    pub fn forward(&self, x: &[f32], dim: usize, y: &mut [f32]) {
        cpu::time_mix(&self.m, &self.b, x, self.frames, self.frames, dim, y);
    }
}

/// One block of AGRoL's MLP: [+ embedding] → LN → time mix → SiLU → residual → LN → linear →
/// SiLU → residual, on a `[frames × dim]` activation.
#[derive(Clone, Debug)]
pub struct MlpBlock {
    pub embed: Option<Linear>,
    pub norm0: LayerNorm,
    pub time: TimeMix,
    pub norm1: LayerNorm,
    pub fc: Linear,
}

impl MlpBlock {
    pub fn shapes(name: &str, dim: usize, frames: usize, embed: bool) -> Vec<(String, Vec<usize>)> {
        let mut s = Vec::new();
        if embed {
            s.extend(Linear::shapes(&format!("{name}.embed"), dim, dim));
        }
        s.extend(LayerNorm::shapes(&format!("{name}.norm0"), dim));
        s.extend(TimeMix::shapes(&format!("{name}.time"), frames));
        s.extend(LayerNorm::shapes(&format!("{name}.norm1"), dim));
        s.extend(Linear::shapes(&format!("{name}.fc"), dim, dim));
        s
    }

    pub fn load(
        w: &Weights,
        name: &str,
        dim: usize,
        frames: usize,
        embed: bool,
    ) -> Result<Self, WeightsError> {
        Ok(Self {
            embed: if embed {
                Some(Linear::load(w, &format!("{name}.embed"), dim, dim)?)
            } else {
                None
            },
            norm0: LayerNorm::load(w, &format!("{name}.norm0"), dim)?,
            time: TimeMix::load(w, &format!("{name}.time"), frames)?,
            norm1: LayerNorm::load(w, &format!("{name}.norm1"), dim)?,
            fc: Linear::load(w, &format!("{name}.fc"), dim, dim)?,
        })
    }

    /// `h` is `[frames × dim]`; `silu_emb` is SiLU(timestep embedding) when the block has one.
    /// `a`, `b` are scratch of `h`'s size, `e` of `dim`.
    pub fn forward(
        &self,
        h: &mut [f32],
        silu_emb: Option<&[f32]>,
        a: &mut [f32],
        b: &mut [f32],
        e: &mut [f32],
    ) {
        let embedding = match (&self.embed, silu_emb) {
            (Some(embed), Some(emb)) => {
                embed.forward(emb, 1, e);
                Some(&*e)
            }
            _ => None,
        };
        self.forward_embedded(h, embedding, a, b);
    }

    /// This block's projection of SiLU(timestep embedding), `[dim]`, for [`forward_embedded`]
    /// (a sampler with fixed timesteps computes it once at load).
    pub fn embedding(&self, silu_emb: &[f32], e: &mut [f32]) {
        match &self.embed {
            Some(embed) => embed.forward(silu_emb, 1, e),
            None => e.fill(0.0),
        }
    }

    /// [`forward`] with the block's embedding already projected (`None`: no embedding).
    pub fn forward_embedded(
        &self,
        h: &mut [f32],
        embedding: Option<&[f32]>,
        a: &mut [f32],
        b: &mut [f32],
    ) {
        let (frames, dim) = (self.time.frames, self.norm0.dim);
        if let Some(e) = embedding {
            h[..frames * dim]
                .chunks_exact_mut(dim)
                .for_each(|row| cpu::add_inplace(row, e));
        }
        self.norm0.forward(h, frames, a);
        self.time.forward(a, dim, b);
        cpu::silu_inplace(b);
        cpu::add_inplace(h, b);
        self.norm1.forward(h, frames, a);
        self.fc.forward(a, frames, b);
        cpu::silu_inplace(b);
        cpu::add_inplace(h, b);
    }

    /// [`forward_embedded`] for the last frame only: after it, only the last row of `h` is
    /// the block's output (the time mix reads every frame, everything else is per frame, so a
    /// network's last block costs one row when only the newest frame is wanted).
    pub fn forward_last_frame(
        &self,
        h: &mut [f32],
        embedding: Option<&[f32]>,
        a: &mut [f32],
        b: &mut [f32],
    ) {
        let (frames, dim) = (self.time.frames, self.norm0.dim);
        if let Some(e) = embedding {
            h[..frames * dim]
                .chunks_exact_mut(dim)
                .for_each(|row| cpu::add_inplace(row, e));
        }
        let last = (frames - 1) * dim..frames * dim;
        self.norm0.forward(h, frames, a);
        // Row `frames − 1` of the time mix: Σ_k m[last, k] · a[k] + bias[last].
        let row = &self.time.m[(frames - 1) * frames..frames * frames];
        let out = &mut b[last.clone()];
        out.fill(self.time.b[frames - 1]);
        for (k, &m) in row.iter().enumerate() {
            for (o, &v) in out.iter_mut().zip(&a[k * dim..(k + 1) * dim]) {
                *o += m * v;
            }
        }
        cpu::silu_inplace(out);
        cpu::add_inplace(&mut h[last.clone()], out);
        self.norm1.forward(&h[last.clone()], 1, &mut a[..dim]);
        self.fc.forward(&a[..dim], 1, &mut b[..dim]);
        cpu::silu_inplace(&mut b[..dim]);
        cpu::add_inplace(&mut h[last], &b[..dim]);
    }
}
