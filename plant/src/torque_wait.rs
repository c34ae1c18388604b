//! The plant's wait for torque k, shared by the two-joint plant (wire contract v2) and the
//! n-joint plant (v3): until torque k arrives (and, in lockstep with an acknowledgement, the
//! supervisor's gains for k + 1) or the tick's budget runs out, waking the fdi and the
//! supervisor as soon as the torque is in. What a torque or an acknowledgement is, and how it is
//! checked, is the caller's: the two closures drain their subscribers.

use crate::process::TorqueBudget;
use node::bus;
use node::signals;
use node::time::monotonic_ns;
use std::time::Duration;

/// What waiting for torque k gave.
pub struct TorqueWait<T> {
    pub torque: Option<T>,
    /// Publish of state k → receipt of torque k (0: none arrived).
    pub rtt: u64,
    pub stalled: bool,
}

/// The plant's side of the wait: its inbox, and the fan-out it sends once the torque is in.
pub struct WaitPorts<'a> {
    pub inbox: &'a bus::Inboxes,
    pub fan_out: &'a bus::Waker,
    pub lockstep: bool,
    /// In lockstep, also wait for the supervisor's acknowledgement.
    pub await_ack: bool,
}

/// `drain_torques` takes every torque sample queued and returns torque k if one was among
/// them; `drain_acks` takes the gains queued and returns whether one acknowledged tick k;
/// `update_connections` connects the plant's ports to peers that joined.
pub fn await_torque<T>(
    w: &WaitPorts,
    stamp: u64,
    wake: u64,
    mut budget: TorqueBudget,
    mut drain_torques: impl FnMut() -> Option<T>,
    mut drain_acks: impl FnMut() -> bool,
    update_connections: impl Fn(),
) -> TorqueWait<T> {
    let mut torque = None;
    let mut acked = !(w.lockstep && w.await_ack);
    let mut announced = false;
    let mut rtt = 0u64;
    // When the plant expected to be running at the latest: right after its wake-up, then the
    // end of each wait it asks for.
    let mut expected = wake;
    // The first look comes after the first wait: until this process blocks, the controller on
    // its core cannot answer (equal priority), and a controller elsewhere that answered already
    // has left a notification that ends the wait at once. An empty receive here would sit in
    // the round trip.
    let mut looked = false;
    loop {
        if looked {
            if let Some(t) = drain_torques() {
                torque = Some(t);
                rtt = monotonic_ns().saturating_sub(stamp);
            }
            // The supervisor's acknowledgement of tick k is the gains it computed from it, which
            // take effect from k + 1. The start-up gains (history, tick 0, effective from 0) are
            // no acknowledgement: taking them for one let the plant run ahead at tick 0 and the
            // supervisor record tick 0 without the fdi's answer (seen on a loaded machine).
            if !acked {
                acked = drain_acks();
            }
        }
        if torque.is_some() && !announced {
            w.fan_out.wake();
            announced = true;
        }
        if torque.is_some() && acked {
            break;
        }
        let now = monotonic_ns();
        // Lockstep waits for a slow peer by design: no stall rule there.
        let out = if w.lockstep {
            now >= budget.end
        } else {
            budget.expired(expected, now)
        };
        if out || signals::termination_requested() {
            break;
        }
        // Lockstep can wait long for a slow peer: wake every 20 ms to hand the newest state
        // to subscribers that joined meanwhile (a swap candidate), which iceoryx2 only
        // does on update_connections or the next send.
        let wait = if w.lockstep {
            (budget.end - now).min(20_000_000)
        } else {
            budget.end - now
        };
        expected = now + wait;
        looked = true;
        if bus::wait(w.inbox, Duration::from_nanos(wait)).is_ok_and(|n| n == 0) && w.lockstep {
            update_connections();
        }
    }
    if !announced {
        w.fan_out.wake();
    }
    bus::drain(w.inbox);
    TorqueWait {
        torque,
        rtt,
        stalled: budget.stalled,
    }
}
