//! The controller process: wakes on the plant's state notification (no polling, no sleeps),
//! takes the newest gains at the tick boundary, answers with torque k and wakes the plant.

use crate::law::{ControllerCore, Gains};
use crate::trajectory::Trajectory;
use arm::ArmParams;
use ipc_types::services::{Inbox, Topic};
use ipc_types::{validate, GainsSample, StateSample, TorqueSample};
use node::bus::{self, Bus};
use node::signals;
use node::time::monotonic_ns;
use std::time::Duration;

#[derive(Debug, Clone)]
pub struct ControllerProcessConfig {
    pub namespace: String,
    pub wake: node::wake::WakeBackend,
    pub trajectory: Trajectory,
    pub gains: Gains,
}

#[derive(Debug, Default, Clone, Copy)]
pub struct ControllerStats {
    pub ticks: u64,
    pub rejected: u64,
    pub skipped: u64,
}

/// Longest wait on the inbox before the loop checks for termination; an idle wake, not a poll.
const IDLE_WAKE: Duration = Duration::from_millis(200);

pub fn run(cfg: &ControllerProcessConfig) -> anyhow::Result<ControllerStats> {
    let bus = Bus::with_wake(&cfg.namespace, "controller", cfg.wake)?;
    let state_sub = bus.subscriber::<StateSample>(Topic::State)?;
    let gains_sub = bus.subscriber::<GainsSample>(Topic::Gains)?;
    let torque_out = bus.outlet::<TorqueSample>(Topic::Torque, &[Inbox::Plant])?;
    let inbox = bus.listener(Inbox::Controller)?;

    let mut core = ControllerCore::new(ArmParams::default(), cfg.trajectory, cfg.gains);
    let mut order = validate::TickOrder::default();
    let mut stats = ControllerStats::default();

    // When to loan the next torque's slot: halfway through the slack of the tick just answered.
    // Not right after the send: the plant shares this core at equal priority and runs only once
    // this process blocks, so anything done here before blocking is inside its round trip.
    let mut loan_at: Option<u64> = None;
    while !signals::termination_requested() {
        let wait = loan_at.map_or(IDLE_WAKE, |t| {
            Duration::from_nanos(t.saturating_sub(monotonic_ns())).min(IDLE_WAKE)
        });
        let _ = bus::wait(&inbox, wait);
        let mut newest: Option<StateSample> = None;
        while let Ok(Some(s)) = state_sub.receive() {
            let s = *s;
            if validate::state(&s).is_err() {
                stats.rejected += 1;
                continue;
            }
            if let Some(prev) = newest.replace(s) {
                let _ = prev;
                stats.skipped += 1;
            }
        }
        // A wake without a state: a peer's PORTS_CHANGED (or the idle wake). Connecting here,
        // between ticks, keeps the mapping of a joining fdi's torque connection out of the
        // round trip.
        let Some(s) = newest else {
            if loan_at.is_some_and(|t| monotonic_ns() >= t) {
                torque_out.loan_ahead();
                loan_at = None;
            }
            torque_out.update_connections();
            continue;
        };
        // Gains after the state: the supervisor publishes the gains for tick k before the plant
        // can publish state k, so once state k is here its gains are too. Draining them first
        // could miss gains published between the two drains.
        while let Ok(Some(g)) = gains_sub.receive() {
            if validate::gains(&g).is_ok() {
                core.offer_gains(&g);
            } else {
                stats.rejected += 1;
            }
        }
        if order.accept(s.header.tick).is_err() {
            stats.rejected += 1;
            continue;
        }
        let c0 = monotonic_ns();
        let mut t = core.step(&s);
        t.compute_ns = monotonic_ns() - c0;
        // Wakes the plant only: the plant wakes the supervisor once it has this torque, and a
        // second notification here would sit inside the round trip (docs/ARCHITECTURE.md,
        // rule 3).
        torque_out.send(t).map_err(anyhow::Error::msg)?;
        stats.ticks += 1;
        loan_at = Some(s.deadline_ns + ipc_types::TICK_NS / 2);
    }
    Ok(stats)
}
