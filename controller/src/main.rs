//! `controller`: the CT-PID of eq. (3) as a stack process. Normally spawned by the supervisor.

use anyhow::Context;
use clap::Parser;
use controller::process::{self, ControllerProcessConfig};
use controller::{Gains, Trajectory};
use node::cli::CommonArgs;

mod robot_cmd;

#[derive(Debug, Parser)]
#[command(
    name = "controller",
    about = "Computed-torque PID of eq. (3) as an event-driven iceoryx2 process",
    args_conflicts_with_subcommands = true
)]
struct Args {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    #[command(flatten)]
    common: CommonArgs,
    /// Reference: shape:amp:omega[:phase] for joint 1, then joint 2 (default: eq. 10).
    #[arg(long, default_value = "cos:0.8:0.5:0,sin:0.8:0.5:0")]
    trajectory: String,
    /// Gain preset: damped (Kp 100, Kv 20, Ki 500) or paper-literal (Kp 20, Kv 100, Ki 500).
    #[arg(long, default_value = "damped")]
    gains: String,
    /// Override Kp per joint (1/s²), e.g. 100,100.
    #[arg(long, value_parser = node::cli::parse_nonneg_pair)]
    kp: Option<[f64; 2]>,
    /// Override Ki per joint (1/s³).
    #[arg(long, value_parser = node::cli::parse_nonneg_pair)]
    ki: Option<[f64; 2]>,
    /// Override Kv per joint (1/s).
    #[arg(long, value_parser = node::cli::parse_nonneg_pair)]
    kv: Option<[f64; 2]>,
}

#[derive(Debug, clap::Subcommand)]
enum Cmd {
    /// Any URDF arm's computed-torque PID at the run's rate (wire contract v3).
    Robot(Box<robot_cmd::RobotArgs>),
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    if let Some(Cmd::Robot(r)) = &a.cmd {
        return robot_cmd::run(r);
    }
    a.common.setup("controller").map_err(anyhow::Error::msg)?;
    let trajectory = Trajectory::parse(&a.trajectory).map_err(anyhow::Error::msg)?;
    let mut gains = Gains::preset(&a.gains).ok_or_else(|| {
        anyhow::anyhow!("unknown gain preset '{}' (damped, paper-literal)", a.gains)
    })?;
    if let Some(kp) = a.kp {
        gains.kp = kp;
    }
    if let Some(ki) = a.ki {
        gains.ki = ki;
    }
    if let Some(kv) = a.kv {
        gains.kv = kv;
    }
    let cfg = ControllerProcessConfig {
        namespace: a.common.namespace.clone(),
        wake: a.common.wake,
        trajectory,
        gains,
    };
    let stats = process::run(&cfg).context("controller failed")?;
    eprintln!(
        "controller: {} ticks, {} rejected samples, {} skipped stale states",
        stats.ticks, stats.rejected, stats.skipped
    );
    Ok(())
}

node::no_clashing_arguments!(Args);
