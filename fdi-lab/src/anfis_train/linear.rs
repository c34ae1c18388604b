//! The affine least-squares baseline.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use fdi::anfis::{AnfisError, Normalizer};

use super::Dataset;

/// The affine least-squares fit y ≈ w·x + b of the same inputs: the baseline an ANFIS has to
/// beat (it has the affine fit among its solutions: every rule's consequent equal).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct LinearFit {
    pub weights: Vec<f64>,
    pub bias: f64,
}

impl LinearFit {
    /// Minimum-norm least squares by SVD of [x 1] with the inputs z-scored first (columns of
    /// very different scale, as τ in N·m and q̇ differences, would otherwise lose digits); a
    /// constant input gets weight 0.
    pub fn fit(data: &Dataset) -> Result<Self, AnfisError> {
        let n = data.n_inputs();
        let norm = Normalizer::fit(data.inputs(), n);
        let a = DMatrix::from_fn(data.len(), n + 1, |i, j| {
            let x = &data.inputs()[i * n..(i + 1) * n];
            if j < n {
                norm.apply_one(j, x[j])
            } else {
                1.0
            }
        });
        let y = DVector::from_column_slice(data.targets());
        let theta = a
            .svd(true, true)
            .solve(&y, 1e-12)
            .map_err(|_| AnfisError::Singular)?;
        let weights: Vec<f64> = (0..n).map(|j| theta[j] / norm.std[j]).collect();
        let bias = theta[n]
            - weights
                .iter()
                .zip(&norm.mean)
                .map(|(w, m)| w * m)
                .sum::<f64>();
        if !(bias.is_finite() && weights.iter().all(|w| w.is_finite())) {
            return Err(AnfisError::NonFiniteOutput);
        }
        Ok(Self { weights, bias })
    }

    pub fn predict(&self, x: &[f64]) -> f64 {
        self.bias + self.weights.iter().zip(x).map(|(w, v)| w * v).sum::<f64>()
    }

    pub fn rmse(&self, data: &Dataset) -> Result<f64, AnfisError> {
        if data.n_inputs() != self.weights.len() {
            return Err(AnfisError::InputCount {
                expected: self.weights.len(),
                found: data.n_inputs(),
            });
        }
        let sse: f64 = data
            .rows()
            .map(|(x, y)| (y - self.predict(x)).powi(2))
            .sum();
        Ok((sse / data.len() as f64).sqrt())
    }
}
