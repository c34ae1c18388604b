//! One test case under one method and FTC rule: the closed-loop run, the tracking error after
//! the fault (RMS, peak, recovery times) and what the fdi said (detection, isolation, α̂).

use super::{diagnoser, Method, FIXED_BAND_RAD};
use crate::protocol::{Case, Protocol, FAULT_TIME};
use fdi::manfis::METHOD_ID;
use fdi::model_file::ModelFile;
use ftc::FtcRule;
use ipc_types::{FdiSample, DT, NO_TICK};
use serde::Serialize;
use sim::{run, LoopConfig, TickRecord};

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
pub(super) struct TrackingAcc {
    band: f64,
    sum: f64,
    n: u64,
    peak: f64,
    last_outside: Option<f64>,
    last_outside_fixed: Option<f64>,
    end: f64,
}

impl TrackingAcc {
    pub(super) fn add(&mut self, r: &TickRecord) {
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

    pub(super) fn finish(&self) -> Tracking {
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

pub(super) fn run_config(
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
