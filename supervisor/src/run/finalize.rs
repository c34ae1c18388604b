//! Tick assembly and finalization: samples land in a ring by tick; a tick is finalized (FTC
//! rule, gains out, measured, recorded) once it is complete, or the plant has moved on, or it is
//! overdue.

use super::{Ports, Session};
use crate::role::Role;
use ipc_types::{validate, FdiSample, StateSample, TorqueSample, DT, NO_TICK};
use node::bus;
use node::cli::Clock;
use node::time::monotonic_ns;
use report::metrics::{Detection, FaultRecord};
use sim::TickRecord;
use std::time::Duration;

pub(super) const RING: usize = 256;

/// In realtime, a tick is finalized without its missing samples once the plant is this many
/// ticks further (the samples are then counted lost).
const MOVED_ON_TICKS: u64 = 5;

/// Samples of one tick as they arrive.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Slot {
    pub tick: u64,
    pub state: Option<StateSample>,
    pub torque: Option<TorqueSample>,
    /// The selected fdi's output and the candidate's.
    pub fdi: Fdis,
    /// When the supervisor took each sample in (CLOCK_MONOTONIC ns): the MCAP publish time.
    pub seen: report::mcap::Seen,
}

#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Fdis {
    pub active: Option<FdiSample>,
    pub candidate: Option<FdiSample>,
}

/// The ticks under assembly.
pub(super) struct Ticks {
    pub ring: Box<[Slot; RING]>,
    /// The next tick to finalize.
    pub next: u64,
    /// The newest state tick received.
    pub newest: Option<u64>,
    pub state_order: validate::TickOrder,
    /// The newest state received, from which a restarted plant resumes.
    pub last_state: Option<StateSample>,
    /// Which ticks the selected fdi instance has answered so far.
    pub active_fdi_seen: Option<FdiSeen>,
}

/// The first and newest tick an fdi instance answered: a tick between them that has no answer
/// was sent and lost, one before the first predates the instance (a restart or a swap).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FdiSeen {
    pub instance: u32,
    pub first: u64,
    pub last: u64,
}

impl FdiSeen {
    /// Records an answer to tick k of `instance`.
    pub fn answered(seen: &mut Option<FdiSeen>, instance: u32, k: u64) {
        match seen {
            Some(s) if s.instance == instance => s.last = s.last.max(k),
            _ => {
                *seen = Some(FdiSeen {
                    instance,
                    first: k,
                    last: k,
                })
            }
        }
    }

    /// Whether `instance`'s answer to tick k was lost: it answered a tick before k and one after.
    pub fn lost(seen: Option<FdiSeen>, instance: Option<u32>, k: u64) -> bool {
        seen.is_some_and(|s| Some(s.instance) == instance && s.first < k && s.last > k)
    }
}

impl Ticks {
    pub fn new() -> Self {
        Self {
            ring: Box::new([Slot::default(); RING]),
            next: 0,
            newest: None,
            state_order: validate::TickOrder::default(),
            last_state: None,
            active_fdi_seen: None,
        }
    }

    /// The slot of tick k, if it holds that tick's state.
    fn slot_of(&mut self, k: u64) -> Option<&mut Slot> {
        let slot = &mut self.ring[k as usize % RING];
        (slot.tick == k && slot.state.is_some()).then_some(slot)
    }
}

impl Session<'_> {
    /// Drains every sample that arrived into the ring.
    pub(super) fn receive(&mut self, p: &Ports) {
        // One clock reading per drain: what it costs is paid once per wake-up, not per sample.
        let now = monotonic_ns();
        self.receive_states(p, now);
        self.receive_torques(p, now);
        self.receive_fdi(p, now);
    }

    fn receive_states(&mut self, p: &Ports, now: u64) {
        let next = self.ticks.next;
        while let Ok(Some(s)) = p.state.receive() {
            let s = *s;
            if validate::state(&s).is_err() || self.ticks.state_order.accept(s.header.tick).is_err()
            {
                self.m.rejected += 1;
                continue;
            }
            self.heard_from(Role::Plant);
            let k = s.header.tick;
            self.ticks.last_state = Some(s);
            if k < next || k >= next + RING as u64 {
                continue;
            }
            self.ticks.ring[k as usize % RING] = Slot {
                tick: k,
                state: Some(s),
                seen: report::mcap::Seen {
                    state_ns: now,
                    ..Default::default()
                },
                ..Default::default()
            };
            self.ticks.newest = Some(self.ticks.newest.map_or(k, |n| n.max(k)));
        }
    }

    fn receive_torques(&mut self, p: &Ports, now: u64) {
        while let Ok(Some(t)) = p.torque.receive() {
            let t = *t;
            if validate::torque(&t).is_err() {
                self.m.rejected += 1;
                continue;
            }
            self.heard_from(Role::Controller);
            if let Some(slot) = self.ticks.slot_of(t.header.tick) {
                slot.torque = Some(t);
                slot.seen.torque_ns = now;
            }
        }
    }

    fn receive_fdi(&mut self, p: &Ports, now: u64) {
        while let Ok(Some(f)) = p.fdi.receive() {
            let f = *f;
            let active = self.children.fdi.as_ref().map(|a| a.instance);
            let cand = self.children.candidate.as_ref().map(|c| c.instance);
            let is_candidate = if Some(f.header.instance) == active {
                false
            } else if Some(f.header.instance) == cand {
                true
            } else {
                continue;
            };
            if let Err(e) = validate::fdi(&f) {
                self.m.rejected += 1;
                if is_candidate {
                    self.fail_swap(&format!("the candidate published an invalid sample: {e}"));
                }
                continue;
            }
            if is_candidate {
                if !self.candidate_sample(&f) {
                    continue;
                }
            } else {
                self.heard_from(Role::Fdi);
                FdiSeen::answered(
                    &mut self.ticks.active_fdi_seen,
                    f.header.instance,
                    f.header.tick,
                );
            }
            if let Some(slot) = self.ticks.slot_of(f.header.tick) {
                if is_candidate {
                    slot.fdi.candidate = Some(f);
                } else {
                    slot.fdi.active = Some(f);
                    slot.seen.fdi_ns = now;
                }
            }
        }
    }

    fn active_fdi_alive(&self) -> bool {
        self.children
            .fdi
            .as_ref()
            .is_some_and(|f| f.proc.exit.is_none())
    }

    /// Finalizes every tick that is ready, in order.
    pub(super) fn finalize(&mut self, p: &Ports, overdue_ns: u64) -> anyhow::Result<()> {
        let now = monotonic_ns();
        while self.ticks.next < self.total {
            let next = self.ticks.next;
            let slot = self.ticks.ring[next as usize % RING];
            let Some(state) = slot.state.filter(|_| slot.tick == next) else {
                // State k never arrived but later ones did: it is lost.
                if self.ticks.newest.is_some_and(|n| n >= next + 2) {
                    self.m.lost += 1;
                    self.ticks.next += 1;
                    continue;
                }
                break;
            };
            let stale = now.saturating_sub(state.wake_ns) > overdue_ns;
            if !(self.complete(next, &slot) || self.moved_on(next) || stale) {
                break;
            }
            let c0 = monotonic_ns();
            self.finalize_tick(p, next, slot, state)?;
            self.m.supervisor_compute.record_ns(monotonic_ns() - c0);
            self.ticks.next += 1;
        }
        Ok(())
    }

    /// Whether tick k has every sample it waits for.
    fn complete(&self, next: u64, slot: &Slot) -> bool {
        // In lockstep the ticks of a dead fdi's outage pass no faster than the real clock's: the
        // restart's back-off and start-up run on wall time, and at lockstep's own speed they
        // were thousands of ticks without a diagnosis (12 s of a soak), a figure of the machine.
        if let Some((since, from)) = self.watch.fdi_down {
            let due = Duration::from_secs_f64(next.saturating_sub(from) as f64 * DT);
            if self.clock == Clock::Lockstep && since.elapsed() < due {
                return false;
            }
        }
        let need_active = self.fdi_enabled() && self.active_fdi_alive();
        let need_cand = self.clock == Clock::Lockstep
            && self.swap.as_ref().is_some_and(|s| next >= s.start_tick)
            && self.children.candidate.is_some();
        slot.torque.is_some()
            && (!need_active || slot.fdi.active.is_some())
            && (!need_cand || slot.fdi.candidate.is_some())
    }

    /// Whether the plant is far enough past tick k to finalize it without its missing samples.
    fn moved_on(&self, next: u64) -> bool {
        match self.clock {
            // A late fdi on a loaded machine still counts up to MOVED_ON_TICKS ticks later.
            Clock::Realtime => self
                .ticks
                .newest
                .is_some_and(|n| n >= next + MOVED_ON_TICKS),
            Clock::Lockstep => self.ticks.newest.is_some_and(|n| n > next),
        }
    }

    fn finalize_tick(
        &mut self,
        p: &Ports,
        next: u64,
        slot: Slot,
        state: StateSample,
    ) -> anyhow::Result<()> {
        if self.fdi_enabled() && slot.fdi.active.is_none() {
            self.fdi_missing(next);
        }
        let fdi = slot.fdi.active;
        let gains = self.ftc.on_tick(&state, slot.torque.as_ref(), fdi.as_ref());
        self.guard_events(p, &state)?;
        let faults = &p.faults;
        let mcap = &mut self.mcap;
        let mut mcap_err = None;
        self.ftc.due_faults(state.t + DT, |mut c| {
            if let Ok(stamp) = bus::publish(faults, c) {
                c.header.stamp_ns = stamp;
                if let Some(Err(e)) = mcap.as_mut().map(|m| m.fault(&c)) {
                    mcap_err = Some(e);
                }
            }
        });
        if let Some(e) = mcap_err {
            return Err(e.into());
        }
        // In lockstep this wakes the plant, for which the gains are the tick's acknowledgement.
        let gains_stamp = p.gains.send(gains).map_err(anyhow::Error::msg)?;
        self.m.gains_origin[gains.seq as usize % 64] = gains.fdi_stamp_ns;
        self.measure(next, &slot, &state);
        if let (Some(f), Some(active)) = (&fdi, &self.children.fdi) {
            track_detection(
                &mut self.report.detections,
                &mut self.last_alarm,
                f,
                &active.variant,
            );
        }
        let record = TickRecord {
            state,
            torque: slot.torque.unwrap_or_default(),
            fdi,
            gains,
        };
        if slot.torque.is_some() {
            self.m.before.add(&record);
            self.m.after.add(&record);
        }
        self.rec.row(&record, slot.torque.is_some())?;
        if let Some(m) = &mut self.mcap {
            // As published: the CSV has no gains stamp, the MCAP's log time is it.
            let mut published = record;
            published.gains.header.stamp_ns = gains_stamp;
            m.tick(&published, slot.torque.is_some(), slot.seen)?;
            for r in &self.report.restarts[self.restarts_recorded..] {
                let e = report::channels::Event {
                    tick: r.tick,
                    t: state.t,
                    kind: report::channels::EventKind::Restart,
                    detail: format!("{}: {}", r.process, r.reason),
                    ..Default::default()
                };
                m.event_at(&e, state.header.stamp_ns)?;
            }
            self.restarts_recorded = self.report.restarts.len();
        }
        self.m.last_misses = self.m.misses_base + state.deadline_misses;

        self.swap_progress(p, next)?;
        self.scheduled_swaps(p, state.t);
        self.inject_process_faults(state.t);
        Ok(())
    }

    /// The safety monitor's decisions of this tick: on `NS/guard` for the live view, into the
    /// report, and as events into the recording. Publishing copies the decision into a slot
    /// loaned in the slack and wakes no one; the report and the recording are rare work (a few
    /// decisions per fault), so the report's vector may grow here.
    fn guard_events(&mut self, p: &Ports, state: &StateSample) -> anyhow::Result<()> {
        let (report, mcap) = (&mut self.report, &mut self.mcap);
        let (decided, unpublished) = (&mut self.guard_decided, &mut self.guard_unpublished);
        let mut err = None;
        self.ftc.drain_guard_events(|e| {
            // Numbered whether or not it goes out: a subscriber sees a failed one as a gap.
            *decided += 1;
            if p.guard
                .publish(e.to_sample(state.header.stamp_ns, *decided))
                .is_err()
            {
                *unpublished += 1;
            }
            let verdict = e.verdict.name().to_string();
            let rec = report::metrics::GuardRecord {
                tick: e.tick,
                t: e.t,
                joint: e.joint as u32,
                verdict,
                reason: e.reason.code().into(),
                detail: e.reason.text(),
                value: e.value,
            };
            if let Some(m) = mcap.as_mut() {
                let ev = report::channels::Event {
                    tick: e.tick,
                    t: e.t,
                    kind: report::channels::EventKind::Guard,
                    joint: e.joint as u64,
                    value: e.value,
                    detail: e.detail(),
                };
                if let Err(x) = m.event_at(&ev, state.header.stamp_ns) {
                    err = Some(x);
                }
            }
            report.guard_events.push(rec);
        });
        match err {
            Some(e) => Err(e.into()),
            None => Ok(()),
        }
    }

    /// The selected fdi gave nothing for tick k.
    fn fdi_missing(&mut self, next: u64) {
        self.m.fdi_missing += 1;
        // Lost only if the selected fdi answered an earlier and a later tick: it answers in
        // order, so this one was sent and never arrived. A hung or dead fdi's silence, and the
        // ticks before a restarted one's first answer (its first state is the newest, from the
        // service's history), are counted in fdi_missing_ticks, not here.
        let active = self.children.fdi.as_ref().map(|f| f.instance);
        if FdiSeen::lost(self.ticks.active_fdi_seen, active, next) {
            self.m.lost += 1;
        }
        if let Some(sw) = &mut self.swap {
            sw.gap_ticks += 1;
        }
    }

    /// Latencies, compute times and fault edges of tick k.
    fn measure(&mut self, next: u64, slot: &Slot, state: &StateSample) {
        let m = &mut self.m;
        let side = m.swap_windows.side(next, self.swap.is_some());
        if self.clock == Clock::Realtime {
            let j = state.wake_ns.saturating_sub(state.deadline_ns);
            m.jitter.record_ns(j);
            if let Some(i) = side {
                m.swap_windows.jitter[i].record_ns(j);
            }
        }
        if state.rtt_prev_ns > 0 {
            m.state_to_torque.record_ns(state.rtt_prev_ns);
            if let Some(i) = side {
                m.swap_windows.state_to_torque[i].record_ns(state.rtt_prev_ns);
            }
        }
        if next > 0 {
            m.compute.plant.record_ns(state.compute_ns);
        }
        if let Some(t) = &slot.torque {
            m.compute.controller.record_ns(t.compute_ns);
            if t.gains_seq > m.seen_gains_seq {
                let origin = m.gains_origin[t.gains_seq as usize % 64];
                if origin > 0 {
                    m.fdi_to_gains
                        .record_ns(t.header.stamp_ns.saturating_sub(origin));
                }
                if let Some((fault_deadline, seq0)) = m.fault_pending {
                    if t.gains_seq > seq0 {
                        self.report.latency_us.fault_to_gains_ms =
                            Some(t.header.stamp_ns.saturating_sub(fault_deadline) as f64 / 1e6);
                        m.fault_pending = None;
                    }
                }
                m.seen_gains_seq = t.gains_seq;
            }
        }
        if let Some(f) = &slot.fdi.active {
            m.state_to_fdi
                .record_ns(f.header.stamp_ns.saturating_sub(state.header.stamp_ns));
            m.compute.fdi.record_ns(f.compute_ns);
        }
        for j in 0..2 {
            if state.fault_alpha[j] != m.prev_alpha[j] {
                self.report.faults.push(FaultRecord {
                    tick: next,
                    joint: j as u32 + 1,
                    alpha: state.fault_alpha[j],
                });
                if state.fault_alpha[j] > 0.0 && m.fault_pending.is_none() {
                    m.fault_pending = Some((state.deadline_ns, m.seen_gains_seq));
                }
            }
        }
        m.prev_alpha = state.fault_alpha;
    }
}

pub(crate) fn track_detection(
    dets: &mut Vec<Detection>,
    last_alarm: &mut bool,
    f: &FdiSample,
    fdi: &str,
) {
    let alarm = f.alarm == 1;
    if alarm && !*last_alarm {
        dets.push(Detection {
            tick: if f.detection_tick == NO_TICK {
                f.header.tick
            } else {
                f.detection_tick
            },
            joint: 0,
            alpha_hat: 0.0,
            isolation_tick: None,
            fdi: fdi.to_string(),
        });
    }
    if alarm && f.isolated_joint != 0 {
        if let Some(d) = dets.last_mut().filter(|d| d.isolation_tick.is_none()) {
            d.joint = f.isolated_joint;
            d.alpha_hat = f.alpha_hat[f.isolated_joint as usize - 1];
            d.isolation_tick = Some(f.header.tick);
        }
    }
    *last_alarm = alarm;
}

#[cfg(test)]
mod fdi_seen_tests {
    use super::FdiSeen;

    #[test]
    fn a_gap_inside_an_instances_answers_is_lost_one_before_its_first_is_not() {
        let mut seen = None;
        for k in [100, 101, 103] {
            FdiSeen::answered(&mut seen, 7, k);
        }
        assert!(FdiSeen::lost(seen, Some(7), 102));
        assert!(
            !FdiSeen::lost(seen, Some(7), 104),
            "not answered yet: not lost"
        );
        assert!(
            !FdiSeen::lost(seen, Some(8), 102),
            "another instance is selected"
        );
        // A restarted instance answers first the newest state: the ticks of the outage before
        // it were never sent to it.
        FdiSeen::answered(&mut seen, 9, 140);
        FdiSeen::answered(&mut seen, 9, 141);
        assert!(!FdiSeen::lost(seen, Some(9), 120));
        assert!(!FdiSeen::lost(seen, Some(9), 140));
        FdiSeen::answered(&mut seen, 9, 143);
        assert!(FdiSeen::lost(seen, Some(9), 142));
    }
}
