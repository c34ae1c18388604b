//! `bridge serve`: the stack's side. Mirrors the chosen services of a namespace out to
//! `ftc/<robot>/<namespace>/…` as a passive subscriber.

use crate::keys::{self, Channel};
use crate::mirror;
use crate::zconfig::{self, Role, ZenohArgs};
use ipc_types::services::Inbox;
use node::bus::Bus;
use node::signals;
use zenoh::Wait;

#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    /// The stack's iceoryx2 namespace.
    #[arg(long, default_value = ipc_types::services::DEFAULT_NAMESPACE)]
    pub namespace: String,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Services to mirror out, comma-separated: state, torque, fdi, gains, events.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "state,torque,fdi,gains,events",
        value_parser = Channel::parse
    )]
    pub services: Vec<Channel>,
}

pub fn run(a: &ServeArgs) -> anyhow::Result<()> {
    ipc_types::services::validate_namespace(&a.namespace).map_err(anyhow::Error::msg)?;
    if a.services.contains(&Channel::FdiIn) {
        anyhow::bail!(
            "fdi_in is the way in, not a service to mirror out: a remote fdi reaches the stack \
             through `bridge fdi-relay`, the fdi variant the supervisor swaps in"
        );
    }
    signals::install_termination_handler();
    let robot = zconfig::robot(&a.zenoh)?;
    let session = zconfig::open(&a.zenoh, Role::Listener)?;
    let bus = Bus::new(&a.namespace, "bridge")?;
    let mut outs = a
        .services
        .iter()
        .map(|&c| mirror::out(&bus, &session, c, keys::key(&robot, &a.namespace, c)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let (listen, connect) = zconfig::endpoints(&a.zenoh, Role::Listener);
    eprintln!(
        "bridge: {} → {}/{robot}/{}/{{{}}} (listen {listen:?}, connect {connect:?})",
        a.namespace,
        keys::ROOT,
        a.namespace,
        a.services
            .iter()
            .map(|c| c.name())
            .collect::<Vec<_>>()
            .join(",")
    );
    // The supervisor's inbox: the plant rings it once torque k is in (state k and torque k are
    // both there) and every fdi rings it with its output.
    let counts = mirror::run_out(&bus, Inbox::Supervisor, &mut outs, &|| {
        signals::termination_requested()
    })?;
    eprintln!("bridge: {} samples mirrored out", counts.passed);
    drop(outs);
    drop(bus);
    let _ = session.close().wait();
    Ok(())
}
