//! Prints every sample's fields with offset and size as Markdown (docs/INTERFACES.md is made
//! from this output, so the table cannot drift from the code).
//! `cargo run -p ipc-types --example layouts`

use ipc_types::*;
use std::mem::{offset_of, size_of};

macro_rules! table {
    ($t:ty, $name:expr, [$(($f:ident, $ty:expr, $unit:expr)),* $(,)?]) => {{
        println!("\n### `{}` — {} bytes\n", $name, size_of::<$t>());
        println!("| field | offset | size | type | unit / meaning |\n|---|---|---|---|---|");
        $(
            let off = offset_of!($t, $f);
            let sz = {
                let u = std::mem::MaybeUninit::<$t>::uninit();
                let p = u.as_ptr();
                // SAFETY: only the address of a field of an uninitialized value is taken.
                unsafe { std::mem::size_of_val(&*std::ptr::addr_of!((*p).$f)) }
            };
            println!("| {} | {} | {} | {} | {} |", stringify!($f), off, sz, $ty, $unit);
        )*
    }};
}

fn main() {
    println!("Header (first 24 bytes of every sample): layout_version u32 @0, instance u32 @4, tick u64 @8, stamp_ns u64 @16 (CLOCK_MONOTONIC ns at publish).");
    table!(
        StateSample,
        "ftc.StateSample.v2",
        [
            (header, "Header", "see above"),
            (
                deadline_ns,
                "u64",
                "absolute deadline of tick k, CLOCK_MONOTONIC ns"
            ),
            (wake_ns, "u64", "plant wake time, ns"),
            (t, "f64", "simulated time k·0.01, s"),
            (q, "[f64; 2]", "measured joint positions (encoder), rad"),
            (
                qd,
                "[f64; 2]",
                "measured joint velocities (drive estimate), rad/s"
            ),
            (
                tau_cmd_prev,
                "[f64; 2]",
                "torque commanded over [t_{k-1}, t_k], N·m"
            ),
            (
                tau_applied_prev,
                "[f64; 2]",
                "ground-truth torque applied over [t_{k-1}, t_k] after limit, faults, ripple, noise (its last sub-step), N·m"
            ),
            (
                fault_alpha,
                "[f64; 2]",
                "ground-truth fault factor α in force (recording only)"
            ),
            (
                torque_tick_prev,
                "u64",
                "tick of the torque used over the last interval (u64::MAX: none)"
            ),
            (deadline_misses, "u64", "misses since plant start"),
            (
                safety_mode,
                "u64",
                "0 normal, 1 holding last torque, 2 braking"
            ),
            (
                compute_ns,
                "u64",
                "plant integration time of the last tick, ns"
            ),
            (
                rtt_prev_ns,
                "u64",
                "state→torque round trip of the last tick, ns"
            ),
            (
                q_true,
                "[f64; 2]",
                "ground-truth joint positions, rad (recording only)"
            ),
            (
                qd_true,
                "[f64; 2]",
                "ground-truth joint velocities, rad/s (recording only)"
            ),
        ]
    );
    table!(
        TorqueSample,
        "ftc.TorqueSample.v2",
        [
            (header, "Header", ""),
            (state_stamp_ns, "u64", "stamp of the state answered, ns"),
            (tau, "[f64; 2]", "commanded torque τ_k, N·m"),
            (q_ref, "[f64; 2]", "reference q_d(t_k), rad"),
            (qd_ref, "[f64; 2]", "reference q̇_d(t_k), rad/s"),
            (kp, "[f64; 2]", "Kp in force, 1/s²"),
            (ki, "[f64; 2]", "Ki in force, 1/s³"),
            (kv, "[f64; 2]", "Kv in force, 1/s"),
            (
                comp,
                "[f64; 2]",
                "torque-loss compensation factor in force (1 = none)"
            ),
            (gains_seq, "u64", "sequence number of the gains in force"),
            (compute_ns, "u64", "controller compute time, ns"),
        ]
    );
    table!(
        FdiSample,
        "ftc.FdiSample.v2",
        [
            (header, "Header", "instance = the fdi's --instance"),
            (state_stamp_ns, "u64", "stamp of the state answered, ns"),
            (r_q, "[f64; 2]", "position residual q − q̂, rad"),
            (r_qd, "[f64; 2]", "velocity residual q̇ − q̂̇, rad/s"),
            (r_q_dot, "[f64; 2]", "derivative of r_q, rad/s"),
            (
                f_hat,
                "[f64; 2]",
                "fault function estimate (torque lost), N·m"
            ),
            (
                alpha_hat,
                "[f64; 2]",
                "α̂ of the isolated joint (0 elsewhere)"
            ),
            (alarm, "u32", "1 = fault detected"),
            (isolated_joint, "u32", "0 none, 1 or 2"),
            (detection_tick, "u64", "tick of the alarm (u64::MAX: none)"),
            (valid, "u32", "1 = output valid (warm-up counts these)"),
            (method, "u32", "1 M-ANFIS, 2 observer, other: external"),
            (compute_ns, "u64", "fdi compute time, ns"),
        ]
    );
    table!(
        GainsSample,
        "ftc.GainsSample.v2",
        [
            (header, "Header", "tick = the tick this decision answers"),
            (
                seq,
                "u64",
                "gain-set sequence number (changes only when values change)"
            ),
            (effective_tick, "u64", "first tick the gains apply to"),
            (kp, "[f64; 2]", "1/s²"),
            (ki, "[f64; 2]", "1/s³"),
            (kv, "[f64; 2]", "1/s"),
            (comp, "[f64; 2]", "τ_j is multiplied by this (≥ 1)"),
            (
                fdi_stamp_ns,
                "u64",
                "stamp of the fdi sample that caused the change, ns"
            ),
        ]
    );
    table!(
        FaultCommand,
        "ftc.FaultCommand.v2",
        [
            (header, "Header", ""),
            (joint, "u32", "1 or 2"),
            (
                family,
                "u32",
                "0 abrupt, 1 incipient (ramp), 2 intermittent (on/off)"
            ),
            (
                alpha,
                "f64",
                "torque-loss factor α in [0, 1) (final / on value); 0 clears"
            ),
            (
                start_time,
                "f64",
                "onset T, s (any time; from the first sub-step ≥ T)"
            ),
            (seq, "u64", "command number"),
            (ramp_s, "f64", "incipient: s from T until α is reached"),
            (period_s, "f64", "intermittent: s per on/off cycle"),
            (duty, "f64", "intermittent: on fraction of a cycle, (0, 1)"),
        ]
    );
    table!(
        ControlRequest,
        "ftc.ControlRequest.v2",
        [
            (header, "Header", ""),
            (request_id, "u64", "echoed in the response"),
            (kind, "u32", "1 = swap fdi"),
            (name_len, "u32", "bytes of name used"),
            (name, "[u8; 32]", "target variant, UTF-8"),
        ]
    );
    table!(
        ControlResponse,
        "ftc.ControlResponse.v2",
        [
            (header, "Header", ""),
            (request_id, "u64", ""),
            (status, "u32", "0 done, 1 refused, 2 in progress"),
            (message_len, "u32", ""),
            (
                effective_tick,
                "u64",
                "tick the swap took effect (u64::MAX: none)"
            ),
            (message, "[u8; 128]", "outcome, UTF-8"),
        ]
    );
    table!(
        GuardEventSample,
        "ftc.GuardEvent.v2",
        [
            (header, "Header", "tick = the tick decided on"),
            (
                state_stamp_ns,
                "u64",
                "stamp of that tick's state, ns (the recording's log time of the decision)"
            ),
            (t, "f64", "simulated time of that tick, s"),
            (joint, "u32", "joint decided about, 1 or 2"),
            (
                verdict,
                "u32",
                "1 allowed, 2 vetoed, 3 held, 4 reverted, 5 released"
            ),
            (
                reason,
                "u32",
                "1 plausible, 2 capped (allowed); 3 no-deficit (vetoed); 4 deficit-stayed, 5 error-grew (reverted); 6 near-limit (held); 7 released (released)"
            ),
            (
                reason_joint,
                "u32",
                "error-grew: the joint whose tracking error grew, 1 or 2; 0 otherwise"
            ),
            (
                value,
                "f64",
                "the figure behind it: own α̂ (allowed, vetoed), deficit (deficit-stayed), tracking error rad (error-grew), comp held (held), 1 (released); NaN: none"
            ),
            (
                seq,
                "u64",
                "decisions made so far, this one included (a gap: one not received)"
            ),
        ]
    );
    v3();
}

/// Wire contract v3 (n joints): joint arrays of MAX_JOINTS = 8 entries, `joints` in use.
fn v3() {
    const J: &str = "[f64; 8]";
    println!("\n## Wire contract v3 (n joints)");
    table!(
        StateSampleV3,
        "ftc.StateSample.v3",
        [
            (header, "Header", "layout_version 3"),
            (
                deadline_ns,
                "u64",
                "absolute deadline of tick k, CLOCK_MONOTONIC ns"
            ),
            (wake_ns, "u64", "plant wake time, ns"),
            (t, "f64", "simulated time k / rate_hz, s"),
            (rate_hz, "f64", "the run's tick rate, Hz"),
            (
                joints,
                "u64",
                "joints in use n, 1–8, URDF chain order root to tip"
            ),
            (
                q,
                J,
                "measured joint positions, rad or m; entries ≥ n are 0"
            ),
            (qd, J, "measured joint velocities, rad/s or m/s"),
            (
                tau_cmd_prev,
                J,
                "torque commanded over the last interval, N·m or N"
            ),
            (
                tau_applied_prev,
                J,
                "ground truth: torque the drives delivered over the last interval, N·m or N"
            ),
            (
                fault_alpha,
                J,
                "ground truth: fault factor α in force (recording only)"
            ),
            (
                torque_tick_prev,
                "u64",
                "tick of the torque used over the last interval (u64::MAX: none)"
            ),
            (deadline_misses, "u64", "misses since plant start"),
            (
                compute_ns,
                "u64",
                "plant integration time of the last tick, ns"
            ),
            (
                rtt_prev_ns,
                "u64",
                "state→torque round trip of the last tick, ns"
            ),
        ]
    );
    table!(
        TorqueSampleV3,
        "ftc.TorqueSample.v3",
        [
            (header, "Header", "layout_version 3"),
            (state_stamp_ns, "u64", "stamp of the state answered, ns"),
            (joints, "u64", "joints in use"),
            (tau, J, "commanded torque τ_k, N·m or N"),
            (q_ref, J, "reference q_d(t_k), rad or m"),
            (gains_seq, "u64", "sequence number of the gains in force"),
            (
                comp_bounded,
                "u64",
                "joint-ticks since start the compensation's guard bounded the command"
            ),
            (compute_ns, "u64", "controller compute time, ns"),
        ]
    );
    table!(
        GainsSampleV3,
        "ftc.GainsSample.v3",
        [
            (header, "Header", "layout_version 3"),
            (seq, "u64", "gain set sequence number (0 = start-up)"),
            (effective_tick, "u64", "first tick the gains apply"),
            (joints, "u64", "joints in use"),
            (effort_margin, "f64", "under the comp guard, the fraction of the effort limit a compensated command may reach (0: none)"),
            (kp, J, "Kp per joint, 1/s²"),
            (ki, J, "Ki per joint, 1/s³"),
            (kv, J, "Kv per joint, 1/s"),
            (
                comp,
                J,
                "torque-loss compensation factor per joint (1 = none)"
            ),
        ]
    );
    table!(
        FdiSampleV3,
        "ftc.FdiSample.v3",
        [
            (header, "Header", "layout_version 3"),
            (state_stamp_ns, "u64", "stamp of the state diagnosed, ns"),
            (joints, "u64", "joints in use"),
            (r, J, "generalized-momentum residual r, N·m or N (f̂ = −r)"),
            (alpha_hat, J, "α̂ of the isolated joint (0 elsewhere)"),
            (
                alpha_fit,
                J,
                "R² of f̂ = α̂·τ on the isolated joint (0 elsewhere)"
            ),
            (
                payload_kg,
                "f64",
                "payload the diagnosis believes the arm carries, kg"
            ),
            (alarm, "u32", "1 while an alarm is up"),
            (isolated_joint, "u32", "isolated joint, 1-based (0: none)"),
            (
                alarm_s,
                "f64",
                "time the alarm in force was raised, s (−1: none)"
            ),
            (
                payload_change_s,
                "f64",
                "time of the latest payload change, s (−1: none)"
            ),
            (compute_ns, "u64", "fdi compute time, ns"),
        ]
    );
}
