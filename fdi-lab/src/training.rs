//! `fdi train`: the M-ANFIS estimators and approximators, their thresholds, and the observer's
//! calibration, all from the protocol's training and calibration runs, into one [`ModelFile`].
//!
//! Deterministic by construction: every simulation is a pure function of (seed, case), batches
//! run through [`par_map`] (results merged in index order), each ANFIS is trained by one thread
//! from fixed data, and nothing iterates a hash map. The same seed and options give the same
//! bytes on any machine with IEEE doubles and the same libm.

use crate::anfis_train::{self as anfis, Dataset, TrainOptions};
use crate::cusum_fit::{CusumFitConfig, CusumFitError};
use crate::dataset::{par_map, simulate_loop, Row};
use crate::protocol::{Case, Protocol, CALIBRATE, FAULT_TIME, TRAIN};
use controller::Gains;
use fdi::anfis::{Anfis, AnfisError};
use fdi::detect::{Calibrator, Residuals};
use fdi::manfis::{
    approximator_inputs, open_thresholds, Approximators, Estimator, EstimatorTarget,
    ManfisDiagnoser, ManfisModel, TickSignals, Variant, ACTIVATION_DELAY_S, CONTINUITY_S, N_INPUTS,
};
use fdi::model_file::{ModelFile, TrainingMeta};
use fdi::observer::{Observer, ObserverCalibration, ObserverModel};
use fdi::{no_torque, Diagnoser};
use ftc::FtcRule;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use ipc_types::FdiSample;
use ipc_types::DT;
use sim::{run, LoopConfig};
use std::ops::Range;
use std::time::Instant;

#[derive(Debug, Clone, PartialEq)]
pub struct TrainConfig {
    /// Seed of the protocol's trajectory draw.
    pub seed: u64,
    pub alphas: Vec<f64>,
    /// Trajectories whose runs train the estimators and approximators.
    pub train: Range<usize>,
    /// Trajectories whose healthy runs calibrate the residual bands (and the observer), and
    /// whose faulty runs calibrate the approximators' on-thresholds.
    pub calibrate: Range<usize>,
    /// Hybrid-learning epochs of each estimator / approximator.
    pub estimator_epochs: usize,
    pub approximator_epochs: usize,
    /// Every n-th tick of a run becomes a training row (after `skip_s`).
    pub estimator_stride: u64,
    pub approximator_stride: u64,
    /// Start-up time left out of the estimators' training rows (s).
    pub skip_s: f64,
    /// Residual checking starts here (s); see [`ManfisModel::arm_after_s`]. The estimators'
    /// rows start at the earlier of this and `skip_s`: they must cover every checked tick.
    pub arm_after_s: f64,
    /// The smallest |A| of the paper protocol's trajectory draw (ours 0.3, the text's 0).
    pub min_amplitude: f64,
    /// What the state estimators are fitted to (ours: residuals over the Euler predictor).
    pub estimator_target: EstimatorTarget,
    /// z-score every ANFIS's inputs (ours) or not (MATLAB's `anfis`).
    pub normalize_inputs: bool,
    /// Widening of the healthy residual extremes, as a fraction of the band's half-width.
    pub detect_margin: f64,
    /// The same for the observer's bands.
    pub observer_margin: f64,
    /// Approximator rows after the fault start this long after it (s).
    pub post_fault_skip_s: f64,
    /// [`Approximators::guard`] of the best variant.
    pub domain_guard: f64,
    /// Controller gains of every run (the shipped model: damped).
    pub gains: Gains,
    /// Name of `gains` for the model's metadata (a preset of [`Gains::preset`]).
    pub gains_name: &'static str,
    /// The `cusum` method's fit: protocol v2's train and calibrate splits of a plant profile
    /// (its seed is this config's `seed`, its threads this config's).
    pub cusum: CusumFitConfig,
    /// None: the paper's protocol (on its ideal plant); Some(profile): protocol v2's splits on
    /// that plant profile ([`RunPlan::v2`]; `seed` is then the v2 seed, `alphas`, `train` and
    /// `calibrate` unused).
    pub profile: Option<String>,
    pub threads: usize,
    pub progress: bool,
}

impl TrainConfig {
    /// What `fdi train` uses (and what built `models/default.fdim` with the default seed).
    pub fn standard(seed: u64, alphas: &[f64]) -> Self {
        Self {
            seed,
            alphas: alphas.to_vec(),
            train: TRAIN,
            calibrate: CALIBRATE,
            estimator_epochs: 10,
            approximator_epochs: 10,
            estimator_stride: 5,
            approximator_stride: 20,
            skip_s: 1.0,
            // The start transient from q(0) = (0.1, 0) decays with the loop's slowest poles
            // (−2.17 ± 5.22j): an initial error of up to ~1.1 rad is down to the healthy
            // tracking level (~1e-3 rad) only after ~3 s, and until then the estimators
            // extrapolate (residuals up to 30× the steady-state extremes at 1–2 s).
            arm_after_s: 3.0,
            min_amplitude: controller::trajectory::FAMILY_MIN_AMPLITUDE,
            estimator_target: EstimatorTarget::Residual,
            normalize_inputs: true,
            // Band = healthy extreme ± 3 half-widths (4× a symmetric extreme). Extremes of one
            // half of the calibration runs differ from the other half's by up to 1.9×, and the
            // derivative residual of a fresh draw of trajectories reached 3.5× the calibrated
            // extreme (seed 99), while a fault's residuals exceed the healthy extremes ≥ 50×
            // within 0.5 s: the wide band costs no detection delay (every fault is still
            // caught on its first tick).
            detect_margin: 3.0,
            observer_margin: 1.0,
            post_fault_skip_s: 2.0,
            domain_guard: 0.25,
            gains: Gains::damped(),
            gains_name: "damped",
            cusum: CusumFitConfig::standard(seed, "ideal"),
            profile: None,
            threads: 2,
            progress: false,
        }
    }

    /// What `fdi train --profile PROFILE` uses: [`TrainConfig::standard`]'s options on
    /// protocol v2's splits (`seed` the v2 seed; what built `models/realistic.fdim` with the
    /// default v2 seed and "realistic").
    pub fn v2(seed: u64, profile: &str) -> Self {
        Self {
            seed,
            profile: Some(profile.to_string()),
            cusum: CusumFitConfig::standard(seed, profile),
            // The v2 runs start on their reference, so there is no start transient to wait
            // out; the paper's 3 s are kept so that both protocols arm alike.
            // The validate split's checking error still fell at the 10th epoch (MATLAB's
            // default) for every estimator and approximator; it picks the epoch among 20.
            estimator_epochs: 20,
            approximator_epochs: 20,
            // v2's onsets fall anywhere in [8, 30) s and the lost arms' rows are dropped, so
            // every other tick of the paper's stride keeps the approximator rows at ~20 000.
            approximator_stride: 10,
            // No floor under the margins chosen on the validate split (V2_MARGIN_HEADROOM ×
            // what its healthy runs need): the paper model's 3 and 1 were picked after looking
            // at evaluation draws of the ideal plant.
            detect_margin: 0.0,
            observer_margin: 0.0,
            ..Self::standard(seed, &crate::protocol::DEFAULT_ALPHAS)
        }
    }

    /// The paper's text read as literally as it allows (docs/FDI.md, "The like-for-like paper
    /// row"): its printed gains; trajectory amplitudes anywhere in [−1, 1]; estimators that output q̂(t), q̂̇(t) themselves; no input
    /// normalization (MATLAB's `anfis`); bands = the healthy extremes of the 80 calibration
    /// runs with no margin, checked "at any time", i.e. from the first tick on.
    pub fn paper_literal(seed: u64, alphas: &[f64]) -> Self {
        Self {
            gains: Gains::paper_literal(),
            gains_name: "paper-literal",
            min_amplitude: 0.0,
            estimator_target: EstimatorTarget::Raw,
            normalize_inputs: false,
            detect_margin: 0.0,
            arm_after_s: 0.0,
            ..Self::standard(seed, alphas)
        }
    }

    /// Where the estimators' training rows start (s).
    pub fn rows_from_s(&self) -> f64 {
        self.skip_s.min(self.arm_after_s)
    }

    pub fn protocol_text(&self) -> String {
        let text = format!(
            "{} trajectories (seed {}), alphas {:?}; train {}-{}, calibrate {}-{}, test {}-{}",
            crate::protocol::TRAJECTORIES,
            self.seed,
            self.alphas,
            self.train.start,
            self.train.end - 1,
            self.calibrate.start,
            self.calibrate.end - 1,
            crate::protocol::TEST.start,
            crate::protocol::TEST.end - 1
        );
        let text = format!(
            "{text}; cusum on protocol v2 {} (seed {}): {} train + {} calibrate healthy runs",
            self.cusum.profile, self.seed, self.cusum.train_runs, self.cusum.calibrate_runs
        );
        // The shipped model's choices say nothing (its file must not change).
        let mut text = text;
        if self.gains != Gains::damped() {
            text.push_str(&format!("; gains {}", self.gains_name));
        }
        if self.estimator_target != EstimatorTarget::Residual {
            text.push_str(&format!(
                "; estimator target {}",
                self.estimator_target.name()
            ));
        }
        if !self.normalize_inputs {
            text.push_str("; inputs not normalized");
        }
        let std = Self::standard(self.seed, &self.alphas);
        if self.min_amplitude != std.min_amplitude {
            text.push_str(&format!("; |A| in [{}, 1]", self.min_amplitude));
        }
        if self.arm_after_s != std.arm_after_s {
            text.push_str(&format!("; armed at {} s", self.arm_after_s));
        }
        if self.detect_margin != std.detect_margin {
            text.push_str(&format!("; band margin {}", self.detect_margin));
        }
        text
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("training {name}: {source}")]
    Anfis { name: String, source: AnfisError },
    #[error("invalid training configuration: {0}")]
    Config(String),
    #[error("the trained model is invalid: {0}")]
    Invalid(String),
    #[error("fitting the cusum method: {0}")]
    Cusum(#[from] CusumFitError),
}

/// The model file plus what is not part of it (wall times vary from run to run, and the file
/// must be reproducible bit for bit).
#[derive(Debug, Clone)]
pub struct Trained {
    pub file: ModelFile,
    /// Wall time of each phase (s), in order.
    pub timings: Vec<(String, f64)>,
}

/// Progress bars, or hidden ones.
pub struct Bars(Option<MultiProgress>);

impl Bars {
    pub fn new(show: bool) -> Self {
        Self(show.then(MultiProgress::new))
    }

    pub fn bar(&self, len: u64, msg: &str) -> ProgressBar {
        let Some(m) = &self.0 else {
            return ProgressBar::hidden();
        };
        let pb = m.add(ProgressBar::new(len));
        pb.set_style(
            ProgressStyle::with_template("{prefix:>28} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        pb.set_prefix(msg.to_string());
        pb
    }
}

/// Per-run extremes of the residual fields of fdi samples (r_q, r_q̇, (r_q)', f̂).
#[derive(Debug, Clone, Copy)]
struct Extremes {
    lo: [f64; 8],
    hi: [f64; 8],
}

impl Default for Extremes {
    fn default() -> Self {
        Self {
            lo: [f64::INFINITY; 8],
            hi: [f64::NEG_INFINITY; 8],
        }
    }
}

impl Extremes {
    fn fields(s: &FdiSample) -> [f64; 8] {
        [
            s.r_q[0],
            s.r_q[1],
            s.r_qd[0],
            s.r_qd[1],
            s.r_q_dot[0],
            s.r_q_dot[1],
            s.f_hat[0],
            s.f_hat[1],
        ]
    }

    fn add(&mut self, s: &FdiSample) {
        for (i, v) in Self::fields(s).into_iter().enumerate() {
            self.lo[i] = self.lo[i].min(v);
            self.hi[i] = self.hi[i].max(v);
        }
    }

    /// Two samples holding the minima and the maxima (none if nothing was added).
    fn samples(&self) -> Vec<FdiSample> {
        if self.lo[0] > self.hi[0] {
            return vec![];
        }
        [self.lo, self.hi]
            .iter()
            .map(|v| FdiSample {
                r_q: [v[0], v[1]],
                r_qd: [v[2], v[3]],
                r_q_dot: [v[4], v[5]],
                f_hat: [v[6], v[7]],
                ..Default::default()
            })
            .collect()
    }
}

/// Largest level |x| stays above for `n` consecutive samples (max over windows of the window's
/// min |x|; 0 if x is shorter than n). A continuity filter that needs n samples above θ never
/// passes iff θ ≥ this.
pub fn sustained_level(x: &[f64], n: usize) -> f64 {
    if n == 0 || x.len() < n {
        return 0.0;
    }
    // Monotonic deque of indices with increasing |x|: the front is the window minimum.
    let mut dq = std::collections::VecDeque::with_capacity(n);
    let mut best: f64 = 0.0;
    for i in 0..x.len() {
        let v = x[i].abs();
        while dq.back().is_some_and(|&b: &usize| x[b].abs() >= v) {
            dq.pop_back();
        }
        dq.push_back(i);
        if dq.front().is_some_and(|&f| f + n <= i) {
            dq.pop_front();
        }
        if i + 1 >= n {
            best = best.max(x[*dq.front().expect("non-empty")].abs());
        }
    }
    best
}

fn rmse_of(errors: impl Iterator<Item = f64>) -> f64 {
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
fn train_one(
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
struct Fitted {
    model: Anfis,
    /// The epoch kept (0-based).
    epoch: usize,
    train_rmse: f64,
    check_rmse: f64,
    /// The affine least-squares fit of the same inputs on the checking data (NaN without).
    linear_check_rmse: f64,
    /// The ANFIS checked worse than that fit, and the model is the fit written as an ANFIS.
    linear_fallback: bool,
}

/// A closed-loop run of the training (no FTC): its configuration, an id for its rows (the
/// trajectory index in the paper's protocol, the case index in protocol v2) and its faults as
/// (joint, onset time) in time order, none when healthy.
#[derive(Debug, Clone)]
pub struct TrainRun {
    pub id: usize,
    pub cfg: LoopConfig,
    pub faults: Vec<(u32, f64)>,
}

/// The runs of each phase of the training, and how the phases use them.
#[derive(Debug, Clone)]
pub struct RunPlan {
    /// Healthy: the estimators' training rows.
    pub estimator: Vec<TrainRun>,
    /// Healthy, never trained on: the estimators' held-out scores (and their checking data with
    /// `check_epochs`).
    pub estimator_check: Vec<TrainRun>,
    /// Healthy: the residual bands (M-ANFIS and observer).
    pub calibrate: Vec<TrainRun>,
    /// Faulty: the approximators' training rows.
    pub approximator: Vec<TrainRun>,
    /// Faulty: the approximators' checking data (empty: none).
    pub approximator_check: Vec<TrainRun>,
    /// Faulty on one joint: the approximators' on-thresholds.
    pub on_threshold: Vec<TrainRun>,
    /// Healthy: the band margin is chosen on these (empty: the configured margin as it is).
    pub validate: Vec<TrainRun>,
    /// Keep each ANFIS's epoch of the lowest checking RMSE (else the lowest training RMSE's).
    pub check_epochs: bool,
    /// A faulty run's approximator rows end where the measured tracking error |q_ref − q| of a
    /// joint first exceeds this (rad): past it the arm is lost and the states run far outside
    /// anything an approximator should be fitted to.
    pub lost_rad: Option<f64>,
    /// The model's `meta.protocol`.
    pub protocol_text: String,
}

/// Protocol v2's runs used for the estimators' checking data: the first 40 healthy runs of the
/// validate split (32 min, as many rows as the paper protocol's 30 held-out runs).
pub const V2_ESTIMATOR_CHECK_RUNS: usize = 40;
/// The smallest α of protocol v2's validate cases that calibrate the on-thresholds: the
/// isolation goal of issue 13 is for α ≥ 0.2, and the on-threshold is the geometric mean of the
/// healthy joint's level and the weakest faulty one, so the 0.05 bin would put it at the
/// noise level.
pub const V2_ON_THRESHOLD_MIN_ALPHA: f64 = 0.2;
/// The band margin under protocol v2 is the larger of the configured one (a floor; 0 in
/// [`TrainConfig::v2`]) and this times the smallest margin that keeps every validate healthy run
/// (5 h) inside the bands: the test split runs twice as long, and the extremes of a light-tailed
/// residual grow slowly with the length. Fixed before any test-split run of a margin so chosen.
pub const V2_MARGIN_HEADROOM: f64 = 1.5;
/// The arm counts as lost once the measured tracking error of a joint exceeds this (rad). On the
/// validate split's 48 abrupt runs with α ≥ 0.2 (seed 271828), every run with α < 0.5 recovered
/// from its post-fault transient, which peaked at 0.26 rad at most; the 15 runs that passed
/// 0.5 rad peaked at 0.98 rad or more (most of those with α ≥ 0.65 at 60–116 rad: lost).
pub const V2_LOST_RAD: f64 = 0.5;

impl RunPlan {
    /// The paper's protocol (what built `models/default.fdim`).
    pub fn paper(cfg: &TrainConfig) -> Self {
        let mut protocol = Protocol::with_min_amplitude(cfg.seed, &cfg.alphas, cfg.min_amplitude);
        protocol.gains = cfg.gains;
        let runs = |cases: Vec<Case>| -> Vec<TrainRun> {
            cases
                .iter()
                .map(|c| TrainRun {
                    id: c.trajectory,
                    cfg: protocol.loop_config(c, FtcRule::None),
                    faults: c.fault.map(|(j, _)| (j, FAULT_TIME)).into_iter().collect(),
                })
                .collect()
        };
        // The calibration trajectories past the training range are never trained on: held out.
        let held_out = cfg.train.end.max(cfg.calibrate.start)..cfg.calibrate.end;
        Self {
            estimator: runs(protocol.healthy_cases(cfg.train.clone())),
            estimator_check: runs(protocol.healthy_cases(held_out)),
            calibrate: runs(protocol.healthy_cases(cfg.calibrate.clone())),
            approximator: runs(protocol.faulty_cases(cfg.train.clone())),
            approximator_check: vec![],
            on_threshold: runs(protocol.faulty_cases(cfg.calibrate.clone())),
            validate: vec![],
            check_epochs: false,
            lost_rad: None,
            protocol_text: cfg.protocol_text(),
        }
    }

    /// Protocol v2 on plant profile `profile` (docs/FDI.md, "Retrained on the realistic
    /// plant"): train split → estimators and approximators; validate split → their checking
    /// data, the on-thresholds and the band margin; calibrate split → the bands. The test
    /// split is never drawn.
    pub fn v2(cfg: &TrainConfig, profile: &str) -> Result<Self, TrainError> {
        use crate::protocol_v2::{Family, ProtocolV2, Split};
        if cfg.gains != Gains::damped() {
            return Err(TrainError::Config(
                "protocol v2 runs the damped gains only".into(),
            ));
        }
        let p =
            ProtocolV2::new(cfg.seed, profile).map_err(|e| TrainError::Config(e.to_string()))?;
        let runs = |cases: &[crate::protocol_v2::CaseV2]| -> Vec<TrainRun> {
            cases
                .iter()
                .map(|c| TrainRun {
                    id: c.index,
                    cfg: p.loop_config(c, FtcRule::None),
                    faults: c.faults.iter().map(|f| (f.joint, f.time)).collect(),
                })
                .collect()
        };
        // Abrupt steps, as the paper's approximators were trained on; the two-joint family adds
        // the second joint's step with the first still on.
        let steps = |split: Split| {
            let all = p.faulty(split, &split.plan());
            all.into_iter()
                .filter(|c| matches!(c.family, Some(Family::Abrupt | Family::TwoJoint)))
                .collect::<Vec<_>>()
        };
        let validate = p.healthy(Split::Validate, &Split::Validate.plan());
        let on: Vec<_> = p
            .faulty(Split::Validate, &Split::Validate.plan())
            .into_iter()
            .filter(|c| c.family == Some(Family::Abrupt) && c.alpha() >= V2_ON_THRESHOLD_MIN_ALPHA)
            .collect();
        let train_plan = Split::Train.plan();
        let text = format!(
            "protocol v2, profile {profile}, seed {}: estimators on the train split's {} healthy \
             runs (epoch by checking RMSE on {} validate healthy runs); bands on the calibrate \
             split's {} healthy runs, margin from the validate split's {} healthy runs; \
             approximators on the train split's abrupt and two-joint runs (epoch by checking \
             RMSE on the validate split's); on-thresholds on the validate split's abrupt runs \
             with alpha >= {}; test split unused",
            cfg.seed,
            train_plan.healthy_runs,
            V2_ESTIMATOR_CHECK_RUNS,
            Split::Calibrate.plan().healthy_runs,
            validate.len(),
            V2_ON_THRESHOLD_MIN_ALPHA
        );
        Ok(Self {
            estimator: runs(&p.healthy(Split::Train, &train_plan)),
            estimator_check: runs(&validate[..V2_ESTIMATOR_CHECK_RUNS.min(validate.len())]),
            calibrate: runs(&p.healthy(Split::Calibrate, &Split::Calibrate.plan())),
            approximator: runs(&steps(Split::Train)),
            approximator_check: runs(&steps(Split::Validate)),
            on_threshold: runs(&on),
            validate: runs(&validate),
            check_epochs: true,
            lost_rad: Some(V2_LOST_RAD),
            protocol_text: text,
        })
    }
}

/// The estimators' rows of healthy runs: from `skip_s` on, every `stride`-th tick.
fn run_rows(
    runs: &[TrainRun],
    skip_s: f64,
    stride: u64,
    threads: usize,
    pb: &ProgressBar,
) -> Vec<Row> {
    par_map(
        runs,
        threads,
        |_, r| {
            simulate_loop(&r.cfg, r.id, 0, None, |row, _| {
                (row.t + 1e-9 >= skip_s && row.tick % stride.max(1) == 0).then_some(*row)
            })
        },
        || pb.inc(1),
    )
    .into_iter()
    .flatten()
    .collect()
}

/// The approximators' rows of faulty runs: after the first fault plus `post_fault_skip_s`
/// (target f_j: α·τ on the faulty joint, 0 on the other), except within `post_fault_skip_s` of
/// a later fault's onset, and before it (target 0) four times sparser; up to where the arm is
/// lost (`plan.lost_rad`).
fn approximator_rows(
    runs: &[TrainRun],
    cfg: &TrainConfig,
    lost_rad: Option<f64>,
    threads: usize,
    pb: &ProgressBar,
) -> Vec<Row> {
    let stride = cfg.approximator_stride.max(1);
    par_map(
        runs,
        threads,
        |_, run| {
            let first = run.faults.first().map_or(f64::INFINITY, |f| f.1);
            let post_from = first + cfg.post_fault_skip_s;
            let later = run.faults.get(1..).unwrap_or_default();
            let fault_joint = run.faults.first().map_or(0, |f| f.0);
            let mut lost = false;
            simulate_loop(&run.cfg, run.id, fault_joint, None, |r, rec| {
                if let Some(lim) = lost_rad {
                    let e = (0..2).map(|j| (rec.torque.q_ref[j] - rec.state.q[j]).abs());
                    lost |= e.fold(0.0, f64::max) > lim;
                }
                let keep = if lost {
                    false
                } else if r.t + 1e-9 >= post_from {
                    let settling = later
                        .iter()
                        .any(|&(_, t)| r.t + 1e-9 >= t && r.t + 1e-9 < t + cfg.post_fault_skip_s);
                    !settling && r.tick % stride == 0
                } else {
                    r.t + 1e-9 >= cfg.arm_after_s && r.t < first && r.tick % (4 * stride) == 0
                };
                keep.then_some(*r)
            })
        },
        || pb.inc(1),
    )
    .into_iter()
    .flatten()
    .collect()
}

/// The M-ANFIS and observer residual extremes of each healthy run (residuals from the arming
/// times on), with `model`'s estimators and open bands.
fn residual_extremes(
    runs: &[TrainRun],
    model: &ManfisModel,
    arm_after_s: f64,
    threads: usize,
    pb: &ProgressBar,
) -> Vec<(Extremes, Extremes)> {
    par_map(
        runs,
        threads,
        |_, r| {
            let mut manfis = ManfisDiagnoser::new(model, Variant::Best, 0);
            let mut obs = Observer::new(ObserverModel::uncalibrated(), 0);
            let mut cal = Extremes::default();
            let mut ocal = Extremes::default();
            let mut prev = no_torque();
            run(&r.cfg, None, |r| {
                let m = manfis.step(&r.state, &prev);
                let o = obs.step(&r.state, &prev);
                prev = r.torque;
                if m.valid == 1 && r.state.t + 1e-9 >= arm_after_s {
                    cal.add(&m);
                }
                if o.valid == 1 && r.state.t + 1e-9 >= fdi::detect::ARM_AFTER_S {
                    ocal.add(&o);
                }
            });
            (cal, ocal)
        },
        || pb.inc(1),
    )
}

/// The margin (as in [`Calibrator::thresholds`]) that bands of the extremes `base` would need
/// to contain the extremes `seen`, per residual field of [`Extremes`]; 0 where they already do.
fn needed_margin(base: &Extremes, seen: &Extremes) -> [f64; 8] {
    std::array::from_fn(|i| {
        let (lo, hi) = (base.lo[i], base.hi[i]);
        let half = (hi - lo).max(1e-12) / 2.0;
        ((seen.hi[i] - hi) / half)
            .max((lo - seen.lo[i]) / half)
            .max(0.0)
    })
}

impl Extremes {
    fn merge(&mut self, o: &Extremes) {
        for i in 0..8 {
            self.lo[i] = self.lo[i].min(o.lo[i]);
            self.hi[i] = self.hi[i].max(o.hi[i]);
        }
    }
}

/// Trains everything on the paper's protocol, or on protocol v2 with `cfg.profile`; see the
/// module docs.
pub fn train(cfg: &TrainConfig) -> Result<Trained, TrainError> {
    if cfg.estimator_epochs == 0 || cfg.approximator_epochs == 0 {
        return Err(TrainError::Config("epochs must be at least 1".into()));
    }
    let plan = match &cfg.profile {
        None => {
            if cfg.train.is_empty() || cfg.calibrate.is_empty() || cfg.alphas.is_empty() {
                return Err(TrainError::Config(
                    "empty training or calibration range, or no alphas".into(),
                ));
            }
            if !(0.0..1.0).contains(&cfg.min_amplitude) {
                return Err(TrainError::Config(format!(
                    "the smallest trajectory amplitude must be in [0, 1), got {}",
                    cfg.min_amplitude
                )));
            }
            RunPlan::paper(cfg)
        }
        Some(p) => RunPlan::v2(cfg, p)?,
    };
    train_plan(cfg, &plan)
}

/// Trains everything from the runs of `plan`.
pub fn train_plan(cfg: &TrainConfig, plan: &RunPlan) -> Result<Trained, TrainError> {
    if plan.estimator.is_empty() || plan.calibrate.is_empty() || plan.approximator.is_empty() {
        return Err(TrainError::Config(
            "a plan needs estimator, calibration and approximator runs".into(),
        ));
    }
    if plan.on_threshold.iter().any(|r| r.faults.is_empty())
        || plan.approximator.iter().any(|r| r.faults.is_empty())
    {
        return Err(TrainError::Config(
            "approximator and on-threshold runs must be faulty".into(),
        ));
    }
    let bars = Bars::new(cfg.progress);
    let threads = cfg.threads.max(1);
    let mut timings = Vec::new();
    let mut meta = TrainingMeta {
        seed: cfg.seed,
        protocol: plan.protocol_text.clone(),
        created_by: match &cfg.profile {
            None => format!(
                "fdi {} train --seed {} (estimator epochs {}, approximator epochs {})",
                env!("CARGO_PKG_VERSION"),
                cfg.seed,
                cfg.estimator_epochs,
                cfg.approximator_epochs
            ),
            Some(p) => format!(
                "fdi {} train --profile {p} --seed {} (estimator epochs {}, approximator epochs {})",
                env!("CARGO_PKG_VERSION"),
                cfg.seed,
                cfg.estimator_epochs,
                cfg.approximator_epochs
            ),
        },
        ..Default::default()
    };
    let mut clock = Instant::now();
    let mut lap = |name: &str, timings: &mut Vec<(String, f64)>| {
        timings.push((name.to_string(), clock.elapsed().as_secs_f64()));
        clock = Instant::now();
    };

    // 1. Healthy runs: the estimators' rows, and the held-out ones.
    let pb = bars.bar(
        (plan.estimator.len() + plan.estimator_check.len()) as u64,
        "simulate healthy runs",
    );
    let rows = run_rows(
        &plan.estimator,
        cfg.rows_from_s(),
        cfg.estimator_stride,
        threads,
        &pb,
    );
    let held = run_rows(
        &plan.estimator_check,
        cfg.rows_from_s(),
        cfg.estimator_stride,
        threads,
        &pb,
    );
    pb.finish();
    lap("simulate healthy runs", &mut timings);

    // 2. The four estimators, in parallel.
    let sig: Vec<TickSignals> = rows.iter().map(TickSignals::from).collect();
    let held_sig: Vec<TickSignals> = held.iter().map(TickSignals::from).collect();
    let x: Vec<f64> = sig.iter().flat_map(|s| s.estimator_inputs()).collect();
    let held_x: Vec<f64> = held_sig.iter().flat_map(|s| s.estimator_inputs()).collect();
    let outputs = cfg.estimator_target.outputs();
    let est_bars: Vec<ProgressBar> = outputs
        .iter()
        .map(|o| {
            bars.bar(
                cfg.estimator_epochs as u64,
                &format!("estimator {}", o.name()),
            )
        })
        .collect();
    let trained = par_map(
        &outputs,
        threads,
        |i, o| {
            let y = sig.iter().map(|s| o.target(s)).collect();
            let check = (plan.check_epochs && !held_sig.is_empty()).then(|| {
                (
                    held_x.clone(),
                    held_sig.iter().map(|s| o.target(s)).collect(),
                )
            });
            train_one(
                &format!("estimator {}", o.name()),
                x.clone(),
                y,
                check,
                cfg.estimator_epochs,
                cfg.normalize_inputs,
                true,
                &est_bars[i],
            )
        },
        || {},
    );
    let mut estimators = Vec::new();
    for (o, r) in outputs.iter().zip(trained) {
        let fitted = r?;
        let e = Estimator {
            output: *o,
            anfis: fitted.model,
        };
        let n = o.name();
        meta.data_rows
            .insert(format!("estimator.{n}"), sig.len() as u64);
        meta.metrics
            .insert(format!("estimator.{n}.train_rmse"), fitted.train_rmse);
        meta.metrics.insert(
            format!("estimator.{n}.train_euler_rmse"),
            rmse_of(sig.iter().map(|s| o.euler_error(s))),
        );
        meta.metrics.insert(
            format!("estimator.{n}.heldout_rmse"),
            rmse_of(held_sig.iter().map(|s| o.truth(s) - e.predict(s))),
        );
        meta.metrics.insert(
            format!("estimator.{n}.heldout_euler_rmse"),
            rmse_of(held_sig.iter().map(|s| o.euler_error(s))),
        );
        if plan.check_epochs {
            meta.metrics
                .insert(format!("estimator.{n}.epoch"), (fitted.epoch + 1) as f64);
            meta.metrics.insert(
                format!("estimator.{n}.heldout_linear_rmse"),
                fitted.linear_check_rmse,
            );
        }
        // Only when it fires, so that a model it leaves alone keeps its bytes.
        if fitted.linear_fallback {
            meta.metrics
                .insert(format!("estimator.{n}.linear_fallback"), 1.0);
        }
        estimators.push(e);
    }
    drop(x);
    drop(held_x);
    lap("train estimators", &mut timings);

    // Placeholder approximators (never consulted with open thresholds) so that the
    // diagnoser can record residuals for calibration.
    let placeholder = |v: Variant| -> Result<Approximators, TrainError> {
        let zero = Dataset::new(vec![0.0; N_INPUTS], N_INPUTS, vec![0.0])
            .and_then(|d| anfis::initial_model(&d, 2));
        let m = zero.map_err(|source| TrainError::Anfis {
            name: "placeholder".into(),
            source,
        })?;
        Ok(Approximators {
            variant: v,
            anfis: [m.clone(), m],
            on_threshold: [f64::INFINITY; 2],
            domain: [[(0.0, 0.0); N_INPUTS]; 2],
            guard: None,
        })
    };
    let mut model = ManfisModel {
        estimators,
        thresholds: open_thresholds(),
        arm_after_s: cfg.arm_after_s,
        approximators: vec![placeholder(Variant::Best)?, placeholder(Variant::Paper)?],
        activation_delay_s: ACTIVATION_DELAY_S,
        continuity_s: CONTINUITY_S,
        alpha_tau_s: 2.0,
    };

    // 3. Residual bands (M-ANFIS and observer) from the healthy calibration runs.
    let pb = bars.bar(plan.calibrate.len() as u64, "calibrate residual bands");
    let cals = residual_extremes(&plan.calibrate, &model, cfg.arm_after_s, threads, &pb);
    pb.finish();
    let mut cal = Calibrator::default();
    let mut ocal = ObserverCalibration::default();
    // Per-run extremes, merged in case order: the bands equal those of one pass over all
    // samples.
    let (mut all_m, mut all_o) = (Extremes::default(), Extremes::default());
    for (c, o) in &cals {
        all_m.merge(c);
        all_o.merge(o);
        for x in c.samples() {
            cal.add(&Residuals {
                r_q: x.r_q,
                r_qd: x.r_qd,
                r_q_dot: x.r_q_dot,
            });
        }
        for x in o.samples() {
            ocal.add(&x);
        }
    }
    let mut detect_margin = cfg.detect_margin;
    let mut observer_margin = cfg.observer_margin;
    lap("calibrate residual bands", &mut timings);
    if !plan.validate.is_empty() {
        // The margin each family of bands needs on the validate runs: M-ANFIS alarms on
        // r_q, r_q̇, (r_q)' (fields 0–5), the observer on those and its momentum residual
        // (fields 6–7, −f̂).
        let pb = bars.bar(plan.validate.len() as u64, "validate residual bands");
        let vals = residual_extremes(&plan.validate, &model, cfg.arm_after_s, threads, &pb);
        pb.finish();
        let (mut vm, mut vo) = (Extremes::default(), Extremes::default());
        for (c, o) in &vals {
            vm.merge(c);
            vo.merge(o);
        }
        let need_m = needed_margin(&all_m, &vm)[..6]
            .iter()
            .fold(0.0f64, |a, &b| a.max(b));
        let need_o = needed_margin(&all_o, &vo)
            .iter()
            .fold(0.0f64, |a, &b| a.max(b));
        detect_margin = detect_margin.max(V2_MARGIN_HEADROOM * need_m);
        observer_margin = observer_margin.max(V2_MARGIN_HEADROOM * need_o);
        meta.metrics
            .insert("validate.detect_margin_needed".into(), need_m);
        meta.metrics
            .insert("validate.observer_margin_needed".into(), need_o);
        meta.data_rows
            .insert("validate_runs".into(), plan.validate.len() as u64);
        lap("validate residual bands", &mut timings);
    }
    model.thresholds = cal.thresholds(detect_margin);
    let observer = ocal.model(observer_margin);
    meta.metrics.insert("detect_margin".into(), detect_margin);
    meta.metrics
        .insert("observer_margin".into(), observer_margin);
    meta.data_rows
        .insert("calibration_runs".into(), plan.calibrate.len() as u64);

    // 4. Approximator rows from the faulty training runs (and the checking ones).
    let pb = bars.bar(
        (plan.approximator.len() + plan.approximator_check.len()) as u64,
        "simulate faulty runs",
    );
    let approx_rows = approximator_rows(&plan.approximator, cfg, plan.lost_rad, threads, &pb);
    let check_rows = approximator_rows(&plan.approximator_check, cfg, plan.lost_rad, threads, &pb);
    pb.finish();
    lap("simulate faulty runs", &mut timings);

    let feats: Vec<TickSignals> = approx_rows.iter().map(TickSignals::from).collect();
    let check_feats: Vec<TickSignals> = check_rows.iter().map(TickSignals::from).collect();
    let jobs: Vec<(Variant, usize)> = Variant::ALL
        .iter()
        .flat_map(|&v| [(v, 0), (v, 1)])
        .collect();
    let ap_bars: Vec<ProgressBar> = jobs
        .iter()
        .map(|(v, j)| {
            bars.bar(
                cfg.approximator_epochs as u64,
                &format!("{} f{}", v.name(), j + 1),
            )
        })
        .collect();
    let trained = par_map(
        &jobs,
        threads,
        |i, &(v, j)| {
            let x: Vec<f64> = feats
                .iter()
                .flat_map(|s| approximator_inputs(v, s))
                .collect();
            let y: Vec<f64> = approx_rows.iter().map(|r| r.f[j]).collect();
            let mut domain = [(f64::INFINITY, f64::NEG_INFINITY); N_INPUTS];
            for row in x.chunks_exact(N_INPUTS) {
                for (d, v) in domain.iter_mut().zip(row) {
                    *d = (d.0.min(*v), d.1.max(*v));
                }
            }
            let check = (plan.check_epochs && !check_rows.is_empty()).then(|| {
                (
                    check_feats
                        .iter()
                        .flat_map(|s| approximator_inputs(v, s))
                        .collect(),
                    check_rows.iter().map(|r| r.f[j]).collect(),
                )
            });
            train_one(
                &format!("{} f{}", v.name(), j + 1),
                x,
                y,
                check,
                cfg.approximator_epochs,
                cfg.normalize_inputs,
                // The paper's approximators stay as the paper describes them, even where a
                // plane checks better (its f1 on the realistic plant, docs/FDI.md).
                v != Variant::Paper,
                &ap_bars[i],
            )
            .map(|f| (f, domain))
        },
        || {},
    );
    let mut fitted = Vec::new();
    for ((v, j), r) in jobs.iter().zip(trained) {
        let (f, domain) = r?;
        let key = format!("approximator.{}.f{}", v.name(), j + 1);
        meta.metrics
            .insert(format!("{key}.train_rmse"), f.train_rmse);
        meta.data_rows.insert(key.clone(), approx_rows.len() as u64);
        if plan.check_epochs {
            meta.metrics
                .insert(format!("{key}.epoch"), (f.epoch + 1) as f64);
            meta.metrics
                .insert(format!("{key}.check_rmse"), f.check_rmse);
            meta.metrics
                .insert(format!("{key}.check_linear_rmse"), f.linear_check_rmse);
            meta.data_rows
                .insert(format!("{key}.check"), check_rows.len() as u64);
        }
        if f.linear_fallback {
            meta.metrics.insert(format!("{key}.linear_fallback"), 1.0);
        }
        fitted.push((f.model, domain));
    }
    let mut fitted = fitted.into_iter();
    for v in Variant::ALL {
        let (m1, d1) = fitted.next().expect("two per variant");
        let (m2, d2) = fitted.next().expect("two per variant");
        model.approximators[v.index()] = Approximators {
            variant: v,
            anfis: [m1, m2],
            on_threshold: [f64::INFINITY; 2],
            domain: [d1, d2],
            guard: (v == Variant::Best).then_some(cfg.domain_guard),
        };
    }
    drop(feats);
    drop(approx_rows);
    drop(check_feats);
    drop(check_rows);
    lap("train approximators", &mut timings);

    // 5. On-thresholds from the faulty calibration runs: the healthy joint's output, from the
    //    approximators' activation on, must never stay above its threshold for the continuity
    //    time.
    let pb = bars.bar(plan.on_threshold.len() as u64, "calibrate on-thresholds");
    let n_cont = (model.continuity_s / DT).round() as usize + 1;
    let levels = par_map(
        &plan.on_threshold,
        threads,
        |_, r| on_levels(r, &model, n_cont, plan.lost_rad),
        || pb.inc(1),
    );
    pb.finish();
    if plan.lost_rad.is_some() {
        meta.data_rows.insert(
            "on_threshold_runs".into(),
            levels.iter().filter(|l| l.is_some()).count() as u64,
        );
        meta.data_rows.insert(
            "on_threshold_runs_lost".into(),
            levels.iter().filter(|l| l.is_none()).count() as u64,
        );
    }
    for v in Variant::ALL {
        let mut healthy = [0.0f64; 2];
        let mut faulty_min = [f64::INFINITY; 2];
        for (run, l) in plan.on_threshold.iter().zip(&levels) {
            let Some(l) = l else { continue };
            let fj = run.faults[0].0 as usize - 1;
            let l = l[v.index()];
            healthy[1 - fj] = healthy[1 - fj].max(l[1 - fj]);
            faulty_min[fj] = faulty_min[fj].min(l[fj]);
        }
        let a = &mut model.approximators[v.index()];
        for j in 0..2 {
            // The geometric mean of the two levels leaves the same ratio margin on both sides:
            // the healthy joint's level may grow by the factor the faulty joint's may shrink.
            a.on_threshold[j] = (healthy[j] * faulty_min[j]).sqrt().max(1e-3);
            let n = v.name();
            meta.metrics.insert(
                format!("approximator.{n}.f{}.healthy_sustained_max", j + 1),
                healthy[j],
            );
            meta.metrics.insert(
                format!("approximator.{n}.f{}.faulty_sustained_min", j + 1),
                faulty_min[j],
            );
            meta.metrics.insert(
                format!("approximator.{n}.f{}.on_threshold", j + 1),
                a.on_threshold[j],
            );
        }
    }
    lap("calibrate on-thresholds", &mut timings);

    // 6. The cusum method, on protocol v2's splits (docs/FDI.md, "The cusum method").
    let mut ccfg = cfg.cusum.clone();
    ccfg.seed = cfg.seed;
    ccfg.threads = threads;
    let (cusum, fit) = crate::cusum_fit::fit(&ccfg)?;
    meta.data_rows
        .insert("cusum.train_runs".into(), ccfg.train_runs as u64);
    meta.data_rows
        .insert("cusum.calibrate_runs".into(), ccfg.calibrate_runs as u64);
    for j in 0..2 {
        let n = j + 1;
        meta.metrics
            .insert(format!("cusum.j{n}.raw_rms"), fit.raw_rms[j]);
        meta.metrics
            .insert(format!("cusum.j{n}.corrected_rms"), fit.corrected_rms[j]);
    }
    for (b, h) in fit.h.iter().enumerate() {
        meta.metrics.insert(format!("cusum.h{b}"), *h);
        meta.metrics
            .insert(format!("cusum.h{b}.max_healthy"), fit.max_healthy[b]);
    }
    lap("fit cusum", &mut timings);

    let file = ModelFile {
        meta,
        manfis: model,
        observer,
        cusum,
    };
    file.validate().map_err(TrainError::Invalid)?;
    Ok(Trained { file, timings })
}

/// Per variant and joint: the sustained level of the approximator output over the window in
/// which it would be active (from the first fault + the activation delay to the end of the run).
/// With `lost_rad`, the window ends where the arm is lost (as in [`approximator_rows`]), and a
/// run whose window is then shorter than the continuity filter gives None: there the
/// approximators never had a chance to be on.
fn on_levels(
    run_: &TrainRun,
    model: &ManfisModel,
    n: usize,
    lost_rad: Option<f64>,
) -> Option<[[f64; 2]; 2]> {
    let from = run_.faults[0].1 + model.activation_delay_s;
    let mut outs: [[Vec<f64>; 2]; 2] = Default::default();
    let mut lost = false;
    simulate_loop(&run_.cfg, run_.id, run_.faults[0].0, None, |r, rec| {
        if let Some(lim) = lost_rad {
            let e = (0..2).map(|j| (rec.torque.q_ref[j] - rec.state.q[j]).abs());
            lost |= e.fold(0.0, f64::max) > lim;
        }
        if !lost && r.t + 1e-9 >= from {
            let s = TickSignals::from(r);
            for v in Variant::ALL {
                let a = model.approximators(v);
                let x = approximator_inputs(v, &s);
                for (j, out) in outs[v.index()].iter_mut().enumerate() {
                    let f = a.anfis[j].predict(&x);
                    // An untrusted output is off, as in the diagnoser.
                    let f = if f.is_finite() && a.trusted(j, &x) {
                        f
                    } else {
                        0.0
                    };
                    out.push(f);
                }
            }
        }
        None::<()>
    });
    if lost_rad.is_some() && outs[0][0].len() < n {
        return None;
    }
    Some(std::array::from_fn(|v| {
        std::array::from_fn(|j| sustained_level(&outs[v][j], n))
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A protocol small enough for a unit test: 3 training and 3 calibration trajectories.
    fn tiny(threads: usize) -> TrainConfig {
        TrainConfig {
            train: 0..3,
            calibrate: 2..5,
            estimator_epochs: 3,
            approximator_epochs: 3,
            estimator_stride: 10,
            approximator_stride: 40,
            cusum: CusumFitConfig {
                train_runs: 3,
                calibrate_runs: 12,
                ..CusumFitConfig::standard(0, "ideal")
            },
            threads,
            ..TrainConfig::standard(crate::protocol::DEFAULT_SEED, &[0.5])
        }
    }

    #[test]
    fn the_paper_literal_switches_reach_the_trainer() {
        let lit = TrainConfig {
            threads: 2,
            ..TrainConfig::paper_literal(crate::protocol::DEFAULT_SEED, &[0.5])
        };
        let lit = TrainConfig {
            gains: lit.gains,
            gains_name: lit.gains_name,
            min_amplitude: lit.min_amplitude,
            estimator_target: lit.estimator_target,
            normalize_inputs: lit.normalize_inputs,
            detect_margin: lit.detect_margin,
            arm_after_s: lit.arm_after_s,
            ..tiny(2)
        };
        assert_eq!(lit.rows_from_s(), 0.0);
        let f = train(&lit).unwrap().file;
        assert!(
            f.meta.protocol.ends_with(
                "; gains paper-literal; estimator target raw; inputs not normalized; \
                 |A| in [0, 1]; armed at 0 s; band margin 0"
            ),
            "{}",
            f.meta.protocol
        );
        let m = &f.manfis;
        assert_eq!(m.arm_after_s, 0.0);
        let identity = fdi::anfis::Normalizer::identity(N_INPUTS);
        let anfis = m
            .estimators
            .iter()
            .map(|e| &e.anfis)
            .chain(m.approximators.iter().flat_map(|a| a.anfis.iter()));
        assert!(anfis.into_iter().all(|a| a.normalizer == identity));
        // Raw estimators: the ANFIS alone gives q̂(t), q̂̇(t) (a residual one gives a number of
        // order 1e-4 that only the Euler base turns into the state).
        let plan = RunPlan::paper(&lit);
        let (mut err2, mut truth2) = (0.0f64, 0.0f64);
        let mut bands = Calibrator::default();
        for r in &plan.calibrate {
            let mut d = ManfisDiagnoser::new(
                &ManfisModel {
                    thresholds: open_thresholds(),
                    ..m.clone()
                },
                Variant::Paper,
                0,
            );
            let mut prev = no_torque();
            let mut last: Option<ipc_types::StateSample> = None;
            run(&r.cfg, None, |rec| {
                let out = d.step(&rec.state, &prev);
                if let Some(p) = last {
                    let s = TickSignals {
                        tau: prev.tau,
                        q_prev: p.q,
                        qd_prev: p.qd,
                        q: rec.state.q,
                        qd: rec.state.qd,
                    };
                    for (e, truth) in m.estimators.iter().zip([s.q[0], s.q[1], s.qd[0], s.qd[1]]) {
                        assert_eq!(e.output.target_kind(), EstimatorTarget::Raw);
                        let own = e.anfis.predict(&s.estimator_inputs());
                        err2 += (own - truth).powi(2);
                        truth2 += truth * truth;
                    }
                }
                // Every valid residual from the first tick on enters the bands.
                if out.valid == 1 {
                    bands.add(&Residuals {
                        r_q: out.r_q,
                        r_qd: out.r_qd,
                        r_q_dot: out.r_q_dot,
                    });
                }
                last = Some(rec.state);
                prev = rec.torque;
            });
        }
        // Fitted on 3 runs for 3 epochs the estimate is rough (measured: off by 5.3 % of the
        // state's RMS over these runs, start transient included; bound 4×), while a residual
        // model's ANFIS alone would miss by the whole state (a ratio of 1).
        let ratio = (err2 / truth2).sqrt();
        assert!(
            ratio < 0.2,
            "raw estimate off the state by {ratio} of its RMS"
        );
        // No margin: the bands are the healthy extremes themselves.
        assert_eq!(m.thresholds, bands.thresholds(0.0));
        let t = &m.thresholds;
        assert!(t.r_q[0].0 < 0.0 && t.r_q[0].1 > 0.0);
    }

    #[test]
    fn only_other_gains_enter_the_protocol_text() {
        let d = TrainConfig::standard(crate::protocol::DEFAULT_SEED, &[0.5]);
        assert!(!d.protocol_text().contains("gains"));
        let p = TrainConfig {
            gains: Gains::paper_literal(),
            gains_name: "paper-literal",
            ..d
        };
        assert!(p.protocol_text().ends_with("; gains paper-literal"));
    }

    #[test]
    fn training_is_deterministic_whatever_the_thread_count() {
        let a = train(&tiny(1)).unwrap();
        let b = train(&tiny(2)).unwrap();
        let (ba, bb) = (a.file.to_bytes().unwrap(), b.file.to_bytes().unwrap());
        assert_eq!(ba, bb, "model bytes differ between 1 and 2 threads");
        let f = &a.file;
        f.validate().unwrap();
        assert_eq!(f.meta.data_rows["calibration_runs"], 3);
        // The estimators are trained and scored: every metric is finite.
        for o in fdi::manfis::EstimatorOutput::ALL {
            let k = format!("estimator.{}.heldout_rmse", o.name());
            assert!(
                f.meta.metrics[&k].is_finite() && f.meta.metrics[&k] > 0.0,
                "{k}"
            );
        }
        // Calibrated bands are finite and contain 0.
        let t = &f.manfis.thresholds;
        for (lo, hi) in t.r_q.iter().chain(&t.r_qd).chain(&t.r_q_dot) {
            assert!(lo.is_finite() && hi.is_finite() && *lo < 0.0 && *hi > 0.0);
        }
        assert!(f
            .observer
            .momentum
            .iter()
            .all(|(lo, hi)| lo.is_finite() && hi.is_finite()));
        let round = ModelFile::from_bytes(&ba, "tiny").unwrap();
        assert_eq!(&round, f);
    }

    #[test]
    fn the_v2_plan_never_touches_the_test_split() {
        use crate::protocol_v2::{ProtocolV2, Split, DEFAULT_SEED};
        let cfg = TrainConfig::v2(DEFAULT_SEED, "realistic");
        let plan = RunPlan::v2(&cfg, "realistic").unwrap();
        let p = ProtocolV2::new(DEFAULT_SEED, "realistic").unwrap();
        let test_plan = Split::Test.plan();
        let mut test = p.healthy(Split::Test, &test_plan);
        test.extend(p.faulty(Split::Test, &test_plan));
        let seeds: std::collections::HashSet<u64> =
            test.iter().map(|c| c.uncertainty_seed).collect();
        let phases = [
            &plan.estimator,
            &plan.estimator_check,
            &plan.calibrate,
            &plan.approximator,
            &plan.approximator_check,
            &plan.on_threshold,
            &plan.validate,
        ];
        for runs in phases {
            assert!(!runs.is_empty());
            for r in runs.iter() {
                assert!(!seeds.contains(&r.cfg.plant.uncertainty_seed), "{r:?}");
                assert!(test
                    .iter()
                    .all(|c| c.trajectory != r.cfg.scenario.trajectory));
                // The realistic plant (the fdi sees its measured signals), with the run's seed.
                let mut want = plant::PlantProfile::named("realistic").unwrap();
                want.seed = r.cfg.plant.profile.seed;
                assert_eq!(r.cfg.plant.profile, want);
            }
        }
        // Each phase draws from its split: training from train, checking data, margins and
        // on-thresholds from validate, bands from calibrate.
        let traj = |s: Split, healthy: bool| -> Vec<controller::Trajectory> {
            let pl = s.plan();
            let c = if healthy {
                p.healthy(s, &pl)
            } else {
                p.faulty(s, &pl)
            };
            c.iter().map(|c| c.trajectory).collect()
        };
        let within = |runs: &[TrainRun], pool: &[controller::Trajectory]| {
            runs.iter()
                .all(|r| pool.contains(&r.cfg.scenario.trajectory))
        };
        assert!(within(&plan.estimator, &traj(Split::Train, true)));
        assert!(within(&plan.approximator, &traj(Split::Train, false)));
        assert!(within(&plan.calibrate, &traj(Split::Calibrate, true)));
        assert!(within(&plan.estimator_check, &traj(Split::Validate, true)));
        assert!(within(&plan.validate, &traj(Split::Validate, true)));
        assert!(within(
            &plan.approximator_check,
            &traj(Split::Validate, false)
        ));
        assert!(within(&plan.on_threshold, &traj(Split::Validate, false)));
        assert_eq!(plan.estimator_check.len(), V2_ESTIMATOR_CHECK_RUNS);
        assert!(plan
            .on_threshold
            .iter()
            .all(|r| r.faults.len() == 1 && r.cfg.scenario.faults[0].alpha >= 0.2));
        assert!(plan.check_epochs && plan.lost_rad == Some(V2_LOST_RAD));
        // The paper's gains are refused, and so is an unknown profile.
        let pl = TrainConfig {
            gains: Gains::paper_literal(),
            ..cfg.clone()
        };
        assert!(matches!(
            RunPlan::v2(&pl, "realistic"),
            Err(TrainError::Config(_))
        ));
        assert!(matches!(
            RunPlan::v2(&cfg, "lab"),
            Err(TrainError::Config(_))
        ));
    }

    #[test]
    fn the_linear_fallback_leaves_every_shipped_anfis_alone() {
        // The fallback keeps an ANFIS that checks no worse than its linear fit, so it cannot
        // change a model whose every fallback-eligible ANFIS beats the fit on its checking data:
        // realistic.fdim's own recorded figures say so (manfis-paper's f1 is the documented
        // exception the rule skips), and default.fdim had no checking data (paper protocol).
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fdi/models");
        let realistic = ModelFile::load(&dir.join("realistic.fdim")).unwrap();
        let m = &realistic.meta.metrics;
        let mut compared = 0;
        for o in ["q1", "q2", "qd1", "qd2"] {
            let (a, l) = (
                m[&format!("estimator.{o}.heldout_rmse")],
                m[&format!("estimator.{o}.heldout_linear_rmse")],
            );
            assert!(a < 0.95 * l, "estimator {o}: {a} vs the linear fit's {l}");
            compared += 1;
        }
        for j in [1, 2] {
            let key = format!("approximator.manfis.f{j}");
            let (a, l) = (
                m[&format!("{key}.check_rmse")],
                m[&format!("{key}.check_linear_rmse")],
            );
            assert!(a < 0.95 * l, "{key}: {a} vs the linear fit's {l}");
            compared += 1;
        }
        assert_eq!(compared, 6);
        let paper = "approximator.manfis-paper.f1";
        assert!(m[&format!("{paper}.check_rmse")] > m[&format!("{paper}.check_linear_rmse")]);
        assert!(!m.keys().any(|k| k.ends_with("linear_fallback")));
        let default = ModelFile::load(&dir.join("default.fdim")).unwrap();
        assert!(!default.meta.metrics.keys().any(|k| k.contains("check")));
    }

    #[test]
    fn v2_training_is_deterministic_and_uses_its_checking_data() {
        // A few runs of each phase of the realistic plan, 3 epochs.
        let cfg = TrainConfig {
            estimator_epochs: 3,
            approximator_epochs: 3,
            estimator_stride: 10,
            ..TrainConfig::v2(crate::protocol_v2::DEFAULT_SEED, "realistic")
        };
        let mut plan = RunPlan::v2(&cfg, "realistic").unwrap();
        plan.estimator.truncate(3);
        plan.estimator_check.truncate(2);
        plan.calibrate.truncate(3);
        plan.validate.truncate(3);
        // Mid-sized abrupt faults of both joints keep the arm.
        let mid = |runs: &mut Vec<TrainRun>, n: usize| {
            runs.retain(|r| {
                let f = &r.cfg.scenario.faults;
                f.len() == 1 && (0.3..0.5).contains(&f[0].alpha)
            });
            let j1 = runs.iter().position(|r| r.faults[0].0 == 1).unwrap();
            let j2 = runs.iter().position(|r| r.faults[0].0 == 2).unwrap();
            let mut keep = vec![runs[j1].clone(), runs[j2].clone()];
            keep.extend(runs.iter().take(n).cloned());
            *runs = keep;
        };
        mid(&mut plan.approximator, 2);
        mid(&mut plan.approximator_check, 0);
        mid(&mut plan.on_threshold, 0);
        let run = |threads| {
            train_plan(
                &TrainConfig {
                    threads,
                    ..cfg.clone()
                },
                &plan,
            )
            .unwrap()
        };
        // Side by side: the one-thread run alone leaves a core idle for most of this test, the
        // longest of the unit tests.
        let (a, b) = std::thread::scope(|s| {
            let one = s.spawn(|| run(1));
            let two = run(2);
            (one.join().unwrap(), two)
        });
        assert_eq!(a.file.to_bytes().unwrap(), b.file.to_bytes().unwrap());
        let m = &a.file.meta.metrics;
        // The checking data chose an epoch and scored the linear fit beside each ANFIS.
        for k in [
            "estimator.q1",
            "approximator.manfis.f1",
            "approximator.manfis-paper.f2",
        ] {
            let e = m[&format!("{k}.epoch")];
            assert!((1.0..=3.0).contains(&e), "{k}: epoch {e}");
        }
        assert!(m["estimator.qd1.heldout_linear_rmse"] > 0.0);
        assert!(m["approximator.manfis.f1.check_rmse"].is_finite());
        // The margin is the validate runs' need times the headroom (no floor).
        let need = m["validate.detect_margin_needed"];
        assert!((m["detect_margin"] - V2_MARGIN_HEADROOM * need).abs() < 1e-12);
        assert!(a
            .file
            .meta
            .protocol
            .starts_with("protocol v2, profile realistic"));
        assert!(a.file.meta.created_by.contains("--profile realistic"));
    }

    #[test]
    fn bad_configurations_are_errors() {
        let mut c = tiny(1);
        c.train = 0..0;
        assert!(matches!(train(&c), Err(TrainError::Config(_))));
        let mut c = tiny(1);
        c.estimator_epochs = 0;
        assert!(matches!(train(&c), Err(TrainError::Config(_))));
    }

    #[test]
    fn sustained_level_is_the_best_window_minimum() {
        let x = [0.0, 5.0, 4.0, 6.0, 1.0, 3.0, 3.0, -3.5];
        assert_eq!(sustained_level(&x, 3), 4.0);
        assert_eq!(sustained_level(&x, 1), 6.0);
        assert_eq!(sustained_level(&x, 4), 1.0);
        assert_eq!(sustained_level(&x, 9), 0.0);
        // Brute force on a longer signal.
        let y: Vec<f64> = (0..500)
            .map(|i| ((i * 37 % 101) as f64 - 50.0) / 7.0)
            .collect();
        for n in [1, 2, 5, 17, 80] {
            let brute = y
                .windows(n)
                .map(|w| w.iter().map(|v| v.abs()).fold(f64::INFINITY, f64::min))
                .fold(0.0, f64::max);
            assert_eq!(sustained_level(&y, n), brute);
        }
    }
}
