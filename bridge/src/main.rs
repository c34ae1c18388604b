//! `bridge`: the FTC stack's iceoryx2 services over Zenoh (docs/INTERFACES.md, "Over Zenoh").

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "bridge",
    about = "Mirrors a stack's iceoryx2 services to Zenoh keys ftc/<robot>/<namespace>/… and back"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// The stack's side: mirror state, torque, fdi, gains and fault events out to Zenoh.
    Serve(bridge::serve::ServeArgs),
    /// An fdi variant: relay a remote diagnosis's outputs from fdi_in into NS/fdi.
    FdiRelay(bridge::relay::RelayArgs),
    /// Beside a remote `fdi serve`: feed it a robot's state and torque, send its outputs back.
    RemoteFdi(bridge::remote::RemoteArgs),
    /// A status line per robot seen on Zenoh.
    Monitor(bridge::monitor::MonitorArgs),
    /// Measure state publication → Zenoh receipt latency (one JSON line).
    Latency(bridge::latency::LatencyArgs),
}

fn main() {
    let r = match Cli::parse().cmd {
        Cmd::Serve(a) => bridge::serve::run(&a),
        Cmd::FdiRelay(a) => bridge::relay::run(&a),
        Cmd::RemoteFdi(a) => bridge::remote::run(&a),
        Cmd::Monitor(a) => bridge::monitor::run(&a),
        Cmd::Latency(a) => bridge::latency::run(&a),
    };
    if let Err(e) = r {
        eprintln!("bridge: error: {e:#}");
        std::process::exit(1);
    }
}

node::no_clashing_arguments!(Cli);
