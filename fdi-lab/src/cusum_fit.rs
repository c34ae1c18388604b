//! Fitting the `cusum` method (fdi/src/cusum.rs) on protocol v2's splits of a plant profile:
//!
//! 1. **Residual model** on the *train* split's healthy runs: per joint, the least-squares β of
//!    the momentum residual on the lagged regressors (normal equations, a ridge of 1e-9 of their
//!    mean diagonal against collinear regressors, e.g. the friction terms on a joint that barely
//!    moves).
//! 2. **σ** per joint on the same runs: e² ≈ σ₀² + σ₁²·τ_f² by least squares (sensor noise, and
//!    the eq. (8) uncertainty, which scales with the torque).
//! 3. **Threshold** on the *calibrate* split's healthy runs, for a target false-alarm rate: the
//!    CUSUM statistic's maximum over each run (alarms off), and a peaks-over-threshold fit of
//!    their upper tail. A CUSUM's run length grows exponentially with its threshold (Siegmund's
//!    approximation), so the tail of the run maxima is exponential: with the k largest of n
//!    maxima above u and mean excess s, P(max > h) = (k/n)·e^(−(h − u)/s), and the rate per hour
//!    over H hours is (k/H)·e^(−(h − u)/s). Each test of the bank gets its own h, solving that
//!    for a quarter of the target (an alarm is any test crossing). An extrapolation, so the
//!    validate split checks it.
//!    Where the tail is heavier than exponential the fit is too low: on the ideal plant the
//!    residual is almost all the slowly varying eq. (8) uncertainty, and the largest healthy
//!    maximum lay above the fitted threshold for two of the four tests. So the threshold is at
//!    least [`HEADROOM`] × the largest healthy maximum of the calibrate split.
//! 4. **Clearing threshold**: the largest-α₁ test's h (a cleared fault is a decision as strong as
//!    an alarm).
//!
//! The test split is never touched.

use crate::dataset::par_map;
use crate::protocol_v2::{CaseV2, ProtocolV2, Split, SplitPlan};
use fdi::cusum::{CusumDiagnoser, CusumModel, JointBank, BANK, FEATURES};
use ftc::FtcRule;
use nalgebra::{SMatrix, SVector};
use serde::Serialize;

/// Floor of a threshold over the largest healthy calibrate maximum.
pub const HEADROOM: f64 = 1.5;

type Gram = SMatrix<f64, FEATURES, FEATURES>;
type Vecf = SVector<f64, FEATURES>;

#[derive(Debug, Clone, PartialEq)]
pub struct CusumFitConfig {
    pub seed: u64,
    pub profile: String,
    pub k_o: f64,
    /// False alarms per hour the threshold is set for.
    pub target_far_per_hour: f64,
    /// Healthy runs of the train split (residual model) and of the calibrate split (threshold).
    pub train_runs: usize,
    pub calibrate_runs: usize,
    pub threads: usize,
}

impl CusumFitConfig {
    /// The fit `fdi train` makes: 2 h of healthy train runs, 5 h of calibrate runs, a target ten
    /// times below the goal of one false alarm per 10 h.
    pub fn standard(seed: u64, profile: &str) -> Self {
        Self {
            seed,
            profile: profile.to_string(),
            k_o: 20.0,
            target_far_per_hour: 0.01,
            train_runs: 150,
            calibrate_runs: 375,
            threads: 2,
        }
    }
}

/// What the fit saw, for the model file's metadata and the report.
#[derive(Debug, Clone, Serialize)]
pub struct CusumFitReport {
    pub train_hours: f64,
    pub calibrate_hours: f64,
    /// Per joint: RMS of the raw momentum residual and of the corrected one (N·m).
    pub raw_rms: [f64; 2],
    pub corrected_rms: [f64; 2],
    /// σ₀ (N·m), σ₁ per joint.
    pub sigma: [[f64; 2]; 2],
    /// Per test of the bank: the tail fit (u, mean excess s, k of n maxima), the largest
    /// healthy calibrate maximum and the threshold chosen.
    pub tail_u: [f64; BANK],
    pub tail_scale: [f64; BANK],
    pub tail_k: usize,
    pub tail_n: usize,
    pub max_healthy: [f64; BANK],
    pub h: [f64; BANK],
}

#[derive(Debug, thiserror::Error)]
pub enum CusumFitError {
    #[error("unknown plant profile: {0}")]
    Profile(String),
    #[error("the residual model's normal equations are singular")]
    Singular,
    #[error("too few healthy runs to fit a tail ({0})")]
    TooFewRuns(usize),
}

/// Per-joint sums of one run.
#[derive(Clone)]
struct Sums {
    gram: Gram,
    xty: [Vecf; 2],
    yy: [f64; 2],
    n: u64,
}

impl Default for Sums {
    fn default() -> Self {
        Self {
            gram: Gram::zeros(),
            xty: [Vecf::zeros(); 2],
            yy: [0.0; 2],
            n: 0,
        }
    }
}

/// Runs `case` without FTC and calls `f(r, x_f, τ_f, τ)` on every armed tick (τ: the torque
/// commanded at the tick before).
fn signals(
    proto: &ProtocolV2,
    case: &CaseV2,
    model: CusumModel,
    mut f: impl FnMut([f64; 2], &[f64; FEATURES], [f64; 2], [f64; 2]),
) {
    let cfg = proto.loop_config(case, FtcRule::None);
    let mut d = CusumDiagnoser::new(model, 0);
    let mut prev = fdi::no_torque();
    sim::run(&cfg, None, |rec| {
        if let Some((r, x, tf)) = d.step_signals(&rec.state, &prev) {
            if rec.state.t + 1e-9 >= model.arm_after_s {
                f(r, &x, tf, prev.tau);
            }
        }
        prev = rec.torque;
    });
}

fn run_sums(proto: &ProtocolV2, case: &CaseV2, model: CusumModel) -> Sums {
    let mut s = Sums::default();
    signals(proto, case, model, |r, x, _, _| {
        let x = Vecf::from_column_slice(x);
        s.gram += x * x.transpose();
        for ((xty, yy), r) in s.xty.iter_mut().zip(&mut s.yy).zip(r) {
            *xty += x * r;
            *yy += r * r;
        }
        s.n += 1;
    });
    s
}

/// The least-squares residual model from summed normal equations.
fn solve(total: &Sums) -> Result<[[f64; FEATURES]; 2], CusumFitError> {
    let ridge = 1e-9 * total.gram.trace() / FEATURES as f64;
    let a = total.gram + Gram::identity() * ridge;
    let chol = a.cholesky().ok_or(CusumFitError::Singular)?;
    let mut beta = [[0.0; FEATURES]; 2];
    for (b, xty) in beta.iter_mut().zip(&total.xty) {
        b.copy_from_slice(chol.solve(xty).as_slice());
    }
    Ok(beta)
}

/// Per test of the bank, the largest statistic of a healthy run (alarms off), over both joints.
fn run_max(proto: &ProtocolV2, case: &CaseV2, model: CusumModel) -> [f64; BANK] {
    let mut banks = [JointBank::default(); 2];
    let mut max = [0.0f64; BANK];
    signals(proto, case, model, |r, x, tf, tau| {
        for (j, b) in banks.iter_mut().enumerate() {
            // The diagnoser's own bank, with h = ∞: it never alarms, so it runs the whole run.
            b.step(
                &model,
                j,
                CusumDiagnoser::corrected(&model, j, r, x),
                tau[j],
                tf[j],
            );
            for (m, v) in max.iter_mut().zip(b.g.iter()) {
                *m = m.max(*v);
            }
        }
    });
    max
}

/// Per joint: the sums of the variance model's least squares, e² ≈ σ₀² + σ₁²·τ_f², over a run.
fn run_variance_sums(proto: &ProtocolV2, case: &CaseV2, model: CusumModel) -> [[f64; 5]; 2] {
    let mut s = [[0.0; 5]; 2];
    signals(proto, case, model, |r, x, tf, _| {
        for (j, sj) in s.iter_mut().enumerate() {
            let e2 = CusumDiagnoser::corrected(&model, j, r, x).powi(2);
            let t2 = tf[j] * tf[j];
            // n, Σt², Σt⁴, Σe², Σe²t²
            sj[0] += 1.0;
            sj[1] += t2;
            sj[2] += t2 * t2;
            sj[3] += e2;
            sj[4] += e2 * t2;
        }
    });
    s
}

/// σ₀, σ₁ from the summed variance regression; a negative coefficient (the noise floor alone
/// explains it) is dropped and the other refitted.
fn variance_model(s: &[f64; 5]) -> [f64; 2] {
    let [n, st, stt, se, set] = *s;
    let det = n * stt - st * st;
    let (mut a, mut b) = if det.abs() > 1e-12 {
        ((stt * se - st * set) / det, (n * set - st * se) / det)
    } else {
        (se / n, 0.0)
    };
    if b < 0.0 {
        (a, b) = (se / n, 0.0);
    }
    if a < 0.0 {
        (a, b) = (1e-12, set / stt.max(1e-12));
    }
    [a.max(1e-12).sqrt(), b.max(0.0).sqrt()]
}

/// The exponential tail of `maxima` over `hours`, and the threshold for `target` per hour.
pub fn tail_threshold(maxima: &[f64], hours: f64, target: f64) -> Option<(f64, f64, usize, f64)> {
    let n = maxima.len();
    let k = (n / 5).max(10);
    if n < k + 1 {
        return None;
    }
    let mut m = maxima.to_vec();
    m.sort_by(|a, b| b.total_cmp(a));
    let u = m[k];
    let s = m[..k].iter().map(|x| x - u).sum::<f64>() / k as f64;
    let s = s.max(1e-9);
    let h = u + s * (k as f64 / (hours * target)).ln();
    Some((u, s, k, h))
}

pub fn fit(cfg: &CusumFitConfig) -> Result<(CusumModel, CusumFitReport), CusumFitError> {
    let proto = ProtocolV2::new(cfg.seed, &cfg.profile)
        .map_err(|e| CusumFitError::Profile(e.to_string()))?;
    let plan = |runs| SplitPlan {
        healthy_runs: runs,
        cases_per_bin: [0; 4],
    };
    let train = proto.healthy(Split::Train, &plan(cfg.train_runs));
    let cal = proto.healthy(Split::Calibrate, &plan(cfg.calibrate_runs));
    let mut model = CusumModel::uncalibrated(cfg.k_o);

    let sums = par_map(
        &train,
        cfg.threads,
        |_, c| run_sums(&proto, c, model),
        || {},
    );
    let mut total = Sums::default();
    for s in &sums {
        total.gram += s.gram;
        for j in 0..2 {
            total.xty[j] += s.xty[j];
            total.yy[j] += s.yy[j];
        }
        total.n += s.n;
    }
    model.beta = solve(&total)?;
    let n = total.n.max(1) as f64;
    let raw_rms = std::array::from_fn(|j| (total.yy[j] / n).sqrt());
    let vs = par_map(
        &train,
        cfg.threads,
        |_, c| run_variance_sums(&proto, c, model),
        || {},
    );
    let mut vsum = [[0.0; 5]; 2];
    for v in &vs {
        for j in 0..2 {
            for i in 0..5 {
                vsum[j][i] += v[j][i];
            }
        }
    }
    model.sigma = std::array::from_fn(|j| variance_model(&vsum[j]));
    let corrected_rms = std::array::from_fn(|j| (vsum[j][3] / vsum[j][0].max(1.0)).sqrt());

    let maxima = par_map(&cal, cfg.threads, |_, c| run_max(&proto, c, model), || {});
    let hours = cal.len() as f64 * crate::protocol_v2::DURATION / 3600.0;
    let mut report = CusumFitReport {
        train_hours: train.len() as f64 * crate::protocol_v2::DURATION / 3600.0,
        calibrate_hours: hours,
        raw_rms,
        corrected_rms,
        sigma: model.sigma,
        tail_u: [0.0; BANK],
        tail_scale: [0.0; BANK],
        tail_k: 0,
        tail_n: maxima.len(),
        max_healthy: [0.0; BANK],
        h: [0.0; BANK],
    };
    // The target is shared among the bank's tests: an alarm is any of them crossing.
    let target = cfg.target_far_per_hour / BANK as f64;
    for b in 0..BANK {
        let m: Vec<f64> = maxima.iter().map(|x| x[b]).collect();
        let (u, s, k, h) =
            tail_threshold(&m, hours, target).ok_or(CusumFitError::TooFewRuns(cal.len()))?;
        report.tail_u[b] = u;
        report.tail_scale[b] = s;
        report.tail_k = k;
        report.max_healthy[b] = m.iter().cloned().fold(0.0, f64::max);
        report.h[b] = h.max(HEADROOM * report.max_healthy[b]);
    }
    model.h = report.h;
    model.h_clear = report.h[BANK - 1];
    Ok((model, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tail_threshold_solves_the_exponential_tail_for_the_target() {
        // Maxima 1..=100 over 10 h: k = 20, u = the 21st largest = 80, mean excess of
        // 81..=100 over 80 = 10.5; h = 80 + 10.5·ln(20 / (10·0.01)) = 80 + 10.5·ln 200.
        let m: Vec<f64> = (1..=100).map(f64::from).collect();
        let (u, s, k, h) = tail_threshold(&m, 10.0, 0.01).unwrap();
        assert_eq!((u, k), (80.0, 20));
        assert!((s - 10.5).abs() < 1e-12);
        assert!((h - (80.0 + 10.5 * 200f64.ln())).abs() < 1e-9);
        // At the threshold the fitted rate is the target.
        let rate = k as f64 / 10.0 * (-(h - u) / s).exp();
        assert!((rate - 0.01).abs() < 1e-12);
        assert!(tail_threshold(&m[..10], 1.0, 0.01).is_none());
    }
}
