//! The samples of the stack: `#[repr(C)]`, fixed-size, pointer-free, zero-copy over iceoryx2.
//!
//! Every field is 8 bytes wide (f64, u64, or two u32 packed in order) so that the layouts have no
//! padding and read the same from C, Python ctypes or any other language; `docs/INTERFACES.md`
//! lists each field's offset, size and unit, and a test pins those offsets.
//!
//! Joint arrays are indexed 0 and 1 for joints 1 and 2 of the paper.

use iceoryx2::prelude::*;

/// Common first fields of every sample.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Header {
    /// [`crate::LAYOUT_VERSION`] of the producer.
    pub layout_version: u32,
    /// Producer-specific instance id (the fdi instance during a swap; 0 elsewhere).
    pub instance: u32,
    /// The tick this sample belongs to.
    pub tick: u64,
    /// CLOCK_MONOTONIC ns at which the producer published it.
    pub stamp_ns: u64,
}

impl Header {
    pub fn new(tick: u64, instance: u32) -> Self {
        Self {
            layout_version: crate::LAYOUT_VERSION,
            instance,
            tick,
            stamp_ns: 0,
        }
    }
}

/// Plant → all, once per tick: the measured state at the tick's deadline.
///
/// `q` and `qd` are what the arm's sensors report (with the ideal plant profile, the state
/// itself); the true state is appended at the end for recording only.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("ftc.StateSample.v2")]
#[repr(C)]
pub struct StateSample {
    pub header: Header,
    /// Absolute deadline of this tick (CLOCK_MONOTONIC ns; in lockstep the wake time).
    pub deadline_ns: u64,
    /// When the plant actually woke for this tick (CLOCK_MONOTONIC ns).
    pub wake_ns: u64,
    /// Simulated time t_k = k · 10 ms (s).
    pub t: f64,
    /// Measured joint positions q(t_k) (rad): the encoder reading, quantized and noisy under a
    /// realistic plant profile.
    pub q: [f64; 2],
    /// Measured joint velocities q̇(t_k) (rad/s): the drive's estimate from the encoder under a
    /// realistic plant profile.
    pub qd: [f64; 2],
    /// Torque commanded over the previous interval [t_{k-1}, t_k] as the plant received it (N·m).
    pub tau_cmd_prev: [f64; 2],
    /// Torque actually applied over the previous interval, after the torque limit, faults,
    /// ripple and noise (N·m); its last integration sub-step where it varies within the interval.
    /// Ground truth, like `fault_alpha`.
    pub tau_applied_prev: [f64; 2],
    /// Ground truth: the joint-fault factor α active at t_k (0 = healthy), for recording only;
    /// an fdi must not read it.
    pub fault_alpha: [f64; 2],
    /// Tick of the torque sample used over the previous interval (u64::MAX: none arrived).
    pub torque_tick_prev: u64,
    /// Deadline misses since the plant started.
    pub deadline_misses: u64,
    /// 0 = normal, 1 = holding the last torque, 2 = braking (safe state).
    pub safety_mode: u64,
    /// Plant compute time of the previous tick's integration (ns).
    pub compute_ns: u64,
    /// The previous tick's state→torque round trip as the plant saw it (ns; 0 if none).
    pub rtt_prev_ns: u64,
    /// Ground truth: the true joint positions q(t_k) (rad), for recording only; an fdi and the
    /// controller must not read them.
    pub q_true: [f64; 2],
    /// Ground truth: the true joint velocities q̇(t_k) (rad/s), for recording only.
    pub qd_true: [f64; 2],
}

/// Controller → plant (and fdi, supervisor), once per tick: the torque command for tick k.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("ftc.TorqueSample.v2")]
#[repr(C)]
pub struct TorqueSample {
    pub header: Header,
    /// `stamp_ns` of the state sample this torque answers.
    pub state_stamp_ns: u64,
    /// Commanded joint torque τ_k (N·m).
    pub tau: [f64; 2],
    /// Reference position q_d(t_k) (rad).
    pub q_ref: [f64; 2],
    /// Reference velocity q̇_d(t_k) (rad/s).
    pub qd_ref: [f64; 2],
    /// Gains in force for this tick: proportional (1/s²), integral (1/s³), derivative (1/s).
    pub kp: [f64; 2],
    pub ki: [f64; 2],
    pub kv: [f64; 2],
    /// Torque-loss compensation factor in force (1 = none).
    pub comp: [f64; 2],
    /// Sequence number of the gains sample in force (0 = the start-up gains).
    pub gains_seq: u64,
    /// Controller compute time for this tick (ns).
    pub compute_ns: u64,
}

/// fdi → supervisor, once per tick: residuals, alarm and the fault-function estimate.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("ftc.FdiSample.v2")]
#[repr(C)]
pub struct FdiSample {
    pub header: Header,
    /// `stamp_ns` of the state sample this output answers.
    pub state_stamp_ns: u64,
    /// Position residual r_q = q − q̂ (rad).
    pub r_q: [f64; 2],
    /// Velocity residual r_q̇ = q̇ − q̂̇ (rad/s).
    pub r_qd: [f64; 2],
    /// Derivative of the position residual (rad/s).
    pub r_q_dot: [f64; 2],
    /// Fault function estimate f̂ (torque lost, N·m) per joint, after the continuity filter.
    pub f_hat: [f64; 2],
    /// Estimated fault factor α̂ = f̂ / τ of the isolated joint (0 where not isolated).
    pub alpha_hat: [f64; 2],
    /// 1 once any residual crossed its threshold (latched until the fault clears).
    pub alarm: u32,
    /// Isolated joint: 0 = none yet, 1 or 2.
    pub isolated_joint: u32,
    /// Tick at which the alarm was raised (u64::MAX: no alarm).
    pub detection_tick: u64,
    /// 1 when this output is valid (warmed up, finite); a candidate must publish valid outputs for
    /// a number of consecutive ticks before a swap selects it.
    pub valid: u32,
    /// Method id: 1 = M-ANFIS, 2 = momentum observer, other = external.
    pub method: u32,
    /// fdi compute time for this tick (ns).
    pub compute_ns: u64,
}

/// Supervisor → controller: gains (and torque-loss compensation) from a given tick on. In
/// lockstep the supervisor publishes one every tick as its acknowledgement of that tick.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("ftc.GainsSample.v2")]
#[repr(C)]
pub struct GainsSample {
    pub header: Header,
    /// Monotonic sequence number of this gain set (0 = start-up gains).
    pub seq: u64,
    /// First tick at which these gains apply.
    pub effective_tick: u64,
    pub kp: [f64; 2],
    pub ki: [f64; 2],
    pub kv: [f64; 2],
    /// Torque-loss compensation factor per joint: τ_j is divided by (1 − α̂_j) ramped in; 1 = none.
    pub comp: [f64; 2],
    /// `stamp_ns` of the fdi sample that caused this gain set (0 for start-up gains).
    pub fdi_stamp_ns: u64,
}

/// Supervisor → plant: start (alpha > 0) or clear (alpha = 0) a partial joint fault. The
/// command replaces whatever fault the joint had from `start_time` on.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("ftc.FaultCommand.v2")]
#[repr(C)]
pub struct FaultCommand {
    pub header: Header,
    /// Joint 1 or 2.
    pub joint: u32,
    /// How α enters: 0 = abrupt (the paper's step), 1 = incipient (α ramps in linearly over
    /// `ramp_s`), 2 = intermittent (α for `duty`·`period_s`, then 0, repeating).
    pub family: u32,
    /// Torque-loss factor α in [0, 1) (the final one of an incipient fault, the "on" one of an
    /// intermittent fault).
    pub alpha: f64,
    /// Simulated time T at which u(t − T) switches (s); any time, in force from the first
    /// integration sub-step at or after it.
    pub start_time: f64,
    /// Command sequence number.
    pub seq: u64,
    /// Incipient: seconds from T until α is reached (> 0). Ignored by the other families.
    pub ramp_s: f64,
    /// Intermittent: seconds of one on/off cycle (> 0). Ignored by the other families.
    pub period_s: f64,
    /// Intermittent: fraction of each cycle the fault is on, in (0, 1). Ignored otherwise.
    pub duty: f64,
}

/// Maximum length of an fdi variant name in a control request.
pub const NAME_LEN: usize = 32;

/// Operator → supervisor: a control request (today: swap the fdi).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("ftc.ControlRequest.v2")]
#[repr(C)]
pub struct ControlRequest {
    pub header: Header,
    /// Request id chosen by the client; echoed in the response.
    pub request_id: u64,
    /// 1 = swap fdi.
    pub kind: u32,
    pub name_len: u32,
    /// Target variant name, UTF-8, `name_len` bytes.
    pub name: [u8; NAME_LEN],
}

/// Supervisor → operator: the outcome of a control request.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("ftc.ControlResponse.v2")]
#[repr(C)]
pub struct ControlResponse {
    pub header: Header,
    pub request_id: u64,
    /// 0 = accepted and done, 1 = refused, 2 = in progress.
    pub status: u32,
    pub message_len: u32,
    /// Tick at which the swap took effect (u64::MAX if none).
    pub effective_tick: u64,
    /// Human-readable outcome, UTF-8, `message_len` bytes.
    pub message: [u8; 128],
}

impl ControlRequest {
    pub fn swap(request_id: u64, name: &str) -> Option<Self> {
        let bytes = name.as_bytes();
        if bytes.len() > NAME_LEN {
            return None;
        }
        let mut buf = [0u8; NAME_LEN];
        buf[..bytes.len()].copy_from_slice(bytes);
        Some(Self {
            header: Header::new(0, 0),
            request_id,
            kind: 1,
            name_len: bytes.len() as u32,
            name: buf,
        })
    }

    pub fn name(&self) -> Option<&str> {
        let n = (self.name_len as usize).min(NAME_LEN);
        std::str::from_utf8(&self.name[..n]).ok()
    }
}

impl ControlResponse {
    pub fn new(request_id: u64, status: u32, effective_tick: u64, message: &str) -> Self {
        let mut buf = [0u8; 128];
        let mut n = message.len().min(128);
        while !message.is_char_boundary(n) {
            n -= 1;
        }
        buf[..n].copy_from_slice(&message.as_bytes()[..n]);
        Self {
            header: Header::new(0, 0),
            request_id,
            status,
            message_len: n as u32,
            effective_tick,
            message: buf,
        }
    }

    pub fn message(&self) -> &str {
        let n = (self.message_len as usize).min(128);
        std::str::from_utf8(&self.message[..n]).unwrap_or("<invalid utf-8>")
    }
}

/// Supervisor → viewers, when the FTC safety monitor (`--guard`) decides about a joint: what it
/// allowed, vetoed, held, reverted or released, and why (docs/FTC.md, "The safety layer").
/// Published without waking anyone; the live view drains it beside the gains. The same
/// decision is a `guard_events` entry of report.json and a `guard` event of recording.mcap.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("ftc.GuardEvent.v2")]
#[repr(C)]
pub struct GuardEventSample {
    /// `tick` = the tick the decision was made on.
    pub header: Header,
    /// `stamp_ns` of that tick's state: recording.mcap logs the decision at it.
    pub state_stamp_ns: u64,
    /// Simulated time of that tick (s).
    pub t: f64,
    /// The joint decided about: 1 or 2.
    pub joint: u32,
    /// One of [`guard::VERDICTS`]: 1 allowed, 2 vetoed, 3 held, 4 reverted, 5 released.
    pub verdict: u32,
    /// One of [`guard::REASONS`], which must go with the verdict ([`guard::reason_fits`]).
    pub reason: u32,
    /// With reason error-grew, the joint whose tracking error grew (1 or 2); 0 otherwise.
    pub reason_joint: u32,
    /// The figure behind the decision: the supervisor's own α̂ (allowed, vetoed), the deficit
    /// left (deficit-stayed), the tracking error in rad (error-grew), the compensation held
    /// (held), 1 (released). NaN when there was no figure (a veto with too little torque to
    /// estimate α̂).
    pub value: f64,
    /// Decisions the monitor made since the supervisor started, this one included: a gap is a
    /// decision the subscriber did not get.
    pub seq: u64,
}

/// The codes of [`GuardEventSample`]'s verdict and reason.
pub mod guard {
    pub const ALLOWED: u32 = 1;
    pub const VETOED: u32 = 2;
    pub const HELD: u32 = 3;
    pub const REVERTED: u32 = 4;
    pub const RELEASED: u32 = 5;
    /// Every verdict, by code, with its name in report.json and the recording.
    pub const VERDICTS: [(u32, &str); 5] = [
        (ALLOWED, "allowed"),
        (VETOED, "vetoed"),
        (HELD, "held"),
        (REVERTED, "reverted"),
        (RELEASED, "released"),
    ];

    /// The supervisor's residual shows the deficit (allowed).
    pub const PLAUSIBLE: u32 = 1;
    /// Allowed, but clamped to the band, the drive's limit or comp_max.
    pub const CAPPED: u32 = 2;
    /// The supervisor's residual shows no deficit on the joint (vetoed).
    pub const NO_DEFICIT: u32 = 3;
    /// Compensation did not take its share of the deficit away within verify_s (reverted).
    pub const DEFICIT_STAYED: u32 = 4;
    /// A joint's tracking error (`reason_joint`) grew past its bound (reverted).
    pub const ERROR_GREW: u32 = 5;
    /// A joint is near a velocity or position limit (held).
    pub const NEAR_LIMIT: u32 = 6;
    /// The rule released the joint (released).
    pub const RULE_RELEASED: u32 = 7;
    /// Every reason, by code, with its code in report.json.
    pub const REASONS: [(u32, &str); 7] = [
        (PLAUSIBLE, "plausible"),
        (CAPPED, "capped"),
        (NO_DEFICIT, "no-deficit"),
        (DEFICIT_STAYED, "deficit-stayed"),
        (ERROR_GREW, "error-grew"),
        (NEAR_LIMIT, "near-limit"),
        (RULE_RELEASED, "released"),
    ];

    /// Whether a reason goes with a verdict (the monitor gives no other pair).
    pub fn reason_fits(verdict: u32, reason: u32) -> bool {
        matches!(
            (verdict, reason),
            (ALLOWED, PLAUSIBLE | CAPPED)
                | (VETOED, NO_DEFICIT)
                | (HELD, NEAR_LIMIT)
                | (REVERTED, DEFICIT_STAYED | ERROR_GREW)
                | (RELEASED, RULE_RELEASED)
        )
    }
}

/// Marker for "no tick" in u64 tick fields.
pub const NO_TICK: u64 = u64::MAX;

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    /// The documented layouts (docs/INTERFACES.md) are a contract with processes written in other
    /// languages: pin them.
    #[test]
    fn layouts_are_pinned() {
        assert_eq!(size_of::<Header>(), 24);
        assert_eq!(size_of::<StateSample>(), 200);
        assert_eq!(offset_of!(StateSample, q), 48);
        assert_eq!(offset_of!(StateSample, qd), 64);
        assert_eq!(offset_of!(StateSample, fault_alpha), 112);
        assert_eq!(offset_of!(StateSample, rtt_prev_ns), 160);
        assert_eq!(offset_of!(StateSample, q_true), 168);
        assert_eq!(offset_of!(StateSample, qd_true), 184);
        assert_eq!(size_of::<TorqueSample>(), 160);
        assert_eq!(offset_of!(TorqueSample, tau), 32);
        assert_eq!(size_of::<FdiSample>(), 144);
        assert_eq!(offset_of!(FdiSample, f_hat), 80);
        assert_eq!(offset_of!(FdiSample, alarm), 112);
        assert_eq!(size_of::<GainsSample>(), 112);
        assert_eq!(size_of::<FaultCommand>(), 80);
        assert_eq!(offset_of!(FaultCommand, family), 28);
        assert_eq!(offset_of!(FaultCommand, seq), 48);
        assert_eq!(offset_of!(FaultCommand, ramp_s), 56);
        assert_eq!(offset_of!(FaultCommand, duty), 72);
        assert_eq!(size_of::<ControlRequest>(), 72);
        assert_eq!(size_of::<ControlResponse>(), 176);
        assert_eq!(size_of::<GuardEventSample>(), 72);
        assert_eq!(offset_of!(GuardEventSample, state_stamp_ns), 24);
        assert_eq!(offset_of!(GuardEventSample, t), 32);
        assert_eq!(offset_of!(GuardEventSample, joint), 40);
        assert_eq!(offset_of!(GuardEventSample, verdict), 44);
        assert_eq!(offset_of!(GuardEventSample, reason), 48);
        assert_eq!(offset_of!(GuardEventSample, reason_joint), 52);
        assert_eq!(offset_of!(GuardEventSample, value), 56);
        assert_eq!(offset_of!(GuardEventSample, seq), 64);
    }

    #[test]
    fn type_names_are_stable_and_versioned() {
        // SAFETY: type_name only returns the static string given to the derive.
        unsafe {
            assert_eq!(StateSample::type_name(), "ftc.StateSample.v2");
            assert_eq!(FdiSample::type_name(), "ftc.FdiSample.v2");
            assert_eq!(FaultCommand::type_name(), "ftc.FaultCommand.v2");
            assert_eq!(GuardEventSample::type_name(), "ftc.GuardEvent.v2");
            // Every name carries the layout version.
            let v = format!(".v{}", crate::LAYOUT_VERSION);
            for name in [
                StateSample::type_name(),
                TorqueSample::type_name(),
                FdiSample::type_name(),
                GainsSample::type_name(),
                FaultCommand::type_name(),
                ControlRequest::type_name(),
                ControlResponse::type_name(),
                GuardEventSample::type_name(),
            ] {
                assert!(name.ends_with(&v), "{name}");
            }
        }
    }

    #[test]
    fn every_guard_verdict_has_a_reason_and_the_codes_are_distinct() {
        use guard::*;
        for (i, (code, _)) in VERDICTS.iter().enumerate() {
            assert_eq!(*code, i as u32 + 1, "verdict codes are 1..");
            assert!(
                REASONS.iter().any(|(r, _)| reason_fits(*code, *r)),
                "verdict {code} has no reason"
            );
        }
        for (i, (code, _)) in REASONS.iter().enumerate() {
            assert_eq!(*code, i as u32 + 1, "reason codes are 1..");
            let verdicts = VERDICTS
                .iter()
                .filter(|(v, _)| reason_fits(*v, *code))
                .count();
            assert_eq!(verdicts, 1, "reason {code} goes with exactly one verdict");
        }
        assert!(!reason_fits(0, 0) && !reason_fits(ALLOWED, NO_DEFICIT));
    }

    #[test]
    fn control_request_round_trips_names() {
        let r = ControlRequest::swap(7, "observer").unwrap();
        assert_eq!(r.name(), Some("observer"));
        assert!(ControlRequest::swap(1, &"x".repeat(33)).is_none());
        let resp = ControlResponse::new(7, 0, 120, "swapped to observer at tick 120");
        assert_eq!(resp.message(), "swapped to observer at tick 120");
    }
}
