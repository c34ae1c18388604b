//! The one interface every diagnosis method implements, and that both the fdi process and the
//! in-process closed loop drive.

use ipc_types::{FdiSample, Header, StateSample, TorqueSample, NO_TICK};

/// A fault diagnosis as a step function: state k and the torque commanded at k − 1 in, the fdi
/// sample for tick k out.
pub trait Diagnoser {
    fn step(&mut self, state: &StateSample, prev_torque: &TorqueSample) -> FdiSample;
}

/// A boxed method is a method, so wrappers (`crate::lie::Lying`) take either.
impl Diagnoser for Box<dyn Diagnoser + Send> {
    fn step(&mut self, s: &StateSample, prev: &TorqueSample) -> FdiSample {
        (**self).step(s, prev)
    }
}

/// The torque sample before the first tick: zero torque, tick "none".
pub fn no_torque() -> TorqueSample {
    TorqueSample {
        header: ipc_types::Header::new(NO_TICK, 0),
        ..Default::default()
    }
}

/// A method's output for state `s` before it has decided anything: not valid, no alarm, no
/// detection tick. Every method starts its tick from this.
pub fn blank_output(s: &StateSample, instance: u32, method: u32) -> FdiSample {
    FdiSample {
        header: Header::new(s.header.tick, instance),
        state_stamp_ns: s.header.stamp_ns,
        detection_tick: NO_TICK,
        method,
        ..Default::default()
    }
}

/// The torque commanded over [t_{k−1}, t_k] for state k, when state k − 1 was seen: the
/// controller's sample k − 1 if it came, else the command the plant reports it applied over the
/// interval (`tau_cmd_prev`: it held its last torque, or braked). A lost or late torque sample
/// is not a gap in what a momentum observer integrates, since the plant says what it applied;
/// restarting on it would drop an alarm that is up and blind the detection for the arming time.
/// The second value says whether the controller's sample came.
pub fn interval_torque(s: &StateSample, prev_torque: &TorqueSample) -> ([f64; 2], bool) {
    if prev_torque.header.tick.wrapping_add(1) == s.header.tick {
        (prev_torque.tau, true)
    } else {
        (s.tau_cmd_prev, false)
    }
}
