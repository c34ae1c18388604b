//! Jang's hybrid learning (MATLAB `anfis` semantics), one epoch being:
//!
//! 1. forward pass with the current premises, collecting the regressors of
//!    the consequents; least-squares estimate of all consequents;
//! 2. training error (RMSE) with the new consequents: this is the epoch's
//!    error, and the model with the lowest one is returned;
//! 3. premise step along the normalized gradient of E = Σ (y − o)², then the
//!    step-size update from the error history.

use nalgebra::{Cholesky, DMatrix, DMatrixView, DVector, DVectorView};
use serde::{Deserialize, Serialize};

use fdi::anfis::{Anfis, AnfisError, Bell, BellGrad, Normalizer, MAX_INPUTS, MAX_MFS};

/// Maximum number of least-squares unknowns (rules × (inputs + 1)): the
/// normal matrix is P² doubles (8192 → 512 MiB) and its Cholesky P³/3 flops.
pub const MAX_LSE_PARAMS: usize = 8192;

/// Lower bound kept on every MF width `a` after a premise step.
pub const A_FLOOR: f64 = 1e-6;

/// Rows per block in the normal-equation accumulation (see `accumulate`).
const BLOCK_ROWS: usize = 128;
/// Column panel width of the lower-triangular block update.
const PANEL: usize = 64;

/// Training options; the defaults are MATLAB's (`genfis1` with 2 MFs,
/// `anfis` with 10 epochs, step 0.01, rates 0.9 / 1.1, goal 0).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct TrainOptions {
    /// Membership functions per input (2..=MAX_MFS); ignored by `train_from`.
    pub mfs: usize,
    pub epochs: usize,
    /// Initial Euclidean length of the premise step.
    pub initial_step: f64,
    pub step_decrease: f64,
    pub step_increase: f64,
    /// λ of the ridge-regularized normal equations (AᵀA + λI)θ = Aᵀy.
    pub ridge: f64,
    /// Stop as soon as the training RMSE is ≤ this.
    pub error_goal: f64,
    /// Placement of the initial MFs; ignored by `train_from`.
    #[serde(default)]
    pub init: Init,
    /// z-score the inputs inside the model (ours), or work on the raw inputs as MATLAB's
    /// `anfis` does (the initial MFs then sit on the raw ranges, the least squares runs on the
    /// raw regressors and the premise step is taken in raw units); ignored by `train_from`.
    #[serde(default = "yes")]
    pub normalize: bool,
}

fn yes() -> bool {
    true
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self {
            mfs: 2,
            epochs: 10,
            initial_step: 0.01,
            step_decrease: 0.9,
            step_increase: 1.1,
            ridge: 1e-6,
            error_goal: 0.0,
            init: Init::Grid,
            normalize: true,
        }
    }
}

/// Why training stopped.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    Epochs,
    ErrorGoal,
    /// The epoch could not be evaluated (no rule fired, singular system or
    /// non-finite error); the best earlier epoch is returned.
    Diverged {
        epoch: usize,
    },
}

/// Per-epoch history of a training run.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct TrainReport {
    /// Training RMSE of each completed epoch (after its LSE).
    pub epoch_rmse: Vec<f64>,
    /// Check RMSE of each epoch (empty without check data).
    pub check_rmse: Vec<f64>,
    /// Epoch of the returned model (lowest training RMSE).
    pub best_epoch: usize,
    /// Epoch of `best_check_model` (lowest check RMSE), with check data.
    pub best_check_epoch: Option<usize>,
    /// The model of the epoch with the lowest check RMSE.
    pub best_check_model: Option<Anfis>,
    /// Step size in force at each epoch.
    pub step_sizes: Vec<f64>,
    pub stop: StopReason,
}

impl TrainReport {
    /// The epoch of the model to use: the lowest checking error's with check data (MATLAB
    /// `anfis`'s choice), else the lowest training error's.
    pub fn chosen_epoch(&self) -> usize {
        self.best_check_epoch.unwrap_or(self.best_epoch)
    }

    /// That epoch's model, given the model `train` returned (the lowest training error's).
    pub fn chosen_model<'a>(&'a self, trained: &'a Anfis) -> &'a Anfis {
        self.best_check_model.as_ref().unwrap_or(trained)
    }
}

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

    fn rows(&self) -> impl Iterator<Item = (&[f64], f64)> {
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

/// The untrained model of MATLAB `genfis1`: z-score normalizer fitted on
/// `data`, `mfs` bells per input spread over the normalized data range
/// [lo, hi] (a = (hi − lo)/(2(m − 1)), b = 2, centres evenly spaced from lo
/// to hi), consequents 0.
pub fn initial_model(data: &Dataset, mfs: usize) -> Result<Anfis, AnfisError> {
    let n = data.n_inputs();
    check_structure(n, mfs)?;
    let normalizer = Normalizer::fit(&data.inputs, n);
    let mut lo = vec![f64::INFINITY; n];
    let mut hi = vec![f64::NEG_INFINITY; n];
    for (x, _) in data.rows() {
        for j in 0..n {
            let z = normalizer.apply_one(j, x[j]);
            lo[j] = lo[j].min(z);
            hi[j] = hi[j].max(z);
        }
    }
    let mut all = Vec::with_capacity(n);
    for j in 0..n {
        // A constant input normalizes to 0 everywhere; give it a unit range
        // so that a > 0.
        let (l, h) = if hi[j] - lo[j] > 1e-12 {
            (lo[j], hi[j])
        } else {
            (lo[j] - 1.0, lo[j] + 1.0)
        };
        let span = h - l;
        let a = span / (2.0 * (mfs - 1) as f64);
        all.push(
            (0..mfs)
                .map(|k| Bell::new(a, 2.0, l + span * k as f64 / (mfs - 1) as f64))
                .collect(),
        );
    }
    let rules = mfs.pow(n as u32);
    Anfis::new(normalizer, all, vec![0.0; rules * (n + 1)])
}

/// Where the initial membership functions of each input sit.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Init {
    /// MATLAB `genfis1`: centres evenly spaced from the input's minimum to its maximum
    /// ([`initial_model`]).
    #[default]
    Grid,
    /// Centres at the input's quantiles (k + ½)/m, so that each MF covers about the same number
    /// of rows: a skewed input (most rows near 0, a few far out) gets its MFs where the data is.
    Quantile,
    /// Centres by one-dimensional k-means (Lloyd's iterations from the quantile centres) on each
    /// input: the MFs sit at the clusters of the data.
    Kmeans,
}

impl Init {
    pub const ALL: [Init; 3] = [Init::Grid, Init::Quantile, Init::Kmeans];

    pub fn name(self) -> &'static str {
        match self {
            Init::Grid => "grid",
            Init::Quantile => "quantile",
            Init::Kmeans => "kmeans",
        }
    }

    pub fn parse(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|i| i.name() == s)
            .ok_or_else(|| format!("unknown MF initialisation '{s}' (grid, quantile, kmeans)"))
    }
}

/// Lloyd's iterations stop after this many rounds at the latest (1-D k-means on sorted data
/// converges in a few dozen).
const KMEANS_MAX_ITER: usize = 200;

/// The untrained model with the MF centres placed by `init` on the normalized inputs (same
/// normalizer and b = 2 as [`initial_model`]; `Init::Grid` is [`initial_model`] exactly). For
/// quantile and k-means centres c_0 < … < c_{m−1}, the width of MF k is half the mean gap to
/// its neighbours, so that adjacent MFs cross near membership ½ as on the grid.
pub fn initial_model_with(data: &Dataset, mfs: usize, init: Init) -> Result<Anfis, AnfisError> {
    let mut model = initial_model(data, mfs)?;
    if init == Init::Grid {
        return Ok(model);
    }
    let n = data.n_inputs();
    for j in 0..n {
        let mut z: Vec<f64> = data
            .rows()
            .map(|(x, _)| model.normalizer.apply_one(j, x[j]))
            .collect();
        z.sort_by(f64::total_cmp);
        // An input with fewer distinct values than MFs (a switch, a constant) has no m
        // quantiles or clusters worth the name: it keeps the grid.
        let distinct = 1 + z.windows(2).filter(|w| w[1] - w[0] > 1e-9).count();
        if distinct < mfs {
            continue;
        }
        let mut c: Vec<f64> = (0..mfs)
            .map(|k| quantile_sorted(&z, (k as f64 + 0.5) / mfs as f64))
            .collect();
        if init == Init::Kmeans {
            kmeans_1d(&z, &mut c);
        }
        // Coinciding centres would give a zero width.
        if c.windows(2).any(|w| w[1] - w[0] <= 1e-9) {
            continue;
        }
        for (k, mf) in model.mfs[j].iter_mut().enumerate() {
            let left = (k > 0).then(|| c[k] - c[k - 1]);
            let right = (k + 1 < mfs).then(|| c[k + 1] - c[k]);
            let gap = match (left, right) {
                (Some(l), Some(r)) => (l + r) / 2.0,
                (Some(g), None) | (None, Some(g)) => g,
                (None, None) => 1.0,
            };
            *mf = Bell::new(gap / 2.0, 2.0, c[k]);
        }
    }
    model.validate()?;
    Ok(model)
}

/// Linear interpolation between order statistics of sorted, non-empty `z` (p in [0, 1]).
fn quantile_sorted(z: &[f64], p: f64) -> f64 {
    let pos = p * (z.len() - 1) as f64;
    let i = pos.floor() as usize;
    let frac = pos - i as f64;
    match z.get(i + 1) {
        Some(&next) => z[i] + frac * (next - z[i]),
        None => z[i],
    }
}

/// Lloyd's k-means on sorted 1-D data from the sorted centres `c`: each point goes to the
/// nearest centre, which for sorted centres means between the midpoints; an emptied cluster
/// keeps its centre. Deterministic: no random restart.
fn kmeans_1d(z: &[f64], c: &mut [f64]) {
    for _ in 0..KMEANS_MAX_ITER {
        let mut sum = vec![0.0; c.len()];
        let mut count = vec![0usize; c.len()];
        let mut k = 0;
        for &v in z {
            while k + 1 < c.len() && v > (c[k] + c[k + 1]) / 2.0 {
                k += 1;
            }
            sum[k] += v;
            count[k] += 1;
        }
        let mut moved = false;
        for ((ck, s), n) in c.iter_mut().zip(&sum).zip(&count) {
            if *n > 0 {
                let next = s / *n as f64;
                moved |= next != *ck;
                *ck = next;
            }
        }
        if !moved {
            break;
        }
    }
}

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

/// `initial_model_with(data, opts.mfs, opts.init)` followed by `train_from`.
///
/// `progress(epoch, rmse)` is called after each epoch's LSE.
pub fn train(
    data: &Dataset,
    check: Option<&Dataset>,
    opts: &TrainOptions,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<(Anfis, TrainReport), AnfisError> {
    check_options(opts)?;
    let mut model = initial_model_with(data, opts.mfs, opts.init)?;
    if !opts.normalize {
        model = without_normalizer(model)?;
    }
    train_from(model, data, check, opts, progress)
}

/// The same function of the raw inputs with an identity normalizer: every MF's centre and
/// width mapped from z back to x (μ((x − c)/a) is unchanged, b too). Only for an untrained
/// model (all consequents 0), whose output does not depend on the normalizer; a trained one's
/// consequents act on z and would need mapping too.
pub fn without_normalizer(model: Anfis) -> Result<Anfis, AnfisError> {
    if model.consequents.iter().any(|c| *c != 0.0) {
        return Err(AnfisError::InvalidModel(
            "only an untrained model can drop its normalizer".into(),
        ));
    }
    let norm = &model.normalizer;
    let mfs = model
        .mfs
        .iter()
        .enumerate()
        .map(|(j, mfs)| {
            let (m, sd) = (norm.mean[j], norm.std[j]);
            mfs.iter()
                .map(|mf| Bell::new(mf.a * sd, mf.b, mf.c * sd + m))
                .collect()
        })
        .collect();
    Anfis::new(
        Normalizer::identity(model.n_inputs()),
        mfs,
        model.consequents,
    )
}

/// Hybrid learning starting from `model` (MATLAB `anfis(data, initfis)`).
/// Returns the model of the epoch with the lowest training RMSE.
pub fn train_from(
    mut model: Anfis,
    data: &Dataset,
    check: Option<&Dataset>,
    opts: &TrainOptions,
    progress: &mut dyn FnMut(usize, f64),
) -> Result<(Anfis, TrainReport), AnfisError> {
    check_options(opts)?;
    model.validate()?;
    check_inputs(&model, data)?;
    if let Some(c) = check {
        check_inputs(&model, c)?;
    }
    let mut ws = Workspace::new(&model)?;
    let mut grad = vec![0.0; model.n_premise_params()];
    let mut ss = opts.initial_step;
    let mut last_change = 0usize;
    let mut report = TrainReport {
        epoch_rmse: Vec::with_capacity(opts.epochs),
        check_rmse: Vec::new(),
        best_epoch: 0,
        best_check_epoch: None,
        best_check_model: None,
        step_sizes: Vec::with_capacity(opts.epochs),
        stop: StopReason::Epochs,
    };
    let mut best: Option<(f64, Anfis)> = None;
    let mut best_check = f64::INFINITY;

    for epoch in 0..opts.epochs {
        let evaluated = ws
            .fit_consequents(&mut model, data, opts.ridge)
            .and_then(|()| ws.error_and_gradient(&model, data, &mut grad));
        let sse = match evaluated {
            Ok(sse) if sse.is_finite() => sse,
            Ok(_) | Err(_) if best.is_some() => {
                report.stop = StopReason::Diverged { epoch };
                break;
            }
            Ok(_) => return Err(AnfisError::NonFiniteOutput),
            Err(e) => return Err(e),
        };
        let err = (sse / data.len() as f64).sqrt();
        report.epoch_rmse.push(err);
        report.step_sizes.push(ss);
        if best.as_ref().is_none_or(|(b, _)| err < *b) {
            best = Some((err, model.clone()));
            report.best_epoch = epoch;
        }
        if let Some(c) = check {
            let ce = rmse(&model, c)?;
            report.check_rmse.push(ce);
            if ce < best_check {
                best_check = ce;
                report.best_check_epoch = Some(epoch);
                report.best_check_model = Some(model.clone());
            }
        }
        progress(epoch, err);
        if err <= opts.error_goal {
            report.stop = StopReason::ErrorGoal;
            break;
        }
        if epoch + 1 == opts.epochs {
            break;
        }
        premise_step(&mut model, &grad, ss);
        match step_size_change(&report.epoch_rmse, last_change) {
            StepChange::Decrease => {
                ss *= opts.step_decrease;
                last_change = epoch;
            }
            StepChange::Increase => {
                ss *= opts.step_increase;
                last_change = epoch;
            }
            StepChange::Keep => {}
        }
    }
    let (_, model) = best.ok_or(AnfisError::EmptyData)?;
    Ok((model, report))
}

/// Least-squares estimate of all consequents of `model` for fixed premises
/// (the LSE half of an epoch), replacing `model.consequents`.
///
/// The regressor row of a sample is `[w̄_r·z_1 … w̄_r·z_n, w̄_r]` for every
/// rule r. Those columns are nearly collinear (Σ_r w̄_r = 1, and adjacent
/// rules' w̄ differ little), so cond(AᵀA) reaches 1e17 and the plain normal
/// equations are singular in double precision. The solve is therefore
/// ridge-regularized, (AᵀA + λI)θ = Aᵀy, by Cholesky:
/// * it is what MATLAB computes: its recursive least squares started at
///   θ₀ = 0, S₀ = γI with γ = 1e6 ends at exactly (AᵀA + I/γ)⁻¹Aᵀy, so the
///   default λ = 1e-6 reproduces `anfis`;
/// * it makes the system positive definite (eigenvalues ≥ λ, so Cholesky
///   cannot break down) and picks the small-norm solution in the
///   near-null directions instead of huge cancelling consequents;
/// * the bias it adds shrinks like λ/N: on an exactly representable plane
///   it leaves an RMSE of 2e-8 with 5000 rows (3.5e-7 with 300), far below
///   any useful fit error.
///
/// QR/SVD of A would avoid squaring the condition number but needs the
/// whole N×P matrix in memory (5000×448 here), costs 2–4× the flops, and
/// still needs a regularization to choose among near-equivalent solutions.
/// Accumulating AᵀA block by block keeps memory at P² + 128·P.
pub fn fit_consequents(model: &mut Anfis, data: &Dataset, ridge: f64) -> Result<(), AnfisError> {
    if !(ridge.is_finite() && ridge >= 0.0) {
        return Err(AnfisError::InvalidOption {
            name: "ridge",
            value: ridge,
        });
    }
    model.validate()?;
    check_inputs(model, data)?;
    Workspace::new(model)?.fit_consequents(model, data, ridge)
}

/// Outcome of the step-size rule.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StepChange {
    Keep,
    Decrease,
    Increase,
}

/// MATLAB's step-size rule on the training errors `errors[0..=i]` (i the
/// current epoch) given the epoch `last_change` of the previous change (0
/// when there was none, as in MATLAB):
/// * decrease when the last five errors alternate
///   e[i] < e[i−1] > e[i−2] < e[i−3] > e[i−4] (oscillation: step too long);
/// * otherwise increase after four consecutive decreases
///   e[i] < e[i−1] < e[i−2] < e[i−3] < e[i−4];
/// * nothing within 4 epochs of the previous change (i − last_change < 4).
pub fn step_size_change(errors: &[f64], last_change: usize) -> StepChange {
    let Some(i) = errors.len().checked_sub(1) else {
        return StepChange::Keep;
    };
    if i < 4 || i - last_change.min(i) < 4 {
        return StepChange::Keep;
    }
    let e = &errors[i - 4..=i];
    if e[4] < e[3] && e[3] > e[2] && e[2] < e[1] && e[1] > e[0] {
        StepChange::Decrease
    } else if e[4] < e[3] && e[3] < e[2] && e[2] < e[1] && e[1] < e[0] {
        StepChange::Increase
    } else {
        StepChange::Keep
    }
}

/// θ ← θ − ss·g/‖g‖₂ over all premise parameters (ordered input, MF, then
/// a, b, c), keeping a ≥ A_FLOOR. A zero or non-finite gradient is skipped.
fn premise_step(model: &mut Anfis, grad: &[f64], ss: f64) {
    let norm = grad.iter().map(|g| g * g).sum::<f64>().sqrt();
    if !(norm > 0.0 && norm.is_finite()) {
        return;
    }
    let scale = ss / norm;
    let mut g = grad.chunks_exact(3);
    for mf in model.mfs.iter_mut().flatten() {
        let Some(d) = g.next() else { return };
        mf.a = (mf.a - scale * d[0]).max(A_FLOOR);
        mf.b -= scale * d[1];
        mf.c -= scale * d[2];
    }
}

fn check_structure(n_inputs: usize, mfs: usize) -> Result<(), AnfisError> {
    if n_inputs == 0 {
        return Err(AnfisError::NoInputs);
    }
    if n_inputs > MAX_INPUTS {
        return Err(AnfisError::TooManyInputs {
            n_inputs,
            max: MAX_INPUTS,
        });
    }
    if !(2..=MAX_MFS).contains(&mfs) {
        return Err(AnfisError::MfCount { mfs, max: MAX_MFS });
    }
    let rules = mfs.pow(n_inputs as u32);
    check_lse_size(rules, n_inputs)
}

fn check_lse_size(rules: usize, n_inputs: usize) -> Result<(), AnfisError> {
    let params = rules.saturating_mul(n_inputs + 1);
    if params > MAX_LSE_PARAMS {
        return Err(AnfisError::TooManyRules {
            rules,
            per_rule: n_inputs + 1,
            params,
            max: MAX_LSE_PARAMS,
        });
    }
    Ok(())
}

fn check_inputs(model: &Anfis, data: &Dataset) -> Result<(), AnfisError> {
    if model.n_inputs() != data.n_inputs() {
        return Err(AnfisError::InputCount {
            expected: model.n_inputs(),
            found: data.n_inputs(),
        });
    }
    Ok(())
}

fn check_options(o: &TrainOptions) -> Result<(), AnfisError> {
    let bad = |name, value| Err(AnfisError::InvalidOption { name, value });
    if o.epochs == 0 {
        return bad("epochs", 0.0);
    }
    if !(o.initial_step.is_finite() && o.initial_step > 0.0) {
        return bad("initial_step", o.initial_step);
    }
    if !(o.step_decrease.is_finite() && o.step_decrease > 0.0) {
        return bad("step_decrease", o.step_decrease);
    }
    if !(o.step_increase.is_finite() && o.step_increase > 0.0) {
        return bad("step_increase", o.step_increase);
    }
    if !(o.ridge.is_finite() && o.ridge >= 0.0) {
        return bad("ridge", o.ridge);
    }
    if o.error_goal.is_nan() {
        return bad("error_goal", o.error_goal);
    }
    Ok(())
}

/// Buffers reused across rows and epochs.
struct Workspace {
    n: usize,
    counts: [usize; MAX_INPUTS],
    rules: usize,
    /// Lower triangle of AᵀA (+ λI), P×P.
    ata: DMatrix<f64>,
    aty: DVector<f64>,
    /// `BLOCK_ROWS` regressor rows, row-major (row i = `block[i*P..(i+1)*P]`).
    block: Vec<f64>,
    block_y: Vec<f64>,
    w: Vec<f64>,
    f: Vec<f64>,
}

/// Per-row forward quantities on the stack.
struct RowEval {
    z: [f64; MAX_INPUTS],
    mu: [[f64; MAX_MFS]; MAX_INPUTS],
    dmu: [[BellGrad; MAX_MFS]; MAX_INPUTS],
}

impl Workspace {
    fn new(model: &Anfis) -> Result<Self, AnfisError> {
        let n = model.n_inputs();
        let rules = model.n_rules();
        check_lse_size(rules, n)?;
        let p = rules * (n + 1);
        let mut counts = [0usize; MAX_INPUTS];
        for (c, m) in counts.iter_mut().zip(&model.mfs) {
            *c = m.len();
        }
        Ok(Self {
            n,
            counts,
            rules,
            ata: DMatrix::zeros(p, p),
            aty: DVector::zeros(p),
            block: vec![0.0; BLOCK_ROWS * p],
            block_y: vec![0.0; BLOCK_ROWS],
            w: vec![0.0; rules],
            f: vec![0.0; rules],
        })
    }

    fn params(&self) -> usize {
        self.rules * (self.n + 1)
    }

    /// Membership values (and optionally derivatives) of one row.
    fn eval_row(&self, model: &Anfis, x: &[f64], with_grad: bool) -> RowEval {
        let zero = BellGrad {
            da: 0.0,
            db: 0.0,
            dc: 0.0,
        };
        let mut r = RowEval {
            z: [0.0; MAX_INPUTS],
            mu: [[0.0; MAX_MFS]; MAX_INPUTS],
            dmu: [[zero; MAX_MFS]; MAX_INPUTS],
        };
        for (j, (&xj, mfs)) in x.iter().zip(&model.mfs).enumerate() {
            let z = model.normalizer.apply_one(j, xj);
            r.z[j] = z;
            for (k, mf) in mfs.iter().enumerate() {
                if with_grad {
                    let (m, g) = mf.eval_grad(z);
                    r.mu[j][k] = m;
                    r.dmu[j][k] = g;
                } else {
                    r.mu[j][k] = mf.eval(z);
                }
            }
        }
        r
    }

    /// Unnormalized firing strengths of all rules into `self.w` as the
    /// Kronecker product μ_1 ⊗ … ⊗ μ_n (last input fastest), expanded in
    /// place from the back; returns Σw.
    fn weights(&mut self, r: &RowEval) -> f64 {
        let w = &mut self.w;
        w[0] = 1.0;
        let mut len = 1;
        for j in 0..self.n {
            let m = self.counts[j];
            let mu = &r.mu[j];
            for i in (0..len).rev() {
                let v = w[i];
                for k in (0..m).rev() {
                    w[i * m + k] = v * mu[k];
                }
            }
            len *= m;
        }
        w.iter().sum()
    }

    /// Accumulates AᵀA and Aᵀy over all rows, then solves the ridge system.
    fn fit_consequents(
        &mut self,
        model: &mut Anfis,
        data: &Dataset,
        ridge: f64,
    ) -> Result<(), AnfisError> {
        let p = self.params();
        let stride = self.n + 1;
        self.ata.fill(0.0);
        self.aty.fill(0.0);
        let mut filled = 0;
        for (x, y) in data.rows() {
            let r = self.eval_row(model, x, false);
            let s = self.weights(&r);
            if !(s > 0.0 && s.is_finite()) {
                return Err(AnfisError::NoRuleFired);
            }
            let inv = 1.0 / s;
            let row = &mut self.block[filled * p..(filled + 1) * p];
            for (dst, &w) in row.chunks_exact_mut(stride).zip(&self.w) {
                let wn = w * inv;
                for (d, &z) in dst.iter_mut().zip(&r.z[..self.n]) {
                    *d = wn * z;
                }
                dst[self.n] = wn;
            }
            self.block_y[filled] = y;
            filled += 1;
            if filled == BLOCK_ROWS {
                self.accumulate(filled);
                filled = 0;
            }
        }
        if filled > 0 {
            self.accumulate(filled);
        }
        for i in 0..p {
            self.ata[(i, i)] += ridge;
        }
        let ata = std::mem::replace(&mut self.ata, DMatrix::zeros(0, 0));
        // Cholesky reads only the lower triangle, which is all we filled.
        let chol = Cholesky::new(ata).ok_or(AnfisError::Singular)?;
        chol.solve_mut(&mut self.aty);
        self.ata = chol.unpack_dirty();
        if self.aty.iter().any(|v| !v.is_finite()) {
            return Err(AnfisError::Singular);
        }
        model.consequents.copy_from_slice(self.aty.as_slice());
        Ok(())
    }

    /// AᵀA += BᵀB and Aᵀy += Bᵀy for the first `k` rows B of the block.
    ///
    /// A per-row rank-1 update (`syger`) streams the whole P² triangle
    /// through the cache for every row and is memory bound; blocking
    /// `BLOCK_ROWS` rows turns it into matrix products that nalgebra hands
    /// to matrixmultiply's packed kernels. Only the lower triangle is formed,
    /// panel by panel (ata[j0.., j0..j0+w] += Bᵀ[j0.., :]·B[:, j0..j0+w]),
    /// which halves the flops relative to a full BᵀB.
    fn accumulate(&mut self, k: usize) {
        let p = self.params();
        let data = &self.block[..k * p];
        // Bᵀ as a P×k view (column i = regressor row i) and B as k×P.
        let bt = DMatrixView::from_slice_with_strides(data, p, k, 1, p);
        let b = DMatrixView::from_slice_with_strides(data, k, p, p, 1);
        let mut j0 = 0;
        while j0 < p {
            let w = PANEL.min(p - j0);
            self.ata.view_mut((j0, j0), (p - j0, w)).gemm(
                1.0,
                &bt.rows(j0, p - j0),
                &b.columns(j0, w),
                1.0,
            );
            j0 += w;
        }
        let y = DVectorView::from_slice(&self.block_y[..k], k);
        self.aty.gemv(1.0, &bt, &y, 1.0);
    }

    /// E = Σ (y − o)² and its gradient with respect to every premise
    /// parameter (order: input, MF, then a, b, c) into `grad`.
    ///
    /// ∂o/∂w_r = (f_r − o)/Σw, and ∂w_r/∂μ_jk = Π_{l≠j} μ_l (for the rules
    /// using MF k of input j), formed from prefix and suffix products rather
    /// than w_r/μ_jk so that an underflowed μ does not divide by zero.
    fn error_and_gradient(
        &mut self,
        model: &Anfis,
        data: &Dataset,
        grad: &mut [f64],
    ) -> Result<f64, AnfisError> {
        let n = self.n;
        let stride = n + 1;
        grad.fill(0.0);
        // Offsets of each input's MFs in `grad` (3 entries per MF).
        let mut offset = [0usize; MAX_INPUTS];
        for j in 1..n {
            offset[j] = offset[j - 1] + 3 * self.counts[j - 1];
        }
        let mut sse = 0.0;
        for (x, y) in data.rows() {
            let r = self.eval_row(model, x, true);
            let s = self.weights(&r);
            if !(s > 0.0 && s.is_finite()) {
                return Err(AnfisError::NoRuleFired);
            }
            let z = &r.z[..n];
            let mut swf = 0.0;
            for ((f, &w), c) in self
                .f
                .iter_mut()
                .zip(&self.w)
                .zip(model.consequents.chunks_exact(stride))
            {
                *f = c[..n].iter().zip(z).fold(c[n], |acc, (p, z)| acc + p * z);
                swf += w * *f;
            }
            let o = swf / s;
            let e = y - o;
            sse += e * e;

            // dO[j][k] = ∂o/∂μ_jk.
            let mut d_o = [[0.0f64; MAX_MFS]; MAX_INPUTS];
            let mut idx = [0usize; MAX_INPUTS];
            for &f in &self.f {
                let g = (f - o) / s;
                let mut suffix = [1.0f64; MAX_INPUTS + 1];
                for j in (0..n).rev() {
                    suffix[j] = suffix[j + 1] * r.mu[j][idx[j]];
                }
                let mut prefix = 1.0;
                for j in 0..n {
                    d_o[j][idx[j]] += g * prefix * suffix[j + 1];
                    prefix *= r.mu[j][idx[j]];
                }
                let mut j = n;
                while j > 0 {
                    j -= 1;
                    idx[j] += 1;
                    if idx[j] < self.counts[j] {
                        break;
                    }
                    idx[j] = 0;
                }
            }
            let de_do = -2.0 * e;
            for j in 0..n {
                for k in 0..self.counts[j] {
                    let c = de_do * d_o[j][k];
                    let dm = r.dmu[j][k];
                    let gi = &mut grad[offset[j] + 3 * k..offset[j] + 3 * k + 3];
                    gi[0] += c * dm.da;
                    gi[1] += c * dm.db;
                    gi[2] += c * dm.dc;
                }
            }
        }
        Ok(sse)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic uniform numbers in [0, 1) (SplitMix64).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.next()
        }
    }

    fn dataset(rows: usize, n: usize, seed: u64, f: impl Fn(&[f64]) -> f64) -> Dataset {
        let mut rng = Rng(seed);
        let inputs: Vec<f64> = (0..rows * n).map(|_| rng.range(-2.0, 3.0)).collect();
        let targets = inputs.chunks_exact(n).map(&f).collect();
        Dataset::new(inputs, n, targets).unwrap()
    }

    fn sse(model: &Anfis, data: &Dataset) -> f64 {
        data.rows()
            .map(|(x, y)| (y - model.predict(x)).powi(2))
            .sum()
    }

    fn set_premise(model: &mut Anfis, i: usize, v: f64) {
        let mf = &mut model.mfs.iter_mut().flatten().nth(i / 3).unwrap();
        match i % 3 {
            0 => mf.a = v,
            1 => mf.b = v,
            _ => mf.c = v,
        }
    }

    fn get_premise(model: &Anfis, i: usize) -> f64 {
        let mf = model.mfs.iter().flatten().nth(i / 3).unwrap();
        [mf.a, mf.b, mf.c][i % 3]
    }

    #[test]
    fn initial_model_follows_genfis1() {
        // Column 0: 0, 1, 2, 3, 4 → mean 2, std √2.5, z range ±2/√2.5.
        // Column 1 constant → z = 0, widened to [−1, 1].
        let rows: Vec<[f64; 2]> = (0..5).map(|i| [i as f64, 7.0]).collect();
        let data = Dataset::from_rows(&rows, &[0.0; 5]).unwrap();
        let m = initial_model(&data, 3).unwrap();
        let hi = 2.0 / 2.5f64.sqrt();
        assert!((m.normalizer.std[0] - 2.5f64.sqrt()).abs() < 1e-15);
        assert_eq!(m.n_rules(), 9);
        assert_eq!(m.consequents, vec![0.0; 27]);
        for (k, mf) in m.mfs[0].iter().enumerate() {
            assert!((mf.a - 2.0 * hi / 4.0).abs() < 1e-15);
            assert_eq!(mf.b, 2.0);
            assert!((mf.c - (-hi + hi * k as f64)).abs() < 1e-15);
        }
        let cs: Vec<f64> = m.mfs[1].iter().map(|mf| mf.c).collect();
        assert_eq!(cs, vec![-1.0, 0.0, 1.0]);
        assert!(m.mfs[1].iter().all(|mf| mf.a == 0.5));
    }

    #[test]
    fn without_normalization_the_initial_mfs_sit_on_the_raw_ranges_as_in_genfis1() {
        // Column 0 spans [10, 50], column 1 [−0.5, 0.5]: genfis1 on the raw data puts the two
        // bells at the ends of each range with a = half the range.
        let rows: Vec<[f64; 2]> = (0..=4)
            .map(|i| [10.0 + 10.0 * i as f64, -0.5 + 0.25 * i as f64])
            .collect();
        let data = Dataset::from_rows(&rows, &[0.0; 5]).unwrap();
        let z = initial_model(&data, 2).unwrap();
        let raw = without_normalizer(z.clone()).unwrap();
        assert_eq!(raw.normalizer, Normalizer::identity(2));
        for (j, (lo, hi)) in [(10.0, 50.0), (-0.5, 0.5)].into_iter().enumerate() {
            let (c0, c1) = (raw.mfs[j][0].c, raw.mfs[j][1].c);
            assert!(
                (c0 - lo).abs() < 1e-12 && (c1 - hi).abs() < 1e-12,
                "{j}: {c0} {c1}"
            );
            assert!(raw.mfs[j]
                .iter()
                .all(|m| (m.a - (hi - lo) / 2.0).abs() < 1e-12));
            assert!(raw.mfs[j].iter().all(|m| m.b == 2.0));
        }
        // The same memberships at any input.
        for x in [[12.0, 0.1], [49.0, -0.4], [30.0, 0.0]] {
            for j in 0..2 {
                let zj = z.normalizer.apply_one(j, x[j]);
                for (mz, mr) in z.mfs[j].iter().zip(&raw.mfs[j]) {
                    let (a, b) = (mz.eval(zj), mr.eval(x[j]));
                    assert!((a - b).abs() < 1e-12, "{x:?} input {j}: {a} vs {b}");
                }
            }
        }
        // A trained model's consequents act on z: it cannot drop its normalizer.
        let mut trained = z;
        trained.consequents[0] = 1.0;
        assert!(without_normalizer(trained).is_err());
    }

    #[test]
    fn training_without_normalization_keeps_the_raw_inputs_and_still_fits() {
        // A target with very different input scales, as the estimators' τ (tens of N·m) and
        // q̇ (rad/s).
        let rows: Vec<[f64; 2]> = (0..200)
            .map(|i| {
                let t = i as f64 / 200.0;
                [40.0 * (7.0 * t).sin(), 0.8 * (3.0 * t).cos()]
            })
            .collect();
        let y: Vec<f64> = rows.iter().map(|r| 0.01 * r[0] + r[1] * r[1]).collect();
        let data = Dataset::from_rows(&rows, &y).unwrap();
        let run = |normalize| {
            let opts = TrainOptions {
                epochs: 5,
                normalize,
                ..TrainOptions::default()
            };
            train(&data, None, &opts, &mut |_, _| {}).unwrap()
        };
        let (raw, raw_report) = run(false);
        let (z, _) = run(true);
        assert_eq!(raw.normalizer, Normalizer::identity(2));
        assert_ne!(z.normalizer, Normalizer::identity(2));
        // 4 rules of first order reproduce this smooth target closely either way.
        assert!(
            raw_report.epoch_rmse[0] < 0.05,
            "{:?}",
            raw_report.epoch_rmse
        );
        assert!(rmse(&raw, &data).unwrap() < 0.05);
    }

    #[test]
    fn premise_gradient_matches_finite_differences() {
        let mut rng = Rng(7);
        // 3 inputs with 2, 3, 2 MFs: mixed radix, 12 rules, 21 parameters.
        let data = dataset(40, 3, 11, |x| (x[0] * x[1]).sin() + 0.3 * x[2]);
        let mut model = initial_model(&data, 2).unwrap();
        model.mfs[1] = vec![
            Bell::new(0.8, 2.0, -1.2),
            Bell::new(0.9, 1.7, 0.1),
            Bell::new(0.7, 2.5, 1.3),
        ];
        for mf in model.mfs.iter_mut().flatten() {
            mf.a *= rng.range(0.8, 1.2);
            mf.b *= rng.range(0.8, 1.2);
            mf.c += rng.range(-0.2, 0.2);
        }
        model.consequents = (0..12 * 4).map(|_| rng.range(-2.0, 2.0)).collect();
        model.validate().unwrap();

        let mut ws = Workspace::new(&model).unwrap();
        let mut grad = vec![0.0; model.n_premise_params()];
        assert_eq!(grad.len(), 21);
        let e = ws.error_and_gradient(&model, &data, &mut grad).unwrap();
        assert!((e - sse(&model, &data)).abs() < 1e-10 * e);

        let gmax = grad.iter().fold(0.0f64, |m, g| m.max(g.abs()));
        for (i, &g) in grad.iter().enumerate() {
            let theta = get_premise(&model, i);
            let h = 1e-5 * theta.abs().max(1.0);
            let mut m = model.clone();
            set_premise(&mut m, i, theta + h);
            let ep = sse(&m, &data);
            set_premise(&mut m, i, theta - h);
            let em = sse(&m, &data);
            let fd = (ep - em) / (2.0 * h);
            let rel = (g - fd).abs() / fd.abs().max(g.abs()).max(1e-3 * gmax);
            assert!(
                rel < 1e-5,
                "param {i}: analytic {g}, numeric {fd}, rel {rel}"
            );
        }
    }

    #[test]
    fn lse_alone_fits_a_linear_target_exactly() {
        // Every rule can represent the plane, so only the ridge bias remains;
        // it is ∝ λ/N (≈ 2e-8 for λ = 1e-6 on 5000 rows, 3.5e-7 on 300).
        let target = |x: &[f64]| 2.0 * x[0] - 3.0 * x[1] + 1.0;
        let data = dataset(5000, 2, 3, target);
        let mut model = initial_model(&data, 2).unwrap();
        fit_consequents(&mut model, &data, TrainOptions::default().ridge).unwrap();
        let e = rmse(&model, &data).unwrap();
        assert!(e < 5e-8, "rmse {e}");
        // Off the training points too: every rule learned the same plane.
        assert!((model.predict(&[0.25, -1.5]) - target(&[0.25, -1.5])).abs() < 1e-7);
        fit_consequents(&mut model, &data, 1e-12).unwrap();
        let e = rmse(&model, &data).unwrap();
        assert!(e < 1e-11, "rmse {e}");
    }

    #[test]
    fn lse_recovers_a_same_structure_sugeno_model() {
        // Targets produced by a 3-input, 2-MF model with random consequents;
        // the LSE with the same premises must reproduce them.
        let mut rng = Rng(5);
        let base = dataset(400, 3, 9, |_| 0.0);
        let mut truth = initial_model(&base, 2).unwrap();
        truth.consequents = (0..8 * 4).map(|_| rng.range(-1.0, 1.0)).collect();
        let targets = base.rows().map(|(x, _)| truth.predict(x)).collect();
        let data = Dataset::new(base.inputs().to_vec(), 3, targets).unwrap();
        let mut model = initial_model(&data, 2).unwrap();
        fit_consequents(&mut model, &data, 1e-6).unwrap();
        let e = rmse(&model, &data).unwrap();
        assert!(e < 1e-6, "rmse {e}");
        let mut exact = model.clone();
        fit_consequents(&mut exact, &data, 0.0).unwrap();
        assert!(rmse(&exact, &data).unwrap() < 1e-9);
    }

    fn grid(n: usize, lo: f64, hi: f64, f: impl Fn(f64, f64) -> f64) -> Dataset {
        let mut rows = Vec::new();
        let mut y = Vec::new();
        for i in 0..n {
            for k in 0..n {
                let x1 = lo + (hi - lo) * i as f64 / (n - 1) as f64;
                let x2 = lo + (hi - lo) * k as f64 / (n - 1) as f64;
                rows.push([x1, x2]);
                y.push(f(x1, x2));
            }
        }
        Dataset::from_rows(&rows, &y).unwrap()
    }

    fn linear_fit_rmse(data: &Dataset) -> f64 {
        let n = data.n_inputs();
        let a = DMatrix::from_fn(data.len(), n + 1, |i, j| {
            if j < n {
                data.row(i).unwrap()[j]
            } else {
                1.0
            }
        });
        let y = DVector::from_column_slice(data.targets());
        let theta = a.clone().svd(true, true).solve(&y, 1e-12).unwrap();
        ((a * theta - y).norm_squared() / data.len() as f64).sqrt()
    }

    #[test]
    fn training_improves_on_a_nonlinear_function() {
        let f = |x1: f64, x2: f64| x1.sin() * x2.cos();
        let data = grid(21, -2.5, 2.5, f);
        let check = grid(10, -2.3, 2.3, f);
        let opts = TrainOptions {
            mfs: 3,
            epochs: 40,
            ..TrainOptions::default()
        };
        let mut seen = Vec::new();
        let (model, rep) =
            train(&data, Some(&check), &opts, &mut |e, r| seen.push((e, r))).unwrap();
        assert_eq!(rep.epoch_rmse.len(), 40);
        assert_eq!(rep.step_sizes.len(), 40);
        assert_eq!(rep.check_rmse.len(), 40);
        assert_eq!(seen.len(), 40);
        assert!(seen.iter().zip(&rep.epoch_rmse).all(|((_, a), b)| a == b));
        assert_eq!(rep.stop, StopReason::Epochs);

        let first = rep.epoch_rmse[0];
        let min = rep.epoch_rmse.iter().copied().fold(f64::INFINITY, f64::min);
        let last = *rep.epoch_rmse.last().unwrap();
        assert!(last < 0.7 * first, "first {first}, last {last}");
        let decreases = rep.epoch_rmse.windows(2).filter(|w| w[1] < w[0]).count();
        assert!(decreases >= 30, "only {decreases} of 39 epochs improved");

        // The returned model is the best epoch's.
        assert_eq!(rep.epoch_rmse[rep.best_epoch], min);
        let e = rmse(&model, &data).unwrap();
        assert!((e - min).abs() < 1e-12 * min.max(1.0), "{e} vs {min}");

        // Far better than a linear fit (≈ 0.4 here: the target is odd in x1).
        let lin = linear_fit_rmse(&data);
        assert!(min < 0.3 * lin, "anfis {min}, linear {lin}");

        let ce = rep.best_check_epoch.unwrap();
        let cmin = rep.check_rmse.iter().copied().fold(f64::INFINITY, f64::min);
        assert_eq!(rep.check_rmse[ce], cmin);
        let cm = rep.best_check_model.as_ref().unwrap();
        assert!((rmse(cm, &check).unwrap() - cmin).abs() < 1e-12);

        // Step sizes follow the rule: start at 0.01, only ×0.9 / ×1.1 moves.
        assert_eq!(rep.step_sizes[0], 0.01);
        for w in rep.step_sizes.windows(2) {
            let q = w[1] / w[0];
            assert!((q - 1.0).abs() < 1e-12 || (q - 0.9).abs() < 1e-12 || (q - 1.1).abs() < 1e-12);
        }
        assert!(rep.step_sizes.iter().any(|&s| s != 0.01));
    }

    #[test]
    fn returned_model_is_the_best_epoch_not_the_last() {
        // A long initial step makes the error oscillate after epoch 8; the
        // step-size rule then shrinks the step, and the model of the lowest
        // error (not the last one) must come back.
        let data = grid(21, -2.5, 2.5, |a, b| a.sin() * b.cos());
        let opts = TrainOptions {
            epochs: 40,
            initial_step: 0.2,
            ..TrainOptions::default()
        };
        let (model, rep) = train(&data, None, &opts, &mut |_, _| {}).unwrap();
        let min = rep.epoch_rmse.iter().copied().fold(f64::INFINITY, f64::min);
        let last = *rep.epoch_rmse.last().unwrap();
        assert!(
            rep.best_epoch < 39 && last > 1.2 * min,
            "{:?}",
            rep.epoch_rmse
        );
        assert_eq!(rep.epoch_rmse[rep.best_epoch], min);
        assert!((rmse(&model, &data).unwrap() - min).abs() < 1e-12);
        let s = &rep.step_sizes;
        assert!(s.windows(2).any(|w| (w[1] / w[0] - 0.9).abs() < 1e-12));
    }

    #[test]
    fn premise_step_has_length_ss_along_minus_gradient() {
        let data = dataset(50, 2, 4, |x| x[0] * x[1]);
        let mut model = initial_model(&data, 2).unwrap();
        fit_consequents(&mut model, &data, 1e-6).unwrap();
        let mut ws = Workspace::new(&model).unwrap();
        let mut g = vec![0.0; model.n_premise_params()];
        ws.error_and_gradient(&model, &data, &mut g).unwrap();
        let gn = g.iter().map(|v| v * v).sum::<f64>().sqrt();
        let mut stepped = model.clone();
        premise_step(&mut stepped, &g, 0.05);
        let d: Vec<f64> = (0..g.len())
            .map(|i| get_premise(&stepped, i) - get_premise(&model, i))
            .collect();
        let dn = d.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((dn - 0.05).abs() < 1e-12, "step length {dn}");
        for (di, gi) in d.iter().zip(&g) {
            assert!((di + 0.05 * gi / gn).abs() < 1e-12);
        }
        // A huge step cannot make a width negative.
        premise_step(&mut stepped, &[1e9, 0.0, 0.0], 1e6);
        assert_eq!(stepped.mfs[0][0].a, A_FLOOR);
    }

    #[test]
    fn error_goal_stops_training() {
        let data = dataset(200, 2, 1, |x| x[0] - x[1]);
        let opts = TrainOptions {
            error_goal: 1e-6,
            ..TrainOptions::default()
        };
        let (_, rep) = train(&data, None, &opts, &mut |_, _| {}).unwrap();
        assert_eq!(rep.stop, StopReason::ErrorGoal);
        assert_eq!(rep.epoch_rmse.len(), 1);
    }

    #[test]
    fn step_size_rule() {
        use StepChange::*;
        // Four consecutive decreases → increase.
        assert_eq!(step_size_change(&[5.0, 4.0, 3.0, 2.0, 1.0], 0), Increase);
        // Down-up-down-up (e[i] < e[i−1] > e[i−2] < e[i−3] > e[i−4]) → decrease.
        assert_eq!(
            step_size_change(&[3.0, 1.0, 2.0, 1.0, 2.0, 1.0], 0),
            Decrease
        );
        assert_eq!(step_size_change(&[1.0, 2.0, 1.0, 2.0, 1.0, 2.0], 0), Keep);
        // Fewer than five errors: nothing.
        assert_eq!(step_size_change(&[4.0, 3.0, 2.0, 1.0], 0), Keep);
        assert_eq!(step_size_change(&[], 0), Keep);
        // Mixed history: nothing.
        assert_eq!(step_size_change(&[5.0, 4.0, 4.5, 2.0, 1.0], 0), Keep);
        // Ties are not decreases.
        assert_eq!(step_size_change(&[5.0, 4.0, 4.0, 2.0, 1.0], 0), Keep);
        // At most one change per 4 epochs: i − last_change must be ≥ 4.
        let dec = [9.0, 8.0, 7.0, 6.0, 5.0, 4.0, 3.0, 2.0];
        assert_eq!(step_size_change(&dec, 3), Increase);
        assert_eq!(step_size_change(&dec, 4), Keep);
        assert_eq!(step_size_change(&dec[..6], 4), Keep);
        let osc = [1.0, 2.0, 1.0, 2.0, 1.0, 2.0, 1.0];
        assert_eq!(step_size_change(&osc, 2), Decrease);
        assert_eq!(step_size_change(&osc, 3), Keep);
    }

    #[test]
    fn step_size_rule_applied_in_training() {
        // A smooth target keeps the error falling: the step must grow by 1.1
        // at epoch 4 (first possible) and again 4 epochs later, not between.
        let data = grid(15, -1.0, 1.0, |a, b| (a + 0.5 * b).tanh());
        let opts = TrainOptions {
            epochs: 12,
            ..TrainOptions::default()
        };
        let (_, rep) = train(&data, None, &opts, &mut |_, _| {}).unwrap();
        let e = &rep.epoch_rmse;
        assert!(e.windows(2).all(|w| w[1] < w[0]), "not monotone: {e:?}");
        let s = &rep.step_sizes;
        for (i, &si) in s.iter().enumerate() {
            let expected = 0.01 * 1.1f64.powi(((i >= 5) as i32) + ((i >= 9) as i32));
            assert!(
                (si - expected).abs() < 1e-15,
                "epoch {i}: {si} vs {expected}"
            );
        }
    }

    #[test]
    fn bad_data_is_an_error_not_a_panic() {
        use AnfisError::*;
        assert_eq!(
            Dataset::from_rows(&[[1.0, 2.0]], &[f64::NAN]),
            Err(NonFiniteTarget { row: 0 })
        );
        assert_eq!(
            Dataset::from_rows(&[vec![1.0, 2.0], vec![1.0]], &[0.0, 1.0]),
            Err(RowLength {
                row: 1,
                expected: 2,
                found: 1
            })
        );
        let empty: [[f64; 2]; 0] = [];
        assert_eq!(Dataset::from_rows(&empty, &[]), Err(EmptyData));
        assert_eq!(Dataset::new(vec![], 2, vec![]), Err(EmptyData));
        assert_eq!(
            Dataset::from_rows(&[[1.0], [2.0]], &[0.0]),
            Err(TargetCount {
                rows: 2,
                targets: 1
            })
        );
        assert_eq!(
            Dataset::new(vec![1.0, 2.0, 3.0], 2, vec![0.0, 1.0]),
            Err(FlatLength {
                len: 3,
                n_inputs: 2,
                targets: 2
            })
        );
        assert_eq!(
            Dataset::new(vec![1.0, f64::INFINITY, 3.0, 4.0], 2, vec![0.0, 1.0]),
            Err(NonFiniteInput { row: 0, col: 1 })
        );
        assert_eq!(Dataset::new(vec![], 0, vec![1.0]), Err(NoInputs));

        let data = dataset(20, 2, 2, |x| x[0]);
        let run = |o: TrainOptions| train(&data, None, &o, &mut |_, _| {}).map(|_| ());
        let d = TrainOptions::default;
        assert_eq!(
            run(TrainOptions { mfs: 1, ..d() }),
            Err(MfCount { mfs: 1, max: 4 })
        );
        assert_eq!(
            run(TrainOptions { mfs: 5, ..d() }),
            Err(MfCount { mfs: 5, max: 4 })
        );
        assert!(matches!(
            run(TrainOptions { epochs: 0, ..d() }),
            Err(InvalidOption { name: "epochs", .. })
        ));
        assert!(matches!(
            run(TrainOptions {
                ridge: f64::NAN,
                ..d()
            }),
            Err(InvalidOption { name: "ridge", .. })
        ));
        assert!(matches!(
            run(TrainOptions {
                initial_step: -1.0,
                ..d()
            }),
            Err(InvalidOption { .. })
        ));

        let wide = dataset(10, 9, 2, |x| x[0]);
        assert_eq!(
            train(&wide, None, &d(), &mut |_, _| {}).map(|_| ()),
            Err(TooManyInputs {
                n_inputs: 9,
                max: MAX_INPUTS
            })
        );
        // 4⁶ rules × 7 = 28672 unknowns: refused before allocating.
        let six = dataset(10, 6, 2, |x| x[0]);
        assert!(matches!(
            train(&six, None, &TrainOptions { mfs: 4, ..d() }, &mut |_, _| {}),
            Err(TooManyRules { rules: 4096, .. })
        ));

        // Check data with the wrong width.
        let other = dataset(10, 3, 2, |x| x[0]);
        assert_eq!(
            train(&data, Some(&other), &d(), &mut |_, _| {}).map(|_| ()),
            Err(InputCount {
                expected: 2,
                found: 3
            })
        );

        // Singular system without ridge: a constant input normalizes to 0,
        // so every slope column of A is zero; the ridge makes it solvable.
        let flat = Dataset::new(vec![4.0; 3], 1, vec![1.0, 1.0, 2.0]).unwrap();
        let mut m = initial_model(&flat, 2).unwrap();
        assert_eq!(fit_consequents(&mut m, &flat, 0.0), Err(Singular));
        assert_eq!(fit_consequents(&mut m, &flat, 1e-6), Ok(()));
        assert!(matches!(
            fit_consequents(&mut m, &flat, -1.0),
            Err(InvalidOption { .. })
        ));

        // Corrupt starting model.
        let mut bad = initial_model(&data, 2).unwrap();
        bad.mfs[0][0].a = f64::NAN;
        assert!(matches!(
            train_from(bad, &data, None, &d(), &mut |_, _| {}),
            Err(InvalidModel(_))
        ));
    }

    /// 40 noisy rows of sin(x1) + x2/2 for 4 MFs per input (48 consequents): the premise steps
    /// keep lowering the training error while the model drifts away from the function between
    /// the rows.
    fn overfitting_case() -> (Dataset, Dataset) {
        let mut rng = Rng(0x1234);
        let f = |a: f64, b: f64| a.sin() + 0.5 * b;
        let mut draw = |n: usize, noise: f64| {
            let mut xs = Vec::new();
            let mut ys = Vec::new();
            for _ in 0..n {
                let a = rng.range(-2.0, 2.0);
                let b = rng.range(-2.0, 2.0);
                xs.push([a, b]);
                ys.push(f(a, b) + noise * rng.range(-1.73, 1.73));
            }
            Dataset::from_rows(&xs, &ys).unwrap()
        };
        let train = draw(40, 0.3);
        let check = draw(400, 0.0);
        (train, check)
    }

    #[test]
    fn checking_data_picks_the_epoch_of_lowest_checking_error() {
        let (data, check) = overfitting_case();
        let opts = TrainOptions {
            mfs: 4,
            epochs: 40,
            ..TrainOptions::default()
        };
        let (model, rep) = train(&data, Some(&check), &opts, &mut |_, _| {}).unwrap();
        let tr = &rep.epoch_rmse;
        let ck = &rep.check_rmse;
        // Training error falls at every epoch, so training-error selection takes the last one.
        assert!(tr.windows(2).all(|w| w[1] < w[0]), "{tr:?}");
        assert_eq!(rep.best_epoch, 39);
        // The checking error falls, then rises: its minimum is well inside the run.
        let e = rep.best_check_epoch.unwrap();
        let cmin = ck.iter().copied().fold(f64::INFINITY, f64::min);
        assert_eq!(ck[e], cmin);
        assert!((10..35).contains(&e), "chosen epoch {e}: {ck:?}");
        assert!(ck[39] > 1.3 * cmin, "{ck:?}");
        assert!(ck[0] > 1.3 * cmin, "{ck:?}");
        // The chosen model is that epoch's: its checking error is the minimum, and it is not
        // the training-error choice.
        let chosen = rep.chosen_model(&model);
        assert!((rmse(chosen, &check).unwrap() - cmin).abs() < 1e-12);
        assert!((rmse(chosen, &data).unwrap() - tr[e]).abs() < 1e-12);
        assert!(rmse(&model, &check).unwrap() > 1.3 * cmin);
        assert_eq!(rep.chosen_epoch(), e);
        // Without checking data the choice is the training error's.
        let (m2, r2) = train(&data, None, &opts, &mut |_, _| {}).unwrap();
        assert_eq!(r2.chosen_epoch(), 39);
        assert_eq!(r2.chosen_model(&m2), &m2);
    }

    #[test]
    fn linear_fit_equals_the_hand_computed_least_squares_line() {
        // (0, 1), (1, 3), (2, 4): x̄ = 1, ȳ = 8/3, Sxy = 3, Sxx = 2, so w = 3/2, b = 7/6; the
        // residuals are −1/6, 1/3, −1/6 and the RMSE √(1/18).
        let d = Dataset::from_rows(&[[0.0], [1.0], [2.0]], &[1.0, 3.0, 4.0]).unwrap();
        let l = LinearFit::fit(&d).unwrap();
        assert!((l.weights[0] - 1.5).abs() < 1e-12, "{l:?}");
        assert!((l.bias - 7.0 / 6.0).abs() < 1e-12, "{l:?}");
        assert!((l.rmse(&d).unwrap() - (1.0f64 / 18.0).sqrt()).abs() < 1e-12);
        // An exact plane over inputs of very different scale, with a constant third input: the
        // plane comes back and the constant input gets no weight.
        let rows: Vec<[f64; 3]> = (0..7)
            .map(|i| [i as f64 * 1e3, ((i * 3) % 5) as f64 * 1e-3, 2.0])
            .collect();
        let y: Vec<f64> = rows
            .iter()
            .map(|r| 2e-3 * r[0] - 500.0 * r[1] + 4.0)
            .collect();
        let d = Dataset::from_rows(&rows, &y).unwrap();
        let l = LinearFit::fit(&d).unwrap();
        assert!((l.weights[0] - 2e-3).abs() < 1e-12, "{l:?}");
        assert!((l.weights[1] + 500.0).abs() < 1e-8, "{l:?}");
        assert!(l.weights[2].abs() < 1e-12, "{l:?}");
        assert!((l.bias - 4.0).abs() < 1e-9, "{l:?}");
        assert!(l.rmse(&d).unwrap() < 1e-9);
        // On data of another width it is an error.
        let other = dataset(5, 2, 1, |x| x[0]);
        assert!(matches!(l.rmse(&other), Err(AnfisError::InputCount { .. })));
    }

    #[test]
    fn mf_initialisations_place_the_centres_as_documented() {
        // Skewed input: 90 rows in [0, 1), 10 rows at 10 — two clusters.
        let rows: Vec<[f64; 1]> = (0..100)
            .map(|i| [if i < 90 { i as f64 / 90.0 } else { 10.0 }])
            .collect();
        let y = vec![0.0; 100];
        let d = Dataset::from_rows(&rows, &y).unwrap();
        let grid = initial_model_with(&d, 2, Init::Grid).unwrap();
        assert_eq!(grid, initial_model(&d, 2).unwrap());
        let norm = &grid.normalizer;
        let raw = |m: &Anfis, k: usize| m.mfs[0][k].c * norm.std[0] + norm.mean[0];
        // Grid: the range's ends.
        assert!((raw(&grid, 0) - 0.0).abs() < 1e-9 && (raw(&grid, 1) - 10.0).abs() < 1e-9);
        // Quantile: the 25 % and 75 % points of the rows, both in the dense part.
        let q = initial_model_with(&d, 2, Init::Quantile).unwrap();
        assert!((raw(&q, 0) - 24.75 / 90.0).abs() < 1e-9, "{}", raw(&q, 0));
        assert!((raw(&q, 1) - 74.25 / 90.0).abs() < 1e-9, "{}", raw(&q, 1));
        // k-means: the two clusters' means.
        let k = initial_model_with(&d, 2, Init::Kmeans).unwrap();
        assert!(
            (raw(&k, 0) - 0.5 - (-0.5 / 90.0)).abs() < 1e-9,
            "{}",
            raw(&k, 0)
        );
        assert!((raw(&k, 1) - 10.0).abs() < 1e-9, "{}", raw(&k, 1));
        // Widths: half the gap, so that the two MFs cross at membership ½.
        let gap = k.mfs[0][1].c - k.mfs[0][0].c;
        assert!((k.mfs[0][0].a - gap / 2.0).abs() < 1e-12);
        let mid = (k.mfs[0][0].c + k.mfs[0][1].c) / 2.0;
        assert!((k.mfs[0][0].eval(mid) - 0.5).abs() < 1e-12);
        // An input with fewer distinct values than MFs keeps the grid.
        let two = Dataset::from_rows(&[[0.0], [0.0], [1.0], [1.0]], &[0.0; 4]).unwrap();
        assert_eq!(
            initial_model_with(&two, 4, Init::Quantile).unwrap(),
            initial_model(&two, 4).unwrap()
        );
        assert_eq!(Init::parse("kmeans"), Ok(Init::Kmeans));
        assert!(Init::parse("fcm")
            .unwrap_err()
            .contains("grid, quantile, kmeans"));
    }
}
