//! `fdi eval --protocol v2`: the shipped methods on protocol v2's test split
//! ([`crate::protocol_v2`]), on the ideal or the realistic plant.
//!
//! Definitions (docs/FDI.md, "Protocol v2"):
//! - **alarm rise**: a valid output with `alarm` = 1 after a valid output with `alarm` = 0 (or
//!   as the first valid output). M-ANFIS latches its alarm, so it rises at most once per run;
//!   the observer clears its alarm after 3 s quiet and can rise again.
//! - **false alarm**: a rise in a healthy run, or a rise before the onset tick of a fault case
//!   (the first tick t_k ≥ T of the first fault). The false-alarm rate is the rises of the
//!   healthy runs per hour of healthy simulated time (the runs' whole length), with the exact
//!   95 % Poisson upper bound.
//! - **detected**: a rise at or after the onset tick. An alarm that rose before the onset and is
//!   still up is a false alarm, not a detection (for M-ANFIS, which latches, the case is then
//!   never detected). Detection delay = time of that rise − T.
//! - **isolated** (one fault): the first change of `isolated_joint` to a joint at or after the
//!   detecting rise names the faulty joint. That is the decision the FTC rule acts on. Isolation
//!   delay = its time − T. For the **two-joint** family: the first fault's joint isolated as
//!   above, and the second joint's own output turning on at or after the second onset (M-ANFIS:
//!   its filtered fault function f̂ non-zero; the observer: `isolated_joint` naming it). Both in
//!   order; `first_fault_isolation` reports the first half alone.
//! - **tracking after the fault**: RMS over both joints of q_ref − q_true over [T, end) (the true
//!   arm, from the recording's ground truth), per FTC rule with the method's output driving the
//!   rule, on the abrupt family.
//!
//! Without an FTC rule the fdi cannot change the run (the gains never move), so every method
//! rides the same simulation of a case: one run per case, not one per method (a test checks
//! that this equals a run with the fdi in the loop).

use crate::dataset::par_map;
use crate::eval::{diagnoser, Method};
use crate::protocol_v2::{onset_tick, CaseV2, Family, ProtocolV2, Split, SplitPlan, ALPHA_BINS};
use crate::stats::{AlarmRate, Rate, Spread};
use fdi::model_file::ModelFile;
use fdi::Diagnoser;
use ftc::scenario::FaultSpec;
use ftc::FtcRule;
use ipc_types::{FdiSample, DT};
use serde::Serialize;
use sim::{run, LoopConfig, TickRecord};
use std::collections::BTreeMap;

/// Level a bin's detection rate must reach for the minimum detectable α.
pub const MIN_DETECTABLE_LEVEL: f64 = 0.95;

/// Tracking RMS after the fault above which a run counts as lost (rad): 50× the healthy
/// realistic-plant RMS, and far outside anything a recovered arm shows.
pub const LOST_TRACKING_RAD: f64 = 0.1;

/// What one method said over one run: the edges of its alarm, its isolation and its per-joint
/// outputs.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Trace {
    /// Ticks at which the alarm rose.
    pub alarm_rises: Vec<u64>,
    /// (tick, joint) whenever `isolated_joint` changed to a joint (1 or 2).
    pub isolations: Vec<(u64, u32)>,
    /// Per joint: ticks at which the joint's own output turned on (M-ANFIS: f̂ ≠ 0 after the
    /// continuity filter; the observer: `isolated_joint` names the joint).
    pub output_on: [Vec<u64>; 2],
    /// Outputs marked invalid after the first second.
    pub invalid_ticks: u64,
    #[serde(skip)]
    last: Option<(bool, u32, [bool; 2])>,
}

impl Trace {
    pub fn add(&mut self, f: &FdiSample, t: f64) {
        if f.valid != 1 {
            if t >= 1.0 {
                self.invalid_ticks += 1;
            }
            return;
        }
        let k = f.header.tick;
        let alarm = f.alarm == 1;
        let on = if f.method == fdi::manfis::METHOD_ID {
            [f.f_hat[0] != 0.0, f.f_hat[1] != 0.0]
        } else {
            [f.isolated_joint == 1, f.isolated_joint == 2]
        };
        let (was_alarm, was_iso, was_on) = self.last.unwrap_or((false, 0, [false; 2]));
        if alarm && !was_alarm {
            self.alarm_rises.push(k);
        }
        if f.isolated_joint != 0 && f.isolated_joint != was_iso {
            self.isolations.push((k, f.isolated_joint));
        }
        for j in 0..2 {
            if on[j] && !was_on[j] {
                self.output_on[j].push(k);
            }
        }
        self.last = Some((alarm, f.isolated_joint, on));
    }
}

/// The verdict on one run of one method (definitions in the module documentation).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Outcome {
    /// Rises before the onset (all rises of a healthy run).
    pub false_alarms: u64,
    pub detected: bool,
    pub detection_delay_s: Option<f64>,
    /// The joint named by the first isolation at or after detection (0: none).
    pub isolated_joint: u32,
    pub isolated: bool,
    pub isolation_delay_s: Option<f64>,
    /// Two-joint family: the first fault's joint named first (the first half of `isolated`).
    pub first_fault_isolated: bool,
}

/// Judges `trace` against the faults of its case (empty: a healthy run).
pub fn judge(faults: &[FaultSpec], trace: &Trace) -> Outcome {
    let Some(first) = faults.first() else {
        return Outcome {
            false_alarms: trace.alarm_rises.len() as u64,
            ..Default::default()
        };
    };
    let t0 = first.time;
    let k0 = onset_tick(t0);
    let false_alarms = trace.alarm_rises.iter().filter(|&&k| k < k0).count() as u64;
    let Some(&k_det) = trace.alarm_rises.iter().find(|&&k| k >= k0) else {
        return Outcome {
            false_alarms,
            ..Default::default()
        };
    };
    let iso = trace.isolations.iter().find(|(k, _)| *k >= k_det).copied();
    let isolated_joint = iso.map_or(0, |(_, j)| j);
    let first_ok = isolated_joint == first.joint;
    let isolated = match faults.get(1) {
        None => first_ok,
        Some(second) => {
            let k2 = onset_tick(second.time);
            first_ok
                && trace.output_on[second.joint as usize - 1]
                    .iter()
                    .any(|&k| k >= k2)
        }
    };
    Outcome {
        false_alarms,
        detected: true,
        detection_delay_s: Some(k_det as f64 * DT - t0),
        isolated_joint,
        isolated,
        isolation_delay_s: iso.filter(|_| first_ok).map(|(k, _)| k as f64 * DT - t0),
        first_fault_isolated: first_ok,
    }
}

/// RMS over both joints of q_ref − q_true from `t0` on.
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct TrueRms {
    t0: f64,
    sum: f64,
    n: u64,
    /// Largest |q_ref − q_true| of either joint from `t0` on.
    peak: f64,
    /// The drive's limit on |τ_cmd| per joint (0: none).
    limit: [f64; 2],
    /// Ticks from `t0` on whose command exceeds the limit on either joint.
    saturated: u64,
}

impl TrueRms {
    pub(crate) fn add(&mut self, r: &TickRecord) {
        if r.state.t + 1e-9 < self.t0 {
            return;
        }
        let over = |j: usize| self.limit[j] > 0.0 && r.torque.tau[j].abs() > self.limit[j];
        if over(0) || over(1) {
            self.saturated += 1;
        }
        for j in 0..2 {
            let e = r.torque.q_ref[j] - r.state.q_true[j];
            self.sum += e * e;
            // NaN (a diverged arm) must win, as it does in the RMS; f64::max drops a NaN.
            self.peak = if e.is_nan() || self.peak.is_nan() {
                f64::NAN
            } else {
                self.peak.max(e.abs())
            };
        }
        self.n += 2;
    }

    pub(crate) fn tracked(&self) -> Tracked {
        if self.n == 0 {
            return Tracked::default();
        }
        Tracked {
            rms: (self.sum / self.n as f64).sqrt(),
            peak: self.peak,
            saturated: self.saturated as f64 / (self.n / 2) as f64,
        }
    }

    pub(crate) fn new(t0: f64, cfg: &LoopConfig) -> Self {
        Self {
            t0,
            limit: cfg.plant.profile.actuator.torque_limit,
            ..Default::default()
        }
    }
}

/// True tracking error after the fault: RMS and peak over both joints (rad).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tracked {
    pub rms: f64,
    pub peak: f64,
    /// Fraction of the ticks after the fault whose torque command exceeds the drive's limit
    /// on either joint (0 on a plant without a limit).
    pub saturated: f64,
}

impl Default for Tracked {
    fn default() -> Self {
        Self {
            rms: f64::NAN,
            peak: f64::NAN,
            saturated: f64::NAN,
        }
    }
}

/// From when a case's tracking counts: the first fault, or (healthy) the start of the onset
/// window, for scale.
fn tracking_from(case: &CaseV2) -> f64 {
    case.faults
        .first()
        .map_or(crate::protocol_v2::ONSET.0, |f| f.time)
}

/// Runs `cfg` without FTC with every diagnoser of `diags` fed exactly what the fdi process
/// would be fed (state k and torque k − 1).
fn ride_along(
    cfg: &LoopConfig,
    diags: &mut [Box<dyn Diagnoser + Send>],
    t0: f64,
) -> (Vec<Trace>, Tracked) {
    debug_assert_eq!(cfg.ftc.rule, FtcRule::None);
    let mut traces = vec![Trace::default(); diags.len()];
    let mut rms = TrueRms::new(t0, cfg);
    let mut prev = fdi::no_torque();
    run(cfg, None, |r| {
        for (d, tr) in diags.iter_mut().zip(traces.iter_mut()) {
            tr.add(&d.step(&r.state, &prev), r.state.t);
        }
        rms.add(r);
        prev = r.torque;
    });
    (traces, rms.tracked())
}

/// Runs `cfg` with `diag` in the loop (its output drives the FTC rule).
fn in_loop(cfg: &LoopConfig, diag: &mut dyn Diagnoser, t0: f64) -> (Trace, Tracked) {
    let mut trace = Trace::default();
    let mut rms = TrueRms::new(t0, cfg);
    run(cfg, Some(diag), |r| {
        if let Some(f) = &r.fdi {
            trace.add(f, r.state.t);
        }
        rms.add(r);
    });
    (trace, rms.tracked())
}

#[derive(Debug, Clone)]
pub struct EvalV2Config {
    pub seed: u64,
    /// The split evaluated: test for the figures, validate while choosing a method's settings.
    pub split: Split,
    pub profile: String,
    pub plan: SplitPlan,
    pub methods: Vec<Method>,
    /// FTC rules run with each method in the loop on the abrupt family, besides none.
    pub rules: Vec<FtcRule>,
    pub threads: usize,
    pub progress: bool,
    /// The FTC rule's compensation ramp and update period (FtcConfig's `ramp_s`, `period_s`).
    pub ftc_ramp_s: f64,
    pub ftc_period_s: Option<f64>,
    /// Controller gains of every run (the FTC rules' base gains too) and their preset's name.
    pub gains: controller::Gains,
    pub gains_name: &'static str,
}

impl EvalV2Config {
    pub fn standard(seed: u64, profile: &str) -> Self {
        Self {
            seed,
            split: Split::Test,
            profile: profile.to_string(),
            plan: Split::Test.plan(),
            methods: Method::ALL.to_vec(),
            rules: vec![FtcRule::Comp, FtcRule::Gs],
            threads: 2,
            progress: false,
            ftc_ramp_s: ftc::FtcConfig::DEFAULT_RAMP_S,
            ftc_period_s: None,
            gains: controller::Gains::damped(),
            gains_name: "damped",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ci95 {
    pub detection: [f64; 2],
    pub isolation: [f64; 2],
}

/// One point of the detection / isolation curve: a family and an α bin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CurvePoint {
    pub family: Family,
    pub alpha_lo: f64,
    pub alpha_hi: f64,
    pub cases: u64,
    pub detected: u64,
    pub isolated: u64,
    pub detection_rate: f64,
    pub isolation_rate: f64,
    pub ci95: Ci95,
}

/// The curve over `results` (case, outcome): every family and bin that has cases, in
/// [`Family::ALL`] and bin order.
pub fn detection_curve<'a>(
    results: impl Iterator<Item = (&'a CaseV2, &'a Outcome)>,
) -> Vec<CurvePoint> {
    let mut counts: BTreeMap<(Family, usize), [u64; 3]> = BTreeMap::new();
    for (c, o) in results {
        let Some(f) = c.family else { continue };
        let e = counts.entry((f, c.bin)).or_default();
        e[0] += 1;
        e[1] += o.detected as u64;
        e[2] += o.isolated as u64;
    }
    counts
        .into_iter()
        .map(|((family, bin), [n, d, i])| {
            let (det, iso) = (Rate::new(d, n), Rate::new(i, n));
            CurvePoint {
                family,
                alpha_lo: ALPHA_BINS[bin].0,
                alpha_hi: ALPHA_BINS[bin].1,
                cases: n,
                detected: d,
                isolated: i,
                detection_rate: det.rate,
                isolation_rate: iso.rate,
                ci95: Ci95 {
                    detection: det.ci95,
                    isolation: iso.ci95,
                },
            }
        })
        .collect()
}

/// The smallest bin edge α_lo of `family` from which every bin at or above it has a detection
/// rate ≥ [`MIN_DETECTABLE_LEVEL`]; None when even the top bin falls short (or has no cases).
pub fn min_detectable_alpha(curve: &[CurvePoint], family: Family) -> Option<f64> {
    let mut bins: Vec<&CurvePoint> = curve.iter().filter(|p| p.family == family).collect();
    bins.sort_by(|a, b| a.alpha_lo.total_cmp(&b.alpha_lo));
    let mut edge = None;
    for p in bins.iter().rev() {
        if p.cases > 0 && p.detection_rate >= MIN_DETECTABLE_LEVEL {
            edge = Some(p.alpha_lo);
        } else {
            break;
        }
    }
    edge
}

#[derive(Debug, Clone, Serialize)]
pub struct FamilySummary {
    pub cases: u64,
    pub detection: Rate,
    pub isolation: Rate,
    /// Cases with α ≥ 0.2 (bins from [0.2, 0.3) up).
    pub isolation_alpha_ge_0_2: Rate,
    /// Detected cases whose first isolation named another joint.
    pub wrong_joint: u64,
    /// Detected cases never isolated.
    pub not_isolated: u64,
    /// Cases with a false alarm before the onset.
    pub early_alarm_cases: u64,
    pub detection_delay_s: Spread,
    pub isolation_delay_s: Spread,
    /// Two-joint family only: the first fault isolated (whatever became of the second).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_fault_isolation: Option<Rate>,
    /// Incipient family only: cases detected while the ramping α was still below
    /// [`EARLY_ALPHA`] (a case whose final α stays below it counts once detected at all).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detected_before_alpha_0_2: Option<Rate>,
}

/// The α an incipient fault must not have reached when it is detected (issue goal: ≥ 90 %).
pub const EARLY_ALPHA: f64 = 0.2;

/// The fault's α at `delay_s` after its onset.
pub fn alpha_at(f: &FaultSpec, delay_s: f64) -> f64 {
    match f.family {
        plant::fault::FaultFamily::Incipient if f.ramp_s > 0.0 => {
            f.alpha * (delay_s / f.ramp_s).clamp(0.0, 1.0)
        }
        _ => f.alpha,
    }
}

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

fn mean(v: &[f64]) -> f64 {
    let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Summary of one family from its (case, outcome) pairs.
pub fn family_summary(family: Family, rs: &[(&CaseV2, &Outcome)]) -> FamilySummary {
    let n = rs.len() as u64;
    let count =
        |f: &dyn Fn(&CaseV2, &Outcome) -> bool| rs.iter().filter(|(c, o)| f(c, o)).count() as u64;
    let ge02: Vec<&(&CaseV2, &Outcome)> = rs
        .iter()
        .filter(|(c, _)| ALPHA_BINS[c.bin].0 >= 0.2 - 1e-12)
        .collect();
    FamilySummary {
        cases: n,
        detection: Rate::new(count(&|_, o| o.detected), n),
        isolation: Rate::new(count(&|_, o| o.isolated), n),
        isolation_alpha_ge_0_2: Rate::new(
            ge02.iter().filter(|(_, o)| o.isolated).count() as u64,
            ge02.len() as u64,
        ),
        wrong_joint: count(&|c, o| {
            o.detected && o.isolated_joint != 0 && o.isolated_joint != c.faults[0].joint
        }),
        not_isolated: count(&|_, o| o.detected && o.isolated_joint == 0),
        early_alarm_cases: count(&|_, o| o.false_alarms > 0),
        detection_delay_s: Spread::of(
            &rs.iter()
                .filter_map(|(_, o)| o.detection_delay_s)
                .collect::<Vec<_>>(),
        ),
        isolation_delay_s: Spread::of(
            &rs.iter()
                .filter_map(|(_, o)| o.isolation_delay_s)
                .collect::<Vec<_>>(),
        ),
        first_fault_isolation: (family == Family::TwoJoint)
            .then(|| Rate::new(count(&|_, o| o.first_fault_isolated), n)),
        detected_before_alpha_0_2: (family == Family::Incipient).then(|| {
            Rate::new(
                count(&|c, o| {
                    o.detection_delay_s
                        .is_some_and(|d| alpha_at(&c.faults[0], d) < EARLY_ALPHA)
                }),
                n,
            )
        }),
    }
}

/// Runs protocol v2's `cfg.split` (the test split for the figures).
pub fn evaluate_v2(
    cfg: &EvalV2Config,
    model: &ModelFile,
    model_name: &str,
) -> Result<EvalV2Report, String> {
    let start = std::time::Instant::now();
    if cfg.methods.is_empty() {
        return Err("no method to evaluate".into());
    }
    let mut protocol = ProtocolV2::new(cfg.seed, &cfg.profile).map_err(|e| e.to_string())?;
    protocol.ftc_ramp_s = cfg.ftc_ramp_s;
    protocol.ftc_period_s = cfg.ftc_period_s;
    protocol.gains = cfg.gains;
    let mut cases = protocol.healthy(cfg.split, &cfg.plan);
    cases.extend(protocol.faulty(cfg.split, &cfg.plan));
    let rules: Vec<FtcRule> = cfg
        .rules
        .iter()
        .copied()
        .filter(|r| *r != FtcRule::None)
        .collect();

    #[derive(Clone, Copy)]
    enum Job {
        Shared(usize),
        Ftc(usize, FtcRule, usize),
    }
    let mut jobs: Vec<Job> = (0..cases.len()).map(Job::Shared).collect();
    for (i, c) in cases.iter().enumerate() {
        if c.family == Some(Family::Abrupt) {
            for m in 0..cfg.methods.len() {
                for &r in &rules {
                    jobs.push(Job::Ftc(m, r, i));
                }
            }
        }
    }
    enum Done {
        Shared(Vec<Trace>, Tracked),
        Ftc(Tracked),
    }
    let bars = crate::training::Bars::new(cfg.progress);
    let pb = bars.bar(jobs.len() as u64, "closed-loop runs");
    let done = par_map(
        &jobs,
        cfg.threads,
        |_, job| match *job {
            Job::Shared(i) => {
                let c = &cases[i];
                let mut diags: Vec<Box<dyn Diagnoser + Send>> = cfg
                    .methods
                    .iter()
                    .map(|&m| diagnoser(m, model, 0))
                    .collect();
                let lc = protocol.loop_config(c, FtcRule::None);
                let (t, rms) = ride_along(&lc, &mut diags, tracking_from(c));
                Done::Shared(t, rms)
            }
            Job::Ftc(m, r, i) => {
                let c = &cases[i];
                let mut d = diagnoser(cfg.methods[m], model, 0);
                let lc = protocol.loop_config(c, r);
                Done::Ftc(in_loop(&lc, d.as_mut(), tracking_from(c)).1)
            }
        },
        || pb.inc(1),
    );
    pb.finish_and_clear();

    let names: Vec<&'static str> = cfg.methods.iter().map(|m| m.name()).collect();
    let mut records: Vec<CaseRecord> = cases
        .iter()
        .map(|c| CaseRecord {
            case: c.clone(),
            outcomes: BTreeMap::new(),
            traces: BTreeMap::new(),
            rms_none: f64::NAN,
            rms_ftc: BTreeMap::new(),
            peak_none: f64::NAN,
            peak_ftc: BTreeMap::new(),
            saturated_none: f64::NAN,
            saturated_ftc: BTreeMap::new(),
        })
        .collect();
    for (job, d) in jobs.iter().zip(done) {
        match (*job, d) {
            (Job::Shared(i), Done::Shared(traces, rms)) => {
                let rec = &mut records[i];
                rec.rms_none = rms.rms;
                rec.peak_none = rms.peak;
                rec.saturated_none = rms.saturated;
                for (name, t) in names.iter().zip(traces) {
                    rec.outcomes.insert(*name, judge(&rec.case.faults, &t));
                    rec.traces.insert(*name, t);
                }
            }
            (Job::Ftc(m, r, i), Done::Ftc(rms)) => {
                records[i]
                    .rms_ftc
                    .entry(names[m])
                    .or_default()
                    .insert(r.name(), rms.rms);
                records[i]
                    .peak_ftc
                    .entry(names[m])
                    .or_default()
                    .insert(r.name(), rms.peak);
                records[i]
                    .saturated_ftc
                    .entry(names[m])
                    .or_default()
                    .insert(r.name(), rms.saturated);
            }
            _ => unreachable!("each job returns its own kind"),
        }
    }

    let mut methods = BTreeMap::new();
    for &name in &names {
        methods.insert(
            name,
            summarize_method(name, &records, &rules, cfg.plan.healthy_hours()),
        );
    }
    let healthy_rms = mean(
        &records
            .iter()
            .filter(|r| r.case.family.is_none())
            .map(|r| r.rms_none)
            .collect::<Vec<_>>(),
    );
    let mut by_family = BTreeMap::new();
    for f in Family::ALL {
        by_family.insert(
            f.name(),
            cases.iter().filter(|c| c.family == Some(f)).count(),
        );
    }
    Ok(EvalV2Report {
        protocol: "v2",
        profile: cfg.profile.clone(),
        seed: cfg.seed,
        split: cfg.split.name(),
        model: model_name.to_string(),
        model_seed: model.meta.seed,
        model_protocol: model.meta.protocol.clone(),
        gains: cfg.gains_name,
        healthy_runs: cfg.plan.healthy_runs,
        healthy_hours: cfg.plan.healthy_hours(),
        run_s: crate::protocol_v2::DURATION,
        alpha_bins: ALPHA_BINS.iter().map(|&(a, b)| [a, b]).collect(),
        cases_by_family: by_family,
        healthy_tracking_rms_rad: healthy_rms,
        first: methods[names[0]].clone(),
        method_order: names,
        methods,
        threads: cfg.threads,
        wall_time_s: start.elapsed().as_secs_f64(),
        cases: records,
    })
}

fn summarize_method(
    name: &'static str,
    records: &[CaseRecord],
    rules: &[FtcRule],
    hours: f64,
) -> MethodV2 {
    let healthy: Vec<&Outcome> = records
        .iter()
        .filter(|r| r.case.family.is_none())
        .map(|r| &r.outcomes[name])
        .collect();
    let alarms: u64 = healthy.iter().map(|o| o.false_alarms).sum();
    let far = AlarmRate::new(alarms, hours);
    let faulty: Vec<(&CaseV2, &Outcome)> = records
        .iter()
        .filter(|r| r.case.family.is_some())
        .map(|r| (&r.case, &r.outcomes[name]))
        .collect();
    let curve = detection_curve(faulty.iter().copied());
    let mut families = BTreeMap::new();
    for f in Family::ALL {
        let rs: Vec<(&CaseV2, &Outcome)> = faulty
            .iter()
            .copied()
            .filter(|(c, _)| c.family == Some(f))
            .collect();
        if !rs.is_empty() {
            families.insert(f.name(), family_summary(f, &rs));
        }
    }
    let abrupt: Vec<&CaseRecord> = records
        .iter()
        .filter(|r| r.case.family == Some(Family::Abrupt))
        .collect();
    let mut tracking = BTreeMap::new();
    let lost = |v: &[f64]| {
        v.iter()
            .filter(|x| x.is_nan() || **x > LOST_TRACKING_RAD)
            .count()
    };
    let none: Vec<f64> = abrupt.iter().map(|r| r.rms_none).collect();
    let none_peak: Vec<f64> = abrupt.iter().map(|r| r.peak_none).collect();
    let held = |r: &&&CaseRecord| r.rms_none <= LOST_TRACKING_RAD;
    let held_none = abrupt.iter().filter(held).count();
    let none_sat: Vec<f64> = abrupt.iter().map(|r| r.saturated_none).collect();
    let none_sat_held: Vec<f64> = abrupt
        .iter()
        .filter(held)
        .map(|r| r.saturated_none)
        .collect();
    tracking.insert(
        FtcRule::None.name(),
        RuleV2 {
            cases: none.len(),
            rms_mean: mean(&none),
            rms: Spread::of(&none),
            lost_tracking: lost(&none),
            beats_none: 0,
            rms_ratio_mean: 1.0,
            peak_mean: mean(&none_peak),
            peak_ratio_mean: 1.0,
            rms_ratio_mean_held: 1.0,
            peak_ratio_mean_held: 1.0,
            held_cases: held_none,
            lost_of_held: 0,
            saturated_mean: mean(&none_sat),
            saturated_mean_held: mean(&none_sat_held),
        },
    );
    for r in rules {
        // (rms, rms none, peak, peak none, saturated)
        let v: Vec<[f64; 5]> = abrupt
            .iter()
            .filter_map(|c| {
                let rms = c.rms_ftc.get(name).and_then(|m| m.get(r.name()))?;
                let peak = c.peak_ftc.get(name).and_then(|m| m.get(r.name()))?;
                let sat = c
                    .saturated_ftc
                    .get(name)
                    .and_then(|m| m.get(r.name()))
                    .copied()
                    .unwrap_or(f64::NAN);
                Some([*rms, c.rms_none, *peak, c.peak_none, sat])
            })
            .collect();
        let is_held = |x: &&[f64; 5]| x[1] <= LOST_TRACKING_RAD;
        let is_lost = |rms: f64| rms.is_nan() || rms > LOST_TRACKING_RAD;
        let rms: Vec<f64> = v.iter().map(|x| x[0]).collect();
        let peaks: Vec<f64> = v.iter().map(|x| x[2]).collect();
        let ratio = |a: usize, b: usize, held: bool| {
            mean(
                &v.iter()
                    .filter(|x| !held || x[1] <= LOST_TRACKING_RAD)
                    .map(|x| x[a] / x[b])
                    .collect::<Vec<_>>(),
            )
        };
        tracking.insert(
            r.name(),
            RuleV2 {
                cases: v.len(),
                rms_mean: mean(&rms),
                rms: Spread::of(&rms),
                lost_tracking: lost(&rms),
                beats_none: v.iter().filter(|x| x[0] < x[1]).count(),
                rms_ratio_mean: ratio(0, 1, false),
                peak_mean: mean(&peaks),
                peak_ratio_mean: ratio(2, 3, false),
                rms_ratio_mean_held: ratio(0, 1, true),
                peak_ratio_mean_held: ratio(2, 3, true),
                held_cases: v.iter().filter(is_held).count(),
                lost_of_held: v.iter().filter(is_held).filter(|x| is_lost(x[0])).count(),
                saturated_mean: mean(&v.iter().map(|x| x[4]).collect::<Vec<_>>()),
                saturated_mean_held: mean(
                    &v.iter().filter(is_held).map(|x| x[4]).collect::<Vec<_>>(),
                ),
            },
        );
    }
    let abrupt_summary = families.get(Family::Abrupt.name());
    MethodV2 {
        method: name,
        far_per_hour: far.per_hour,
        far_per_hour_upper95: far.per_hour_upper95,
        false_alarms: alarms,
        healthy_hours: hours,
        healthy_runs_with_alarm: healthy.iter().filter(|o| o.false_alarms > 0).count() as u64,
        first_false_alarm_t_s: Spread::of(
            &records
                .iter()
                .filter(|r| r.case.family.is_none())
                .filter_map(|r| r.traces[name].alarm_rises.first())
                .map(|&k| k as f64 * DT)
                .collect::<Vec<_>>(),
        ),
        min_detectable_alpha: min_detectable_alpha(&curve, Family::Abrupt),
        detection_curve: curve,
        detection_delay_s: abrupt_summary.map_or(Spread::of(&[]), |s| s.detection_delay_s),
        isolation_delay_s: abrupt_summary.map_or(Spread::of(&[]), |s| s.isolation_delay_s),
        families,
        tracking_rms_after_fault_rad: tracking,
        invalid_ticks: records.iter().map(|r| r.traces[name].invalid_ticks).sum(),
    }
}

fn pct(r: &Rate) -> String {
    if r.n == 0 {
        return "-".into();
    }
    format!(
        "{:>5.1} % [{:>5.1}, {:>5.1}]",
        100.0 * r.rate,
        100.0 * r.ci95[0],
        100.0 * r.ci95[1]
    )
}

fn secs(s: &Spread) -> String {
    if s.n == 0 {
        return "-".into();
    }
    format!("{:.2}/{:.2}/{:.2}", s.p50, s.p95, s.max)
}

fn alpha_text(a: Option<f64>) -> String {
    a.map_or_else(|| "none".into(), |a| format!("{a:.2}"))
}

/// The readable tables `fdi eval --protocol v2` prints.
pub fn render_v2(r: &EvalV2Report) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "fdi eval --protocol v2: profile {}, seed {}, {} split; model {} (trained on seed {}, {})",
        r.profile,
        r.seed,
        r.split,
        r.model,
        r.model_seed,
        // The paper protocol's text predates this line: name its plant as before.
        if r.model_protocol.starts_with("protocol v2") {
            r.model_protocol.clone()
        } else {
            "paper protocol, ideal plant".to_string()
        }
    );
    let fams: Vec<String> = r
        .cases_by_family
        .iter()
        .map(|(k, v)| format!("{v} {k}"))
        .collect();
    let _ = writeln!(s, "controller gains {}", r.gains);
    let _ = writeln!(
        s,
        "healthy: {} runs of {} s = {:.2} h; fault cases: {}; alpha bins {:?}",
        r.healthy_runs,
        r.run_s,
        r.healthy_hours,
        fams.join(", "),
        r.alpha_bins
    );
    let _ = writeln!(
        s,
        "\n{:<13} {:>17} {:>9} {:>26} {:>17} {:>17}",
        "method",
        "FAR /h (95% up)",
        "min a",
        "isolation abrupt a>=0.2",
        "det. delay s",
        "iso. delay s"
    );
    let _ = writeln!(
        s,
        "{:<13} {:>17} {:>9} {:>26} {:>17} {:>17}",
        "", "", "(abrupt)", "", "p50/p95/max", "p50/p95/max"
    );
    for name in &r.method_order {
        let m = &r.methods[name];
        let iso = m
            .families
            .get(Family::Abrupt.name())
            .map_or("-".into(), |f| pct(&f.isolation_alpha_ge_0_2));
        let _ = writeln!(
            s,
            "{:<13} {:>7.2} ({:>7.2}) {:>9} {:>26} {:>17} {:>17}",
            m.method,
            m.far_per_hour,
            m.far_per_hour_upper95,
            alpha_text(m.min_detectable_alpha),
            iso,
            secs(&m.detection_delay_s),
            secs(&m.isolation_delay_s)
        );
    }
    for name in &r.method_order {
        let m = &r.methods[name];
        let _ = writeln!(
            s,
            "\n{}: {} false alarms in {:.2} h ({} of {} healthy runs; first at {} s p50/p95/max), invalid outputs {}",
            m.method,
            m.false_alarms,
            m.healthy_hours,
            m.healthy_runs_with_alarm,
            r.healthy_runs,
            secs(&m.first_false_alarm_t_s),
            m.invalid_ticks
        );
        let _ = writeln!(
            s,
            "  {:<13} {:>7} {:>26} {:>26} {:>6} {:>6} {:>6} {:>17} {:>17}",
            "family",
            "cases",
            "detection [95% CI]",
            "isolation [95% CI]",
            "wrong",
            "no iso",
            "early",
            "det. delay s",
            "iso. delay s"
        );
        for (fname, f) in &m.families {
            let _ = writeln!(
                s,
                "  {:<13} {:>7} {:>26} {:>26} {:>6} {:>6} {:>6} {:>17} {:>17}",
                fname,
                f.cases,
                pct(&f.detection),
                pct(&f.isolation),
                f.wrong_joint,
                f.not_isolated,
                f.early_alarm_cases,
                secs(&f.detection_delay_s),
                secs(&f.isolation_delay_s)
            );
            if let Some(first) = &f.first_fault_isolation {
                let _ = writeln!(s, "  {:<13} first fault alone isolated: {}", "", pct(first));
            }
            if let Some(early) = &f.detected_before_alpha_0_2 {
                let _ = writeln!(
                    s,
                    "  {:<13} detected before alpha reached {EARLY_ALPHA}: {}",
                    "",
                    pct(early)
                );
            }
        }
        let _ = writeln!(s, "  per alpha bin: detection / isolation");
        for p in &m.detection_curve {
            let _ = writeln!(
                s,
                "    {:<13} [{:.2}, {:.2}) {:>4} cases: {:>26} {:>26}",
                p.family.name(),
                p.alpha_lo,
                p.alpha_hi,
                p.cases,
                pct(&Rate::new(p.detected, p.cases)),
                pct(&Rate::new(p.isolated, p.cases))
            );
        }
        let _ = writeln!(
            s,
            "  tracking after the fault, abrupt family (true error RMS, rad; healthy runs {:.2e}):",
            r.healthy_tracking_rms_rad
        );
        for (rule, t) in &m.tracking_rms_after_fault_rad {
            let _ = writeln!(
                s,
                "    {:<9} {:>4} cases: mean {:.3e}, p50 {:.3e}, p95 {:.3e}, max {:.3e}, lost (> {} rad) {}, beats none {}; vs none: RMS x{:.2}, peak x{:.2} (held by none, {} cases: RMS x{:.2}, peak x{:.2}, lost {}); at the torque limit {:.1} % of the ticks after the fault ({:.1} % on the cases none held)",
                rule, t.cases, t.rms_mean, t.rms.p50, t.rms.p95, t.rms.max, LOST_TRACKING_RAD, t.lost_tracking, t.beats_none,
                t.rms_ratio_mean, t.peak_ratio_mean, t.held_cases, t.rms_ratio_mean_held, t.peak_ratio_mean_held,
                t.lost_of_held, 100.0 * t.saturated_mean, 100.0 * t.saturated_mean_held
            );
        }
    }
    let _ = writeln!(
        s,
        "\nwall time {:.1} s on {} threads",
        r.wall_time_s, r.threads
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol_v2::DEFAULT_SEED;
    use ipc_types::{Header, StateSample, TorqueSample};

    /// A valid output of `method` at tick k.
    fn out(method: u32, k: u64, alarm: bool, iso: u32, f_hat: [f64; 2]) -> FdiSample {
        FdiSample {
            header: Header::new(k, 0),
            alarm: alarm as u32,
            isolated_joint: iso,
            f_hat,
            valid: 1,
            method,
            ..Default::default()
        }
    }

    /// A trace of observer-like outputs: alarm on within the given tick ranges, isolating
    /// `iso` from the tick after each range starts + 30.
    fn observer_trace(on: &[(u64, u64, u32)], ticks: u64) -> Trace {
        let mut t = Trace::default();
        for k in 0..ticks {
            let (alarm, iso) = on
                .iter()
                .find(|(a, b, _)| (*a..*b).contains(&k))
                .map_or((false, 0), |&(a, _, j)| {
                    (true, if k >= a + 30 { j } else { 0 })
                });
            t.add(
                &out(fdi::observer::METHOD_ID, k, alarm, iso, [0.0; 2]),
                k as f64 * DT,
            );
        }
        t
    }

    #[test]
    fn trace_records_rises_isolations_and_skips_invalid_outputs() {
        let t = observer_trace(&[(500, 900, 2), (1500, 4000, 1)], 4000);
        assert_eq!(t.alarm_rises, vec![500, 1500]);
        assert_eq!(t.isolations, vec![(530, 2), (1530, 1)]);
        assert_eq!(t.output_on, [vec![1530], vec![530]]);
        // An invalid output in the middle of an alarm neither ends nor restarts it.
        let mut t = Trace::default();
        for k in 0..10u64 {
            let mut f = out(
                fdi::manfis::METHOD_ID,
                200 + k,
                k >= 2,
                0,
                [0.0, if k >= 6 { 3.0 } else { 0.0 }],
            );
            if k == 4 {
                f.valid = 0;
                f.alarm = 0;
            }
            t.add(&f, 2.0 + k as f64 * DT);
        }
        assert_eq!(t.alarm_rises, vec![202]);
        assert_eq!(t.output_on, [vec![], vec![206]]);
        assert_eq!(t.invalid_ticks, 1);
    }

    #[test]
    fn an_alarm_before_the_onset_is_a_false_alarm_not_a_detection() {
        // Onset at 20.005 s: tick 2001 is the first that can show it.
        let faults = [FaultSpec::abrupt(20.005, 1, 0.3)];
        // A latched alarm from 15 s: a false alarm, and the fault is never detected.
        let latched = observer_trace(&[(1500, 4800, 1)], 4800);
        let o = judge(&faults, &latched);
        assert_eq!((o.false_alarms, o.detected, o.isolated), (1, false, false));
        assert_eq!(o.detection_delay_s, None);
        // An alarm on tick 2000 (t = 20.00 s, before the onset) is early too.
        let o = judge(&faults, &observer_trace(&[(2000, 4800, 1)], 4800));
        assert_eq!((o.false_alarms, o.detected), (1, false));
        // A false alarm that cleared, then a rise on the onset tick: both counted.
        let t = observer_trace(&[(1500, 1700, 2), (2001, 4800, 1)], 4800);
        let o = judge(&faults, &t);
        assert_eq!((o.false_alarms, o.detected, o.isolated), (1, true, true));
        assert!((o.detection_delay_s.unwrap() - 0.005).abs() < 1e-9);
        assert!((o.isolation_delay_s.unwrap() - 0.305).abs() < 1e-9);
        // The isolation of the false alarm (joint 2) does not count for the fault.
        assert_eq!(o.isolated_joint, 1);
        // Wrong joint: detected, not isolated, no isolation delay.
        let o = judge(&faults, &observer_trace(&[(2100, 4800, 2)], 4800));
        assert!(o.detected && !o.isolated && o.isolated_joint == 2);
        assert_eq!(o.isolation_delay_s, None);
        // Healthy: every rise is a false alarm.
        let o = judge(
            &[],
            &observer_trace(&[(300, 700, 1), (1000, 1400, 2)], 4800),
        );
        assert_eq!((o.false_alarms, o.detected), (2, false));
    }

    #[test]
    fn two_joint_isolation_needs_both_joints_in_order() {
        let faults = [
            FaultSpec::abrupt(10.0, 1, 0.3),
            FaultSpec::abrupt(18.0, 2, 0.3),
        ];
        let manfis = |on2: &[u64]| {
            let mut t = Trace::default();
            for k in 0..3000u64 {
                let f1 = if k >= 1400 { 2.0 } else { 0.0 };
                let f2 = if on2.iter().any(|&a| k >= a) {
                    2.0
                } else {
                    0.0
                };
                t.add(
                    &out(
                        fdi::manfis::METHOD_ID,
                        k,
                        k >= 1001,
                        if k >= 1400 { 1 } else { 0 },
                        [f1, f2],
                    ),
                    k as f64 * DT,
                );
            }
            t
        };
        let o = judge(&faults, &manfis(&[1850]));
        assert!(o.isolated && o.first_fault_isolated);
        // The second joint's output came on before its fault (and stayed on): not an isolation
        // of the second fault.
        let o = judge(&faults, &manfis(&[1500]));
        assert!(!o.isolated && o.first_fault_isolated);
        let o = judge(&faults, &manfis(&[]));
        assert!(!o.isolated && o.first_fault_isolated);
        assert!((o.isolation_delay_s.unwrap() - 4.0).abs() < 1e-9);
    }

    fn case(family: Family, bin: usize) -> CaseV2 {
        let a = ALPHA_BINS[bin].0;
        CaseV2 {
            split: Split::Test,
            family: Some(family),
            index: 0,
            bin,
            trajectory: controller::Trajectory::eq10(),
            uncertainty_seed: 0,
            profile_seed: 0,
            faults: vec![FaultSpec::abrupt(10.0, 1, a)],
        }
    }

    fn outcome(detected: bool, isolated: bool) -> Outcome {
        Outcome {
            detected,
            isolated,
            isolated_joint: isolated as u32,
            ..Default::default()
        }
    }

    #[test]
    fn an_incipient_fault_counts_as_early_only_if_detected_below_alpha_0_2() {
        // α at a delay: the ramp's fraction for incipient, the full α otherwise.
        let inc = FaultSpec::incipient(10.0, 1, 0.4, 4.0);
        assert!((alpha_at(&inc, 1.0) - 0.1).abs() < 1e-12);
        assert!((alpha_at(&inc, 6.0) - 0.4).abs() < 1e-12);
        assert_eq!(alpha_at(&FaultSpec::abrupt(10.0, 1, 0.3), 0.0), 0.3);
        let c = |alpha: f64| CaseV2 {
            family: Some(Family::Incipient),
            faults: vec![FaultSpec::incipient(10.0, 1, alpha, 4.0)],
            ..case(Family::Incipient, 1)
        };
        let det = |d: Option<f64>| Outcome {
            detected: d.is_some(),
            detection_delay_s: d,
            ..Default::default()
        };
        let cases = [c(0.4), c(0.4), c(0.15), c(0.4)];
        // α = 0.1 at 1 s (early), 0.3 at 3 s (late), 0.15 ramped fully at 10 s (early: it
        // never reaches 0.2), never detected (not early).
        let outs = [det(Some(1.0)), det(Some(3.0)), det(Some(10.0)), det(None)];
        let rs: Vec<(&CaseV2, &Outcome)> = cases.iter().zip(&outs).collect();
        let early = family_summary(Family::Incipient, &rs)
            .detected_before_alpha_0_2
            .unwrap();
        assert_eq!((early.k, early.n), (2, 4));
        let abrupt: Vec<(&CaseV2, &Outcome)> = vec![(&cases[0], &outs[0])];
        assert!(family_summary(Family::Abrupt, &abrupt)
            .detected_before_alpha_0_2
            .is_none());
    }

    #[test]
    fn saturation_counts_the_ticks_after_t0_with_a_command_beyond_the_limit() {
        let rec = |t: f64, tau: [f64; 2]| TickRecord {
            state: StateSample {
                t,
                ..Default::default()
            },
            torque: TorqueSample {
                tau,
                ..Default::default()
            },
            fdi: None,
            gains: Default::default(),
        };
        let mut a = TrueRms {
            t0: 1.0,
            limit: [87.0, 40.0],
            ..Default::default()
        };
        // Before t0 (not counted), at the limit (not beyond it), joint 2 beyond its own limit,
        // joint 1 beyond on the negative side.
        for (t, tau) in [
            (0.5, [100.0, 0.0]),
            (1.0, [87.0, 40.0]),
            (1.5, [0.0, 41.0]),
            (2.0, [-90.0, 0.0]),
        ] {
            a.add(&rec(t, tau));
        }
        assert!((a.tracked().saturated - 2.0 / 3.0).abs() < 1e-15);
        // Without a limit nothing saturates.
        let mut b = TrueRms {
            t0: 0.0,
            ..Default::default()
        };
        b.add(&rec(0.0, [1e6, 1e6]));
        assert_eq!(b.tracked().saturated, 0.0);
    }

    #[test]
    fn the_gains_option_reaches_the_controller_of_every_run() {
        // The paper's printed gains track worse: measured on this healthy run 1.43e-3 against
        // 5.98e-4 rad (x2.4; not docs/CONTROL.md's x600, because protocol v2 starts the arm on
        // its reference and so never excites their lightly damped pair of poles much). Bound
        // x1.5: with the gains not passed on, the two runs would be identical (x1).
        let model = ModelFile::from_bytes(fdi::methods::DEFAULT_MODEL, "default").unwrap();
        let run = |gains: controller::Gains, name: &'static str| {
            let mut cfg = EvalV2Config::standard(DEFAULT_SEED, "ideal");
            cfg.plan = SplitPlan {
                healthy_runs: 1,
                cases_per_bin: [1, 0, 0, 0],
            };
            cfg.methods = vec![Method::Observer];
            cfg.rules = vec![FtcRule::GsSudden];
            (cfg.gains, cfg.gains_name) = (gains, name);
            evaluate_v2(&cfg, &model, "default").unwrap()
        };
        let damped = run(controller::Gains::damped(), "damped");
        let literal = run(controller::Gains::paper_literal(), "paper-literal");
        assert_eq!(literal.gains, "paper-literal");
        assert!(render_v2(&literal).contains("controller gains paper-literal"));
        assert!(
            literal.healthy_tracking_rms_rad > 1.5 * damped.healthy_tracking_rms_rad,
            "healthy RMS {} (paper-literal) vs {} (damped)",
            literal.healthy_tracking_rms_rad,
            damped.healthy_tracking_rms_rad
        );
        // The FTC runs too: the same rule gives other errors under the other base gains.
        let rms = |r: &EvalV2Report| -> Vec<f64> {
            r.cases
                .iter()
                .filter_map(|c| c.rms_ftc.get("observer").map(|m| m["gs-sudden"]))
                .collect()
        };
        assert_eq!(rms(&literal).len(), 5);
        assert!(
            rms(&literal)
                .iter()
                .zip(rms(&damped))
                .all(|(a, b)| a.to_bits() != b.to_bits()),
            "{:?} vs {:?}",
            rms(&literal),
            rms(&damped)
        );
    }

    #[test]
    fn tracking_takes_the_peak_and_lets_a_diverged_arm_win() {
        let rec = |t: f64, e: f64| TickRecord {
            state: StateSample {
                t,
                q_true: [e, 0.0],
                ..Default::default()
            },
            torque: TorqueSample::default(),
            fdi: None,
            gains: Default::default(),
        };
        let mut a = TrueRms {
            t0: 1.0,
            ..Default::default()
        };
        for (t, e) in [(0.5, 9.0), (1.0, -0.3), (1.5, 0.4)] {
            a.add(&rec(t, e));
        }
        let got = a.tracked();
        // Before t0 nothing counts; 4 values (both joints), 0.09 + 0.16 over 4.
        assert_eq!(got.peak, 0.4);
        assert!((got.rms - (0.25f64 / 4.0).sqrt()).abs() < 1e-15);
        a.add(&rec(2.0, f64::NAN));
        a.add(&rec(2.5, 0.1));
        let got = a.tracked();
        assert!(got.rms.is_nan() && got.peak.is_nan(), "{got:?}");
        assert!(TrueRms::default().tracked().rms.is_nan());
    }

    #[test]
    fn ftc_ratios_are_per_case_and_held_cases_leave_out_what_none_lost() {
        let rec = |rms_none: f64, rms: f64, peak_none: f64, peak: f64| {
            let c = case(Family::Abrupt, 2);
            CaseRecord {
                outcomes: [("m", Outcome::default())].into(),
                traces: [("m", Trace::default())].into(),
                rms_none,
                rms_ftc: [("m", [("comp", rms)].into())].into(),
                peak_none,
                peak_ftc: [("m", [("comp", peak)].into())].into(),
                saturated_none: 0.1,
                saturated_ftc: [("m", [("comp", if rms > 0.1 { 0.5 } else { 0.0 })].into())].into(),
                case: c,
            }
        };
        // A held case halved, and a case none lost (0.5 rad) made worse.
        let records = [rec(0.02, 0.01, 0.1, 0.08), rec(0.5, 0.6, 2.0, 3.0)];
        let m = summarize_method("m", &records, &[FtcRule::Comp], 1.0);
        let comp = &m.tracking_rms_after_fault_rad["comp"];
        assert_eq!((comp.cases, comp.beats_none, comp.held_cases), (2, 1, 1));
        assert!((comp.rms_ratio_mean - (0.5 + 1.2) / 2.0).abs() < 1e-12);
        assert!((comp.peak_ratio_mean - (0.8 + 1.5) / 2.0).abs() < 1e-12);
        assert!((comp.rms_ratio_mean_held - 0.5).abs() < 1e-12);
        assert!((comp.peak_ratio_mean_held - 0.8).abs() < 1e-12);
        assert!((comp.peak_mean - 1.54).abs() < 1e-12);
        // Saturated 0 % of the held case's ticks and 50 % of the lost one's.
        assert!((comp.saturated_mean - 0.25).abs() < 1e-12);
        assert_eq!(comp.saturated_mean_held, 0.0);
        assert_eq!(comp.lost_of_held, 0);
        let none = &m.tracking_rms_after_fault_rad["none"];
        assert_eq!((none.rms_ratio_mean, none.held_cases), (1.0, 1));
        assert!((none.saturated_mean - 0.1).abs() < 1e-12);
        // A case none held and the rule lost counts in lost_of_held.
        let records = [rec(0.02, 0.3, 0.1, 1.0)];
        let m = summarize_method("m", &records, &[FtcRule::Comp], 1.0);
        assert_eq!(m.tracking_rms_after_fault_rad["comp"].lost_of_held, 1);
    }

    #[test]
    fn the_curve_counts_cases_per_family_and_bin_with_wilson_intervals() {
        let rs = [
            (case(Family::Incipient, 2), outcome(true, false)),
            (case(Family::Abrupt, 0), outcome(true, true)),
            (case(Family::Abrupt, 0), outcome(true, false)),
            (case(Family::Abrupt, 0), outcome(false, false)),
            (case(Family::Abrupt, 4), outcome(true, true)),
            (case(Family::Abrupt, 4), outcome(true, true)),
        ];
        let curve = detection_curve(rs.iter().map(|(c, o)| (c, o)));
        let keys: Vec<(Family, f64, u64)> = curve
            .iter()
            .map(|p| (p.family, p.alpha_lo, p.cases))
            .collect();
        assert_eq!(
            keys,
            vec![
                (Family::Abrupt, 0.05, 3),
                (Family::Abrupt, 0.5, 2),
                (Family::Incipient, 0.2, 1)
            ]
        );
        let p = &curve[0];
        assert_eq!((p.detected, p.isolated, p.alpha_hi), (2, 1, 0.1));
        assert!((p.detection_rate - 2.0 / 3.0).abs() < 1e-12);
        assert!((p.isolation_rate - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(
            p.ci95.detection,
            crate::stats::wilson(2, 3, crate::stats::Z95)
        );
        assert_eq!(
            p.ci95.isolation,
            crate::stats::wilson(1, 3, crate::stats::Z95)
        );
        assert_eq!(curve[1].detection_rate, 1.0);
        assert_eq!(curve[2].isolation_rate, 0.0);
        // The JSON carries the keys the issue lists.
        let v = serde_json::to_value(p).unwrap();
        for k in [
            "family",
            "alpha_lo",
            "alpha_hi",
            "cases",
            "detection_rate",
            "isolation_rate",
        ] {
            assert!(v.get(k).is_some(), "{k}");
        }
        assert_eq!(v["ci95"]["detection"].as_array().unwrap().len(), 2);
        assert_eq!(v["family"], "abrupt");
        // The family summary: α ≥ 0.2 isolation counts bins from [0.2, 0.3) up only.
        let abrupt: Vec<(&CaseV2, &Outcome)> = rs[1..].iter().map(|(c, o)| (c, o)).collect();
        let s = family_summary(Family::Abrupt, &abrupt);
        assert_eq!(
            (s.isolation_alpha_ge_0_2.k, s.isolation_alpha_ge_0_2.n),
            (2, 2)
        );
        assert_eq!((s.detection.k, s.detection.n, s.isolation.k), (4, 5, 3));
        assert_eq!(s.not_isolated, 1);
    }

    fn point(bin: usize, cases: u64, detected: u64) -> CurvePoint {
        let (lo, hi) = ALPHA_BINS[bin];
        CurvePoint {
            family: Family::Abrupt,
            alpha_lo: lo,
            alpha_hi: hi,
            cases,
            detected,
            isolated: 0,
            detection_rate: detected as f64 / cases as f64,
            isolation_rate: 0.0,
            ci95: Ci95 {
                detection: [0.0, 1.0],
                isolation: [0.0, 1.0],
            },
        }
    }

    #[test]
    fn min_detectable_alpha_is_the_lowest_edge_above_which_every_bin_reaches_95_percent() {
        // 50 %, 97 %, 90 %, 100 %, 100 %: the [0.2, 0.3) bin fails, so 0.3 — not 0.1.
        let c: Vec<CurvePoint> = [(0, 16), (1, 31), (2, 29), (3, 32), (4, 32)]
            .iter()
            .map(|&(b, d)| point(b, 32, d))
            .collect();
        assert_eq!(min_detectable_alpha(&c, Family::Abrupt), Some(0.3));
        // Exactly 95 % passes (19/20); every bin passing gives the lowest edge.
        let c: Vec<CurvePoint> = (0..5).map(|b| point(b, 20, 19)).collect();
        assert_eq!(min_detectable_alpha(&c, Family::Abrupt), Some(0.05));
        // The top bin failing: no minimum detectable α, whatever the lower bins do.
        let mut c = c;
        c[4] = point(4, 20, 18);
        assert_eq!(min_detectable_alpha(&c, Family::Abrupt), None);
        assert_eq!(min_detectable_alpha(&c, Family::Incipient), None);
    }

    /// α_j(t) of a fault spec, written out from the family definitions (docs/PLANT-PROFILES.md).
    fn expected_alpha(f: &FaultSpec, t: f64) -> f64 {
        if t + 1e-9 < f.time {
            return 0.0;
        }
        match f.family {
            plant::FaultFamily::Abrupt => f.alpha,
            plant::FaultFamily::Incipient => f.alpha * ((t - f.time) / f.ramp_s).min(1.0),
            plant::FaultFamily::Intermittent => {
                if (t - f.time + 1e-9).rem_euclid(f.period_s) < f.duty * f.period_s {
                    f.alpha
                } else {
                    0.0
                }
            }
        }
    }

    #[test]
    fn a_case_of_each_family_reaches_the_plant_and_is_recorded_as_drawn() {
        let p = ProtocolV2::new(DEFAULT_SEED, "realistic").unwrap();
        let cases = p.faulty(Split::Test, &SplitPlan::test(2, 0.0));
        for family in Family::ALL {
            let c = cases.iter().find(|c| c.family == Some(family)).unwrap();
            let json = serde_json::to_value(c).unwrap();
            assert_eq!(json["family"], family.name());
            let specs = json["faults"].as_array().unwrap();
            assert_eq!(specs.len(), if family == Family::TwoJoint { 2 } else { 1 });
            let want_family = if family == Family::TwoJoint {
                "abrupt"
            } else {
                family.name()
            };
            assert_eq!(specs[0]["family"], want_family);
            assert_eq!(specs[0]["alpha"].as_f64().unwrap(), c.faults[0].alpha);
            match family {
                Family::Incipient => assert!(specs[0]["ramp_s"].as_f64().unwrap() >= 2.0),
                Family::Intermittent => assert!(specs[0]["period_s"].as_f64().unwrap() >= 1.0),
                _ => {}
            }
            let mut cfg = p.loop_config(c, FtcRule::None);
            assert_eq!(cfg.plant.profile.seed, c.profile_seed);
            assert_eq!(cfg.plant.uncertainty_seed, c.uncertainty_seed);
            assert!(!cfg.plant.profile.is_ideal());
            let last = c.faults.last().unwrap();
            cfg.scenario.duration = last.time + last.ramp_s + 2.0 * last.period_s.max(1.0);
            let mut seen = [false; 2];
            run(&cfg, None, |r| {
                let t = r.state.t;
                for (j, seen) in seen.iter_mut().enumerate() {
                    let want = c
                        .faults
                        .iter()
                        .filter(|f| f.joint as usize == j + 1)
                        .map(|f| expected_alpha(f, t))
                        .sum::<f64>();
                    let got = r.state.fault_alpha[j];
                    assert!(
                        (got - want).abs() < 1e-12,
                        "{family:?} joint {} t {t}: {got} vs {want}",
                        j + 1
                    );
                    *seen |= got > 0.0;
                }
            });
            for f in &c.faults {
                assert!(
                    seen[f.joint as usize - 1],
                    "{family:?}: the fault never showed"
                );
            }
        }
    }

    #[test]
    fn riding_along_equals_the_fdi_in_the_loop_without_ftc() {
        let p = ProtocolV2::new(DEFAULT_SEED, "realistic").unwrap();
        let c = &p.faulty(Split::Test, &SplitPlan::test(1, 0.0))[4];
        let mut cfg = p.loop_config(c, FtcRule::None);
        cfg.scenario.duration = c.faults[0].time + 6.0;
        let model = ModelFile::from_bytes(fdi::methods::DEFAULT_MODEL, "default").unwrap();
        let methods = [Method::Manfis, Method::Observer];
        let mut diags: Vec<Box<dyn Diagnoser + Send>> =
            methods.iter().map(|&m| diagnoser(m, &model, 0)).collect();
        let (shared, rms) = ride_along(&cfg, &mut diags, c.faults[0].time);
        for (m, tr) in methods.iter().zip(&shared) {
            let mut d = diagnoser(*m, &model, 0);
            let (alone, rms_alone) = in_loop(&cfg, d.as_mut(), c.faults[0].time);
            assert_eq!(tr, &alone, "{m:?}");
            assert_eq!(rms, rms_alone);
            assert!(!alone.alarm_rises.is_empty(), "{m:?} saw nothing");
        }
    }

    #[test]
    fn a_small_evaluation_writes_the_listed_keys_for_every_method() {
        let model = ModelFile::from_bytes(fdi::methods::DEFAULT_MODEL, "default").unwrap();
        let mut cfg = EvalV2Config::standard(DEFAULT_SEED, "ideal");
        cfg.plan = SplitPlan {
            healthy_runs: 2,
            cases_per_bin: [1, 0, 0, 1],
        };
        cfg.methods = vec![Method::Observer, Method::Manfis];
        cfg.rules = vec![FtcRule::Comp];
        let r = evaluate_v2(&cfg, &model, "default").unwrap();
        assert_eq!(r.cases.len(), 2 + 10);
        assert_eq!(r.method_order, ["observer", "manfis"]);
        let json = serde_json::to_value(&r).unwrap();
        for k in [
            "far_per_hour",
            "far_per_hour_upper95",
            "detection_curve",
            "min_detectable_alpha",
            "detection_delay_s",
            "isolation_delay_s",
        ] {
            assert!(json.get(k).is_some(), "eval.json lacks {k}");
            for m in ["observer", "manfis"] {
                assert!(json["methods"][m].get(k).is_some(), "{m} lacks {k}");
            }
        }
        assert_eq!(json["method"], "observer");
        for k in ["p50", "p95", "max"] {
            assert!(json["detection_delay_s"][k].is_number(), "{k}");
        }
        // On the ideal plant both methods detect and isolate the mid-sized abrupt faults (an
        // α in the top bin can lose the arm, and M-ANFIS with it); the FTC runs happened for
        // the abrupt cases only.
        for m in ["observer", "manfis"] {
            let mm = &r.methods[m];
            for lo in [0.2, 0.3] {
                let p = mm
                    .detection_curve
                    .iter()
                    .find(|p| p.family == Family::Abrupt && p.alpha_lo == lo)
                    .unwrap();
                assert_eq!((p.detected, p.isolated), (1, 1), "{m} {lo}");
            }
            assert_eq!(mm.tracking_rms_after_fault_rad["comp"].cases, 5);
            assert_eq!(mm.tracking_rms_after_fault_rad["none"].cases, 5);
            assert!((mm.healthy_hours - 2.0 * 48.0 / 3600.0).abs() < 1e-12);
        }
        let dir = std::env::temp_dir().join(format!("fdi-v2-plots-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let files = crate::eval_plots::render_v2_plots(&r, &dir).unwrap();
        assert_eq!(files.len(), 2);
        for f in &files {
            assert!(
                std::fs::metadata(f).unwrap().len() > 10_000,
                "{}",
                f.display()
            );
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
