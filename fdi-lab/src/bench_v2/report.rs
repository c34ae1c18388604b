//! What protocol v2 reports: per FTC rule, per method, one record per run (cases.json), and the
//! whole report (eval.json).

use super::curve::{CurvePoint, FamilySummary};
use super::verdict::{Outcome, Trace};
use crate::protocol_v2::CaseV2;
use crate::stats::Spread;
use serde::Serialize;
use std::collections::BTreeMap;

#[derive(Debug, Clone, Serialize)]
pub struct RuleV2 {
    pub cases: usize,
    pub rms_mean: f64,
    pub rms: Spread,
    /// Cases with an RMS above [`LOST_TRACKING_RAD`]: the arm was lost (a large α on joint 1
    /// cannot hold the arm against gravity without help).
    pub lost_tracking: usize,
    /// Cases whose RMS under this rule is below that of the same case under none.
    pub beats_none: usize,
    /// Mean over the cases of this rule's RMS / none's RMS, and of its peak error / none's
    /// (1 for none itself): the goal's "≤ 0.5 × none on average" reads the first.
    pub rms_ratio_mean: f64,
    pub peak_mean: f64,
    pub peak_ratio_mean: f64,
    /// The same two ratios over the cases none did not lose (the arm held without FTC): on a
    /// lost case a ratio says little, as any rule may lose it by more or less.
    pub rms_ratio_mean_held: f64,
    pub peak_ratio_mean_held: f64,
    pub held_cases: usize,
    /// Of the cases none held, how many this rule loses (RMS above [`LOST_TRACKING_RAD`]).
    pub lost_of_held: usize,
    /// Mean over the cases of the fraction of post-fault ticks with a torque command beyond
    /// the drive's limit ([`Tracked::saturated`]), over all cases and over those none held.
    pub saturated_mean: f64,
    pub saturated_mean_held: f64,
}

/// Everything protocol v2 reports about one method.
#[derive(Debug, Clone, Serialize)]
pub struct MethodV2 {
    pub method: &'static str,
    pub far_per_hour: f64,
    pub far_per_hour_upper95: f64,
    pub false_alarms: u64,
    pub healthy_hours: f64,
    pub healthy_runs_with_alarm: u64,
    /// Time of the first false alarm of the healthy runs that had one (s from the run's start).
    pub first_false_alarm_t_s: Spread,
    pub detection_curve: Vec<CurvePoint>,
    /// Abrupt family, at the false-alarm rate above.
    pub min_detectable_alpha: Option<f64>,
    /// Abrupt family (per family in `families`).
    pub detection_delay_s: Spread,
    pub isolation_delay_s: Spread,
    pub families: BTreeMap<&'static str, FamilySummary>,
    /// Abrupt family: RMS after the fault (rad) per FTC rule.
    pub tracking_rms_after_fault_rad: BTreeMap<&'static str, RuleV2>,
    pub invalid_ticks: u64,
}

/// One run's record in cases.json.
#[derive(Debug, Clone, Serialize)]
pub struct CaseRecord {
    pub case: CaseV2,
    /// Per method (in the order of `methods`), without FTC.
    pub outcomes: BTreeMap<&'static str, Outcome>,
    pub traces: BTreeMap<&'static str, Trace>,
    /// RMS of the true tracking error after the fault without FTC (healthy: from 8 s on).
    pub rms_none: f64,
    /// method → rule → RMS after the fault, for the cases run under FTC.
    pub rms_ftc: BTreeMap<&'static str, BTreeMap<&'static str, f64>>,
    /// The peak true error after the fault, without FTC and per method and rule.
    pub peak_none: f64,
    pub peak_ftc: BTreeMap<&'static str, BTreeMap<&'static str, f64>>,
    /// The fraction of post-fault ticks at the torque limit ([`Tracked::saturated`]), the same
    /// way.
    pub saturated_none: f64,
    pub saturated_ftc: BTreeMap<&'static str, BTreeMap<&'static str, f64>>,
}

#[derive(Debug, Clone, Serialize)]
pub struct EvalV2Report {
    pub protocol: &'static str,
    pub profile: String,
    pub seed: u64,
    pub split: &'static str,
    pub model: String,
    pub model_seed: u64,
    /// How the model was trained (its `meta.protocol`).
    pub model_protocol: String,
    /// The controller gains' preset.
    pub gains: &'static str,
    pub healthy_runs: usize,
    pub healthy_hours: f64,
    pub run_s: f64,
    pub alpha_bins: Vec<[f64; 2]>,
    pub cases_by_family: BTreeMap<&'static str, usize>,
    /// Mean of the healthy runs' true tracking RMS from 8 s on (rad), for scale.
    pub healthy_tracking_rms_rad: f64,
    /// The first method's figures at the top level.
    #[serde(flatten)]
    pub first: MethodV2,
    pub method_order: Vec<&'static str>,
    pub methods: BTreeMap<&'static str, MethodV2>,
    pub threads: usize,
    pub wall_time_s: f64,
    /// Every run (written to cases.json, not eval.json).
    #[serde(skip)]
    pub cases: Vec<CaseRecord>,
}
