//! The channels of the stack's own samples (state, torque, fdi output, gains, fault commands),
//! the stack's timing derived from each state sample, and the fdi's residual bands repeated so a
//! plot can draw them.

use super::{Channel, Field, Val};
use ipc_types::{FaultCommand, FdiSample, GainsSample, StateSample, TorqueSample};

/// Plant → all, once per tick.
pub const STATE: Channel<StateSample> = Channel {
    topic: "/state",
    schema_name: "ftc.StateSample.v2",
    doc: "Plant state at the tick's deadline (measured, and the ground truth for recording)",
    header: Some(|s| &s.header),
    fields: &[
        field!(
            "deadline_ns",
            |s| Val::U(s.deadline_ns),
            "absolute deadline of this tick, CLOCK_MONOTONIC ns"
        ),
        field!(
            "wake_ns",
            |s| Val::U(s.wake_ns),
            "when the plant woke for this tick, CLOCK_MONOTONIC ns"
        ),
        field!("t", |s| Val::F(s.t), "simulated time t_k = k * 10 ms, s"),
        field!("q", |s| Val::F2(s.q), "measured joint positions, rad"),
        field!("qd", |s| Val::F2(s.qd), "measured joint velocities, rad/s"),
        field!(
            "tau_cmd_prev",
            |s| Val::F2(s.tau_cmd_prev),
            "torque commanded over the previous interval as received, N m"
        ),
        field!(
            "tau_applied_prev",
            |s| Val::F2(s.tau_applied_prev),
            "torque applied over the previous interval (ground truth), N m"
        ),
        field!(
            "fault_alpha",
            |s| Val::F2(s.fault_alpha),
            "ground truth joint-fault factor alpha (0 = healthy)"
        ),
        field!(
            "torque_tick_prev",
            |s| Val::U(s.torque_tick_prev),
            "tick of the torque used over the previous interval (u64::MAX: none)"
        ),
        field!(
            "deadline_misses",
            |s| Val::U(s.deadline_misses),
            "deadline misses since the plant started"
        ),
        field!(
            "safety_mode",
            |s| Val::U(s.safety_mode),
            "0 normal, 1 holding the last torque, 2 braking"
        ),
        field!(
            "compute_ns",
            |s| Val::U(s.compute_ns),
            "plant compute time of the previous tick, ns"
        ),
        field!(
            "rtt_prev_ns",
            |s| Val::U(s.rtt_prev_ns),
            "previous tick's state-to-torque round trip, ns (0: none)"
        ),
        field!(
            "q_true",
            |s| Val::F2(s.q_true),
            "ground truth joint positions, rad"
        ),
        field!(
            "qd_true",
            |s| Val::F2(s.qd_true),
            "ground truth joint velocities, rad/s"
        ),
    ],
};

/// Controller → plant, once per tick.
pub const TORQUE: Channel<TorqueSample> = Channel {
    topic: "/torque",
    schema_name: "ftc.TorqueSample.v2",
    doc: "Computed-torque PID output of eq. (3) with the references and the gains in force",
    header: Some(|s| &s.header),
    fields: &[
        field!(
            "state_stamp_ns",
            |s| Val::U(s.state_stamp_ns),
            "stamp_ns of the state this torque answers"
        ),
        field!("tau", |s| Val::F2(s.tau), "commanded joint torque, N m"),
        field!("q_ref", |s| Val::F2(s.q_ref), "reference position, rad"),
        field!("qd_ref", |s| Val::F2(s.qd_ref), "reference velocity, rad/s"),
        field!("kp", |s| Val::F2(s.kp), "proportional gain in force, 1/s^2"),
        field!("ki", |s| Val::F2(s.ki), "integral gain in force, 1/s^3"),
        field!("kv", |s| Val::F2(s.kv), "derivative gain in force, 1/s"),
        field!(
            "comp",
            |s| Val::F2(s.comp),
            "torque-loss compensation factor in force (1 = none)"
        ),
        field!(
            "gains_seq",
            |s| Val::U(s.gains_seq),
            "sequence number of the gains in force"
        ),
        field!(
            "compute_ns",
            |s| Val::U(s.compute_ns),
            "controller compute time, ns"
        ),
    ],
};

/// fdi → supervisor, once per tick.
pub const FDI: Channel<FdiSample> = Channel {
    topic: "/fdi",
    schema_name: "ftc.FdiSample.v2",
    doc: "Residuals, alarm, isolation and the fault-function estimate of the fdi",
    header: Some(|s| &s.header),
    fields: &[
        field!(
            "state_stamp_ns",
            |s| Val::U(s.state_stamp_ns),
            "stamp_ns of the state this output answers"
        ),
        field!("r_q", |s| Val::F2(s.r_q), "position residual, rad"),
        field!("r_qd", |s| Val::F2(s.r_qd), "velocity residual, rad/s"),
        field!(
            "r_q_dot",
            |s| Val::F2(s.r_q_dot),
            "derivative of the position residual, rad/s"
        ),
        field!(
            "f_hat",
            |s| Val::F2(s.f_hat),
            "fault function estimate (torque lost), N m"
        ),
        field!(
            "alpha_hat",
            |s| Val::F2(s.alpha_hat),
            "estimated fault factor of the isolated joint"
        ),
        field!(
            "alarm",
            |s| Val::U(s.alarm as u64),
            "1 once a residual left its band"
        ),
        field!(
            "isolated_joint",
            |s| Val::U(s.isolated_joint as u64),
            "0 none yet, 1 or 2"
        ),
        field!(
            "detection_tick",
            |s| Val::U(s.detection_tick),
            "tick of the alarm (u64::MAX: none)"
        ),
        field!(
            "valid",
            |s| Val::U(s.valid as u64),
            "1 when warmed up and finite"
        ),
        field!(
            "method",
            |s| Val::U(s.method as u64),
            "1 M-ANFIS, 2 momentum observer, other external"
        ),
        field!(
            "compute_ns",
            |s| Val::U(s.compute_ns),
            "fdi compute time, ns"
        ),
    ],
};

/// Supervisor → controller.
pub const GAINS: Channel<GainsSample> = Channel {
    topic: "/gains",
    schema_name: "ftc.GainsSample.v2",
    doc: "Gains and torque-loss compensation the FTC rule publishes (eq. 5 with the eq. 9 ramp)",
    header: Some(|s| &s.header),
    fields: &[
        field!("seq", |s| Val::U(s.seq), "sequence number of this gain set"),
        field!(
            "effective_tick",
            |s| Val::U(s.effective_tick),
            "first tick at which these gains apply"
        ),
        field!("kp", |s| Val::F2(s.kp), "proportional gain, 1/s^2"),
        field!("ki", |s| Val::F2(s.ki), "integral gain, 1/s^3"),
        field!("kv", |s| Val::F2(s.kv), "derivative gain, 1/s"),
        field!(
            "comp",
            |s| Val::F2(s.comp),
            "torque-loss compensation factor (1 = none)"
        ),
        field!(
            "fdi_stamp_ns",
            |s| Val::U(s.fdi_stamp_ns),
            "stamp_ns of the fdi sample that caused this gain set"
        ),
    ],
};

/// Supervisor → plant.
pub const FAULTS: Channel<FaultCommand> = Channel {
    topic: "/faults",
    schema_name: "ftc.FaultCommand.v2",
    doc: "Joint-fault commands of the scenario (eq. 4)",
    header: Some(|s| &s.header),
    fields: &[
        field!("joint", |s| Val::U(s.joint as u64), "joint 1 or 2"),
        field!(
            "family",
            |s| Val::U(s.family as u64),
            "0 abrupt, 1 incipient, 2 intermittent"
        ),
        field!("alpha", |s| Val::F(s.alpha), "torque-loss factor alpha"),
        field!(
            "start_time",
            |s| Val::F(s.start_time),
            "simulated time T of the switch, s"
        ),
        field!("seq", |s| Val::U(s.seq), "command sequence number"),
        field!(
            "ramp_s",
            |s| Val::F(s.ramp_s),
            "incipient: seconds until alpha is reached"
        ),
        field!(
            "period_s",
            |s| Val::F(s.period_s),
            "intermittent: seconds of one cycle"
        ),
        field!(
            "duty",
            |s| Val::F(s.duty),
            "intermittent: fraction of a cycle the fault is on"
        ),
    ],
};

/// Derived from each state sample: the stack's timing in the units a plot wants.
pub const TIMING: Channel<StateSample> = Channel {
    topic: "/timing",
    schema_name: "ftc.Timing.v1",
    doc: "Tick timing derived from each state sample: wake-up jitter, round trip, plant compute",
    header: None,
    fields: &[
        field!("tick", |s| Val::U(s.header.tick), "the tick"),
        field!(
            "jitter_us",
            |s| Val::F(s.wake_ns.saturating_sub(s.deadline_ns) as f64 / 1e3),
            "wake-up after the deadline, us (0 in lockstep)"
        ),
        field!(
            "rtt_prev_us",
            |s| Val::F(s.rtt_prev_ns as f64 / 1e3),
            "previous tick's state-to-torque round trip, us"
        ),
        field!(
            "plant_compute_us",
            |s| Val::F(s.compute_ns as f64 / 1e3),
            "plant compute time, us"
        ),
        field!(
            "deadline_misses",
            |s| Val::U(s.deadline_misses),
            "deadline misses since the plant started"
        ),
    ],
};

/// The residual bands of the fdi in force, repeated so that a plot draws them as lines.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Bands {
    pub tick: u64,
    pub thr: Option<fdi::detect::Thresholds>,
}

fn band(
    b: &Bands,
    f: impl Fn(&fdi::detect::Thresholds) -> [(f64, f64); 2],
    hi: bool,
) -> Val<'static> {
    let v = b.thr.as_ref().map(f).unwrap_or_default();
    Val::F2(if hi {
        [v[0].1, v[1].1]
    } else {
        [v[0].0, v[1].0]
    })
}

/// How often the bands are repeated, in ticks (1 s).
pub const BANDS_EVERY: u64 = 100;

pub const BANDS: Channel<Bands> = Channel {
    topic: "/bands",
    schema_name: "ftc.ResidualBands.v1",
    doc: "Detection bands [lo, hi] of each residual (eqs. 1-2), repeated every second",
    header: None,
    fields: &[
        field!("tick", |b| Val::U(b.tick), "the tick"),
        field!(
            "r_q_lo",
            |b| band(b, |t| t.r_q, false),
            "low band of r_q, rad"
        ),
        field!(
            "r_q_hi",
            |b| band(b, |t| t.r_q, true),
            "high band of r_q, rad"
        ),
        field!(
            "r_qd_lo",
            |b| band(b, |t| t.r_qd, false),
            "low band of r_qd, rad/s"
        ),
        field!(
            "r_qd_hi",
            |b| band(b, |t| t.r_qd, true),
            "high band of r_qd, rad/s"
        ),
        field!(
            "r_q_dot_lo",
            |b| band(b, |t| t.r_q_dot, false),
            "low band of r_q_dot, rad/s"
        ),
        field!(
            "r_q_dot_hi",
            |b| band(b, |t| t.r_q_dot, true),
            "high band of r_q_dot, rad/s"
        ),
    ],
};
