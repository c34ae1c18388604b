//! `fdi eval`: the paper's protocol on the test trajectories (docs/FDI.md, "The protocol and the results").
//!
//! Per method, every faulty test case (40 trajectories × the fault set) and every healthy test
//! run goes through the in-process closed loop with the fdi in the loop:
//! - without FTC, for detection, isolation, α̂ and the untreated tracking error;
//! - with each further FTC rule, driven by that fdi's output, for the tracking error.
//!
//! Definitions (also in the JSON):
//! - detected: an alarm at or after the fault tick; delay = alarm tick − fault tick. An alarm
//!   before the fault tick counts as a false alarm of that case, not as a detection.
//! - isolated: the faulty joint's filtered fault-function output (`f_hat`, after the continuity
//!   filter) turned on at some tick, the healthy joint's never did, and `isolated_joint` names
//!   the faulty joint at the end of the run.
//! - α̂ error: |α̂ − α| of the faulty joint at the end of the run, over isolated cases (and, as a
//!   second figure, at the tick of isolation: that is the value the paper's GS rule acts on).
//! - false alarms: healthy test runs with any alarm.
//! - tracking after the fault: RMS of the error of both joints over [24, 48) s; peak |e| over
//!   [24, 48); recovery time: from the fault until the error of both joints is back inside the
//!   healthy band for good, the band being max |e| over [5, 24) s of the same run (its healthy
//!   part); a run still outside the band in its last second counts as not recovered.

use crate::dataset::par_map;
use crate::protocol::{Case, Protocol, FAULT_TIME, TEST};
use fdi::manfis::{ManfisDiagnoser, Variant, METHOD_ID};
use fdi::model_file::ModelFile;
use fdi::observer::Observer;
use fdi::Diagnoser;
use ftc::FtcRule;
use ipc_types::{FdiSample, DT, NO_TICK};
use serde::Serialize;
use sim::{run, LoopConfig, TickRecord};
use std::collections::BTreeMap;
use std::ops::Range;

pub use fdi::methods::Method;

/// Parses a comma-separated list of method names, `all` standing for every method; order is
/// kept, duplicates are dropped.
pub fn parse_methods(s: &str) -> Result<Vec<Method>, String> {
    let mut out: Vec<Method> = Vec::new();
    for part in s.split(',').map(str::trim) {
        let add: Vec<Method> = if part == "all" {
            Method::ALL.to_vec()
        } else {
            vec![Method::parse(part).map_err(|e| format!("{e}, or all"))?]
        };
        for m in add {
            if !out.contains(&m) {
                out.push(m);
            }
        }
    }
    Ok(out)
}

pub use fdi::methods::diagnoser;

#[derive(Debug, Clone)]
pub struct EvalConfig {
    pub seed: u64,
    pub alphas: Vec<f64>,
    pub methods: Vec<Method>,
    /// FTC rules to run besides `none` (which always runs).
    pub rules: Vec<FtcRule>,
    pub test: Range<usize>,
    /// Controller gains of every run, the default scenario's too (damped unless a like-for-like
    /// reproduction asks for the paper's printed gains).
    pub gains: controller::Gains,
    /// The smallest |A| of the trajectory draw (ours 0.3; the paper's text: 0).
    pub min_amplitude: f64,
    pub threads: usize,
    pub progress: bool,
}

impl EvalConfig {
    pub fn standard(seed: u64, alphas: &[f64]) -> Self {
        Self {
            seed,
            alphas: alphas.to_vec(),
            methods: vec![Method::Manfis],
            rules: FtcRule::ALL.to_vec(),
            test: TEST,
            gains: controller::Gains::damped(),
            min_amplitude: controller::trajectory::FAMILY_MIN_AMPLITUDE,
            threads: 2,
            progress: false,
        }
    }
}

/// The fixed error band of the second recovery time (rad): about a plotting line at the 1 rad
/// scale of the paper's Figure 3.
pub const FIXED_BAND_RAD: f64 = 0.01;

/// Tracking error of one run after the fault.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Tracking {
    pub rms: f64,
    pub peak: f64,
    /// Healthy band of the run (max |e| over [5, 24) s).
    pub band: f64,
    /// Seconds from the fault until the error is inside the band for good (None: not by the end).
    pub recovery_s: Option<f64>,
    /// The same for the fixed band [`FIXED_BAND_RAD`].
    pub recovery_fixed_s: Option<f64>,
}

#[derive(Debug, Default)]
struct TrackingAcc {
    band: f64,
    sum: f64,
    n: u64,
    peak: f64,
    last_outside: Option<f64>,
    last_outside_fixed: Option<f64>,
    end: f64,
}

impl TrackingAcc {
    fn add(&mut self, r: &TickRecord) {
        let t = r.state.t;
        let e = (0..2)
            .map(|j| (r.torque.q_ref[j] - r.state.q[j]).abs())
            .fold(0.0, f64::max);
        if (5.0..FAULT_TIME - 1e-9).contains(&t) {
            self.band = self.band.max(e);
        } else if t + 1e-9 >= FAULT_TIME {
            for j in 0..2 {
                let ej = r.torque.q_ref[j] - r.state.q[j];
                self.sum += ej * ej;
            }
            self.n += 2;
            self.peak = self.peak.max(e);
            if e > self.band {
                self.last_outside = Some(t);
            }
            if e > FIXED_BAND_RAD {
                self.last_outside_fixed = Some(t);
            }
            self.end = t;
        }
    }

    fn finish(&self) -> Tracking {
        Tracking {
            rms: if self.n > 0 {
                (self.sum / self.n as f64).sqrt()
            } else {
                f64::NAN
            },
            peak: self.peak,
            band: self.band,
            recovery_s: self.recovery(self.last_outside),
            recovery_fixed_s: self.recovery(self.last_outside_fixed),
        }
    }

    fn recovery(&self, last_outside: Option<f64>) -> Option<f64> {
        match last_outside {
            None => Some(0.0),
            Some(t) if t + 1.0 > self.end => None,
            Some(t) => Some(t + DT - FAULT_TIME),
        }
    }
}

/// What the fdi said over one run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Diagnosis {
    pub alarm_tick: Option<u64>,
    /// Ticks at which each joint's filtered output first turned on.
    pub on_tick: [Option<u64>; 2],
    pub isolated_joint_end: u32,
    /// First tick `isolated_joint` was non-zero, and α̂ of that joint then.
    pub isolation_tick: Option<u64>,
    pub alpha_hat_at_isolation: f64,
    pub alpha_hat_end: [f64; 2],
    /// Ticks whose output was invalid after the first second.
    pub invalid_ticks: u64,
}

impl Diagnosis {
    fn add(&mut self, f: &FdiSample, t: f64) {
        if f.valid != 1 {
            if t >= 1.0 {
                self.invalid_ticks += 1;
            }
            return;
        }
        let k = f.header.tick;
        if f.alarm == 1 && self.alarm_tick.is_none() {
            self.alarm_tick = Some(if f.detection_tick == NO_TICK {
                k
            } else {
                f.detection_tick
            });
        }
        // The observer reports its torque estimate in f_hat at all times; its filtered output
        // is the isolation itself.
        let on = if f.method == METHOD_ID {
            [f.f_hat[0] != 0.0, f.f_hat[1] != 0.0]
        } else {
            [f.isolated_joint == 1, f.isolated_joint == 2]
        };
        for (first, on) in self.on_tick.iter_mut().zip(on) {
            if on && first.is_none() {
                *first = Some(k);
            }
        }
        if f.isolated_joint != 0 && self.isolation_tick.is_none() {
            self.isolation_tick = Some(k);
            self.alpha_hat_at_isolation = f.alpha_hat[f.isolated_joint as usize - 1];
        }
        self.isolated_joint_end = f.isolated_joint;
        self.alpha_hat_end = f.alpha_hat;
    }
}

/// One faulty or healthy test case under one method and rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CaseResult {
    pub trajectory: usize,
    /// (joint, α), None for a healthy run.
    pub fault: Option<(u32, f64)>,
    pub rule: &'static str,
    pub diagnosis: Diagnosis,
    pub tracking: Tracking,
}

impl CaseResult {
    pub fn fault_tick(&self) -> u64 {
        (FAULT_TIME / DT).round() as u64
    }

    pub fn false_alarm(&self) -> bool {
        match self.fault {
            None => self.diagnosis.alarm_tick.is_some(),
            Some(_) => self
                .diagnosis
                .alarm_tick
                .is_some_and(|a| a < self.fault_tick()),
        }
    }

    pub fn detected(&self) -> bool {
        self.fault.is_some()
            && self
                .diagnosis
                .alarm_tick
                .is_some_and(|a| a >= self.fault_tick())
    }

    pub fn isolated(&self) -> bool {
        let Some((j, _)) = self.fault else {
            return false;
        };
        let d = &self.diagnosis;
        let (fj, hj) = (j as usize - 1, 2 - j as usize);
        self.detected()
            && d.on_tick[fj].is_some()
            && d.on_tick[hj].is_none()
            && d.isolated_joint_end == j
    }
}

/// Runs one case with `method` in the loop under `rule`.
pub fn run_case(
    protocol: &Protocol,
    model: &ModelFile,
    method: Method,
    case: &Case,
    rule: FtcRule,
) -> CaseResult {
    let cfg = protocol.loop_config(case, rule);
    run_config(&cfg, model, method, case.trajectory, case.fault, rule)
}

fn run_config(
    cfg: &LoopConfig,
    model: &ModelFile,
    method: Method,
    trajectory: usize,
    fault: Option<(u32, f64)>,
    rule: FtcRule,
) -> CaseResult {
    let mut diag = diagnoser(method, model, 0);
    let mut d = Diagnosis::default();
    let mut tr = TrackingAcc::default();
    run(cfg, Some(diag.as_mut()), |r| {
        if let Some(f) = &r.fdi {
            d.add(f, r.state.t);
        }
        tr.add(r);
    });
    CaseResult {
        trajectory,
        fault,
        rule: rule.name(),
        diagnosis: d,
        tracking: tr.finish(),
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct MeanMax {
    pub mean: f64,
    pub max: f64,
    pub n: usize,
}

impl MeanMax {
    fn of(v: impl Iterator<Item = f64>) -> Self {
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

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn summarize(
    method: Method,
    faulty: &[CaseResult],
    healthy: &[CaseResult],
    rules: &BTreeMap<&'static str, Vec<CaseResult>>,
    scenario: Vec<ScenarioResult>,
    faults: &[(u32, f64)],
) -> MethodSummary {
    let iso: Vec<&CaseResult> = faulty.iter().filter(|c| c.isolated()).collect();
    let det: Vec<&CaseResult> = faulty.iter().filter(|c| c.detected()).collect();
    let alpha_err = |c: &CaseResult, at_iso: bool| {
        let (j, a) = c.fault.expect("faulty");
        let est = if at_iso {
            c.diagnosis.alpha_hat_at_isolation
        } else {
            c.diagnosis.alpha_hat_end[j as usize - 1]
        };
        (est - a).abs()
    };
    let mean = |v: Vec<f64>| {
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let fault_tick = (FAULT_TIME / DT).round() as u64;
    let none = &rules["none"];
    let tracking = rules
        .iter()
        .map(|(name, cs)| {
            let rec: Vec<f64> = cs.iter().filter_map(|c| c.tracking.recovery_s).collect();
            let rec_fixed: Vec<f64> = cs
                .iter()
                .filter_map(|c| c.tracking.recovery_fixed_s)
                .collect();
            (
                *name,
                RuleSummary {
                    rms_mean: mean(cs.iter().map(|c| c.tracking.rms).collect()),
                    rms_median: median(cs.iter().map(|c| c.tracking.rms).collect()),
                    peak_mean: mean(cs.iter().map(|c| c.tracking.peak).collect()),
                    recovery_s_mean: mean(rec.clone()),
                    not_recovered: cs.len() - rec.len(),
                    recovery_fixed_s_mean: mean(rec_fixed.clone()),
                    not_recovered_fixed: cs.len() - rec_fixed.len(),
                    beats_none: cs
                        .iter()
                        .zip(none)
                        .filter(|(c, n)| c.tracking.rms < n.tracking.rms)
                        .count(),
                    cases: cs.len(),
                },
            )
        })
        .collect();
    MethodSummary {
        method: method.name(),
        cases: faulty.len(),
        isolation_pct: 100.0 * iso.len() as f64 / faulty.len().max(1) as f64,
        isolated_cases: iso.len(),
        wrong_joint_cases: faulty
            .iter()
            .filter(|c| {
                let j = c.fault.expect("faulty").0 as usize;
                c.diagnosis.on_tick[2 - j].is_some()
            })
            .count(),
        unisolated_cases: det
            .iter()
            .filter(|c| c.diagnosis.on_tick.iter().all(Option::is_none))
            .count(),
        detection_rate: det.len() as f64 / faulty.len().max(1) as f64,
        detected_cases: det.len(),
        detection_delay_s: MeanMax::of(
            det.iter()
                .map(|c| (c.diagnosis.alarm_tick.expect("detected") - fault_tick) as f64 * DT),
        ),
        isolation_delay_s: MeanMax::of(iso.iter().filter_map(|c| {
            c.diagnosis
                .isolation_tick
                .map(|k| (k.saturating_sub(fault_tick)) as f64 * DT)
        })),
        false_alarms: healthy.iter().filter(|c| c.false_alarm()).count(),
        healthy_runs: healthy.len(),
        early_alarms: faulty.iter().filter(|c| c.false_alarm()).count(),
        alpha_abs_err_mean: mean(iso.iter().map(|c| alpha_err(c, false)).collect()),
        alpha_abs_err_at_isolation_mean: mean(iso.iter().map(|c| alpha_err(c, true)).collect()),
        invalid_ticks: faulty
            .iter()
            .chain(healthy)
            .map(|c| c.diagnosis.invalid_ticks)
            .sum(),
        by_fault: faults
            .iter()
            .map(|&(joint, alpha)| {
                let cs: Vec<&CaseResult> = faulty
                    .iter()
                    .filter(|c| c.fault == Some((joint, alpha)))
                    .collect();
                let det: Vec<&&CaseResult> = cs.iter().filter(|c| c.detected()).collect();
                let iso: Vec<&&CaseResult> = cs.iter().filter(|c| c.isolated()).collect();
                FaultSummary {
                    joint,
                    alpha,
                    cases: cs.len(),
                    isolated: iso.len(),
                    detected: det.len(),
                    detection_delay_s_mean: mean(
                        det.iter()
                            .map(|c| {
                                (c.diagnosis.alarm_tick.expect("detected") - fault_tick) as f64 * DT
                            })
                            .collect(),
                    ),
                    alpha_abs_err_mean: mean(iso.iter().map(|c| alpha_err(c, false)).collect()),
                }
            })
            .collect(),
        tracking_rms_after_fault_rad: tracking,
        default_scenario: scenario,
    }
}

/// Estimator RMSEs on the healthy test runs, from 1 s on.
fn estimator_rmse(
    protocol: &Protocol,
    model: &ModelFile,
    cases: &[Case],
    threads: usize,
) -> BTreeMap<&'static str, EstimatorRmse> {
    // Per run: sums of squares of [anfis; euler; nominal] × [q1, q2, qd1, qd2] and the count.
    let sums = par_map(
        cases,
        threads,
        |_, case| {
            let cfg = protocol.loop_config(case, FtcRule::None);
            let mut manfis = ManfisDiagnoser::new(&model.manfis, Variant::Best, 0);
            let mut obs = Observer::new(model.observer, 0);
            let mut prev: Option<TickRecord> = None;
            let mut s = [[0.0f64; 4]; 3];
            let mut n = 0u64;
            run(&cfg, None, |r| {
                let pt = prev.map(|p| p.torque).unwrap_or_else(fdi::no_torque);
                let m = manfis.step(&r.state, &pt);
                let o = obs.step(&r.state, &pt);
                if let (Some(p), true) = (&prev, r.state.t + 1e-9 >= 1.0) {
                    let st = &r.state;
                    let ps = &p.state;
                    let euler = [
                        st.q[0] - ps.q[0] - DT * ps.qd[0],
                        st.q[1] - ps.q[1] - DT * ps.qd[1],
                        st.qd[0] - ps.qd[0],
                        st.qd[1] - ps.qd[1],
                    ];
                    let an = [m.r_q[0], m.r_q[1], m.r_qd[0], m.r_qd[1]];
                    let no = [o.r_q[0], o.r_q[1], o.r_qd[0], o.r_qd[1]];
                    for (row, e) in s.iter_mut().zip([an, euler, no]) {
                        for i in 0..4 {
                            row[i] += e[i] * e[i];
                        }
                    }
                    n += 1;
                }
                prev = Some(*r);
            });
            (s, n)
        },
        || {},
    );
    let mut tot = [[0.0f64; 4]; 3];
    let mut n = 0u64;
    for (s, k) in &sums {
        for a in 0..3 {
            for i in 0..4 {
                tot[a][i] += s[a][i];
            }
        }
        n += k;
    }
    let r = |a: usize, i: usize| (tot[a][i] / n.max(1) as f64).sqrt();
    ["q1", "q2", "qd1", "qd2"]
        .iter()
        .enumerate()
        .map(|(i, name)| {
            (
                *name,
                EstimatorRmse {
                    anfis: r(0, i),
                    euler: r(1, i),
                    nominal: r(2, i),
                },
            )
        })
        .collect()
}

/// `fdi eval --paper-literal` runs the paper's printed gains; a model trained under other gains
/// (the built-in one: damped) would be judged on a loop it never saw.
pub fn check_paper_literal_model(model: &ModelFile) -> Result<(), String> {
    if model.meta.protocol.contains("; gains paper-literal") {
        Ok(())
    } else {
        Err(format!(
            "--paper-literal needs a model trained with the paper's gains (`fdi train \
             --paper-literal --out M.fdim`, then --model M.fdim); this one was trained on: {}",
            model.meta.protocol
        ))
    }
}

/// Runs the whole evaluation.
pub fn evaluate(cfg: &EvalConfig, model: &ModelFile, model_name: &str) -> EvalReport {
    let start = std::time::Instant::now();
    let mut protocol = Protocol::with_min_amplitude(cfg.seed, &cfg.alphas, cfg.min_amplitude);
    protocol.gains = cfg.gains;
    let faulty = protocol.faulty_cases(cfg.test.clone());
    let healthy = protocol.healthy_cases(cfg.test.clone());
    let mut rules = vec![FtcRule::None];
    rules.extend(cfg.rules.iter().copied().filter(|r| *r != FtcRule::None));

    // Every (method, rule, case) run is one job; the healthy runs only without FTC.
    #[derive(Clone, Copy)]
    enum Job {
        Case(Method, FtcRule, Case),
        Scenario(Method, FtcRule),
    }
    let mut jobs = Vec::new();
    for &m in &cfg.methods {
        for &r in &rules {
            for c in &faulty {
                jobs.push(Job::Case(m, r, *c));
            }
            if r == FtcRule::None {
                for c in &healthy {
                    jobs.push(Job::Case(m, r, *c));
                }
            }
            jobs.push(Job::Scenario(m, r));
        }
    }
    let bars = crate::training::Bars::new(cfg.progress);
    let pb = bars.bar(jobs.len() as u64, "closed-loop runs");
    let results = par_map(
        &jobs,
        cfg.threads,
        |_, job| match *job {
            Job::Case(m, r, c) => run_case(&protocol, model, m, &c, r),
            Job::Scenario(m, r) => {
                let mut lc = LoopConfig::paper(1, r);
                lc.gains = cfg.gains;
                lc.ftc = ftc::FtcConfig::new(r, cfg.gains);
                let fault = lc.scenario.faults.first().map(|f| (f.joint, f.alpha));
                run_config(&lc, model, m, usize::MAX, fault, r)
            }
        },
        || pb.inc(1),
    );
    pb.finish();
    let pb = bars.bar(healthy.len() as u64, "estimator RMSE");
    let est = estimator_rmse(&protocol, model, &healthy, cfg.threads);
    pb.finish();

    let mut methods = Vec::new();
    for &m in &cfg.methods {
        let mut faulty_none = Vec::new();
        let mut healthy_none = Vec::new();
        let mut by_rule: BTreeMap<&'static str, Vec<CaseResult>> = BTreeMap::new();
        let mut scenario = Vec::new();
        for (job, res) in jobs.iter().zip(&results) {
            match *job {
                Job::Case(jm, r, c) if jm == m => {
                    if c.fault.is_none() {
                        healthy_none.push(*res);
                        continue;
                    }
                    if r == FtcRule::None {
                        faulty_none.push(*res);
                    }
                    by_rule.entry(r.name()).or_default().push(*res);
                }
                Job::Scenario(jm, r) if jm == m => {
                    let d = &res.diagnosis;
                    let t = |k: Option<u64>| k.map(|k| k as f64 * DT);
                    scenario.push(ScenarioResult {
                        rule: r.name(),
                        detection_t_s: t(d.alarm_tick),
                        isolated_joint: d.isolated_joint_end,
                        isolation_t_s: t(d.isolation_tick),
                        alpha_hat_at_isolation: d.alpha_hat_at_isolation,
                        alpha_hat_end: if d.isolated_joint_end > 0 {
                            d.alpha_hat_end[d.isolated_joint_end as usize - 1]
                        } else {
                            0.0
                        },
                        rms_after_fault_rad: res.tracking.rms,
                        peak_after_fault_rad: res.tracking.peak,
                        recovery_s: res.tracking.recovery_s,
                    });
                }
                _ => {}
            }
        }
        methods.push(summarize(
            m,
            &faulty_none,
            &healthy_none,
            &by_rule,
            scenario,
            &protocol.faults(),
        ));
    }
    let healthy_rms = {
        let h: Vec<f64> = jobs
            .iter()
            .zip(&results)
            .filter_map(|(j, r)| match j {
                Job::Case(m, FtcRule::None, c) if c.fault.is_none() && *m == cfg.methods[0] => {
                    Some(r.tracking.rms)
                }
                _ => None,
            })
            .collect();
        h.iter().sum::<f64>() / h.len().max(1) as f64
    };
    let first = &methods[0];
    EvalReport {
        seed: cfg.seed,
        alphas: cfg.alphas.clone(),
        model: model_name.to_string(),
        model_seed: model.meta.seed,
        test_trajectories: format!("{}-{}", cfg.test.start, cfg.test.end - 1),
        min_amplitude: cfg.min_amplitude,
        method: first.method,
        cases: first.cases,
        isolation_pct: first.isolation_pct,
        detection_rate: first.detection_rate,
        detection_delay_s: first.detection_delay_s,
        false_alarms: first.false_alarms,
        alpha_abs_err_mean: first.alpha_abs_err_mean,
        tracking_rms_after_fault_rad: first.tracking_rms_after_fault_rad.clone(),
        estimator_rmse: est,
        healthy_tracking_rms_rad: healthy_rms,
        methods,
        wall_time_s: start.elapsed().as_secs_f64(),
        runs: jobs
            .iter()
            .zip(&results)
            .map(|(j, r)| {
                let m = match j {
                    Job::Case(m, ..) | Job::Scenario(m, _) => m.name(),
                };
                (m, *r)
            })
            .collect(),
    }
}

/// The readable tables `fdi eval` prints.
pub fn render(r: &EvalReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "fdi eval: seed {}, alphas {:?}, test trajectories {}, model {} (trained on seed {})",
        r.seed, r.alphas, r.test_trajectories, r.model, r.model_seed
    );
    if r.min_amplitude != controller::trajectory::FAMILY_MIN_AMPLITUDE {
        let _ = writeln!(
            s,
            "trajectory amplitudes |A| in [{}, 1] rad",
            r.min_amplitude
        );
    }
    let _ = writeln!(s, "\nestimators (healthy test runs, t >= 1 s): RMSE");
    let _ = writeln!(
        s,
        "  {:<6} {:>12} {:>12} {:>12}",
        "", "ANFIS", "Euler", "nominal"
    );
    for (k, e) in &r.estimator_rmse {
        let _ = writeln!(
            s,
            "  {:<6} {:>12.3e} {:>12.3e} {:>12.3e}",
            k, e.anfis, e.euler, e.nominal
        );
    }
    let _ = writeln!(
        s,
        "\n{:<14} {:>10} {:>9} {:>9} {:>8} {:>15} {:>13} {:>7} {:>8}",
        "method",
        "isolation",
        "wrong j.",
        "no iso.",
        "detect",
        "delay mean/max",
        "iso. delay",
        "false",
        "|a^-a|"
    );
    for m in &r.methods {
        let _ = writeln!(
            s,
            "{:<14} {:>6.2} % {:>9} {:>9} {:>7.1}% {:>7.3}/{:<7.3} {:>11.2} s {:>4}/{:<2} {:>8.3}",
            m.method,
            m.isolation_pct,
            m.wrong_joint_cases,
            m.unisolated_cases,
            100.0 * m.detection_rate,
            m.detection_delay_s.mean,
            m.detection_delay_s.max,
            m.isolation_delay_s.mean,
            m.false_alarms,
            m.healthy_runs,
            m.alpha_abs_err_mean
        );
    }
    for m in &r.methods {
        let _ = writeln!(s, "\n{} per fault:", m.method);
        for f in &m.by_fault {
            let _ = writeln!(
                s,
                "  joint {} alpha {:.2}: isolated {:>2}/{:<2} detected {:>2}/{:<2} delay {:.3} s  |a^-a| {:.3}",
                f.joint, f.alpha, f.isolated, f.cases, f.detected, f.cases, f.detection_delay_s_mean, f.alpha_abs_err_mean
            );
        }
        let _ = writeln!(
            s,
            "  tracking after the fault (mean over {} cases; healthy runs: RMS {:.2e} rad):",
            m.cases, r.healthy_tracking_rms_rad
        );
        let _ = writeln!(
            s,
            "    {:<10} {:>10} {:>10} {:>10} {:>17} {:>17} {:>10}",
            "rule",
            "RMS mean",
            "RMS med.",
            "peak mean",
            "rec. band (s/no)",
            "rec. 0.01 (s/no)",
            "beats none"
        );
        for rule in FtcRule::ALL {
            let Some(t) = m.tracking_rms_after_fault_rad.get(rule.name()) else {
                continue;
            };
            let secs = |v: f64| {
                if v.is_finite() {
                    format!("{v:.2}")
                } else {
                    "-".into()
                }
            };
            let _ = writeln!(
                s,
                "    {:<10} {:>10.3e} {:>10.3e} {:>10.3e} {:>10}/{:<6} {:>10}/{:<6} {:>6}/{:<3}",
                rule.name(),
                t.rms_mean,
                t.rms_median,
                t.peak_mean,
                secs(t.recovery_s_mean),
                t.not_recovered,
                secs(t.recovery_fixed_s_mean),
                t.not_recovered_fixed,
                t.beats_none,
                t.cases
            );
        }
        let _ = writeln!(s, "  default scenario (eq. 10, f2 at 24 s, plant seed 1):");
        for d in &m.default_scenario {
            let opt = |v: Option<f64>| v.map(|v| format!("{v:.2}")).unwrap_or_else(|| "-".into());
            let _ = writeln!(
                s,
                "    {:<10} alarm {:>6} s, joint {}, isolated {:>6} s, a^ {:.3} (end {:.3}), RMS {:.3e} rad, peak {:.3e}",
                d.rule,
                opt(d.detection_t_s),
                d.isolated_joint,
                opt(d.isolation_t_s),
                d.alpha_hat_at_isolation,
                d.alpha_hat_end,
                d.rms_after_fault_rad,
                d.peak_after_fault_rad
            );
        }
    }
    let _ = writeln!(s, "\nwall time {:.1} s", r.wall_time_s);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case(fault: Option<(u32, f64)>, d: Diagnosis) -> CaseResult {
        CaseResult {
            trajectory: 0,
            fault,
            rule: "none",
            diagnosis: d,
            tracking: Tracking::default(),
        }
    }

    #[test]
    fn isolation_needs_the_faulty_joint_and_never_the_healthy_one() {
        let ok = Diagnosis {
            alarm_tick: Some(2401),
            on_tick: [Some(2800), None],
            isolated_joint_end: 1,
            isolation_tick: Some(2800),
            ..Default::default()
        };
        assert!(case(Some((1, 0.5)), ok).detected());
        assert!(case(Some((1, 0.5)), ok).isolated());
        assert!(!case(Some((2, 0.5)), ok).isolated(), "wrong joint");
        let late_wrong = Diagnosis {
            on_tick: [Some(2800), Some(4000)],
            ..ok
        };
        assert!(
            !case(Some((1, 0.5)), late_wrong).isolated(),
            "healthy joint on later"
        );
        let early = Diagnosis {
            alarm_tick: Some(2000),
            ..ok
        };
        let c = case(Some((1, 0.5)), early);
        assert!(c.false_alarm() && !c.detected() && !c.isolated());
        let healthy = case(None, Diagnosis::default());
        assert!(!healthy.false_alarm() && !healthy.detected());
        assert!(case(None, ok).false_alarm());
    }

    #[test]
    fn recovery_is_the_end_of_the_last_excursion_outside_the_band() {
        let mut acc = TrackingAcc::default();
        let mut rec = |t: f64, e: f64| {
            let mut r = TickRecord {
                state: Default::default(),
                torque: Default::default(),
                fdi: None,
                gains: Default::default(),
            };
            r.state.t = t;
            r.torque.q_ref = [e, 0.0];
            acc.add(&r);
        };
        for k in 500..4800 {
            let t = k as f64 * DT;
            let e = if t < 24.0 {
                0.001
            } else if t < 30.0 {
                0.05
            } else {
                0.0005
            };
            rec(t, e);
        }
        let tr = acc.finish();
        assert_eq!(tr.band, 0.001);
        assert!((tr.recovery_s.unwrap() - 6.0).abs() < 1e-6, "{tr:?}");
        assert!((tr.recovery_fixed_s.unwrap() - 6.0).abs() < 1e-6);
        assert!((tr.peak - 0.05).abs() < 1e-12);
    }

    #[test]
    fn a_small_evaluation_has_the_documented_figures() {
        let model = ModelFile::from_bytes(fdi::methods::DEFAULT_MODEL, "default").unwrap();
        let cfg = EvalConfig {
            methods: vec![Method::Manfis, Method::Observer],
            rules: vec![FtcRule::Comp],
            test: 106..108,
            ..EvalConfig::standard(
                crate::protocol::DEFAULT_SEED,
                &crate::protocol::DEFAULT_ALPHAS,
            )
        };
        let r = evaluate(&cfg, &model, "default");
        assert_eq!((r.cases, r.method), (12, "manfis"));
        assert_eq!(r.methods.len(), 2);
        for m in &r.methods {
            assert_eq!(m.healthy_runs, 2);
            assert_eq!(m.false_alarms, 0, "{}", m.method);
            assert_eq!(m.detected_cases, 12, "{}", m.method);
            assert_eq!(m.isolation_pct, 100.0, "{}", m.method);
            assert!(m.detection_delay_s.max < 0.5, "{}", m.method);
            assert!(m.alpha_abs_err_mean < 0.1, "{}", m.method);
            let keys: Vec<&str> = m.tracking_rms_after_fault_rad.keys().copied().collect();
            assert_eq!(keys, ["comp", "none"]);
            assert_eq!(m.tracking_rms_after_fault_rad["comp"].cases, 12);
            assert_eq!(m.default_scenario.len(), 2);
            assert!(m.default_scenario.iter().all(|d| d.isolated_joint == 1));
        }
        // M-ANFIS isolates after the paper's 3.2 s + 0.8 s; the observer much sooner.
        assert!(r.methods[0].isolation_delay_s.mean >= 4.0);
        assert!(r.methods[1].isolation_delay_s.mean < 1.0);
        let e = &r.estimator_rmse["qd1"];
        assert!(e.anfis < e.euler, "{e:?}");
        let json = serde_json::to_value(&r).unwrap();
        for k in [
            "cases",
            "isolation_pct",
            "detection_rate",
            "detection_delay_s",
            "false_alarms",
            "alpha_abs_err_mean",
            "estimator_rmse",
            "tracking_rms_after_fault_rad",
        ] {
            assert!(json.get(k).is_some(), "eval.json lacks {k}");
        }
        assert_eq!(r.runs.len(), 2 * (12 + 2 + 1 + 12 + 1));
    }

    #[test]
    fn the_gains_reach_every_run_of_the_evaluation() {
        // The paper's printed gains track far worse (docs/CONTROL.md): the healthy runs and the
        // default scenario must show it, or a like-for-like row would silently run damped
        // (measured: default scenario RMS after the fault 8.4e-2 against 3.8e-2 rad).
        let model = ModelFile::from_bytes(fdi::methods::DEFAULT_MODEL, "default").unwrap();
        let run = |gains| {
            let cfg = EvalConfig {
                methods: vec![Method::Observer],
                rules: vec![],
                test: 106..107,
                gains,
                ..EvalConfig::standard(crate::protocol::DEFAULT_SEED, &[0.5])
            };
            evaluate(&cfg, &model, "default")
        };
        let damped = run(controller::Gains::damped());
        let literal = run(controller::Gains::paper_literal());
        assert!(literal.healthy_tracking_rms_rad > 10.0 * damped.healthy_tracking_rms_rad);
        let rms = |r: &EvalReport| r.methods[0].default_scenario[0].rms_after_fault_rad;
        assert!(rms(&literal) > 1.5 * rms(&damped));
    }

    #[test]
    fn paper_literal_evaluation_needs_a_model_trained_on_the_paper_gains() {
        let mut model = ModelFile::from_bytes(fdi::methods::DEFAULT_MODEL, "default").unwrap();
        let e = check_paper_literal_model(&model).unwrap_err();
        assert!(e.contains("fdi train --paper-literal"), "{e}");
        model
            .meta
            .protocol
            .push_str("; gains paper-literal; estimator target raw");
        check_paper_literal_model(&model).unwrap();
    }

    #[test]
    fn method_lists_parse() {
        assert_eq!(parse_methods("all").unwrap().len(), Method::ALL.len());
        assert_eq!(parse_methods("cusum").unwrap(), vec![Method::Cusum]);
        assert_eq!(
            parse_methods("observer,manfis,observer").unwrap(),
            vec![Method::Observer, Method::Manfis]
        );
        assert!(parse_methods("manfis,nope").unwrap_err().contains("nope"));
    }
}
