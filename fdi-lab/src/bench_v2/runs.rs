//! One case's simulation: without FTC every method rides along on the same run (fed exactly
//! what the fdi process would be), with FTC one method in the loop; and the true tracking error
//! after the fault, from the recording's ground truth.

use super::verdict::Trace;
use crate::protocol_v2::CaseV2;
use fdi::Diagnoser;
use ftc::FtcRule;
use serde::Serialize;
use sim::{run, LoopConfig, TickRecord};

/// RMS over both joints of q_ref − q_true from `t0` on.
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct TrueRms {
    pub(super) t0: f64,
    pub(super) sum: f64,
    pub(super) n: u64,
    /// Largest |q_ref − q_true| of either joint from `t0` on.
    pub(super) peak: f64,
    /// The drive's limit on |τ_cmd| per joint (0: none).
    pub(super) limit: [f64; 2],
    /// Ticks from `t0` on whose command exceeds the limit on either joint.
    pub(super) saturated: u64,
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
pub(super) fn tracking_from(case: &CaseV2) -> f64 {
    case.faults
        .first()
        .map_or(crate::protocol_v2::ONSET.0, |f| f.time)
}

/// Runs `cfg` without FTC with every diagnoser of `diags` fed exactly what the fdi process
/// would be fed (state k and torque k − 1).
pub(super) fn ride_along(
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
pub(super) fn in_loop(cfg: &LoopConfig, diag: &mut dyn Diagnoser, t0: f64) -> (Trace, Tracked) {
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
