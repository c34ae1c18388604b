//! Per-input z-score normalizer, stored inside the model so that callers
//! always pass raw inputs.

use serde::{Deserialize, Serialize};

/// A standard deviation below `STD_FLOOR_REL · max(|mean|, 1)` is treated as
/// a constant input.
pub const STD_FLOOR_REL: f64 = 1e-12;

/// z = (x − mean) / std, per input.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Normalizer {
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
}

impl Normalizer {
    /// Leaves inputs unchanged.
    pub fn identity(n_inputs: usize) -> Self {
        Self {
            mean: vec![0.0; n_inputs],
            std: vec![1.0; n_inputs],
        }
    }

    /// Fits mean and sample standard deviation of each column of a row-major
    /// `rows × n_inputs` buffer (assumed finite and non-empty; `Dataset`
    /// guarantees it).
    ///
    /// A (near-)constant column gets std = 1 rather than a tiny floor: a
    /// floor of, say, 1e-12 would turn any later deviation of that input into
    /// a z-score of 1e12 and swamp every membership function.
    pub fn fit(inputs: &[f64], n_inputs: usize) -> Self {
        let rows = inputs.len().checked_div(n_inputs).unwrap_or(0);
        let mut mean = vec![0.0; n_inputs];
        let mut std = vec![1.0; n_inputs];
        if rows == 0 {
            return Self { mean, std };
        }
        for row in inputs.chunks_exact(n_inputs) {
            for (m, &x) in mean.iter_mut().zip(row) {
                *m += x;
            }
        }
        for m in &mut mean {
            *m /= rows as f64;
        }
        // Two-pass variance: no cancellation for inputs with a large offset.
        let mut var = vec![0.0; n_inputs];
        for row in inputs.chunks_exact(n_inputs) {
            for ((v, &x), &m) in var.iter_mut().zip(row).zip(&mean) {
                *v += (x - m) * (x - m);
            }
        }
        let dof = if rows > 1 { rows - 1 } else { 1 } as f64;
        for ((s, &v), &m) in std.iter_mut().zip(&var).zip(&mean) {
            let sd = (v / dof).sqrt();
            *s = if sd > STD_FLOOR_REL * m.abs().max(1.0) {
                sd
            } else {
                1.0
            };
        }
        Self { mean, std }
    }

    pub fn n_inputs(&self) -> usize {
        self.mean.len()
    }

    #[inline]
    pub fn apply_one(&self, j: usize, x: f64) -> f64 {
        (x - self.mean[j]) / self.std[j]
    }

    /// Writes the normalized `x` into `out[..x.len()]`.
    #[inline]
    pub fn apply(&self, x: &[f64], out: &mut [f64]) {
        for (((o, &xi), &m), &s) in out.iter_mut().zip(x).zip(&self.mean).zip(&self.std) {
            *o = (xi - m) / s;
        }
    }

    /// Equal lengths, finite values, std > 0.
    pub fn is_valid(&self) -> bool {
        self.mean.len() == self.std.len()
            && self.mean.iter().all(|m| m.is_finite())
            && self.std.iter().all(|s| s.is_finite() && *s > 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zscore_and_constant_column() {
        // Column 0: 1, 2, 3 (mean 2, sample std 1); column 1 constant 5.
        let data = [1.0, 5.0, 2.0, 5.0, 3.0, 5.0];
        let n = Normalizer::fit(&data, 2);
        assert_eq!(n.mean, vec![2.0, 5.0]);
        assert!((n.std[0] - 1.0).abs() < 1e-15);
        assert_eq!(n.std[1], 1.0);
        let mut z = [0.0; 2];
        n.apply(&[3.0, 7.0], &mut z);
        assert!((z[0] - 1.0).abs() < 1e-15);
        assert_eq!(z[1], 2.0);
        assert!(n.is_valid());
        assert!(!Normalizer {
            mean: vec![0.0],
            std: vec![0.0]
        }
        .is_valid());
    }

    #[test]
    fn zscore_with_a_large_offset_and_a_non_unit_spread() {
        // Column 0: mean 1e6, sample std 0.5; column 1: constant at 1e8 + 0.1, whose mean
        // rounds off by ~1e-8 — the relative floor must still call it constant.
        let c = 1e8 + 0.1;
        let data = [1e6 - 0.5, c, 1e6, c, 1e6 + 0.5, c];
        let n = Normalizer::fit(&data, 2);
        assert_eq!(n.n_inputs(), 2);
        assert_eq!(n.mean[0], 1e6);
        assert!((n.std[0] - 0.5).abs() < 1e-12, "{}", n.std[0]);
        assert_eq!(n.std[1], 1.0);
        let mut z = [0.0; 2];
        n.apply(&[1e6 + 1.0, c], &mut z);
        assert!((z[0] - 2.0).abs() < 1e-9, "{}", z[0]);
        assert!(z[1].abs() < 1e-6);
        assert!((n.apply_one(0, 1e6 - 0.25) + 0.5).abs() < 1e-9);
        // One row: no spread to measure, so every std is 1.
        let one = Normalizer::fit(&[4.0, -2.0], 2);
        assert_eq!((one.mean, one.std), (vec![4.0, -2.0], vec![1.0; 2]));
        // No rows: the identity.
        assert_eq!(Normalizer::fit(&[], 2), Normalizer::identity(2));
    }

    #[test]
    fn validity_needs_matching_lengths_finite_means_and_positive_finite_stds() {
        let ok = Normalizer::identity(2);
        assert!(ok.is_valid());
        let bad = [
            Normalizer {
                mean: vec![0.0; 2],
                std: vec![1.0; 3],
            },
            Normalizer {
                mean: vec![f64::NAN, 0.0],
                std: vec![1.0; 2],
            },
            Normalizer {
                mean: vec![0.0; 2],
                std: vec![1.0, f64::INFINITY],
            },
            Normalizer {
                mean: vec![0.0; 2],
                std: vec![1.0, -1.0],
            },
        ];
        for n in bad {
            assert!(!n.is_valid(), "{n:?}");
        }
    }
}
