//! The n-joint controller process (wire contract v3): wakes on the plant's state notification,
//! takes the supervisor's newest gains and compensation at the tick boundary, answers with
//! torque k from [`RobotCtPid`] and [`crate::robot_law::compensate`] (the step functions
//! `sim::robot_loop` calls in process) and wakes the plant.

use crate::robot_law::RobotCtPid;
use ipc_types::samples_v3::{header_v3, MAX_JOINTS};
use ipc_types::services::{Inbox, Topic};
use ipc_types::validate::TickOrder;
use ipc_types::{validate_v3, GainsSampleV3, StateSampleV3, TorqueSampleV3};
use node::bus::{self, Bus};
use node::signals;
use node::time::monotonic_ns;
use std::time::Duration;

pub struct RobotControllerConfig {
    pub namespace: String,
    pub wake: node::wake::WakeBackend,
    pub rate_hz: f64,
    pub law: RobotCtPid,
    /// Joints of the robot the law drives.
    pub joints: usize,
    /// Each joint's effort limit (∞ where the URDF gives none), for the guard's bound on a
    /// compensated command.
    pub effort_limit: Vec<f64>,
}

#[derive(Debug, Default, Clone, Copy)]
pub struct RobotControllerStats {
    pub ticks: u64,
    pub rejected: u64,
    pub skipped: u64,
    /// Commands the compensation's guard bounded (joint-ticks).
    pub bounded: u64,
    /// The first refused sample's reason, for the log (a peer of another robot says so here).
    pub first_refusal: Option<validate_v3::SampleErrorV3>,
}

/// Longest wait on the inbox before the loop checks for termination; an idle wake, not a poll.
const IDLE_WAKE: Duration = Duration::from_millis(200);

pub fn run(mut cfg: RobotControllerConfig) -> anyhow::Result<RobotControllerStats> {
    let n = cfg.joints;
    let bus = Bus::with_wake(&cfg.namespace, "controller", cfg.wake)?;
    let state_sub = bus.subscriber::<StateSampleV3>(Topic::State)?;
    let gains_sub = bus.subscriber::<GainsSampleV3>(Topic::Gains)?;
    let torque_out = bus.outlet::<TorqueSampleV3>(Topic::Torque, &[Inbox::Plant])?;
    let inbox = bus.listener(Inbox::Controller)?;
    let mut order = TickOrder::default();
    let mut stats = RobotControllerStats::default();
    let refuse = |stats: &mut RobotControllerStats, e| {
        stats.rejected += 1;
        stats.first_refusal.get_or_insert(e);
    };
    if cfg.effort_limit.len() != n {
        anyhow::bail!("{} effort limits for {n} joints", cfg.effort_limit.len());
    }
    let (mut gains_seq, mut pending): (u64, Option<GainsSampleV3>) = (0, None);
    // The supervisor's compensation in force (1: none) and its guard's margin.
    let (mut comp, mut margin) = ([1.0; MAX_JOINTS], None);
    let period = (1e9 / cfg.rate_hz).round() as u64;
    // When to loan the next torque's slot: halfway through the slack of the tick just
    // answered, as the two-joint controller does; a loan right after the send would sit in the
    // plant's round trip (the two share a core at equal priority).
    let mut loan_at: Option<u64> = None;
    while !signals::termination_requested() {
        let wait = loan_at.map_or(IDLE_WAKE, |t| {
            Duration::from_nanos(t.saturating_sub(monotonic_ns())).min(IDLE_WAKE)
        });
        let _ = bus::wait(&inbox, wait);
        let mut newest: Option<StateSampleV3> = None;
        while let Ok(Some(s)) = state_sub.receive() {
            let s = *s;
            if let Err(e) = validate_v3::state(&s, n, cfg.rate_hz) {
                refuse(&mut stats, e);
                continue;
            }
            if newest.replace(s).is_some() {
                stats.skipped += 1;
            }
        }
        let Some(s) = newest else {
            if loan_at.is_some_and(|t| monotonic_ns() >= t) {
                torque_out.loan_ahead();
                loan_at = None;
            }
            torque_out.update_connections();
            continue;
        };
        // Gains after the state: the supervisor publishes the gains for tick k before the
        // plant publishes state k, so once state k is here so are they. The gains for k + 1
        // may be here as well (the fdi on the other core answered state k first): they wait,
        // instead of replacing the ones due now, or tick k would run on the gains of k − 1 and
        // a lockstep run would depend on which process woke first.
        let k = s.header.tick;
        let mut due = pending.take_if(|g| g.effective_tick <= k);
        while let Ok(Some(g)) = gains_sub.receive() {
            match validate_v3::gains(&g, n) {
                Ok(()) if g.effective_tick <= k => due = Some(*g),
                Ok(()) => pending = Some(*g),
                Err(e) => refuse(&mut stats, e),
            }
        }
        if let Some(g) = due {
            cfg.law.set_gains(&g.kp, &g.ki, &g.kv);
            comp = g.comp;
            margin = (g.effort_margin > 0.0).then_some(g.effort_margin);
            gains_seq = g.seq;
        }
        if order.accept(k).is_err() {
            stats.rejected += 1;
            continue;
        }
        let c0 = monotonic_ns();
        let mut t = TorqueSampleV3 {
            header: header_v3(k),
            state_stamp_ns: s.header.stamp_ns,
            joints: n as u64,
            gains_seq,
            ..Default::default()
        };
        let (mut tau, mut q_ref) = ([0.0; MAX_JOINTS], [0.0; MAX_JOINTS]);
        cfg.law
            .step(s.t, &s.q[..n], &s.qd[..n], &mut tau[..n], &mut q_ref[..n]);
        stats.bounded +=
            crate::robot_law::compensate(&mut tau[..n], &comp[..n], margin, &cfg.effort_limit);
        t.tau = tau;
        t.q_ref = q_ref;
        t.comp_bounded = stats.bounded;
        t.compute_ns = monotonic_ns() - c0;
        // Wakes the plant only (docs/ARCHITECTURE.md, rule 3).
        torque_out.send(t).map_err(anyhow::Error::msg)?;
        stats.ticks += 1;
        loan_at = Some(s.deadline_ns + period / 2);
    }
    Ok(stats)
}
