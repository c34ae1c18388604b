//! The iceoryx2 side: subscribes to the stack's services, encodes each sample with
//! `report::channels` and hands it to the hub. Log time is the sample's CLOCK_MONOTONIC stamp
//! mapped to wall time once at start, as in recording.mcap.

use crate::server::Hub;
use ftc::guard_log::GuardEvent;
use ipc_types::services::{Inbox, Topic};
use ipc_types::{
    FaultCommand, FdiSample, GainsSample, GuardEventSample, StateSample, TorqueSample,
};
use node::bus::{self, Bus};
use report::channels::{self, Bands, EventTracker};
use std::time::Duration;

/// Channel ids, in the order of `report::channels::all()` (ids start at 1).
const STATE: u32 = 1;
const TORQUE: u32 = 2;
const FDI: u32 = 3;
const GAINS: u32 = 4;
const FAULTS: u32 = 5;
const TIMING: u32 = 6;
const BANDS: u32 = 7;
const EVENTS: u32 = 8;

/// Ticks without output after which the fdi instance followed for events is taken as retired.
const FDI_SILENT_TICKS: u64 = 5;

/// Wakes on the supervisor's inbox, which the plant rings once torque k is in (state k and
/// torque k are then both published), as the Zenoh bridge does: one more listener of an event
/// the stack sends anyway, so the view costs the stack nothing and takes no look at an empty
/// subscription. `max_wait` bounds the sleep when no ring comes (a stack that stopped, or the
/// gains and fault commands, which ring no one the view listens to).
pub fn run(
    namespace: &str,
    hub: &Hub,
    thresholds: Option<fdi::detect::Thresholds>,
    max_wait: Duration,
) -> anyhow::Result<()> {
    let bus = Bus::new(namespace, "live")?;
    let wake = bus.listener(Inbox::Supervisor)?;
    let state = bus.subscriber::<StateSample>(Topic::State)?;
    let torque = bus.subscriber::<TorqueSample>(Topic::Torque)?;
    let fdi = bus.subscriber::<FdiSample>(Topic::Fdi)?;
    let gains = bus.subscriber::<GainsSample>(Topic::Gains)?;
    let faults = bus.subscriber::<FaultCommand>(Topic::Faults)?;
    let guard = bus.subscriber::<GuardEventSample>(Topic::Guard)?;
    let mut guard_count = GuardCount::default();
    let wall = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0);
    let offset = wall - node::time::monotonic_ns() as i64;
    let to_wall = |mono: u64| (mono as i64 + offset).max(0) as u64;
    let mut buf = Vec::with_capacity(2048);
    let mut tracker = EventTracker::default();
    // The fdi instance followed for detection and isolation events, and its newest tick.
    let mut followed: Option<(u32, u64)> = None;
    let mut last_tick = 0u64;
    let mut events = vec![];
    while !node::signals::termination_requested() {
        bus::wait(&wake, max_wait).map_err(anyhow::Error::msg)?;
        while let Ok(Some(s)) = state.receive() {
            let s = *s;
            let at = to_wall(s.header.stamp_ns);
            channels::STATE.encode(&s, &mut buf);
            hub.publish(STATE, at, &buf);
            channels::TIMING.encode(&s, &mut buf);
            hub.publish(TIMING, at, &buf);
            if thresholds.is_some() && s.header.tick.checked_rem(channels::BANDS_EVERY) == Some(0) {
                let b = Bands {
                    tick: s.header.tick,
                    thr: thresholds,
                };
                channels::BANDS.encode(&b, &mut buf);
                hub.publish(BANDS, at, &buf);
            }
            tracker.state(&s, |e| events.push((e, at)));
            last_tick = s.header.tick;
        }
        while let Ok(Some(t)) = torque.receive() {
            channels::TORQUE.encode(&t, &mut buf);
            hub.publish(TORQUE, to_wall(t.header.stamp_ns), &buf);
        }
        while let Ok(Some(f)) = fdi.receive() {
            let f = *f;
            let at = to_wall(f.header.stamp_ns);
            channels::FDI.encode(&f, &mut buf);
            hub.publish(FDI, at, &buf);
            let follow = match followed {
                None => true,
                Some((i, _)) if i == f.header.instance => true,
                Some((_, k)) => last_tick > k + FDI_SILENT_TICKS,
            };
            if follow {
                followed = Some((f.header.instance, f.header.tick));
                let t = f.header.tick as f64 * ipc_types::DT;
                tracker.fdi(&f, t, |e| events.push((e, at)));
            }
        }
        while let Ok(Some(g)) = gains.receive() {
            channels::GAINS.encode(&g, &mut buf);
            hub.publish(GAINS, to_wall(g.header.stamp_ns), &buf);
        }
        while let Ok(Some(c)) = faults.receive() {
            channels::FAULTS.encode(&c, &mut buf);
            hub.publish(FAULTS, to_wall(c.header.stamp_ns), &buf);
        }
        // The safety monitor's decisions, at their tick's state's time as in recording.mcap.
        while let Ok(Some(g)) = guard.receive() {
            if let Some(e) = guard_count.take(&g) {
                events.push((e, to_wall(g.state_stamp_ns)));
            }
        }
        for (e, at) in events.drain(..) {
            channels::EVENTS.encode(&e, &mut buf);
            hub.publish(EVENTS, at, &buf);
        }
    }
    eprintln!(
        "live: {} safety monitor decisions forwarded, {} refused, {} lost",
        guard_count.forwarded, guard_count.refused, guard_count.lost
    );
    Ok(())
}

/// The safety monitor's decisions the view took in (`NS/guard`).
#[derive(Debug, Default)]
struct GuardCount {
    forwarded: u64,
    /// Refused by the validation (`ipc_types::validate::guard_event`).
    refused: u64,
    /// Missing from the sequence between two received decisions.
    lost: u64,
    last_seq: u64,
}

impl GuardCount {
    /// The `/events` message of a decision, the same as recording.mcap's; None for a sample
    /// that fails validation.
    fn take(&mut self, g: &GuardEventSample) -> Option<channels::Event> {
        let Ok(e) = GuardEvent::from_sample(g) else {
            self.refused += 1;
            return None;
        };
        if self.last_seq > 0 && g.seq > self.last_seq {
            self.lost += g.seq - self.last_seq - 1;
        }
        self.last_seq = g.seq;
        self.forwarded += 1;
        Some(channels::Event {
            tick: e.tick,
            t: e.t,
            kind: channels::EventKind::Guard,
            joint: e.joint as u64,
            value: e.value,
            detail: e.detail(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ftc::guard_log::{Reason, Verdict};

    /// A decision reaches /events as the recording writes it (supervisor/src/run/finalize.rs):
    /// kind guard, the joint, the figure, `VERDICT: why`; a sample that fails validation is
    /// refused and counted, a gap in the sequence is counted as lost.
    #[test]
    fn a_decision_becomes_the_recordings_guard_event_and_a_bad_one_is_refused() {
        let e = GuardEvent {
            tick: 771,
            t: 7.71,
            joint: 1,
            verdict: Verdict::Allowed,
            reason: Reason::Plausible,
            value: 0.4855633356091924,
        };
        let mut c = GuardCount::default();
        let ev = c.take(&e.to_sample(42, 1)).expect("a valid decision");
        assert_eq!(
            ev,
            channels::Event {
                tick: 771,
                t: 7.71,
                kind: channels::EventKind::Guard,
                joint: 1,
                value: 0.4855633356091924,
                detail: "allowed: the supervisor's residual shows the deficit".into(),
            }
        );
        let mut buf = vec![];
        channels::EVENTS.encode(&ev, &mut buf);
        let json: serde_json::Value = serde_json::from_slice(&buf).unwrap();
        assert_eq!(json["kind"], "guard");
        assert_eq!(json["joint"], 1);
        let bad = GuardEventSample {
            joint: 3,
            ..e.to_sample(42, 2)
        };
        assert_eq!(c.take(&bad), None);
        assert!(c.take(&e.to_sample(43, 5)).is_some());
        assert_eq!((c.forwarded, c.refused, c.lost), (2, 1, 3));
    }

    /// The ids above are positions in report::channels::all(): pin them.
    #[test]
    fn channel_ids_follow_the_shared_channel_order() {
        let chs = crate::protocol::channels();
        let ids = [
            (super::STATE, "/state"),
            (super::TORQUE, "/torque"),
            (super::FDI, "/fdi"),
            (super::GAINS, "/gains"),
            (super::FAULTS, "/faults"),
            (super::TIMING, "/timing"),
            (super::BANDS, "/bands"),
            (super::EVENTS, "/events"),
        ];
        assert_eq!(chs.len(), ids.len());
        for (id, topic) in ids {
            assert_eq!(chs[id as usize - 1].topic, topic);
            assert_eq!(chs[id as usize - 1].id, id);
        }
    }
}
