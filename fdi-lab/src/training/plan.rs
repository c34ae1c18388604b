//! The closed-loop runs of the training: which runs each phase uses (the paper's protocol or
//! protocol v2) and the constants protocol v2's phases are set with.

use super::{TrainConfig, TrainError};
use crate::protocol::{Case, Protocol, FAULT_TIME};
use controller::Gains;
use ftc::FtcRule;
use sim::LoopConfig;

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
