//! The plant process: owns the tick. Publishes state k at deadline t_k, waits for torque k up to
//! the tick's budget (realtime) or until it arrives (lockstep), then integrates [t_k, t_{k+1}].

use crate::sim::{PlantConfig, PlantSim};
use crate::torque_wait::{await_torque as await_torque_on, TorqueWait, WaitPorts};
use ipc_types::services::{Inbox, Topic};
use ipc_types::{validate, FaultCommand, GainsSample, StateSample, TorqueSample};
use node::bus::{self, Bus};
use node::cli::Clock;
use node::signals;
use node::startup;
use node::time::{monotonic_ns, sleep_until_ns};
use std::time::Duration;

/// Default of `budget_ns` (µs): torque k arrives within half a tick of its deadline.
pub const DEFAULT_BUDGET_US: u64 = 5000;

#[derive(Debug, Clone)]
pub struct PlantProcessConfig {
    pub namespace: String,
    pub wake: node::wake::WakeBackend,
    pub clock: Clock,
    pub sim: PlantConfig,
    /// Time after the deadline within which torque k must arrive (realtime).
    pub budget_ns: u64,
    /// In lockstep, also wait for the supervisor's per-tick acknowledgement (its gains sample).
    pub await_ack: bool,
    /// In lockstep, how long to wait for a torque before treating the tick as missed.
    pub stall_timeout: Duration,
    /// Subscribers of the state service to wait for before the first tick.
    pub wait_subscribers: usize,
    /// Stop after this many ticks (None: until terminated).
    pub max_ticks: Option<u64>,
    /// Resume at this tick from `resume_state` (q, q̇) instead of starting at tick 0.
    pub resume: Option<(u64, [f64; 2], [f64; 2])>,
    /// Faults in force at start (joint, alpha, start time), e.g. replayed after a restart.
    pub faults: Vec<(u32, f64, f64)>,
}

#[derive(Debug, Default, Clone, Copy)]
pub struct PlantStats {
    pub ticks: u64,
    pub misses: u64,
    pub late_torques: u64,
    pub rejected: u64,
    /// Ticks in which the plant itself was off its core for over 1 ms (a late wake-up or a
    /// stall inside the torque wait): the host's doing, reported apart from misses.
    pub stalls: u64,
}

/// Torque budget of a tick the plant starts late (after a stall of its own).
const CATCH_UP_BUDGET_NS: u64 = 1_000_000;

/// A wake-up this much later than the plant asked for means the plant did not have its core.
const STALL_NS: u64 = 1_000_000;

/// The torque budget of one realtime tick.
///
/// If the plant was off its core for longer than [`STALL_NS`] (the host preempted the vCPU, or
/// the controller ran on the same core at equal priority), the controller had no CPU either, so
/// it gets [`CATCH_UP_BUDGET_NS`] from then; this also makes the plant block once before it
/// judges a miss instead of deciding without having waited at all. Once per tick: a wake-up
/// that is late again after that means the controller had its CPU while the plant waited (on a
/// loaded machine under the default scheduler every wake-up can be over 1 ms late, and a hung
/// controller must still cost a tick no more than the budget and one extension).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TorqueBudget {
    pub end: u64,
    pub stalled: bool,
}

impl TorqueBudget {
    pub fn new(end: u64) -> Self {
        Self {
            end,
            stalled: false,
        }
    }

    /// The plant looked at the clock at `now`, having expected to run again by `expected`.
    /// Returns whether the budget has run out.
    pub fn expired(&mut self, expected: u64, now: u64) -> bool {
        if !self.stalled && now > expected.saturating_add(STALL_NS) {
            self.stalled = true;
            self.end = self.end.max(now + CATCH_UP_BUDGET_NS);
        }
        now >= self.end
    }
}

/// The plant's endpoints on the bus.
struct Ports {
    /// Inside the round trip only the controller is woken; the fan-out waits (docs/ARCHITECTURE.md,
    /// rule 3).
    state_out: bus::Outlet<StateSample>,
    torque_sub: bus::Sub<TorqueSample>,
    gains_sub: bus::Sub<GainsSample>,
    fault_sub: bus::Sub<FaultCommand>,
    inbox: bus::Inboxes,
    fan_out: bus::Waker,
}

impl Ports {
    fn open(bus: &Bus) -> anyhow::Result<Self> {
        Ok(Self {
            state_out: bus.outlet::<StateSample>(Topic::State, &[Inbox::Controller])?,
            torque_sub: bus.subscriber::<TorqueSample>(Topic::Torque)?,
            gains_sub: bus.subscriber::<GainsSample>(Topic::Gains)?,
            fault_sub: bus.subscriber::<FaultCommand>(Topic::Faults)?,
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
        let _ = self.fault_sub.update_connections();
    }
}

/// Most early wake-ups in one slack: a peer that floods the inbox cannot make the plant spin.
const MAX_SLACK_WAKES: u32 = 8;

/// The sleep until deadline `d`. An event on the inbox in the meantime (a joining or leaving
/// peer's [`ipc_types::services::event::PORTS_CHANGED`], or a torque that came after its
/// budget) ends it early: the plant then connects to new ports, or releases those of a peer
/// that left, here, where the mapping and unmapping of shared memory (0.2–0.4 ms measured)
/// costs no round trip, and sleeps on.
fn sleep_in_slack(p: &Ports, slack: &bus::DeadlineWait, d: u64) {
    for _ in 0..MAX_SLACK_WAKES {
        if slack.until(d, &p.inbox) == bus::Woke::Deadline {
            return;
        }
        p.update_connections();
    }
    sleep_until_ns(d);
}

pub fn run(cfg: &PlantProcessConfig) -> anyhow::Result<PlantStats> {
    let bus = Bus::with_wake(&cfg.namespace, "plant", cfg.wake)?;
    let p = Ports::open(&bus)?;
    let slack = bus::DeadlineWait::new().map_err(anyhow::Error::msg)?;
    // The controller and the supervisor (and the fdi) subscribe before the first state.
    startup::wait_for_subscribers::<StateSample>(
        &bus,
        Topic::State,
        cfg.wait_subscribers,
        Duration::from_secs(30),
        || Ok(()),
    )?;

    let mut sim = PlantSim::new(cfg.sim);
    if let Some((tick, q, qd)) = cfg.resume {
        sim.resume(tick, q, qd);
    }
    for &(joint, alpha, start) in &cfg.faults {
        sim.schedule_fault(joint, alpha, start)
            .map_err(|e| anyhow::anyhow!("--fault {joint}:{alpha}:{start}: {e}"))?;
    }
    let first_tick = sim.tick();
    let mut stats = PlantStats::default();
    let mut torque_order = validate::TickOrder::default();
    let lockstep = cfg.clock == Clock::Lockstep;
    let t0 = monotonic_ns() + 2 * ipc_types::TICK_NS;
    let mut compute_ns = 0u64;
    let mut rtt_prev = 0u64;

    while !signals::termination_requested() {
        let k = sim.tick();
        if cfg.max_ticks.is_some_and(|m| k >= m) {
            break;
        }
        let deadline = if lockstep {
            monotonic_ns()
        } else {
            let d = t0 + (k - first_tick) * ipc_types::TICK_NS;
            sleep_in_slack(&p, &slack, d);
            d
        };
        let wake = monotonic_ns();
        if signals::termination_requested() {
            break;
        }
        drain_faults(&p.fault_sub, &mut sim, &mut stats);

        let mut s = sim.state_sample();
        s.deadline_ns = deadline;
        s.wake_ns = wake;
        s.compute_ns = compute_ns;
        s.rtt_prev_ns = rtt_prev;
        // Only the controller is woken inside the round trip: plant and controller share a
        // core at equal priority, so every other notification sent here (a datagram that wakes
        // a task on the other vCPU) would be paid inside state→torque. The fdi and the
        // supervisor are woken once torque k is here (or the budget ran out).
        let stamp = p.state_out.send(s).map_err(anyhow::Error::msg)?;

        // A plant that itself woke late (the host stalled it; tick_jitter shows it) still gives
        // the controller a fair chance at each tick of the backlog: a miss is the controller's
        // lateness, not the plant's.
        let budget = TorqueBudget::new(if lockstep {
            wake + cfg.stall_timeout.as_nanos() as u64
        } else {
            (deadline + cfg.budget_ns).max(wake + cfg.budget_ns.min(CATCH_UP_BUDGET_NS))
        });
        let got = await_torque(
            &p,
            cfg,
            k,
            stamp,
            wake,
            budget,
            &mut torque_order,
            &mut stats,
        );
        stats.stalls += u64::from(got.stalled || wake > deadline + STALL_NS);
        rtt_prev = got.rtt;
        drain_faults(&p.fault_sub, &mut sim, &mut stats);
        let c0 = monotonic_ns();
        sim.advance(got.torque);
        compute_ns = monotonic_ns() - c0;
        stats.ticks += 1;
        // The slot for state k + 1, loaned now that the round trip is over.
        p.state_out.loan_ahead();
    }
    stats.misses = sim.deadline_misses();
    Ok(stats)
}

/// Torque k (and in lockstep with `await_ack` the supervisor's gains for k + 1), or the end of
/// the budget: [`crate::torque_wait::await_torque`] over this plant's v2 ports.
#[allow(clippy::too_many_arguments)] // the tick's state, passed by the loop that owns it
fn await_torque(
    p: &Ports,
    cfg: &PlantProcessConfig,
    k: u64,
    stamp: u64,
    wake: u64,
    budget: TorqueBudget,
    torque_order: &mut validate::TickOrder,
    stats: &mut PlantStats,
) -> TorqueWait<[f64; 2]> {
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
            if validate::torque(&t).is_err() {
                stats.rejected += 1;
                continue;
            }
            if t.header.tick == k {
                if torque_order.accept(k).is_ok() {
                    got = Some(t.tau);
                }
            } else if t.header.tick < k {
                stats.late_torques += 1;
            } else {
                stats.rejected += 1;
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

fn drain_faults(sub: &bus::Sub<FaultCommand>, sim: &mut PlantSim, stats: &mut PlantStats) {
    while let Ok(Some(c)) = sub.receive() {
        if c.header.layout_version != ipc_types::LAYOUT_VERSION {
            stats.rejected += 1;
            continue;
        }
        if let Err(e) = sim.schedule_command(&c) {
            stats.rejected += 1;
            eprintln!("plant: refused fault command {}: {e}", c.seq);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn an_on_time_check_keeps_the_budget() {
        // Timer wake-ups are tens of µs late on any box: no extension.
        let mut b = TorqueBudget::new(5 * MS);
        assert!(!b.expired(2 * MS, 2 * MS + 80_000));
        assert!(!b.expired(3 * MS, 3 * MS + MS));
        assert!(b.expired(5 * MS, 5 * MS + 50_000));
        assert_eq!(
            b,
            TorqueBudget {
                end: 5 * MS,
                stalled: false
            }
        );
    }

    #[test]
    fn a_stall_before_the_wait_gives_the_controller_its_catch_up_budget() {
        // The tick of t = 508.43 s in a 10-minute --rt run: the plant published at 2.4 ms and
        // next ran at 13.4 ms, past its 7.4 ms budget, without ever having blocked.
        let mut b = TorqueBudget::new(7_400_000);
        assert!(!b.expired(2_400_000, 13_400_000));
        assert_eq!(b.end, 13_400_000 + CATCH_UP_BUDGET_NS);
        assert!(b.stalled);
    }

    #[test]
    fn a_stall_never_shortens_a_budget() {
        let mut b = TorqueBudget::new(10 * MS);
        assert!(!b.expired(0, 3 * MS));
        assert_eq!(b.end, 10 * MS);
    }

    #[test]
    fn late_wake_ups_extend_a_tick_once_so_a_hung_controller_still_misses() {
        // A loaded machine under the default scheduler, every wake-up 1.5 ms late, and no
        // torque coming: the tick must end after the budget and one extension.
        let mut b = TorqueBudget::new(5 * MS);
        assert!(!b.expired(4_500_000, 6 * MS)); // late: extended to 7 ms
        assert_eq!(b.end, 7 * MS);
        assert!(b.expired(7 * MS, 8_500_000)); // late again: no second extension
        assert_eq!(b.end, 7 * MS);
    }
}
