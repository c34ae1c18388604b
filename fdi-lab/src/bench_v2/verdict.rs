//! What one method said over one run (its alarm rises, isolations and per-joint outputs, taken
//! from its fdi samples) and the verdict on it against the case's faults: false alarm,
//! detection, isolation and their delays, by the definitions of the module documentation.

use crate::protocol_v2::onset_tick;
use ftc::scenario::FaultSpec;
use ipc_types::{FdiSample, DT};
use serde::Serialize;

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
