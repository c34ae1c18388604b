//! The trained model and its allocation-free inference.

use serde::{Deserialize, Serialize};

use super::mf::Bell;
use super::norm::Normalizer;
use super::AnfisError;

/// Largest number of inputs supported (stack arrays in `predict`).
pub const MAX_INPUTS: usize = 8;
/// Largest number of membership functions per input supported.
pub const MAX_MFS: usize = 4;

/// First-order Sugeno FIS with a grid partition.
///
/// * `mfs[j]` are the membership functions of input `j`, defined on the
///   normalized input `z_j = normalizer.apply_one(j, x_j)`.
/// * Rules enumerate every combination of one MF per input, the LAST input
///   varying fastest (MATLAB `genfis1` order): rule `r` has MF index
///   `idx_j(r)` with `r = Σ_j idx_j · Π_{l>j} |mfs[l]|`.
/// * `consequents[r·(n+1) .. (r+1)·(n+1)] = [p_r1, …, p_rn, r_r]`, the rule
///   output being `f_r = p_r · z + r_r` (on normalized inputs).
/// * Output `o = Σ_r w_r f_r / Σ_r w_r` with `w_r = Π_j μ_{j, idx_j(r)}(z_j)`.
///
/// Fields are public so that a model can be built or inspected directly;
/// `validate` checks one that came from outside (e.g. deserialized).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Anfis {
    pub normalizer: Normalizer,
    pub mfs: Vec<Vec<Bell>>,
    pub consequents: Vec<f64>,
}

impl Anfis {
    /// Builds and validates a model.
    pub fn new(
        normalizer: Normalizer,
        mfs: Vec<Vec<Bell>>,
        consequents: Vec<f64>,
    ) -> Result<Self, AnfisError> {
        let model = Self {
            normalizer,
            mfs,
            consequents,
        };
        model.validate()?;
        Ok(model)
    }

    pub fn n_inputs(&self) -> usize {
        self.mfs.len()
    }

    /// Product of the MF counts (saturating, so a corrupt model cannot
    /// overflow; `validate` rejects it).
    pub fn n_rules(&self) -> usize {
        self.mfs
            .iter()
            .try_fold(1usize, |acc, m| acc.checked_mul(m.len()))
            .unwrap_or(usize::MAX)
    }

    /// Number of premise parameters (3 per MF), the length of the gradient.
    pub fn n_premise_params(&self) -> usize {
        3 * self.mfs.iter().map(Vec::len).sum::<usize>()
    }

    /// Sizes consistent and within `MAX_INPUTS`/`MAX_MFS`, every value
    /// finite, every `a > 0`, every std > 0.
    pub fn validate(&self) -> Result<(), AnfisError> {
        let n = self.mfs.len();
        if n == 0 {
            return Err(AnfisError::NoInputs);
        }
        if n > MAX_INPUTS {
            return Err(AnfisError::TooManyInputs {
                n_inputs: n,
                max: MAX_INPUTS,
            });
        }
        if self.normalizer.mean.len() != n || self.normalizer.std.len() != n {
            return Err(AnfisError::InvalidModel(format!(
                "normalizer has {}/{} entries for {n} inputs",
                self.normalizer.mean.len(),
                self.normalizer.std.len()
            )));
        }
        if !self.normalizer.is_valid() {
            return Err(AnfisError::InvalidModel(
                "normalizer has a non-finite mean or a non-positive std".into(),
            ));
        }
        for (j, mfs) in self.mfs.iter().enumerate() {
            if mfs.is_empty() || mfs.len() > MAX_MFS {
                return Err(AnfisError::InvalidModel(format!(
                    "input {j} has {} membership functions (1..={MAX_MFS} supported)",
                    mfs.len()
                )));
            }
            if let Some(k) = mfs.iter().position(|mf| !mf.is_valid()) {
                return Err(AnfisError::InvalidModel(format!(
                    "input {j} MF {k} is not finite or has a <= 0: {:?}",
                    mfs[k]
                )));
            }
        }
        let expected = self.n_rules() * (n + 1);
        if self.consequents.len() != expected {
            return Err(AnfisError::InvalidModel(format!(
                "{} consequents, expected {} rules x {} = {expected}",
                self.consequents.len(),
                self.n_rules(),
                n + 1
            )));
        }
        if let Some(i) = self.consequents.iter().position(|c| !c.is_finite()) {
            return Err(AnfisError::InvalidModel(format!(
                "consequent {i} is not finite"
            )));
        }
        Ok(())
    }

    /// Model output for raw inputs `x`. Never allocates and never panics:
    /// returns NaN when `x.len() != n_inputs()`, when the model's sizes are
    /// inconsistent, when an input is not finite or when no rule fires (Σw
    /// underflows to 0 far outside the training range). Use `try_predict` to
    /// learn which.
    #[inline]
    pub fn predict(&self, x: &[f64]) -> f64 {
        match self.sums(x) {
            Some((swf, sw)) if sw > 0.0 => swf / sw,
            _ => f64::NAN,
        }
    }

    /// Like `predict`, but says why there is no finite output.
    pub fn try_predict(&self, x: &[f64]) -> Result<f64, AnfisError> {
        if x.len() != self.n_inputs() {
            return Err(AnfisError::InputCount {
                expected: self.n_inputs(),
                found: x.len(),
            });
        }
        if let Some(col) = x.iter().position(|v| !v.is_finite()) {
            return Err(AnfisError::NonFiniteInput { row: 0, col });
        }
        let (swf, sw) = match self.sums(x) {
            Some(s) => s,
            None => {
                self.validate()?;
                return Err(AnfisError::InvalidModel("inconsistent sizes".into()));
            }
        };
        if !(sw > 0.0 && sw.is_finite()) {
            return Err(AnfisError::NoRuleFired);
        }
        let out = swf / sw;
        if out.is_finite() {
            Ok(out)
        } else {
            Err(AnfisError::NonFiniteOutput)
        }
    }

    /// Predicts every row of a row-major `rows × n_inputs` buffer into `out`
    /// (NaN for rows without a finite output, as `predict`).
    pub fn predict_batch(&self, inputs: &[f64], out: &mut [f64]) -> Result<(), AnfisError> {
        let n = self.n_inputs();
        if n == 0 {
            return Err(AnfisError::NoInputs);
        }
        if inputs.len() != n * out.len() {
            return Err(AnfisError::FlatLength {
                len: inputs.len(),
                n_inputs: n,
                targets: out.len(),
            });
        }
        for (o, row) in out.iter_mut().zip(inputs.chunks_exact(n)) {
            *o = self.predict(row);
        }
        Ok(())
    }

    /// (Σ w_r f_r, Σ w_r), or None if the sizes are inconsistent.
    ///
    /// Σ_r w_r f_r = Σ_a z̃_a v_a with v = Σ_r w_r θ_r (z̃ = [z, 1]): one
    /// short axpy per rule into n+1 accumulators instead of a dot product
    /// per rule. Rules are visited in storage order, grouped by the digits
    /// of all but the last input (mixed-radix counter, last input fastest);
    /// `prefix[j]` caches Π_{l<j} μ_l so that advancing the counter only
    /// recomputes the products from the digit that changed. On a full grid
    /// Σ_r w_r = Π_j Σ_k μ_jk.
    #[inline]
    fn sums(&self, x: &[f64]) -> Option<(f64, f64)> {
        let n = self.mfs.len();
        let norm = &self.normalizer;
        if n == 0 || n > MAX_INPUTS || x.len() != n || norm.mean.len() != n || norm.std.len() != n {
            return None;
        }
        let mut counts = [0usize; MAX_INPUTS];
        let mut z = [0.0f64; MAX_INPUTS];
        let mut mu = [[0.0f64; MAX_MFS]; MAX_INPUTS];
        let mut rules = 1usize;
        let mut sw = 1.0;
        for j in 0..n {
            let mfs = &self.mfs[j];
            let m = mfs.len();
            if m == 0 || m > MAX_MFS {
                return None;
            }
            counts[j] = m;
            rules *= m;
            let zj = (x[j] - norm.mean[j]) / norm.std[j];
            z[j] = zj;
            let mut s = 0.0;
            for (slot, mf) in mu[j].iter_mut().zip(mfs) {
                *slot = mf.eval(zj);
                s += *slot;
            }
            sw *= s;
        }
        let stride = n + 1;
        if self.consequents.len() != rules * stride {
            return None;
        }
        let last = n - 1;
        let mu_last = &mu[last][..counts[last]];
        let mut v = [0.0f64; MAX_INPUTS + 1];
        let v = &mut v[..stride];
        let mut idx = [0usize; MAX_INPUTS];
        let mut prefix = [1.0f64; MAX_INPUTS + 1];
        for j in 0..last {
            prefix[j + 1] = prefix[j] * mu[j][0];
        }
        for group in self.consequents.chunks_exact(stride * mu_last.len()) {
            let base = prefix[last];
            for (coeff, &m) in group.chunks_exact(stride).zip(mu_last) {
                let w = base * m;
                for (va, &c) in v.iter_mut().zip(coeff) {
                    *va += w * c;
                }
            }
            let mut j = last;
            while j > 0 {
                j -= 1;
                idx[j] += 1;
                if idx[j] < counts[j] {
                    break;
                }
                idx[j] = 0;
            }
            for l in j..last {
                prefix[l + 1] = prefix[l] * mu[l][idx[l]];
            }
        }
        let swf = v[..n]
            .iter()
            .zip(&z[..n])
            .fold(v[n], |acc, (va, zj)| acc + va * zj);
        Some((swf, sw))
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    // Counts heap allocations of the current thread only, so tests running
    // in parallel do not disturb each other.
    struct CountingAlloc;
    thread_local! {
        static ALLOCS: Cell<usize> = const { Cell::new(0) };
    }
    unsafe impl GlobalAlloc for CountingAlloc {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
            unsafe { System.alloc(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            unsafe { System.dealloc(ptr, layout) }
        }
    }
    #[global_allocator]
    static GLOBAL: CountingAlloc = CountingAlloc;

    fn bell_by_hand(x: f64, a: f64, b: f64, c: f64) -> f64 {
        1.0 / (1.0 + ((x - c) / a).abs().powf(2.0 * b))
    }

    /// Two inputs, two MFs each, given consequents; identity normalizer.
    pub(crate) fn tiny_model() -> Anfis {
        Anfis::new(
            Normalizer::identity(2),
            vec![
                vec![Bell::new(1.0, 2.0, 0.0), Bell::new(1.0, 2.0, 2.0)],
                vec![Bell::new(2.0, 1.0, -1.0), Bell::new(2.0, 1.0, 1.0)],
            ],
            vec![
                1.0, 0.0, 0.0, // rule (A1, B1): f = x1
                0.0, 1.0, 0.0, // rule (A1, B2): f = x2
                0.0, 0.0, 5.0, // rule (A2, B1): f = 5
                1.0, 1.0, -1.0, // rule (A2, B2): f = x1 + x2 − 1
            ],
        )
        .unwrap()
    }

    #[test]
    fn hand_computed_two_input_model() {
        let model = tiny_model();
        assert_eq!(model.n_inputs(), 2);
        assert_eq!(model.n_rules(), 4);
        // x = (1, 0): μ_A1 = μ_A2 = 1/(1+1) = 1/2 (|t| = 1 for both);
        // μ_B1 = 1/(1 + (1/2)²) = 4/5, μ_B2 = 4/5 too.
        // w = [2/5, 2/5, 2/5, 2/5], f = [1, 0, 5, 0] → o = 6/4 = 1.5.
        assert!((model.predict(&[1.0, 0.0]) - 1.5).abs() < 1e-15);

        // x = (0.5, 1): μ_A1 = 1/(1+0.5⁴) = 16/17, μ_A2 = 1/(1+1.5⁴) = 16/97,
        // μ_B1 = 1/(1+1²) = 1/2, μ_B2 = 1/(1+0) = 1.
        // f = [0.5, 1, 5, 0.5].
        let (a1, a2, b1, b2) = (16.0 / 17.0, 16.0 / 97.0, 0.5, 1.0);
        let w = [a1 * b1, a1 * b2, a2 * b1, a2 * b2];
        let f = [0.5, 1.0, 5.0, 0.5];
        let expected = w.iter().zip(&f).map(|(w, f)| w * f).sum::<f64>() / w.iter().sum::<f64>();
        assert!((a1 - bell_by_hand(0.5, 1.0, 2.0, 0.0)).abs() < 1e-15);
        assert!((b1 - bell_by_hand(1.0, 2.0, 1.0, -1.0)).abs() < 1e-15);
        let got = model.predict(&[0.5, 1.0]);
        assert!((got - expected).abs() < 1e-14, "{got} vs {expected}");
        assert_eq!(model.try_predict(&[0.5, 1.0]), Ok(got));
    }

    #[test]
    fn normalizer_is_applied_to_raw_inputs() {
        let mut model = tiny_model();
        let plain = model.predict(&[0.5, 1.0]);
        model.normalizer = Normalizer {
            mean: vec![10.0, -3.0],
            std: vec![2.0, 4.0],
        };
        // Raw (11, 1) normalizes to (0.5, 1).
        assert_eq!(model.predict(&[11.0, 1.0]), plain);
    }

    #[test]
    fn rule_order_last_input_fastest() {
        // Three inputs with 2, 3, 2 MFs; each rule's consequent is its index.
        // Far from every centre but one per input, exactly one rule dominates.
        let mfs = vec![
            vec![Bell::new(0.1, 4.0, 0.0), Bell::new(0.1, 4.0, 10.0)],
            vec![
                Bell::new(0.1, 4.0, 0.0),
                Bell::new(0.1, 4.0, 10.0),
                Bell::new(0.1, 4.0, 20.0),
            ],
            vec![Bell::new(0.1, 4.0, 0.0), Bell::new(0.1, 4.0, 10.0)],
        ];
        let mut cons = vec![0.0; 12 * 4];
        for r in 0..12 {
            cons[r * 4 + 3] = r as f64;
        }
        let model = Anfis::new(Normalizer::identity(3), mfs, cons).unwrap();
        for i in 0..2 {
            for k in 0..3 {
                for l in 0..2 {
                    let x = [10.0 * i as f64, 10.0 * k as f64, 10.0 * l as f64];
                    let r = (i * 3 + k) * 2 + l;
                    assert!((model.predict(&x) - r as f64).abs() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn predict_does_not_allocate() {
        let n = 6;
        let mfs = vec![vec![Bell::new(1.0, 2.0, -1.0), Bell::new(1.0, 2.0, 1.0)]; n];
        let cons: Vec<f64> = (0..64 * 7).map(|i| (i as f64 * 0.37).sin()).collect();
        let model = Anfis::new(Normalizer::identity(n), mfs, cons).unwrap();
        let x = [0.1, -0.2, 0.3, 0.4, -0.5, 0.6];
        let before = ALLOCS.with(Cell::get);
        let mut acc = 0.0;
        for _ in 0..100 {
            acc += model.predict(std::hint::black_box(&x));
        }
        let after = ALLOCS.with(Cell::get);
        assert!(acc.is_finite());
        assert_eq!(after - before, 0, "predict allocated");
        // The counter itself works.
        let v = std::hint::black_box(vec![1u8; 3]);
        assert!(ALLOCS.with(Cell::get) > after && v.len() == 3);
    }

    #[test]
    fn bad_inputs_and_corrupt_models_do_not_panic() {
        let model = tiny_model();
        assert!(model.predict(&[1.0]).is_nan());
        assert!(model.predict(&[1.0, f64::NAN]).is_nan());
        assert_eq!(
            model.try_predict(&[1.0]),
            Err(AnfisError::InputCount {
                expected: 2,
                found: 1
            })
        );
        assert_eq!(
            model.try_predict(&[f64::INFINITY, 0.0]),
            Err(AnfisError::NonFiniteInput { row: 0, col: 0 })
        );
        // Far outside every MF: Σw underflows.
        let narrow = Anfis::new(
            Normalizer::identity(1),
            vec![vec![Bell::new(1e-3, 50.0, 0.0), Bell::new(1e-3, 50.0, 1.0)]],
            vec![1.0, 0.0, 2.0, 0.0],
        )
        .unwrap();
        assert!(narrow.predict(&[1e3]).is_nan());
        assert_eq!(narrow.try_predict(&[1e3]), Err(AnfisError::NoRuleFired));

        let mut bad = model.clone();
        bad.consequents.pop();
        assert!(bad.predict(&[1.0, 0.0]).is_nan());
        assert!(matches!(bad.validate(), Err(AnfisError::InvalidModel(_))));
        assert!(matches!(
            bad.try_predict(&[1.0, 0.0]),
            Err(AnfisError::InvalidModel(_))
        ));
        let mut bad = model.clone();
        bad.mfs[1][0].a = 0.0;
        assert!(matches!(bad.validate(), Err(AnfisError::InvalidModel(_))));
        let mut bad = model.clone();
        bad.consequents[3] = f64::NAN;
        assert!(matches!(bad.validate(), Err(AnfisError::InvalidModel(_))));
        let mut bad = model.clone();
        bad.mfs[0].extend([Bell::new(1.0, 2.0, 0.0); 4]);
        assert!(bad.predict(&[1.0, 0.0]).is_nan());
        assert!(bad.validate().is_err());
        let bad = Anfis {
            normalizer: Normalizer::identity(9),
            mfs: vec![vec![Bell::new(1.0, 2.0, 0.0)]; 9],
            consequents: vec![0.0; 10],
        };
        assert!(bad.predict(&[0.0; 9]).is_nan());
        assert_eq!(
            bad.validate(),
            Err(AnfisError::TooManyInputs {
                n_inputs: 9,
                max: MAX_INPUTS
            })
        );
        let mut out = [0.0; 2];
        assert!(model.predict_batch(&[0.0; 3], &mut out).is_err());
        model
            .predict_batch(&[1.0, 0.0, 1.0, 0.0], &mut out)
            .unwrap();
        assert!(out.iter().all(|o| (o - 1.5).abs() < 1e-15));
    }

    #[test]
    fn bincode_round_trip() {
        let model = tiny_model();
        let cfg = bincode::config::standard();
        let bytes = bincode::serde::encode_to_vec(&model, cfg).unwrap();
        let (back, _): (Anfis, usize) = bincode::serde::decode_from_slice(&bytes, cfg).unwrap();
        assert_eq!(back, model);
        assert!(back.validate().is_ok());
    }

    #[test]
    fn the_largest_supported_sizes_are_accepted() {
        // MAX_INPUTS inputs of 2 MFs, and one input of MAX_MFS MFs.
        let wide = Anfis::new(
            Normalizer::identity(MAX_INPUTS),
            vec![vec![Bell::new(1.0, 2.0, -1.0), Bell::new(1.0, 2.0, 1.0)]; MAX_INPUTS],
            vec![0.5; (1 << MAX_INPUTS) * (MAX_INPUTS + 1)],
        )
        .unwrap();
        assert_eq!(wide.n_rules(), 1 << MAX_INPUTS);
        assert_eq!(wide.n_premise_params(), 3 * 2 * MAX_INPUTS);
        // Every rule's output is 0.5·(Σz + 1): at z = 0 that is 0.5.
        assert!((wide.predict(&[0.0; MAX_INPUTS]) - 0.5).abs() < 1e-12);
        let deep = Anfis::new(
            Normalizer::identity(1),
            (0..1)
                .map(|_| {
                    (0..MAX_MFS)
                        .map(|k| Bell::new(1.0, 2.0, k as f64))
                        .collect()
                })
                .collect(),
            (0..MAX_MFS).flat_map(|k| [0.0, k as f64]).collect(),
        )
        .unwrap();
        // x = 1: μ = 1/2, 1, 1/2, 1/17 for the MFs centred at 0..3, whose rules output 0..3.
        let y = deep.predict(&[1.0]);
        assert!((y - 37.0 / 35.0).abs() < 1e-14, "{y}");
        assert_eq!(tiny_model().n_premise_params(), 12);
    }

    #[test]
    fn corrupt_sizes_give_nan_not_a_panic() {
        let model = tiny_model();
        let mut short_mean = model.clone();
        short_mean.normalizer.mean.pop();
        let mut short_std = model.clone();
        short_std.normalizer.std.pop();
        for bad in [&short_mean, &short_std] {
            assert!(bad.predict(&[1.0, 0.0]).is_nan());
            // The error names the length mismatch, not a bad value.
            let e = bad.validate().unwrap_err().to_string();
            assert!(e.contains("entries for 2 inputs"), "{e}");
        }
        // An input without membership functions (so no rules, no consequents).
        let mut no_mfs = model.clone();
        no_mfs.mfs[1].clear();
        no_mfs.consequents.clear();
        assert!(no_mfs.predict(&[1.0, 0.0]).is_nan());
        assert!(matches!(
            no_mfs.validate(),
            Err(AnfisError::InvalidModel(_))
        ));
        // No inputs at all, with a lone consequent.
        let empty = Anfis {
            normalizer: Normalizer::identity(0),
            mfs: vec![],
            consequents: vec![1.0],
        };
        assert!(empty.predict(&[]).is_nan());
        assert_eq!(empty.validate(), Err(AnfisError::NoInputs));
        let mut out = [0.0; 1];
        assert_eq!(
            empty.predict_batch(&[], &mut out),
            Err(AnfisError::NoInputs)
        );
    }

    #[test]
    fn batches_of_any_length_and_an_overflowing_output() {
        let model = tiny_model();
        let rows = [1.0, 0.0, 0.5, 1.0, 1.0, 0.0];
        let mut out = [0.0; 3];
        model.predict_batch(&rows, &mut out).unwrap();
        assert_eq!(out[0], model.predict(&[1.0, 0.0]));
        assert_eq!(out[1], model.predict(&[0.5, 1.0]));
        assert_eq!(out[2], out[0]);
        assert_eq!(
            model.predict_batch(&rows[..5], &mut out),
            Err(AnfisError::FlatLength {
                len: 5,
                n_inputs: 2,
                targets: 3
            })
        );
        // Finite weights and consequents can still overflow the weighted sum.
        let mut huge = model.clone();
        huge.consequents.iter_mut().for_each(|c| *c = 1e308);
        assert_eq!(
            huge.try_predict(&[10.0, 10.0]),
            Err(AnfisError::NonFiniteOutput)
        );
    }
}
