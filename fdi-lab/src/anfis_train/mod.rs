//! Jang's hybrid learning (MATLAB `anfis` semantics), one epoch being:
//!
//! 1. forward pass with the current premises, collecting the regressors of
//!    the consequents; least-squares estimate of all consequents;
//! 2. training error (RMSE) with the new consequents: this is the epoch's
//!    error, and the model with the lowest one is returned;
//! 3. premise step along the normalized gradient of E = Σ (y − o)², then the
//!    step-size update from the error history.
//!
//! With checking data and a ridge grid ([`TrainOptions::ridge_grid`]), step 1 solves the least
//! squares for every ridge of the grid and keeps the consequents of lowest checking error.
//!
//! The pieces: [`dataset`] (validated rows), [`init`] (the untrained models), [`linear`]
//! (the affine baseline and the ANFIS that is exactly it), [`hybrid`] (the least squares, the
//! premise gradient and the step-size rule); this module runs the epochs.

use serde::{Deserialize, Serialize};

use fdi::anfis::{Anfis, AnfisError, MAX_INPUTS, MAX_MFS};

pub mod dataset;
pub mod hybrid;
pub mod init;
pub mod linear;

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_generalize;

pub use dataset::{rmse, Dataset};
pub use hybrid::{fit_consequents, step_size_change, StepChange};
pub use init::{initial_model, initial_model_with, without_normalizer, Init};
pub use linear::{against_linear, LinearFit, Verdict};

use hybrid::{premise_step, Workspace};

/// Maximum number of least-squares unknowns (rules × (inputs + 1)): the
/// normal matrix is P² doubles (8192 → 512 MiB) and its Cholesky P³/3 flops.
pub const MAX_LSE_PARAMS: usize = 8192;

/// Lower bound kept on every MF width `a` after a premise step.
pub const A_FLOOR: f64 = 1e-6;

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
    /// With checking data: the relative ridges s tried at every epoch, λ = s·tr(AᵀA)/P, the
    /// consequents of lowest checking RMSE kept ([`RIDGE_GRID`] is `fdi anfis fit`'s). Empty:
    /// `ridge` alone at every epoch (MATLAB's `anfis`). Ignored without checking data.
    #[serde(default)]
    pub ridge_grid: Vec<f64>,
    /// What the ridge pulls the consequents toward.
    #[serde(default)]
    pub ridge_toward: RidgeToward,
}

/// The target of the ridge term λ‖θ − θ₀‖² in the consequents' least squares.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum RidgeToward {
    /// θ₀ = 0 (MATLAB's recursive least squares from θ = 0): a large λ shrinks every rule's
    /// output toward 0, so a strong ridge costs bias.
    #[default]
    Zero,
    /// θ₀ = the affine least-squares fit of the training data in every rule ([`LinearFit`]):
    /// a large λ tends to that fit exactly (Σ w̄_r = 1), a small one to the free ANFIS, so the
    /// ridge grid runs from the ANFIS to its linear baseline.
    Linear,
}

impl RidgeToward {
    pub const ALL: [RidgeToward; 2] = [RidgeToward::Zero, RidgeToward::Linear];

    pub fn name(self) -> &'static str {
        match self {
            RidgeToward::Zero => "zero",
            RidgeToward::Linear => "linear",
        }
    }

    pub fn parse(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|t| t.name() == s)
            .ok_or_else(|| format!("unknown ridge target '{s}' (zero, linear)"))
    }
}

/// The relative ridges `fdi anfis fit --check` tries at each epoch: decades from 1e-8 to 1e2
/// of the mean eigenvalue of AᵀA, from practically unregularized to practically the prior.
pub const RIDGE_GRID: [f64; 11] = [
    1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1e0, 1e1, 1e2,
];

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
            ridge_grid: Vec::new(),
            ridge_toward: RidgeToward::Zero,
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
    /// λ of each epoch's least squares (the grid's choice with a ridge grid and checking data).
    #[serde(default)]
    pub ridges: Vec<f64>,
    /// With a ridge grid and checking data, each epoch's chosen s of λ = s·tr(AᵀA)/P.
    #[serde(default)]
    pub ridge_scales: Vec<f64>,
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
        ridges: Vec::with_capacity(opts.epochs),
        ridge_scales: Vec::new(),
        stop: StopReason::Epochs,
    };
    let mut best: Option<(f64, Anfis)> = None;
    let mut best_check = f64::INFINITY;
    let select = check.filter(|_| !opts.ridge_grid.is_empty());
    let prior = match opts.ridge_toward {
        RidgeToward::Zero => None,
        RidgeToward::Linear => Some(LinearFit::fit(data)?.as_consequents(&model)?),
    };

    for epoch in 0..opts.epochs {
        let lse = match select {
            Some(c) => ws
                .fit_consequents_on_check(&mut model, data, c, &opts.ridge_grid, prior.as_deref())
                .map(|(scale, lambda, _)| (Some(scale), lambda)),
            None => match &prior {
                Some(t0) => ws.fit_consequents_toward(&mut model, data, opts.ridge, t0),
                None => ws.fit_consequents(&mut model, data, opts.ridge),
            }
            .map(|()| (None, opts.ridge)),
        };
        let evaluated = lse.and_then(|ridge| {
            ws.error_and_gradient(&model, data, &mut grad)
                .map(|sse| (ridge, sse))
        });
        let ((scale, lambda), sse) = match evaluated {
            Ok((ridge, sse)) if sse.is_finite() => (ridge, sse),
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
        report.ridges.push(lambda);
        report.ridge_scales.extend(scale);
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
    if let Some(&s) = o.ridge_grid.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        return bad("ridge_grid", s);
    }
    if o.error_goal.is_nan() {
        return bad("error_goal", o.error_goal);
    }
    Ok(())
}
