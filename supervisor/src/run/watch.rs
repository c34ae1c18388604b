//! Watching the process set: hangs (a live process that stopped answering), deaths, restarts per
//! policy with exponential backoff, the recovery time of each restart, retired fdi processes, and
//! the process faults a soak injects.

use super::{Ports, Session};
use crate::config::{ProcessFault, RestartMode};
use crate::role::{PerRole, Role};
use anyhow::bail;
use node::bus::Bus;
use node::cli::Clock;
use node::spawn;
use std::process::ExitStatus;
use std::time::{Duration, Instant};

/// A dead process waiting for its restart.
struct PendingRestart {
    role: Role,
    at: Instant,
    died: Instant,
    /// Its entry in the report's restarts.
    restart_index: usize,
}

/// A restarted process not yet heard from.
struct AwaitingRecovery {
    role: Role,
    died: Instant,
    restart_index: usize,
}

pub(super) struct Watch {
    /// Process faults still to inject, by time.
    pub process_faults: Vec<ProcessFault>,
    restarts: Vec<PendingRestart>,
    restart_counts: PerRole<u32>,
    /// Killed as hung and not yet reaped.
    hung: PerRole<bool>,
    /// The variant a dead selected fdi ran, to restart the same.
    respawn_variant: Option<String>,
    awaiting_recovery: Vec<AwaitingRecovery>,
    /// Since when (and from which tick) the selected fdi has been dead, until its restart.
    pub fdi_down: Option<(Instant, u64)>,
    /// When each process was last heard from.
    pub last_seen: PerRole<Instant>,
    /// State subscribers the plant waits for before its first tick (also after a restart).
    pub expected_subscribers: usize,
}

impl Watch {
    pub fn new(process_faults: Vec<ProcessFault>) -> Self {
        Self {
            process_faults,
            restarts: vec![],
            restart_counts: PerRole::default(),
            hung: PerRole::default(),
            respawn_variant: None,
            awaiting_recovery: vec![],
            fdi_down: None,
            last_seen: PerRole::splat(Instant::now()),
            expected_subscribers: 0,
        }
    }
}

impl Session<'_> {
    /// A valid sample from `role` arrived.
    pub(super) fn heard_from(&mut self, role: Role) {
        self.watch.last_seen[role] = Instant::now();
        let w = &mut self.watch.awaiting_recovery;
        if let Some(i) = w.iter().position(|a| a.role == role) {
            let a = w.remove(i);
            if let Some(r) = self.report.restarts.get_mut(a.restart_index) {
                r.recovery_ms = Some(a.died.elapsed().as_secs_f64() * 1e3);
            }
        }
    }

    /// Reaps children, detects hangs, restarts the dead per policy.
    pub(super) fn watch_children(&mut self, bus: &Bus, p: &Ports) -> anyhow::Result<()> {
        self.kill_hung();
        if let Some(status) = self.children.bridge.as_mut().and_then(|c| c.poll_exit()) {
            // Outside the loop: the run goes on without it, and a restarted plant no longer
            // waits for its subscription.
            let c = self.children.bridge.take().expect("the bridge that exited");
            eprintln!(
                "supervisor: warning: the bridge exited ({}); the run goes on without it; its \
                 log {} ends with:\n{}",
                spawn::describe(&status),
                c.log.display(),
                c.log_tail(4)
            );
            self.watch.expected_subscribers = self.watch.expected_subscribers.saturating_sub(1);
        }
        for role in Role::ALL {
            if let Some(status) = self.children.get_mut(role).and_then(|c| c.poll_exit()) {
                self.died(role, status)?;
            }
        }
        if let Some(c) = self.children.candidate.as_mut() {
            if let Some(status) = c.proc.poll_exit() {
                let msg = format!(
                    "the candidate died during warm-up ({})",
                    spawn::describe(&status)
                );
                self.fail_swap(&msg);
            }
        }
        // In lockstep every tick of a warm-up waits for the candidate's output, so a silent
        // candidate would stall the run (5 s a tick, for the 1000 ticks of the warm-up timeout).
        let silent = Duration::from_secs(3);
        if self.clock == Clock::Lockstep
            && self
                .swap
                .as_ref()
                .is_some_and(|s| s.heard.elapsed() > silent)
        {
            self.fail_swap(&format!(
                "the candidate gave no output for {} s",
                silent.as_secs()
            ));
        }
        self.restart_due(bus, p)?;
        self.reap_retired(bus, p);
        Ok(())
    }

    /// Kills a live process that stopped answering while its inputs kept coming.
    fn kill_hung(&mut self) {
        let hang = match self.clock {
            Clock::Realtime => Duration::from_millis(self.opts.config.restart.hang_ticks * 10),
            Clock::Lockstep => Duration::from_secs(3),
        };
        let seen = &self.watch.last_seen;
        let plant_alive = self.children.plant.as_mut().is_some_and(|c| c.alive());
        let states_flow = seen.plant.elapsed() < hang;
        let hung = PerRole {
            plant: seen.plant.elapsed() > hang && plant_alive,
            controller: states_flow && seen.controller.elapsed() > hang,
            fdi: states_flow && self.fdi_enabled() && seen.fdi.elapsed() > hang,
        };
        for role in Role::ALL.into_iter().filter(|r| hung[*r]) {
            if let Some(c) = self.children.get_mut(role) {
                if c.alive() && c.started.elapsed() > Duration::from_secs(2) {
                    eprintln!(
                        "supervisor: {} gave no answer for {} ms: killing it as hung",
                        c.name,
                        hang.as_millis()
                    );
                    c.signal(libc::SIGKILL);
                    self.watch.hung[role] = true;
                }
            }
        }
    }

    /// `role` exited: schedules its restart with backoff, or ends the run if its policy allows
    /// no further start.
    fn died(&mut self, role: Role, status: ExitStatus) -> anyhow::Result<()> {
        let reason = if std::mem::take(&mut self.watch.hung[role]) {
            "hung (no answer), killed".to_string()
        } else {
            spawn::describe(&status)
        };
        let policy = self.opts.config.restart.policy(role);
        let n = self.watch.restart_counts[role];
        let c = self.children.get(role).expect("a child that exited");
        if policy.policy == RestartMode::Never || n >= policy.max {
            bail!(
                "{} died at tick {} ({reason}) and its restart policy ({}, {} of {} used) \
                 does not allow another start; its log {} ends with:\n{}",
                c.name,
                self.ticks.next,
                policy.policy.name(),
                n,
                policy.max,
                c.log.display(),
                c.log_tail(8)
            );
        }
        let backoff = Duration::from_millis(policy.backoff_ms.saturating_mul(1 << n.min(6)));
        self.watch.restart_counts[role] += 1;
        self.report.restarts.push(report::metrics::Restart {
            tick: self.ticks.next,
            process: c.name.clone(),
            reason,
            recovery_ms: None,
        });
        self.watch.restarts.push(PendingRestart {
            role,
            at: Instant::now() + backoff,
            died: Instant::now(),
            restart_index: self.report.restarts.len() - 1,
        });
        match role {
            Role::Plant => self.children.plant = None,
            Role::Controller => self.children.controller = None,
            Role::Fdi => {
                if let Some(f) = self.children.fdi.take() {
                    self.watch.respawn_variant = Some(f.variant);
                }
                self.watch.fdi_down = Some((Instant::now(), self.ticks.next));
            }
        }
        Ok(())
    }

    /// Restarts whose backoff has passed. Dead nodes go first, so that the new process never
    /// meets the ports of its dead predecessor.
    fn restart_due(&mut self, bus: &Bus, p: &Ports) -> anyhow::Result<()> {
        let now = Instant::now();
        let (due, wait): (Vec<_>, Vec<_>) = std::mem::take(&mut self.watch.restarts)
            .into_iter()
            .partition(|r| r.at <= now);
        self.watch.restarts = wait;
        if !due.is_empty() {
            clear_dead_nodes(bus, p);
        }
        for r in due {
            self.restart(r.role)?;
            self.watch.last_seen[r.role] = Instant::now();
            self.watch.awaiting_recovery.push(AwaitingRecovery {
                role: r.role,
                died: r.died,
                restart_index: r.restart_index,
            });
        }
        Ok(())
    }

    fn restart(&mut self, role: Role) -> anyhow::Result<()> {
        match role {
            Role::Plant => {
                let resume = self.ticks.last_state;
                self.children.plant = Some(
                    self.launcher
                        .spawn_plant(self.watch.expected_subscribers, resume.as_ref())?,
                );
                if let Some(s) = resume {
                    self.m.misses_base += s.deadline_misses;
                }
            }
            Role::Controller => self.children.controller = Some(self.launcher.spawn_controller()?),
            Role::Fdi => {
                let v = self
                    .watch
                    .respawn_variant
                    .take()
                    .unwrap_or_else(|| self.opts.config.fdi.active.clone());
                self.children.fdi = Some(self.launcher.spawn_fdi(&v)?);
                self.watch.fdi_down = None;
                self.ftc.fdi_swapped();
                self.last_alarm = false;
            }
        }
        Ok(())
    }

    /// Retired fdi processes: reap; SIGKILL whoever ignores SIGTERM for 2 s.
    fn reap_retired(&mut self, bus: &Bus, p: &Ports) {
        let mut reaped = false;
        self.retiring.retain_mut(|c| {
            if c.poll_exit().is_some() {
                reaped = true;
                return false;
            }
            if c.started.elapsed() > Duration::from_secs(2) {
                c.signal(libc::SIGKILL);
            }
            true
        });
        if reaped {
            clear_dead_nodes(bus, p);
        }
    }

    /// Process faults due at simulated time t: SIGKILL, or SIGSTOP (a hang to detect).
    pub(super) fn inject_process_faults(&mut self, t: f64) {
        while self
            .watch
            .process_faults
            .first()
            .is_some_and(|f| f.time <= t + 1e-9)
        {
            let f = self.watch.process_faults.remove(0);
            if let Some(c) = self.children.get(f.target) {
                c.signal(f.kind.signal());
            }
        }
    }
}

/// Removes the ports of dead processes and tells the plant and the controller, so that they
/// release their connections to those ports between ticks.
fn clear_dead_nodes(bus: &Bus, p: &Ports) {
    bus.try_cleanup_dead_nodes();
    p.announcer.announce();
}
