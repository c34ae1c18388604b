//! The two directions of a bridge: iceoryx2 samples out to Zenoh keys, Zenoh payloads in to
//! iceoryx2 services.
//!
//! Neither is in the stack's tick: out, the bridge is one more subscriber of services whose
//! publishers never wait for a subscriber (safe overflow); in, it is one more publisher of a
//! service the stack's receivers already drain.

use crate::keys::Channel;
use crate::wire::{self, Wire};
use ipc_types::services::Inbox;
use ipc_types::{FaultCommand, FdiSample, GainsSample, StateSample, TorqueSample};
use node::bus::{self, Bus, Stamped};
use std::fmt::Debug;
use std::sync::mpsc;
use std::time::Duration;
use zenoh::Wait;

/// Samples sent and dropped by one direction.
#[derive(Debug, Default, Clone, Copy)]
pub struct Counts {
    pub passed: u64,
    pub refused: u64,
}

/// One iceoryx2 subscriber and the Zenoh publisher its samples go to.
pub trait Out {
    /// Sends every sample waiting on the subscriber; returns how many.
    fn drain(&mut self) -> anyhow::Result<u64>;
    fn channel(&self) -> Channel;
}

struct OutOf<T: Debug + Wire + iceoryx2::prelude::ZeroCopySend + 'static> {
    channel: Channel,
    sub: bus::Sub<T>,
    publisher: zenoh::pubsub::Publisher<'static>,
}

impl<T: Debug + Wire + iceoryx2::prelude::ZeroCopySend + 'static> Out for OutOf<T> {
    fn drain(&mut self) -> anyhow::Result<u64> {
        let mut n = 0;
        while let Ok(Some(s)) = self.sub.receive() {
            // put copies the 80–200 bytes; a congested link drops (the default congestion
            // control of a put), never blocks.
            self.publisher
                .put(wire::to_bytes::<T>(&s))
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh put on {}: {e}", self.publisher.key_expr()))?;
            n += 1;
        }
        Ok(n)
    }

    fn channel(&self) -> Channel {
        self.channel
    }
}

/// Opens the subscriber of `channel` on the bus and its Zenoh publisher on `key`.
pub fn out(
    bus: &Bus,
    session: &zenoh::Session,
    channel: Channel,
    key: String,
) -> anyhow::Result<Box<dyn Out>> {
    let publisher = session
        .declare_publisher(key.clone())
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot declare the zenoh publisher {key}: {e}"))?;
    let topic = channel.topic();
    Ok(match channel {
        Channel::State => Box::new(OutOf::<StateSample> {
            channel,
            sub: bus.subscriber(topic)?,
            publisher,
        }),
        Channel::Torque => Box::new(OutOf::<TorqueSample> {
            channel,
            sub: bus.subscriber(topic)?,
            publisher,
        }),
        Channel::Fdi | Channel::FdiIn => Box::new(OutOf::<FdiSample> {
            channel,
            sub: bus.subscriber(topic)?,
            publisher,
        }),
        Channel::Gains => Box::new(OutOf::<GainsSample> {
            channel,
            sub: bus.subscriber(topic)?,
            publisher,
        }),
        Channel::Events => Box::new(OutOf::<FaultCommand> {
            channel,
            sub: bus.subscriber(topic)?,
            publisher,
        }),
    })
}

/// Longest sleep between two drains when no wake-up comes: gains and fault commands wake no one
/// the bridge listens to, so they go out within this.
pub const DRAIN_EVERY: Duration = Duration::from_millis(20);

/// Mirrors out until termination: wakes on `inbox` (or after [`DRAIN_EVERY`]) and drains every
/// subscriber. Torque before state, so a remote diagnosis meets torque k − 1 before state k.
pub fn run_out(
    bus: &Bus,
    inbox: Inbox,
    outs: &mut [Box<dyn Out>],
    stop: &dyn Fn() -> bool,
) -> anyhow::Result<Counts> {
    outs.sort_by_key(|o| o.channel() != Channel::Torque);
    let listener = bus.listener(inbox)?;
    let mut counts = Counts::default();
    while !stop() {
        let _ = bus::wait(&listener, DRAIN_EVERY);
        for o in outs.iter_mut() {
            counts.passed += o.drain()?;
        }
    }
    Ok(counts)
}

/// Where a payload from Zenoh goes in the stack.
pub struct In<T: Wire + Stamped + bus::Sample> {
    publisher: bus::Pub<T>,
    waker: bus::Waker,
    /// Keep the producer's stamp (a mirrored state: its stamp is what an fdi's answer refers
    /// to) or stamp on entry (a relayed fdi output: when it reached the stack).
    keep_stamp: bool,
    /// Rewrite the header's instance (the relay speaks for the instance the supervisor gave it).
    instance: Option<u32>,
    pub counts: Counts,
}

impl<T: Wire + Stamped + bus::Sample> In<T> {
    pub fn open(
        bus: &Bus,
        channel: Channel,
        wakes: &[Inbox],
        keep_stamp: bool,
        instance: Option<u32>,
    ) -> anyhow::Result<Self> {
        Ok(Self {
            publisher: bus.publisher::<T>(channel.topic())?,
            waker: bus.waker(wakes)?,
            keep_stamp,
            instance,
            counts: Counts::default(),
        })
    }

    /// Publishes one payload into the stack, or counts it refused (wrong size or version).
    pub fn deliver(&mut self, payload: &[u8]) -> anyhow::Result<Result<(), wire::WireError>> {
        let mut s = match wire::from_bytes::<T>(payload) {
            Ok(s) => s,
            Err(e) => {
                self.counts.refused += 1;
                return Ok(Err(e));
            }
        };
        if let Some(i) = self.instance {
            s.header_mut().instance = i;
        }
        if self.keep_stamp {
            publish_as_is(&self.publisher, s)?;
        } else {
            bus::publish(&self.publisher, s).map_err(anyhow::Error::msg)?;
        }
        // Published first, then woken (node::bus::Outlet's order).
        self.waker.wake();
        self.counts.passed += 1;
        Ok(Ok(()))
    }
}

/// Publishes a sample with its header untouched.
fn publish_as_is<T: Debug + Copy + iceoryx2::prelude::ZeroCopySend>(
    p: &bus::Pub<T>,
    value: T,
) -> anyhow::Result<()> {
    let sample = p
        .loan_uninit()
        .map_err(|e| anyhow::anyhow!("loan failed: {e:?}"))?;
    sample
        .write_payload(value)
        .send()
        .map_err(|e| anyhow::anyhow!("send failed: {e:?}"))?;
    Ok(())
}

/// A payload as it came off Zenoh: its key and bytes.
pub type Incoming = (String, Vec<u8>);

/// Samples waiting between Zenoh's receive thread and the bridge's loop; past this they are
/// dropped rather than block Zenoh.
const INCOMING_CAPACITY: usize = 256;

/// Subscribes to `keys`, all into one queue, so that samples keep the order they arrived in
/// across keys (torque k − 1 before state k).
pub fn subscribe(
    session: &zenoh::Session,
    keys: &[String],
) -> anyhow::Result<(Vec<zenoh::pubsub::Subscriber<()>>, mpsc::Receiver<Incoming>)> {
    let (tx, rx) = mpsc::sync_channel::<Incoming>(INCOMING_CAPACITY);
    let mut subs = vec![];
    for k in keys {
        let tx = tx.clone();
        let s = session
            .declare_subscriber(k.clone())
            .callback(move |sample| {
                let _ = tx.try_send((
                    sample.key_expr().as_str().to_string(),
                    sample.payload().to_bytes().into_owned(),
                ));
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("cannot subscribe to {k}: {e}"))?;
        subs.push(s);
    }
    Ok((subs, rx))
}
