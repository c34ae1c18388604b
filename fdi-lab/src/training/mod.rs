//! `fdi train`: the M-ANFIS estimators and approximators, their thresholds, and the observer's
//! calibration, all from the protocol's training and calibration runs, into one [`ModelFile`].
//!
//! Deterministic by construction: every simulation is a pure function of (seed, case), batches
//! run through [`par_map`] (results merged in index order), each ANFIS is trained by one thread
//! from fixed data, and nothing iterates a hash map. The same seed and options give the same
//! bytes on any machine with IEEE doubles and the same libm.
//!
//! The pieces: this module holds the options, the error and the result; [`plan`] (the runs of
//! each phase and how the phases use them), [`rows`] (the training rows taken from the runs),
//! [`fit`] (training one ANFIS and scoring it), [`extremes`] (the residual extremes of healthy
//! runs and the levels and margins the thresholds are set from), [`pipeline`] (the whole
//! training, phase by phase) and [`progress`] (the progress bars).

use crate::cusum_fit::{CusumFitConfig, CusumFitError};
use crate::protocol::{CALIBRATE, TRAIN};
use controller::Gains;
use fdi::anfis::AnfisError;
use fdi::manfis::EstimatorTarget;
use fdi::model_file::ModelFile;
use std::ops::Range;

mod extremes;
mod fit;
mod pipeline;
mod plan;
mod progress;
mod rows;

#[cfg(test)]
mod tests;

pub use extremes::sustained_level;
pub use pipeline::{train, train_plan};
pub use plan::{
    RunPlan, TrainRun, V2_ESTIMATOR_CHECK_RUNS, V2_LOST_RAD, V2_MARGIN_HEADROOM,
    V2_ON_THRESHOLD_MIN_ALPHA,
};
pub use progress::Bars;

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
