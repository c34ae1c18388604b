//! The n-joint plant process (wire contract v3): any URDF arm at the run's rate. It owns the
//! tick as the two-joint plant does: publishes state k at deadline t_k = t_0 + k / rate, waits
//! for torque k up to the tick's budget (realtime) or until it arrives (lockstep), then
//! integrates [t_k, t_{k+1}] with [`RobotPlant`], the step function `sim::robot_loop` drives in
//! process, so a lockstep run is the in-process run bit for bit.
//!
//! A tick whose torque does not come is a deadline miss: the last torque is held for 50 ms,
//! then the plant brakes ([`crate::robot_safety`]); `safety_mode` in the state says which.

use crate::process::TorqueBudget;
use crate::robot_plant::{RobotPlant, RobotPlantConfig};
use crate::robot_safety::RobotSafety;
use crate::torque_wait::{await_torque as await_torque_on, TorqueWait, WaitPorts};
use ipc_types::samples_v3::{header_v3, MAX_JOINTS};
use ipc_types::services::{Inbox, Topic};
use ipc_types::validate::TickOrder;
use ipc_types::{validate_v3, GainsSampleV3, StateSampleV3, TorqueSampleV3};
use node::bus::{self, Bus};
use node::cli::Clock;
use node::signals;
use node::startup;
use node::time::{monotonic_ns, sleep_until_ns};
use robot::Robot;
use std::time::Duration;

#[derive(Debug, Clone)]
pub struct RobotProcessConfig {
    pub namespace: String,
    pub wake: node::wake::WakeBackend,
    pub clock: Clock,
    pub robot: Robot,
    pub plant: RobotPlantConfig,
    /// Time after the deadline within which torque k must arrive (realtime).
    pub budget_ns: u64,
    /// In lockstep, also wait for the supervisor's acknowledgement (its gains for k + 1).
    pub await_ack: bool,
    /// In lockstep, how long to wait for a torque before treating the tick as missed.
    pub stall_timeout: Duration,
    /// Subscribers of the state service to wait for before the first tick.
    pub wait_subscribers: usize,
    /// Stop after this many ticks (None: until terminated).
    pub max_ticks: Option<u64>,
}

#[derive(Debug, Default, Clone, Copy)]
pub struct RobotPlantStats {
    pub ticks: u64,
    pub misses: u64,
    pub late_torques: u64,
    pub rejected: u64,
    /// Ticks in which the plant itself was off its core for over a millisecond.
    pub stalls: u64,
}

/// The tick period (ns) of a rate: whole nanoseconds, so that deadlines never drift.
pub fn period_ns(rate_hz: f64) -> u64 {
    (1e9 / rate_hz).round() as u64
}

struct Ports {
    state_out: bus::Outlet<StateSampleV3>,
    torque_sub: bus::Sub<TorqueSampleV3>,
    gains_sub: bus::Sub<GainsSampleV3>,
    inbox: bus::Inboxes,
    /// Woken once torque k is in (never inside the round trip).
    fan_out: bus::Waker,
}

impl Ports {
    fn open(bus: &Bus) -> anyhow::Result<Self> {
        Ok(Self {
            state_out: bus.outlet::<StateSampleV3>(Topic::State, &[Inbox::Controller])?,
            torque_sub: bus.subscriber::<TorqueSampleV3>(Topic::Torque)?,
            gains_sub: bus.subscriber::<GainsSampleV3>(Topic::Gains)?,
            inbox: bus.listener(Inbox::Plant)?,
            fan_out: bus.waker(&[Inbox::Fdi, Inbox::Supervisor])?,
        })
    }

    fn update_connections(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.state_out.update_connections();
        self.fan_out.update_connections();
        let _ = self.torque_sub.update_connections();
        let _ = self.gains_sub.update_connections();
    }
}

/// A wake-up this much later than asked means the plant did not have its core.
const STALL_NS: u64 = 1_000_000;
/// Most early wake-ups in one slack (a peer flooding the inbox cannot make the plant spin).
const MAX_SLACK_WAKES: u32 = 8;

pub fn run(cfg: &RobotProcessConfig) -> anyhow::Result<RobotPlantStats> {
    let mut plant = RobotPlant::new(cfg.robot.clone(), &cfg.plant)?;
    let n = plant.dof();
    let rate = cfg.plant.rate_hz;
    let period = period_ns(rate);
    let bus = Bus::with_wake(&cfg.namespace, "plant", cfg.wake)?;
    let p = Ports::open(&bus)?;
    let slack = bus::DeadlineWait::new().map_err(anyhow::Error::msg)?;
    // The controller and the supervisor (and the fdi) subscribe before the first state.
    startup::wait_for_subscribers::<StateSampleV3>(
        &bus,
        Topic::State,
        cfg.wait_subscribers,
        Duration::from_secs(30),
        || Ok(()),
    )?;

    let lockstep = cfg.clock == Clock::Lockstep;
    let mut stats = RobotPlantStats::default();
    let mut order = TickOrder::default();
    let mut tau = [0.0; MAX_JOINTS];
    let mut safety = RobotSafety::new(rate);
    let mut torque_tick_prev = u64::MAX;
    let (mut compute_ns, mut rtt_prev, mut mode) = (0u64, 0u64, 0u64);
    let t0 = monotonic_ns() + 2 * period;
    while !signals::termination_requested() {
        let k = plant.tick();
        if cfg.max_ticks.is_some_and(|m| k >= m) {
            break;
        }
        let deadline = if lockstep {
            monotonic_ns()
        } else {
            let d = t0 + k * period;
            for _ in 0..MAX_SLACK_WAKES {
                if slack.until(d, &p.inbox) == bus::Woke::Deadline {
                    break;
                }
                p.update_connections();
            }
            sleep_until_ns(d);
            d
        };
        let wake = monotonic_ns();
        if signals::termination_requested() {
            break;
        }
        let mut s = StateSampleV3 {
            header: header_v3(k),
            deadline_ns: deadline,
            wake_ns: wake,
            t: plant.time(),
            rate_hz: rate,
            joints: n as u64,
            torque_tick_prev,
            deadline_misses: stats.misses,
            safety_mode: mode,
            compute_ns,
            rtt_prev_ns: rtt_prev,
            ..Default::default()
        };
        // What the encoders read: an outlier reaches every consumer of the state.
        s.q[..n].copy_from_slice(plant.q_measured());
        s.qd[..n].copy_from_slice(plant.qd());
        if k > 0 {
            s.tau_cmd_prev[..n].copy_from_slice(&tau[..n]);
        }
        s.tau_applied_prev[..n].copy_from_slice(plant.tau_applied());
        plant.fault_alpha(&mut s.fault_alpha[..n]);
        let stamp = p.state_out.send(s).map_err(anyhow::Error::msg)?;

        let budget = TorqueBudget::new(if lockstep {
            wake + cfg.stall_timeout.as_nanos() as u64
        } else {
            (deadline + cfg.budget_ns).max(wake + cfg.budget_ns.min(STALL_NS))
        });
        let got = await_torque(&p, cfg, n, k, stamp, wake, budget, &mut order, &mut stats);
        stats.stalls += u64::from(got.stalled || wake > deadline + STALL_NS);
        rtt_prev = got.rtt;
        if got.torque.is_some() {
            torque_tick_prev = k;
        } else {
            stats.misses += 1;
        }
        let (q, qd) = (s.q, s.qd);
        safety.choose(
            got.torque.as_ref().map(|t| &t[..n]),
            &mut tau[..n],
            &q[..n],
            &qd[..n],
            &cfg.robot,
        );
        mode = safety.mode() as u64;
        let c0 = monotonic_ns();
        plant.advance(&tau[..n]);
        compute_ns = monotonic_ns() - c0;
        stats.ticks += 1;
        p.state_out.loan_ahead();
    }
    Ok(stats)
}

/// Torque k (and in lockstep with `await_ack` the supervisor's gains for k + 1), or the end of
/// the budget: [`crate::torque_wait::await_torque`] over this plant's v3 ports.
#[allow(clippy::too_many_arguments)] // the tick's state, passed by the loop that owns it
fn await_torque(
    p: &Ports,
    cfg: &RobotProcessConfig,
    n: usize,
    k: u64,
    stamp: u64,
    wake: u64,
    budget: TorqueBudget,
    order: &mut TickOrder,
    stats: &mut RobotPlantStats,
) -> TorqueWait<[f64; MAX_JOINTS]> {
    let w = WaitPorts {
        inbox: &p.inbox,
        fan_out: &p.fan_out,
        lockstep: cfg.clock == Clock::Lockstep,
        await_ack: cfg.await_ack,
    };
    let drain_torques = || {
        let mut got = None;
        while let Ok(Some(t)) = p.torque_sub.receive() {
            let t = *t;
            if validate_v3::torque(&t, n).is_err() {
                stats.rejected += 1;
                continue;
            }
            match t.header.tick.cmp(&k) {
                std::cmp::Ordering::Equal if order.accept(k).is_ok() => got = Some(t.tau),
                std::cmp::Ordering::Less => stats.late_torques += 1,
                _ => stats.rejected += 1,
            }
        }
        got
    };
    let drain_acks = || {
        let mut acked = false;
        while let Ok(Some(g)) = p.gains_sub.receive() {
            acked |= g.effective_tick > k;
        }
        acked
    };
    await_torque_on(&w, stamp, wake, budget, drain_torques, drain_acks, || {
        p.update_connections()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periods_are_whole_nanoseconds() {
        assert_eq!(period_ns(100.0), 10_000_000);
        assert_eq!(period_ns(1000.0), 1_000_000);
        assert_eq!(period_ns(500.0), 2_000_000);
        assert_eq!(period_ns(300.0), 3_333_333);
    }
}
