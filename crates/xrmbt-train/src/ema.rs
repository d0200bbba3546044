//! An exponential moving average of a network's weights (Polyak averaging): the average of
//! the last ~1/(1 − decay) steps sits in the middle of where SGD's last steps wandered. (At
//! 1,000 steps it did not beat the last step's weights: `docs/RESULTS.md`.)

use crate::error::Result;
use xrmbt_nn::Weights;

/// The running sum `Σ_s (1 − d) d^(t−s) w_s`, started at zero; [`WeightAverage::average`]
/// divides by `1 − d^t`, as Adam corrects its moments, so the first steps are not pulled
/// towards zero.
#[derive(Clone, Debug)]
pub struct WeightAverage {
    decay: f32,
    steps: usize,
    sum: Weights,
}

impl WeightAverage {
    /// `decay` in (0, 1); `sum` and `steps` from a checkpoint (empty weights and 0 when new).
    pub fn new(decay: f32, sum: Weights, steps: usize) -> Result<Self> {
        if !(decay > 0.0 && decay < 1.0) {
            return Err(
                format!("the weight average's decay must be in (0, 1), got {decay}").into(),
            );
        }
        Ok(Self { decay, steps, sum })
    }

    /// Fold in the weights after one more step.
    pub fn update(&mut self, current: &Weights) -> Result<()> {
        let d = self.decay;
        for (name, (shape, values)) in &current.tensors {
            let (s, sum) = self
                .sum
                .tensors
                .entry(name.clone())
                .or_insert_with(|| (shape.clone(), vec![0.0; values.len()]));
            if s != shape {
                return Err(format!("`{name}` changed shape from {s:?} to {shape:?}").into());
            }
            for (a, v) in sum.iter_mut().zip(values) {
                *a = d * *a + (1.0 - d) * v;
            }
        }
        self.steps += 1;
        Ok(())
    }

    /// The bias-corrected average (the raw sum before any update).
    pub fn average(&self) -> Weights {
        let correction = 1.0 - (self.decay as f64).powi(self.steps as i32);
        let mut out = self.sum.clone();
        if correction > 0.0 {
            for (_, values) in out.tensors.values_mut() {
                values
                    .iter_mut()
                    .for_each(|v| *v = (*v as f64 / correction) as f32);
            }
        }
        out
    }

    /// The uncorrected running sum, to checkpoint.
    pub fn sum(&self) -> &Weights {
        &self.sum
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(v: f32) -> Weights {
        let mut w = Weights::default();
        w.insert("a", vec![1], vec![v]);
        w
    }

    /// Hand-computed: d = 0.5 after 1 then 3 is (0.5·0.5·1 + 0.5·3) / (1 − 0.25) = 2.333….
    #[test]
    fn average_is_bias_corrected() {
        let mut avg = WeightAverage::new(0.5, Weights::default(), 0).unwrap();
        avg.update(&one(1.0)).unwrap();
        assert_eq!(avg.average(), one(1.0));
        avg.update(&one(3.0)).unwrap();
        let a = avg.average().get("a", &[1]).unwrap()[0];
        assert!((a - 7.0 / 3.0).abs() < 1e-6, "{a}");
        // A constant is its own average, whatever came before it, once it has run long enough.
        for _ in 0..60 {
            avg.update(&one(5.0)).unwrap();
        }
        assert!((avg.average().get("a", &[1]).unwrap()[0] - 5.0).abs() < 1e-5);
    }

    #[test]
    fn bad_decay_and_changed_shapes_are_errors() {
        assert!(WeightAverage::new(1.0, Weights::default(), 0).is_err());
        assert!(WeightAverage::new(f32::NAN, Weights::default(), 0).is_err());
        let mut avg = WeightAverage::new(0.9, Weights::default(), 0).unwrap();
        avg.update(&one(1.0)).unwrap();
        let mut wider = Weights::default();
        wider.insert("a", vec![2], vec![1.0, 2.0]);
        assert!(avg.update(&wider).is_err());
    }
}
