//! Named f32 tensors read from and written to safetensors.

use std::collections::BTreeMap;

#[derive(Debug, PartialEq)]
pub enum WeightsError {
    Format(String),
    Missing(String),
    Shape {
        name: String,
        expected: Vec<usize>,
        found: Vec<usize>,
    },
    NonFinite(String),
}

impl std::fmt::Display for WeightsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WeightsError::Format(m) => write!(f, "weights: {m}"),
            WeightsError::Missing(n) => write!(f, "weights: tensor `{n}` is missing"),
            WeightsError::Shape {
                name,
                expected,
                found,
            } => {
                write!(
                    f,
                    "weights: tensor `{name}` has shape {found:?}, the config needs {expected:?}"
                )
            }
            WeightsError::NonFinite(n) => {
                write!(f, "weights: tensor `{n}` contains NaN or infinity")
            }
        }
    }
}

impl std::error::Error for WeightsError {}

/// A set of named tensors (shape, row-major f32 values).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Weights {
    pub tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
}

impl Weights {
    pub fn from_safetensors(bytes: &[u8]) -> Result<Self, WeightsError> {
        let st = safetensors::SafeTensors::deserialize(bytes)
            .map_err(|e| WeightsError::Format(e.to_string()))?;
        let mut tensors = BTreeMap::new();
        for (name, view) in st.tensors() {
            if view.dtype() != safetensors::Dtype::F32 {
                return Err(WeightsError::Format(format!(
                    "tensor `{name}` is {:?}, only F32 is supported",
                    view.dtype()
                )));
            }
            let values: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            if values.iter().any(|v| !v.is_finite()) {
                return Err(WeightsError::NonFinite(name));
            }
            tensors.insert(name, (view.shape().to_vec(), values));
        }
        Ok(Self { tensors })
    }

    pub fn to_safetensors(&self) -> Result<Vec<u8>, WeightsError> {
        let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = self
            .tensors
            .iter()
            .map(|(n, (s, v))| {
                (
                    n.clone(),
                    s.clone(),
                    v.iter().flat_map(|x| x.to_le_bytes()).collect(),
                )
            })
            .collect();
        let views = bytes
            .iter()
            .map(|(n, s, b)| {
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, s.clone(), b)
                    .map(|v| (n.clone(), v))
                    .map_err(|e| WeightsError::Format(e.to_string()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        safetensors::serialize(views, None).map_err(|e| WeightsError::Format(e.to_string()))
    }

    pub fn insert(&mut self, name: &str, shape: Vec<usize>, values: Vec<f32>) {
        self.tensors.insert(name.to_string(), (shape, values));
    }

    /// The values of `name`, which must have exactly `shape`.
    pub fn get(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, WeightsError> {
        let (s, v) = self
            .tensors
            .get(name)
            .ok_or_else(|| WeightsError::Missing(name.to_string()))?;
        if s.as_slice() != shape {
            return Err(WeightsError::Shape {
                name: name.to_string(),
                expected: shape.to_vec(),
                found: s.clone(),
            });
        }
        Ok(v.clone())
    }

    /// Random weights for a list of (name, shape): uniform ±1/√fan_in for matrices (fan-in =
    /// first dimension), zeros for biases and betas, ones for gammas.
    pub fn random(shapes: &[(String, Vec<usize>)], rng: &mut xrmbt_core::Rng) -> Self {
        let mut w = Weights::default();
        for (name, shape) in shapes {
            let n: usize = shape.iter().product();
            let values = if name.ends_with(".gamma") {
                vec![1.0; n]
            } else if name.ends_with(".bias") || name.ends_with(".beta") {
                (0..n).map(|_| rng.range(-0.05, 0.05)).collect()
            } else {
                let bound = 1.0 / (shape[0] as f32).sqrt();
                (0..n).map(|_| rng.range(-bound, bound)).collect()
            };
            w.insert(name, shape.clone(), values);
        }
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn safetensors_round_trip_and_errors() {
        let mut w = Weights::default();
        w.insert("a.weight", vec![2, 3], vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        w.insert("a.bias", vec![3], vec![0.5, -0.5, 0.0]);
        let bytes = w.to_safetensors().unwrap();
        let back = Weights::from_safetensors(&bytes).unwrap();
        assert_eq!(back, w);
        assert_eq!(back.get("a.bias", &[3]).unwrap(), vec![0.5, -0.5, 0.0]);
        assert!(matches!(
            back.get("a.bias", &[4]),
            Err(WeightsError::Shape { .. })
        ));
        assert!(matches!(back.get("b", &[1]), Err(WeightsError::Missing(_))));
        assert!(matches!(
            Weights::from_safetensors(b"nonsense"),
            Err(WeightsError::Format(_))
        ));
        let mut bad = Weights::default();
        bad.insert("x", vec![1], vec![f32::NAN]);
        let bytes = bad.to_safetensors().unwrap();
        assert!(matches!(
            Weights::from_safetensors(&bytes),
            Err(WeightsError::NonFinite(_))
        ));
    }
}
