//! `bridge fdi-relay`: a remote diagnosis as an fdi variant. The supervisor spawns it like any
//! fdi (appending `--namespace NS --instance N` and the common options) and swaps it in and out
//! with the same warm-up and refusals; it relays the fdi outputs that come in on
//! `ftc/<robot>/<namespace>/fdi_in` into `NS/fdi` under its own instance id and wakes the
//! supervisor. When the link drops it falls silent, and the supervisor treats it as a hung fdi.

use crate::keys::{self, Channel};
use crate::mirror::{self, In};
use crate::zconfig::{self, Role, ZenohArgs};
use ipc_types::services::Inbox;
use ipc_types::FdiSample;
use node::bus::Bus;
use node::cli::CommonArgs;
use node::signals;
use std::sync::mpsc::RecvTimeoutError;
use std::time::Duration;
use zenoh::Wait;

#[derive(Debug, Clone, clap::Args)]
pub struct RelayArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Instance id the relayed samples carry (the supervisor tells instances apart by it).
    #[arg(long, default_value_t = 1)]
    pub instance: u32,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// The namespace in the key the remote fdi answers on (default: --namespace).
    #[arg(long)]
    pub key_namespace: Option<String>,
}

/// Longest wait for a sample before the loop looks at the termination flag.
const IDLE_WAKE: Duration = Duration::from_millis(200);

pub fn run(a: &RelayArgs) -> anyhow::Result<()> {
    let who = format!("fdi-relay[{}]", a.instance);
    a.common.setup(&who).map_err(anyhow::Error::msg)?;
    let robot = zconfig::robot(&a.zenoh)?;
    let key_ns = a.key_namespace.as_deref().unwrap_or(&a.common.namespace);
    ipc_types::services::validate_namespace(key_ns).map_err(anyhow::Error::msg)?;
    let key = keys::key(&robot, key_ns, Channel::FdiIn);
    let session = zconfig::open(&a.zenoh, Role::Connector)?;
    let bus = Bus::new(&a.common.namespace, &format!("fdi-relay-{}", a.instance))?;
    let mut into = In::<FdiSample>::open(
        &bus,
        Channel::FdiIn,
        &[Inbox::Supervisor],
        false,
        Some(a.instance),
    )?;
    let (subs, rx) = mirror::subscribe(&session, std::slice::from_ref(&key))?;
    eprintln!("{who}: {key} → {}/fdi", a.common.namespace);
    while !signals::termination_requested() {
        match rx.recv_timeout(IDLE_WAKE) {
            Ok((_, payload)) => {
                if let Err(e) = into.deliver(&payload)? {
                    if into.counts.refused <= 3 {
                        eprintln!("{who}: refused a sample on {key}: {e}");
                    }
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => anyhow::bail!("the zenoh subscription ended"),
        }
    }
    eprintln!(
        "{who}: {} samples relayed, {} refused",
        into.counts.passed, into.counts.refused
    );
    drop(subs);
    drop(into);
    drop(bus);
    let _ = session.close().wait();
    Ok(())
}
