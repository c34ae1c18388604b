//! Wire contract v3: the samples of an n-joint arm (any URDF arm of up to [`MAX_JOINTS`]
//! joints, at any tick rate from 50 Hz to 1 kHz).
//!
//! One layout for every joint count: a `joints` field and joint arrays sized for
//! [`MAX_JOINTS`], the entries from `joints` on zero. A layout per joint count would make the
//! type name, and so every peer, depend on the robot; the unused entries cost 8 bytes each per
//! sample, which the round trip does not see (docs/INTERFACES.md, "Wire contract v3"). Fields
//! stay 8 bytes wide, so there is no padding, as in v2.
//!
//! The paper's two-link stack still speaks v2 (`samples.rs`); a v2 peer that opens a v3
//! service is refused by iceoryx2 on the type name, and a sample of another version by
//! [`crate::validate_v3`] on `layout_version`.

use crate::Header;
use iceoryx2::prelude::*;

/// The most joints a v3 sample carries (the robot layer's limit too: a 7-joint arm and a
/// gripper or a linear axis).
pub const MAX_JOINTS: usize = 8;

/// `Header::layout_version` of a v3 sample.
pub const LAYOUT_VERSION_V3: u32 = 3;

/// The header of a v3 sample.
pub fn header_v3(tick: u64) -> Header {
    Header {
        layout_version: LAYOUT_VERSION_V3,
        instance: 0,
        tick,
        stamp_ns: 0,
    }
}

/// Plant → all, once per tick: the measured state of an n-joint arm at the tick's deadline.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("ftc.StateSample.v3")]
#[repr(C)]
pub struct StateSampleV3 {
    pub header: Header,
    /// Absolute deadline of this tick (CLOCK_MONOTONIC ns; in lockstep the wake time).
    pub deadline_ns: u64,
    /// When the plant actually woke for this tick (CLOCK_MONOTONIC ns).
    pub wake_ns: u64,
    /// Simulated time t_k = k / rate (s).
    pub t: f64,
    /// The run's tick rate (Hz): a peer checks it against its own.
    pub rate_hz: f64,
    /// Joints in use, 1 to [`MAX_JOINTS`], in the URDF's chain order root to tip.
    pub joints: u64,
    /// Measured joint positions (rad, or m for a prismatic joint).
    pub q: [f64; MAX_JOINTS],
    /// Measured joint velocities (rad/s or m/s).
    pub qd: [f64; MAX_JOINTS],
    /// Torque commanded over the previous interval as the plant received it (N·m or N).
    pub tau_cmd_prev: [f64; MAX_JOINTS],
    /// Ground truth: torque the drives delivered over the previous interval, after the effort
    /// limit and the faults (N·m or N).
    pub tau_applied_prev: [f64; MAX_JOINTS],
    /// Ground truth: the joint-fault factor α in force at t_k (0 = healthy); an fdi must not
    /// read it.
    pub fault_alpha: [f64; MAX_JOINTS],
    /// Tick of the torque sample used over the previous interval (u64::MAX: none arrived).
    pub torque_tick_prev: u64,
    /// Deadline misses since the plant started.
    pub deadline_misses: u64,
    /// Over the previous interval: 0 = the controller's torque, 1 = holding the last torque,
    /// 2 = braking (safe state).
    pub safety_mode: u64,
    /// Plant compute time of the previous tick's integration (ns).
    pub compute_ns: u64,
    /// The previous tick's state→torque round trip as the plant saw it (ns; 0 if none).
    pub rtt_prev_ns: u64,
}

/// Controller → plant (and supervisor), once per tick: the torque command for tick k.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("ftc.TorqueSample.v3")]
#[repr(C)]
pub struct TorqueSampleV3 {
    pub header: Header,
    /// `stamp_ns` of the state sample this torque answers.
    pub state_stamp_ns: u64,
    pub joints: u64,
    /// Commanded joint torque τ_k (N·m or N), after any compensation.
    pub tau: [f64; MAX_JOINTS],
    /// Reference position q_d(t_k) (rad or m).
    pub q_ref: [f64; MAX_JOINTS],
    /// Sequence number of the gains sample in force (0 = the start-up gains).
    pub gains_seq: u64,
    /// Joint-ticks since start at which the compensation's guard bounded the command.
    pub comp_bounded: u64,
    /// Controller compute time for this tick (ns).
    pub compute_ns: u64,
}

/// Supervisor → controller: per-joint gains and compensation from a given tick on. In lockstep
/// the supervisor publishes one every tick as its acknowledgement of that tick.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("ftc.GainsSample.v3")]
#[repr(C)]
pub struct GainsSampleV3 {
    pub header: Header,
    /// Monotonic sequence number of this gain set (0 = start-up gains).
    pub seq: u64,
    /// First tick at which these gains apply.
    pub effective_tick: u64,
    pub joints: u64,
    /// Under the compensation's guard, the fraction of each joint's effort limit a compensated
    /// command may reach (0: no bound but the drive's).
    pub effort_margin: f64,
    /// Proportional (1/s²), integral (1/s³) and derivative (1/s) gain per joint.
    pub kp: [f64; MAX_JOINTS],
    pub ki: [f64; MAX_JOINTS],
    pub kv: [f64; MAX_JOINTS],
    /// Torque-loss compensation factor per joint (1 = none).
    pub comp: [f64; MAX_JOINTS],
}

/// fdi → supervisor, once per tick: the n-joint diagnosis of state k.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("ftc.FdiSample.v3")]
#[repr(C)]
pub struct FdiSampleV3 {
    pub header: Header,
    /// `stamp_ns` of the state sample this output answers.
    pub state_stamp_ns: u64,
    pub joints: u64,
    /// The generalized-momentum residual r (N·m or N); f̂ = −r is the torque not delivered.
    pub r: [f64; MAX_JOINTS],
    /// α̂ of the isolated joint (0 elsewhere).
    pub alpha_hat: [f64; MAX_JOINTS],
    /// R² of the fit f̂ = α̂·τ on the isolated joint (0 elsewhere).
    pub alpha_fit: [f64; MAX_JOINTS],
    /// The payload the diagnosis believes the arm carries (kg).
    pub payload_kg: f64,
    /// 1 while an alarm is up.
    pub alarm: u32,
    /// The isolated joint, 1-based (0: none).
    pub isolated_joint: u32,
    /// Time the alarm in force was raised (s; NaN-free: −1 without an alarm).
    pub alarm_s: f64,
    /// Time the latest payload change was recognized (s; −1: none).
    pub payload_change_s: f64,
    /// fdi compute time for this tick (ns).
    pub compute_ns: u64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    // The offsets docs/INTERFACES.md gives a peer in another language.
    #[test]
    fn v3_layouts_are_pinned() {
        assert_eq!(size_of::<StateSampleV3>(), 424);
        assert_eq!(offset_of!(StateSampleV3, joints), 56);
        assert_eq!(offset_of!(StateSampleV3, q), 64);
        assert_eq!(offset_of!(StateSampleV3, qd), 128);
        assert_eq!(offset_of!(StateSampleV3, tau_cmd_prev), 192);
        assert_eq!(offset_of!(StateSampleV3, tau_applied_prev), 256);
        assert_eq!(offset_of!(StateSampleV3, fault_alpha), 320);
        assert_eq!(offset_of!(StateSampleV3, torque_tick_prev), 384);
        assert_eq!(offset_of!(StateSampleV3, safety_mode), 400);
        assert_eq!(offset_of!(StateSampleV3, rtt_prev_ns), 416);
        assert_eq!(size_of::<TorqueSampleV3>(), 192);
        assert_eq!(offset_of!(TorqueSampleV3, tau), 40);
        assert_eq!(offset_of!(TorqueSampleV3, q_ref), 104);
        assert_eq!(offset_of!(TorqueSampleV3, compute_ns), 184);
        assert_eq!(size_of::<GainsSampleV3>(), 312);
        assert_eq!(offset_of!(GainsSampleV3, effort_margin), 48);
        assert_eq!(offset_of!(GainsSampleV3, kp), 56);
        assert_eq!(offset_of!(GainsSampleV3, comp), 248);
        assert_eq!(size_of::<FdiSampleV3>(), 272);
        assert_eq!(offset_of!(FdiSampleV3, r), 40);
        assert_eq!(offset_of!(FdiSampleV3, alpha_fit), 168);
        assert_eq!(offset_of!(FdiSampleV3, alarm), 240);
        assert_eq!(offset_of!(FdiSampleV3, compute_ns), 264);
    }
}
