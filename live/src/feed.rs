//! The iceoryx2 side: subscribes to the stack's services, encodes each sample with
//! `report::channels` and hands it to the hub. Log time is the sample's CLOCK_MONOTONIC stamp
//! mapped to wall time once at start, as in recording.mcap.

use crate::server::Hub;
use ipc_types::services::{Inbox, Topic};
use ipc_types::{FaultCommand, FdiSample, GainsSample, StateSample, TorqueSample};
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
        for (e, at) in events.drain(..) {
            channels::EVENTS.encode(&e, &mut buf);
            hub.publish(EVENTS, at, &buf);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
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
