//! The two directions of a bridge: iceoryx2 samples out to Zenoh keys, Zenoh payloads in to
//! iceoryx2 services.
//!
//! Neither is in the stack's tick: out, the bridge is one more subscriber of services whose
//! publishers never wait for a subscriber (safe overflow); in, it is one more publisher of a
//! service the stack's receivers already drain.

use crate::keys::Channel;
use crate::wire::{self, Wire};
use ipc_types::services::Inbox;
use ipc_types::validate_v3::{self, SampleErrorV3};
use ipc_types::{
    FaultCommand, FdiSample, FdiSampleV3, GainsSample, GainsSampleV3, StateSample, StateSampleV3,
    TorqueSample, TorqueSampleV3,
};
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

impl std::ops::AddAssign for Counts {
    fn add_assign(&mut self, o: Counts) {
        self.passed += o.passed;
        self.refused += o.refused;
    }
}

/// One iceoryx2 subscriber and the Zenoh publisher its samples go to.
pub trait Out {
    /// Sends every sample waiting on the subscriber that passes its check; returns how many
    /// went out and how many were refused.
    fn drain(&mut self) -> anyhow::Result<Counts>;
    fn channel(&self) -> Channel;
}

/// What every v3 sample must be to leave the bridge: the arm's joint count and the run's rate,
/// checked with `ipc_types::validate_v3` as the stack's own receivers check them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Expect {
    pub joints: usize,
    pub rate_hz: f64,
}

/// The check a sample passes before it is forwarded (None: forwarded as it is, v2).
type Check<T> = Option<(fn(&T, Expect) -> Result<(), SampleErrorV3>, Expect)>;

struct OutOf<T: Debug + Wire + iceoryx2::prelude::ZeroCopySend + 'static> {
    channel: Channel,
    sub: bus::Sub<T>,
    publisher: zenoh::pubsub::Publisher<'static>,
    check: Check<T>,
    refused: u64,
}

impl<T: Debug + Wire + iceoryx2::prelude::ZeroCopySend + 'static> Out for OutOf<T> {
    fn drain(&mut self) -> anyhow::Result<Counts> {
        let mut n = Counts::default();
        while let Ok(Some(s)) = self.sub.receive() {
            if let Some((check, expect)) = self.check {
                if let Err(e) = check(&s, expect) {
                    if self.refused == 0 {
                        eprintln!(
                            "bridge: refused a {} sample (counted, not forwarded): {e}",
                            self.channel.name()
                        );
                    }
                    self.refused += 1;
                    n.refused += 1;
                    continue;
                }
            }
            // put copies the 80–424 bytes; a congested link drops (the default congestion
            // control of a put), never blocks.
            self.publisher
                .put(wire::to_bytes::<T>(&s))
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh put on {}: {e}", self.publisher.key_expr()))?;
            n.passed += 1;
        }
        Ok(n)
    }

    fn channel(&self) -> Channel {
        self.channel
    }
}

fn boxed<T: Debug + Wire + bus::Sample + iceoryx2::prelude::ZeroCopySend + 'static>(
    bus: &Bus,
    channel: Channel,
    publisher: zenoh::pubsub::Publisher<'static>,
    check: Check<T>,
) -> anyhow::Result<Box<dyn Out>> {
    Ok(Box::new(OutOf::<T> {
        channel,
        sub: bus.subscriber(channel.topic())?,
        publisher,
        check,
        refused: 0,
    }))
}

fn publisher(
    session: &zenoh::Session,
    key: String,
) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    session
        .declare_publisher(key.clone())
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot declare the zenoh publisher {key}: {e}"))
}

/// Opens the subscriber of `channel` on the bus and its Zenoh publisher on `key` (wire
/// contract v2: the paper's two-joint stack).
pub fn out(
    bus: &Bus,
    session: &zenoh::Session,
    channel: Channel,
    key: String,
) -> anyhow::Result<Box<dyn Out>> {
    let p = publisher(session, key)?;
    match channel {
        Channel::State => boxed::<StateSample>(bus, channel, p, None),
        Channel::Torque => boxed::<TorqueSample>(bus, channel, p, None),
        Channel::Fdi | Channel::FdiIn => boxed::<FdiSample>(bus, channel, p, None),
        Channel::Gains => boxed::<GainsSample>(bus, channel, p, None),
        Channel::Events => boxed::<FaultCommand>(bus, channel, p, None),
    }
}

/// As [`out`] for the n-joint stack (wire contract v3): every sample is checked against
/// `expect` before it leaves; one that fails is counted and dropped.
pub fn out_v3(
    bus: &Bus,
    session: &zenoh::Session,
    channel: Channel,
    key: String,
    expect: Expect,
) -> anyhow::Result<Box<dyn Out>> {
    match channel {
        Channel::State => {
            let check: fn(&StateSampleV3, Expect) -> _ =
                |s, e| validate_v3::state(s, e.joints, e.rate_hz);
            boxed(
                bus,
                channel,
                publisher(session, key)?,
                Some((check, expect)),
            )
        }
        Channel::Torque => {
            let check: fn(&TorqueSampleV3, Expect) -> _ = |s, e| validate_v3::torque(s, e.joints);
            boxed(
                bus,
                channel,
                publisher(session, key)?,
                Some((check, expect)),
            )
        }
        Channel::Fdi => {
            let check: fn(&FdiSampleV3, Expect) -> _ = |s, e| validate_v3::fdi(s, e.joints);
            boxed(
                bus,
                channel,
                publisher(session, key)?,
                Some((check, expect)),
            )
        }
        Channel::Gains => {
            let check: fn(&GainsSampleV3, Expect) -> _ = |s, e| validate_v3::gains(s, e.joints);
            boxed(
                bus,
                channel,
                publisher(session, key)?,
                Some((check, expect)),
            )
        }
        Channel::Events | Channel::FdiIn => anyhow::bail!(
            "the n-joint stack (wire contract v3) has no '{}' service to mirror: its channels \
             are state, torque, fdi and gains",
            channel.name()
        ),
    }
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
            counts += o.drain()?;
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
