//! Training one ANFIS (with checking data, the epoch of lowest checking error) and the scores it
//! is kept or reported with.

use super::TrainError;
use crate::anfis_train as anfis;
use crate::anfis_train::{Dataset, TrainOptions};
use fdi::anfis::Anfis;
use fdi::manfis::N_INPUTS;
use indicatif::ProgressBar;

pub(super) fn rmse_of(errors: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for e in errors {
        s += e * e;
        n += 1;
    }
    if n == 0 {
        f64::NAN
    } else {
        (s / n as f64).sqrt()
    }
}

/// Trains one ANFIS; with checking data and `check_epochs`, the epoch of the lowest checking
/// RMSE is kept (MATLAB `anfis` with chkData), else the lowest training RMSE's. Returns the
/// model, its training RMSE and its checking RMSE (NaN without checking data).
///
/// With checking data and `linear_fallback`, the rule of `fdi anfis fit --check`: when the
/// affine least-squares fit checks better than that epoch's ANFIS, the ANFIS whose every rule
/// is that fit is kept instead ([`anfis::against_linear`]). The least squares stay MATLAB's
/// (λ = 1e-6 toward 0, no ridge chosen on the checking data): the shipped models were trained
/// so, and a ridge grid would change every one of them.
#[allow(clippy::too_many_arguments)]
pub(super) fn train_one(
    name: &str,
    x: Vec<f64>,
    y: Vec<f64>,
    check: Option<(Vec<f64>, Vec<f64>)>,
    epochs: usize,
    normalize: bool,
    linear_fallback: bool,
    bar: &ProgressBar,
) -> Result<Fitted, TrainError> {
    let wrap = |source| TrainError::Anfis {
        name: name.to_string(),
        source,
    };
    let data = Dataset::new(x, N_INPUTS, y).map_err(wrap)?;
    let check = check
        .map(|(x, y)| Dataset::new(x, N_INPUTS, y))
        .transpose()
        .map_err(wrap)?;
    let opts = TrainOptions {
        epochs,
        normalize,
        ..TrainOptions::default()
    };
    let (model, report) = anfis::train(&data, check.as_ref(), &opts, &mut |_, e| {
        bar.set_message(format!("rmse {e:.3e}"));
        bar.inc(1);
    })
    .map_err(wrap)?;
    bar.finish();
    let epoch = report.chosen_epoch();
    let linear = check
        .as_ref()
        .map(|_| anfis::LinearFit::fit(&data))
        .transpose()
        .map_err(wrap)?;
    let linear_check = match (&linear, &check) {
        (Some(l), Some(c)) => l.rmse(c).map_err(wrap)?,
        _ => f64::NAN,
    };
    let mut fitted = Fitted {
        model: report.chosen_model(&model).clone(),
        epoch,
        train_rmse: report.epoch_rmse[epoch],
        check_rmse: report.check_rmse.get(epoch).copied().unwrap_or(f64::NAN),
        linear_check_rmse: linear_check,
        linear_fallback: false,
    };
    if let (Some(l), Some(c), true) = (&linear, &check, linear_fallback) {
        let (chosen, v) = anfis::against_linear(&fitted.model, l, c).map_err(wrap)?;
        if v.linear_chosen {
            fitted.train_rmse = anfis::rmse(&chosen, &data).map_err(wrap)?;
            fitted.check_rmse = v.linear_rmse;
            fitted.model = chosen;
            fitted.linear_fallback = true;
        }
    }
    Ok(fitted)
}

/// One trained ANFIS and its scores.
pub(super) struct Fitted {
    pub(super) model: Anfis,
    /// The epoch kept (0-based).
    pub(super) epoch: usize,
    pub(super) train_rmse: f64,
    pub(super) check_rmse: f64,
    /// The affine least-squares fit of the same inputs on the checking data (NaN without).
    pub(super) linear_check_rmse: f64,
    /// The ANFIS checked worse than that fit, and the model is the fit written as an ANFIS.
    pub(super) linear_fallback: bool,
}
