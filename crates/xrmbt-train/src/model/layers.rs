//! burn layers with the export names and layouts of `xrmbt_nn::layers`.

use burn::module::{Module, Param};
use burn::nn::{
    Dropout, DropoutConfig, Initializer, LayerNorm, LayerNormConfig, Linear, LinearConfig,
};
use burn::prelude::*;
use burn::tensor::activation::silu;
use xrmbt_nn::weights::WeightsError;
use xrmbt_nn::Weights;

/// The values of a tensor as f32.
pub fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .expect("f32 tensor data")
}

pub fn export_linear(w: &mut Weights, name: &str, l: &Linear) {
    let weight = l.weight.val();
    let shape = weight.dims().to_vec();
    w.insert(&format!("{name}.weight"), shape, values(weight));
    let bias = l.bias.as_ref().expect("linear layers have a bias").val();
    w.insert(&format!("{name}.bias"), bias.dims().to_vec(), values(bias));
}

/// Replace `p` by the exported tensor `name` of the same shape (the import of what the
/// `export_*` functions write, to start training from shipped weights).
fn import_param<const D: usize>(
    p: &mut Param<Tensor<D>>,
    w: &Weights,
    name: &str,
) -> Result<(), WeightsError> {
    let t = p.val();
    let (shape, device) = (t.dims(), t.device());
    let v = w.get(name, &shape)?;
    *p = Param::from_tensor(Tensor::from_data(TensorData::new(v, shape), &device));
    Ok(())
}

pub fn import_linear(l: &mut Linear, w: &Weights, name: &str) -> Result<(), WeightsError> {
    import_param(&mut l.weight, w, &format!("{name}.weight"))?;
    let bias = l.bias.as_mut().expect("linear layers have a bias");
    import_param(bias, w, &format!("{name}.bias"))
}

pub fn import_norm(n: &mut LayerNorm, w: &Weights, name: &str) -> Result<(), WeightsError> {
    import_param(&mut n.gamma, w, &format!("{name}.gamma"))?;
    let beta = n.beta.as_mut().expect("layer norms have a beta");
    import_param(beta, w, &format!("{name}.beta"))
}

pub fn export_norm(w: &mut Weights, name: &str, n: &LayerNorm) {
    let g = n.gamma.val();
    w.insert(&format!("{name}.gamma"), g.dims().to_vec(), values(g));
    let b = n.beta.as_ref().expect("layer norms have a beta").val();
    w.insert(&format!("{name}.beta"), b.dims().to_vec(), values(b));
}

/// AGRoL's `Conv1d(W, W, 1)`: mixes the frames of a `[B, W, D]` activation.
#[derive(Module, Debug)]
pub struct TimeMix {
    pub weight: Param<Tensor<2>>,
    pub bias: Param<Tensor<1>>,
}

impl TimeMix {
    pub fn new(frames: usize, device: &Device) -> Self {
        let k = 1.0 / (frames as f64).sqrt();
        Self {
            weight: Initializer::Uniform { min: -k, max: k }.init([frames, frames], device),
            bias: Initializer::Uniform { min: -k, max: k }.init([frames], device),
        }
    }

    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let [b, w, d] = x.dims();
        // [B, W, D] → [B·D, W] · Mᵀ → [B, W, D]
        let flat = x.swap_dims(1, 2).reshape([b * d, w]);
        let mixed = flat
            .matmul(self.weight.val().transpose())
            .reshape([b, d, w])
            .swap_dims(1, 2);
        mixed + self.bias.val().reshape([1, w, 1])
    }

    pub fn import(&mut self, w: &Weights, name: &str) -> Result<(), WeightsError> {
        import_param(&mut self.weight, w, &format!("{name}.weight"))?;
        import_param(&mut self.bias, w, &format!("{name}.bias"))
    }

    pub fn export(&self, w: &mut Weights, name: &str) {
        let m = self.weight.val();
        w.insert(&format!("{name}.weight"), m.dims().to_vec(), values(m));
        let b = self.bias.val();
        w.insert(&format!("{name}.bias"), b.dims().to_vec(), values(b));
    }
}

/// One block of AGRoL's MLP (see `xrmbt_nn::layers::MlpBlock`).
#[derive(Module, Debug)]
pub struct MlpBlock {
    pub embed: Option<Linear>,
    pub norm0: LayerNorm,
    pub time: TimeMix,
    pub norm1: LayerNorm,
    pub fc: Linear,
    /// Zeroes each residual branch's activations with this probability while training (not
    /// exported: the runtime's blocks have none).
    pub dropout: Dropout,
}

impl MlpBlock {
    pub fn new(dim: usize, frames: usize, embed: bool, dropout: f64, device: &Device) -> Self {
        Self {
            embed: embed.then(|| LinearConfig::new(dim, dim).init(device)),
            norm0: LayerNormConfig::new(dim).init(device),
            time: TimeMix::new(frames, device),
            norm1: LayerNormConfig::new(dim).init(device),
            fc: LinearConfig::new(dim, dim).init(device),
            dropout: DropoutConfig::new(dropout).init(),
        }
    }

    /// `h` `[B, W, D]`; `silu_emb` `[B, D]`.
    pub fn forward(&self, h: Tensor<3>, silu_emb: Option<Tensor<2>>) -> Tensor<3> {
        let h = match (&self.embed, silu_emb) {
            (Some(embed), Some(e)) => h + embed.forward(e).unsqueeze_dim::<3>(1),
            _ => h,
        };
        let y = silu(self.time.forward(self.norm0.forward(h.clone())));
        let h = h + self.dropout.forward(y);
        let y = silu(self.fc.forward(self.norm1.forward(h.clone())));
        h + self.dropout.forward(y)
    }

    pub fn import(&mut self, w: &Weights, name: &str) -> Result<(), WeightsError> {
        if let Some(e) = &mut self.embed {
            import_linear(e, w, &format!("{name}.embed"))?;
        }
        import_norm(&mut self.norm0, w, &format!("{name}.norm0"))?;
        self.time.import(w, &format!("{name}.time"))?;
        import_norm(&mut self.norm1, w, &format!("{name}.norm1"))?;
        import_linear(&mut self.fc, w, &format!("{name}.fc"))
    }

    pub fn export(&self, w: &mut Weights, name: &str) {
        if let Some(e) = &self.embed {
            export_linear(w, &format!("{name}.embed"), e);
        }
        export_norm(w, &format!("{name}.norm0"), &self.norm0);
        self.time.export(w, &format!("{name}.time"));
        export_norm(w, &format!("{name}.norm1"), &self.norm1);
        export_linear(w, &format!("{name}.fc"), &self.fc);
    }
}
