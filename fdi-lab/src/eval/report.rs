//! What `fdi eval` reports (eval.json): per rule, per fault, per method, and the whole report.

use super::case::CaseResult;
use serde::Serialize;
use std::collections::BTreeMap;

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct MeanMax {
    pub mean: f64,
    pub max: f64,
    pub n: usize,
}

impl MeanMax {
    pub(super) fn of(v: impl Iterator<Item = f64>) -> Self {
        let v: Vec<f64> = v.collect();
        if v.is_empty() {
            return Self {
                mean: f64::NAN,
                max: f64::NAN,
                n: 0,
            };
        }
        Self {
            mean: v.iter().sum::<f64>() / v.len() as f64,
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            n: v.len(),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct RuleSummary {
    /// Mean over the faulty cases of the RMS over [24, 48) s (rad).
    pub rms_mean: f64,
    /// Median of the same (a few runaway cases dominate the mean).
    pub rms_median: f64,
    /// Mean over the faulty cases of the peak |e| after the fault (rad).
    pub peak_mean: f64,
    /// Mean recovery time over the cases that recovered (s), and how many did not.
    pub recovery_s_mean: f64,
    pub not_recovered: usize,
    /// The same for the fixed band [`FIXED_BAND_RAD`].
    pub recovery_fixed_s_mean: f64,
    pub not_recovered_fixed: usize,
    /// Cases in which this rule's RMS after the fault is below that of `none`.
    pub beats_none: usize,
    pub cases: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct FaultSummary {
    pub joint: u32,
    pub alpha: f64,
    pub cases: usize,
    pub isolated: usize,
    pub detected: usize,
    pub detection_delay_s_mean: f64,
    pub alpha_abs_err_mean: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct ScenarioResult {
    pub rule: &'static str,
    pub detection_t_s: Option<f64>,
    pub isolated_joint: u32,
    pub isolation_t_s: Option<f64>,
    pub alpha_hat_at_isolation: f64,
    pub alpha_hat_end: f64,
    pub rms_after_fault_rad: f64,
    pub peak_after_fault_rad: f64,
    pub recovery_s: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct MethodSummary {
    pub method: &'static str,
    pub cases: usize,
    pub isolation_pct: f64,
    pub isolated_cases: usize,
    /// Cases in which the healthy joint's output turned on (at any time).
    pub wrong_joint_cases: usize,
    /// Detected cases in which no output turned on by the end.
    pub unisolated_cases: usize,
    pub detection_rate: f64,
    pub detected_cases: usize,
    pub detection_delay_s: MeanMax,
    /// Fault → isolation, over isolated cases.
    pub isolation_delay_s: MeanMax,
    pub false_alarms: usize,
    pub healthy_runs: usize,
    /// Faulty cases whose alarm came before the fault.
    pub early_alarms: usize,
    pub alpha_abs_err_mean: f64,
    pub alpha_abs_err_at_isolation_mean: f64,
    pub invalid_ticks: u64,
    pub by_fault: Vec<FaultSummary>,
    pub tracking_rms_after_fault_rad: BTreeMap<&'static str, RuleSummary>,
    /// The default scenario (eq. 10, f2 at 24 s, plant seed 1) under each rule.
    pub default_scenario: Vec<ScenarioResult>,
}

#[derive(Debug, Clone, Serialize)]
pub struct EstimatorRmse {
    pub anfis: f64,
    pub euler: f64,
    /// The nominal model's one-step prediction (RK4 over the tick), for reference.
    pub nominal: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    pub seed: u64,
    pub alphas: Vec<f64>,
    pub model: String,
    pub model_seed: u64,
    pub test_trajectories: String,
    /// The smallest |A| of the trajectory draw (rad).
    pub min_amplitude: f64,
    /// The first method's figures, at the top level (the keys docs/FDI.md lists).
    pub method: &'static str,
    pub cases: usize,
    pub isolation_pct: f64,
    pub detection_rate: f64,
    pub detection_delay_s: MeanMax,
    pub false_alarms: usize,
    pub alpha_abs_err_mean: f64,
    pub tracking_rms_after_fault_rad: BTreeMap<&'static str, RuleSummary>,
    /// On the healthy test runs from 1 s on (rad for q, rad/s for q̇).
    pub estimator_rmse: BTreeMap<&'static str, EstimatorRmse>,
    /// Healthy test runs' tracking RMS over [24, 48) s, for scale.
    pub healthy_tracking_rms_rad: f64,
    pub methods: Vec<MethodSummary>,
    pub wall_time_s: f64,
    /// Every run's result (written to cases.json, not eval.json).
    #[serde(skip)]
    pub runs: Vec<(&'static str, CaseResult)>,
}
