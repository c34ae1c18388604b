//! `bridge remote-fdi`: the far side of a remote fdi. Feeds a robot's state and torque from
//! Zenoh into a local namespace, where an ordinary `fdi serve` diagnoses them, and sends that
//! fdi's outputs back to the robot's `fdi_in` key.

use crate::keys::{self, Channel};
use crate::mirror::{self, In};
use crate::zconfig::{self, Role, ZenohArgs};
use ipc_types::services::Inbox;
use ipc_types::{StateSample, TorqueSample};
use node::bus::Bus;
use node::signals;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::Duration;
use zenoh::Wait;

#[derive(Debug, Clone, clap::Args)]
pub struct RemoteArgs {
    /// The local iceoryx2 namespace the remote `fdi serve` runs in.
    #[arg(long, default_value = ipc_types::services::DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// The robot's stack namespace, as in its keys (default: --namespace).
    #[arg(long)]
    pub stack_namespace: Option<String>,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

const IDLE_WAKE: Duration = Duration::from_millis(200);

pub fn run(a: &RemoteArgs) -> anyhow::Result<()> {
    ipc_types::services::validate_namespace(&a.namespace).map_err(anyhow::Error::msg)?;
    let stack_ns = a.stack_namespace.clone().unwrap_or(a.namespace.clone());
    ipc_types::services::validate_namespace(&stack_ns).map_err(anyhow::Error::msg)?;
    signals::install_termination_handler();
    let robot = zconfig::robot(&a.zenoh)?;
    let session = zconfig::open(&a.zenoh, Role::Connector)?;
    let in_keys = [
        keys::key(&robot, &stack_ns, Channel::Torque),
        keys::key(&robot, &stack_ns, Channel::State),
    ];
    let (subs, rx) = mirror::subscribe(&session, &in_keys)?;
    let local = a.namespace.clone();
    // iceoryx2 ports stay on the thread that made them: one node per direction.
    let inward = std::thread::spawn(move || feed_in(&local, rx));

    let bus = Bus::new(&a.namespace, "remote-fdi-out")?;
    let out_key = keys::key(&robot, &stack_ns, Channel::FdiIn);
    eprintln!(
        "remote-fdi: {robot}/{stack_ns} state,torque → {}; {}/fdi → {out_key}",
        a.namespace, a.namespace
    );
    let mut outs = vec![mirror::out(&bus, &session, Channel::Fdi, out_key)?];
    // The local fdi rings the supervisor's inbox with each output; no supervisor runs here.
    let out = mirror::run_out(&bus, Inbox::Supervisor, &mut outs, &|| {
        signals::termination_requested()
    });
    let fed = inward
        .join()
        .map_err(|_| anyhow::anyhow!("the inward thread panicked"))?;
    drop(subs);
    drop(outs);
    drop(bus);
    let _ = session.close().wait();
    let (out, fed) = (out?, fed?);
    eprintln!(
        "remote-fdi: {} samples in ({} refused), {} fdi outputs out",
        fed.passed, fed.refused, out.passed
    );
    Ok(())
}

/// Zenoh → the local namespace, in arrival order: torque k − 1 lands before state k, and state
/// wakes the local fdi as the plant would. Stamps stay the robot's, so the fdi's answers refer
/// to the robot's state samples.
fn feed_in(ns: &str, rx: Receiver<mirror::Incoming>) -> anyhow::Result<mirror::Counts> {
    let bus = Bus::new(ns, "remote-fdi-in")?;
    let mut torque = In::<TorqueSample>::open(&bus, Channel::Torque, &[], true, None)?;
    let mut state = In::<StateSample>::open(&bus, Channel::State, &[Inbox::Fdi], true, None)?;
    while !signals::termination_requested() {
        match rx.recv_timeout(IDLE_WAKE) {
            Ok((key, payload)) => {
                let r = match keys::parse_key(&key) {
                    Some((_, _, Channel::Torque)) => torque.deliver(&payload)?,
                    Some((_, _, Channel::State)) => state.deliver(&payload)?,
                    _ => continue,
                };
                if let Err(e) = r {
                    if torque.counts.refused + state.counts.refused <= 3 {
                        eprintln!("remote-fdi: refused a sample on {key}: {e}");
                    }
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => anyhow::bail!("the zenoh subscription ended"),
        }
    }
    Ok(mirror::Counts {
        passed: torque.counts.passed + state.counts.passed,
        refused: torque.counts.refused + state.counts.refused,
    })
}
