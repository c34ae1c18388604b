//! Validated training data and the RMSE of a model on it.

use fdi::anfis::{Anfis, AnfisError};

use super::check_inputs;

/// Validated training data: row-major inputs, one target per row, all finite.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    inputs: Vec<f64>,
    n_inputs: usize,
    targets: Vec<f64>,
}

impl Dataset {
    /// From a row-major `targets.len() × n_inputs` buffer.
    pub fn new(inputs: Vec<f64>, n_inputs: usize, targets: Vec<f64>) -> Result<Self, AnfisError> {
        if targets.is_empty() {
            return Err(AnfisError::EmptyData);
        }
        if n_inputs == 0 {
            return Err(AnfisError::NoInputs);
        }
        if targets.len().checked_mul(n_inputs) != Some(inputs.len()) {
            return Err(AnfisError::FlatLength {
                len: inputs.len(),
                n_inputs,
                targets: targets.len(),
            });
        }
        if let Some(i) = inputs.iter().position(|v| !v.is_finite()) {
            return Err(AnfisError::NonFiniteInput {
                row: i / n_inputs,
                col: i % n_inputs,
            });
        }
        if let Some(row) = targets.iter().position(|v| !v.is_finite()) {
            return Err(AnfisError::NonFiniteTarget { row });
        }
        Ok(Self {
            inputs,
            n_inputs,
            targets,
        })
    }

    /// From one slice per row (`Vec<Vec<f64>>`, `Vec<[f64; N]>`, …); the first
    /// row fixes the number of inputs.
    pub fn from_rows<R: AsRef<[f64]>>(rows: &[R], targets: &[f64]) -> Result<Self, AnfisError> {
        let Some(first) = rows.first() else {
            return Err(AnfisError::EmptyData);
        };
        let n = first.as_ref().len();
        if rows.len() != targets.len() {
            return Err(AnfisError::TargetCount {
                rows: rows.len(),
                targets: targets.len(),
            });
        }
        let mut flat = Vec::with_capacity(rows.len() * n);
        for (row, r) in rows.iter().enumerate() {
            let r = r.as_ref();
            if r.len() != n {
                return Err(AnfisError::RowLength {
                    row,
                    expected: n,
                    found: r.len(),
                });
            }
            flat.extend_from_slice(r);
        }
        Self::new(flat, n, targets.to_vec())
    }

    pub fn len(&self) -> usize {
        self.targets.len()
    }

    /// Always false (an empty data set is refused); for clippy's sake.
    pub fn is_empty(&self) -> bool {
        self.targets.is_empty()
    }

    pub fn n_inputs(&self) -> usize {
        self.n_inputs
    }

    /// Inputs of row `i`, None past the end.
    pub fn row(&self, i: usize) -> Option<&[f64]> {
        self.inputs.chunks_exact(self.n_inputs).nth(i)
    }

    pub fn inputs(&self) -> &[f64] {
        &self.inputs
    }

    pub fn targets(&self) -> &[f64] {
        &self.targets
    }

    pub(super) fn rows(&self) -> impl Iterator<Item = (&[f64], f64)> {
        self.inputs
            .chunks_exact(self.n_inputs)
            .zip(self.targets.iter().copied())
    }
}

/// Root-mean-square error of `model` on `data`.
pub fn rmse(model: &Anfis, data: &Dataset) -> Result<f64, AnfisError> {
    check_inputs(model, data)?;
    let mut sse = 0.0;
    for (x, y) in data.rows() {
        let e = y - model.predict(x);
        sse += e * e;
    }
    Ok((sse / data.len() as f64).sqrt())
}
