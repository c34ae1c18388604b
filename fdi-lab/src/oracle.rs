//! The oracle diagnosis: the true fault factor and joint from the fault's onset, read from the
//! plant's ground truth. It exists only in-process, as the limit an FTC rule is measured
//! against (docs/FTC.md, "The oracle"); no process can publish it.

use fdi::Diagnoser;
use ipc_types::{FdiSample, StateSample, TorqueSample, NO_TICK};

/// Method id of the oracle's samples (no shipped method uses it).
pub const METHOD_ID: u32 = 99;

#[derive(Debug, Clone, Default)]
pub struct Oracle {
    last_alpha: [f64; 2],
    /// The joint whose fault started last (1-based; 0: none yet).
    newest: u32,
    detection_tick: Option<u64>,
}

impl Diagnoser for Oracle {
    fn step(&mut self, s: &StateSample, _: &TorqueSample) -> FdiSample {
        let a = s.fault_alpha;
        for (j, (now, before)) in a.iter().zip(self.last_alpha).enumerate() {
            if *now > 0.0 && before == 0.0 {
                self.newest = j as u32 + 1;
            }
        }
        self.last_alpha = a;
        let alarm = a.iter().any(|&x| x > 0.0);
        if !alarm {
            self.newest = 0;
            self.detection_tick = None;
        }
        let det = *self.detection_tick.get_or_insert(s.header.tick);
        FdiSample {
            header: ipc_types::Header::new(s.header.tick, 0),
            state_stamp_ns: s.header.stamp_ns,
            alpha_hat: a,
            alarm: alarm as u32,
            isolated_joint: self.newest,
            detection_tick: if alarm { det } else { NO_TICK },
            valid: 1,
            method: METHOD_ID,
            ..Default::default()
        }
    }
}
