//! `live`: watches a running stack and serves it over the Foxglove WebSocket protocol.
//!
//! A passive viewer: it subscribes to the stack's services over iceoryx2 like any other
//! subscriber and wakes on the supervisor's inbox like one more listener of it (as the Zenoh
//! bridge does); it wakes nobody, so the plant and the controller never wait on it. It serves the channels of `report::channels`, the
//! same topics and schemas as recording.mcap, so a Foxglove layout works on both; with
//! `--contract v3`, the n-joint stack's channels (`v3.rs`).

mod feed;
mod protocol;
mod server;
mod v3;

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
    /// Wire contract of the stack: v2 (`supervisor run`, the two-joint channels) or v3
    /// (`supervisor robot run`: /joint_states, /torque, /fdi, /gains of an n-joint arm).
    #[arg(long, value_enum, default_value_t = Contract::V2)]
    contract: Contract,
    /// v3: the arm's joint names, root to tip (their count is the n every sample must have).
    #[arg(long, value_delimiter = ',', value_name = "A,B,..")]
    joint_names: Vec<String>,
    /// v3: the stack's tick rate, Hz (every sample must have it).
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// v3: forward at most this many ticks per second, evenly stepped (every ⌈rate / HZ⌉-th
    /// tick): JSON at 1 kHz costs the view more than a plot can show (docs/PERFORMANCE.md).
    #[arg(long, value_name = "HZ", default_value_t = 100.0)]
    max_rate: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Contract {
    V2,
    V3,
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
    let arm = match a.contract {
        Contract::V2 => None,
        Contract::V3 => {
            let n = a.joint_names.len();
            if !(1..=ipc_types::samples_v3::MAX_JOINTS).contains(&n) {
                anyhow::bail!("--contract v3 needs --joint-names with 1 to 8 names, got {n}");
            }
            let rate_hz = a
                .rate
                .filter(|r| r.is_finite() && *r > 0.0)
                .ok_or_else(|| anyhow::anyhow!("--contract v3 needs --rate HZ > 0"))?;
            if !(a.max_rate.is_finite() && a.max_rate > 0.0) {
                anyhow::bail!("--max-rate {} must be > 0", a.max_rate);
            }
            Some(v3::Arm {
                names: a.joint_names.clone(),
                rate_hz,
                every: v3::step_for(rate_hz, a.max_rate),
            })
        }
    };
    let listener = TcpListener::bind(&a.addr)
        .map_err(|e| anyhow::anyhow!("cannot listen on {}: {e}", a.addr))?;
    let hub = server::Hub::default();
    let stop = Arc::new(AtomicBool::new(false));
    let name = format!("ftc live view ({})", a.namespace);
    let channels = match arm {
        None => protocol::channels(),
        Some(_) => v3::channels(),
    };
    let acceptor = {
        let (hub, stop) = (hub.clone(), stop.clone());
        std::thread::Builder::new()
            .name("live-accept".into())
            .spawn(move || server::serve(listener, hub, name, channels, stop))?
    };
    eprintln!(
        "live: serving namespace '{}' on ws://{} (foxglove.websocket.v1)",
        a.namespace, a.addr
    );
    let max_wait = std::time::Duration::from_millis(a.poll_ms);
    let counts = v3::Counts::default();
    let cpu0 = node::procstat::sample(std::process::id());
    let result = match &arm {
        None => feed::run(&a.namespace, &hub, thresholds, max_wait),
        Some(arm) => {
            eprintln!(
                "live: contract v3, {} joints at {} Hz, forwarding every tick k with k % {} == 0 ({} Hz)",
                arm.names.len(),
                arm.rate_hz,
                arm.every,
                arm.rate_hz / arm.every as f64
            );
            v3::run(&a.namespace, &hub, arm, &counts, max_wait)
        }
    };
    stop.store(true, Ordering::Relaxed);
    let _ = acceptor.join();
    eprintln!(
        "live: stopped; {} frames dropped for slow clients",
        hub.dropped.load(Ordering::Relaxed)
    );
    if arm.is_some() {
        eprintln!(
            "live: {} messages forwarded, {} samples refused",
            counts.forwarded.load(Ordering::Relaxed),
            counts.refused.load(Ordering::Relaxed)
        );
    }
    // The view's own cost, every thread (the feed and the clients'), for docs/PERFORMANCE.md.
    if let (Some(a0), Some(a1)) = (cpu0, node::procstat::sample(std::process::id())) {
        eprintln!(
            "live: CPU {:.2} % of a core over {:.1} s",
            node::procstat::cpu_pct(&a0, &a1),
            a1.at.duration_since(a0.at).as_secs_f64()
        );
    }
    result
}

node::no_clashing_arguments!(Args);
