//! The affine least-squares baseline, the ANFIS that is exactly it, and the choice between that
//! one and a trained ANFIS on checking data.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use fdi::anfis::{Anfis, AnfisError, Normalizer};

use super::{check_inputs, rmse, Dataset};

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

    /// One rule's consequent [p_1 … p_n, r] of the same affine function on `model`'s
    /// normalized inputs z = (x − mean)/std: p_j = w_j·std_j, r = b + Σ w_j·mean_j. Repeated
    /// for every rule of `model`, so that `model` with these consequents is this fit
    /// (o = Σ w̄_r f_r = f when every f_r = f, since Σ w̄_r = 1).
    pub fn as_consequents(&self, model: &Anfis) -> Result<Vec<f64>, AnfisError> {
        let n = model.n_inputs();
        if n != self.weights.len() {
            return Err(AnfisError::InputCount {
                expected: n,
                found: self.weights.len(),
            });
        }
        let norm = &model.normalizer;
        let mut rule: Vec<f64> = self
            .weights
            .iter()
            .zip(&norm.std)
            .map(|(w, s)| w * s)
            .collect();
        rule.push(
            self.bias
                + self
                    .weights
                    .iter()
                    .zip(&norm.mean)
                    .map(|(w, m)| w * m)
                    .sum::<f64>(),
        );
        Ok(rule.repeat(model.n_rules()))
    }

    /// `like` (its normalizer and MFs) with every rule's consequent this fit: the linear fit
    /// written as an ANFIS, equal to [`LinearFit::predict`] to rounding wherever a rule fires.
    pub fn as_anfis(&self, like: &Anfis) -> Result<Anfis, AnfisError> {
        let consequents = self.as_consequents(like)?;
        Anfis::new(like.normalizer.clone(), like.mfs.clone(), consequents)
    }
}

/// The checking RMSE of a trained ANFIS and of the linear fit written as an ANFIS.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Verdict {
    pub anfis_rmse: f64,
    pub linear_rmse: f64,
    /// The linear fit checks better (or the ANFIS has no finite checking RMSE): it is the
    /// model to use.
    pub linear_chosen: bool,
}

/// The model to use of `model` and `linear.as_anfis(model)`: the one of lower RMSE on `check`,
/// the ANFIS on a tie. So the model returned never checks worse than the linear fit, which an
/// ANFIS trained on other rows can (its extra freedom fits the training rows' noise and
/// extrapolates between them).
pub fn against_linear(
    model: &Anfis,
    linear: &LinearFit,
    check: &Dataset,
) -> Result<(Anfis, Verdict), AnfisError> {
    check_inputs(model, check)?;
    let flat = linear.as_anfis(model)?;
    let anfis_rmse = rmse(model, check)?;
    let linear_rmse = rmse(&flat, check)?;
    let linear_chosen = linear_rmse < anfis_rmse || anfis_rmse.is_nan();
    let verdict = Verdict {
        anfis_rmse,
        linear_rmse,
        linear_chosen,
    };
    Ok((if linear_chosen { flat } else { model.clone() }, verdict))
}
