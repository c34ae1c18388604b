//! `live`: watches a running stack and serves it over the Foxglove WebSocket protocol.
//!
//! A passive viewer: it subscribes to the stack's services over iceoryx2 like any other
//! subscriber and wakes on the supervisor's inbox like one more listener of it (as the Zenoh
//! bridge does); it wakes nobody, so the plant and the controller never wait on it. It serves the channels of `report::channels`, the
//! same topics and schemas as recording.mcap, so a Foxglove layout works on both.

mod feed;
mod protocol;
mod server;

use clap::Parser;
use std::net::TcpListener;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Debug, Parser)]
#[command(
    name = "live",
    about = "Serve a running FTC stack over the Foxglove WebSocket protocol (foxglove.websocket.v1)"
)]
struct Args {
    /// Namespace of the running stack (`supervisor run --namespace`).
    #[arg(long, default_value = ipc_types::services::DEFAULT_NAMESPACE)]
    namespace: String,
    /// Address to listen on (loopback by default: the view has no authentication).
    #[arg(long, default_value = "127.0.0.1:8765")]
    addr: String,
    /// Pin to this core (the supervisor's; never the plant's).
    #[arg(long)]
    core: Option<usize>,
    /// thresholds.json of the run, for the residual bands channel.
    #[arg(long)]
    thresholds: Option<std::path::PathBuf>,
    /// Longest wait (ms) for the stack's tick event before the view looks at its subscriptions
    /// anyway (gains and fault commands ring no one it listens to).
    #[arg(long, default_value_t = 20)]
    poll_ms: u64,
}

fn main() {
    if let Err(e) = real_main() {
        eprintln!("live: error: {e:#}");
        std::process::exit(1);
    }
}

fn real_main() -> anyhow::Result<()> {
    let a = Args::parse();
    ipc_types::services::validate_namespace(&a.namespace).map_err(anyhow::Error::msg)?;
    if !(1..=100).contains(&a.poll_ms) {
        anyhow::bail!("--poll-ms {} must be within 1..=100", a.poll_ms);
    }
    node::signals::install_termination_handler();
    node::signals::die_with_parent();
    for w in node::rt::apply(a.core, false, 0).warnings {
        eprintln!("live: warning: {w}");
    }
    let thresholds = match &a.thresholds {
        Some(p) => {
            let t = std::fs::read_to_string(p)
                .map_err(|e| anyhow::anyhow!("cannot read --thresholds {}: {e}", p.display()))?;
            Some(
                serde_json::from_str::<fdi::detect::Thresholds>(&t).map_err(|e| {
                    anyhow::anyhow!("--thresholds {} is not a thresholds file: {e}", p.display())
                })?,
            )
        }
        None => None,
    };
    let listener = TcpListener::bind(&a.addr)
        .map_err(|e| anyhow::anyhow!("cannot listen on {}: {e}", a.addr))?;
    let hub = server::Hub::default();
    let stop = Arc::new(AtomicBool::new(false));
    let name = format!("ftc live view ({})", a.namespace);
    let acceptor = {
        let (hub, stop) = (hub.clone(), stop.clone());
        std::thread::Builder::new()
            .name("live-accept".into())
            .spawn(move || server::serve(listener, hub, name, stop))?
    };
    eprintln!(
        "live: serving namespace '{}' on ws://{} (foxglove.websocket.v1)",
        a.namespace, a.addr
    );
    let result = feed::run(
        &a.namespace,
        &hub,
        thresholds,
        std::time::Duration::from_millis(a.poll_ms),
    );
    stop.store(true, Ordering::Relaxed);
    let _ = acceptor.join();
    eprintln!(
        "live: stopped; {} frames dropped for slow clients",
        hub.dropped.load(Ordering::Relaxed)
    );
    result
}
