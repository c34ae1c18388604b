//! `plant`: the simulated two-link arm as a stack process. Normally spawned by the supervisor.

use anyhow::Context;
use clap::Parser;
use node::cli::CommonArgs;
use plant::process::{self, PlantProcessConfig};
use plant::{limits, PlantConfig};
use std::sync::LazyLock;
use std::time::Duration;

mod robot_cmd;

/// The defaults of the pair options, in the form `parse_pair` reads (from `PlantConfig`, the one
/// source of the plant's defaults).
static Q0_DEFAULT: LazyLock<String> = LazyLock::new(|| pair_arg(PlantConfig::default().q0));
static QD0_DEFAULT: LazyLock<String> = LazyLock::new(|| pair_arg(PlantConfig::default().qd0));

fn pair_arg(v: [f64; 2]) -> String {
    format!("{:?},{:?}", v[0], v[1])
}

#[derive(Debug, Parser)]
#[command(
    name = "plant",
    about = "Two-link arm of eq. (6) as an iceoryx2 process that owns the 100 Hz tick",
    args_conflicts_with_subcommands = true
)]
struct Args {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    #[command(flatten)]
    common: CommonArgs,
    /// Seed of the eq. (8) uncertainty.
    #[arg(long, default_value_t = PlantConfig::default().uncertainty_seed)]
    seed: u64,
    /// Uncertainty bound (0.05 = 5 %; 0 = nominal plant).
    #[arg(long, default_value_t = PlantConfig::default().uncertainty_bound)]
    uncertainty: f64,
    /// Initial joint positions q1,q2 (rad).
    #[arg(long, default_value = Q0_DEFAULT.as_str(), value_parser = node::cli::parse_pair)]
    q0: [f64; 2],
    /// RK4 sub-steps per tick (10 = 1 kHz).
    #[arg(long, default_value_t = PlantConfig::default().substeps)]
    substeps: u32,
    /// Torque budget after the deadline (µs, realtime clock).
    #[arg(long, default_value_t = process::DEFAULT_BUDGET_US)]
    budget_us: u64,
    /// Missed ticks in a row during which the last torque is held before braking.
    #[arg(long, default_value_t = PlantConfig::default().safety.hold_ticks)]
    hold_ticks: u32,
    /// In lockstep, wait for the supervisor's acknowledgement of each tick.
    #[arg(long)]
    await_ack: bool,
    /// In lockstep, wait this long for a torque before counting a miss (ms).
    #[arg(long, default_value_t = 2000)]
    stall_timeout_ms: u64,
    /// Subscribers of the state service to wait for before the first tick.
    #[arg(long, default_value_t = 1)]
    wait_subscribers: usize,
    /// Stop after this many ticks.
    #[arg(long)]
    max_ticks: Option<u64>,
    /// Resume at this tick (with --q0 and --qd0) instead of starting at 0.
    #[arg(long)]
    start_tick: Option<u64>,
    /// Initial joint velocities (rad/s), with --start-tick.
    #[arg(long, default_value = QD0_DEFAULT.as_str(), value_parser = node::cli::parse_pair)]
    qd0: [f64; 2],
    /// Plant profile: ideal (the paper's plant) or realistic (encoders, actuator limit, ripple
    /// and noise, friction, parameter mismatch; docs/PLANT-PROFILES.md).
    #[arg(long, default_value = "ideal")]
    profile: String,
    /// Seed of the profile's random elements (encoder and actuator noise, ripple phases).
    #[arg(long, default_value_t = 1)]
    profile_seed: u64,
    /// An abrupt fault in force from the start: joint:alpha:start_time (repeatable).
    #[arg(long = "fault", value_parser = parse_fault)]
    faults: Vec<(u32, f64, f64)>,
}

#[derive(Debug, clap::Subcommand)]
enum Cmd {
    /// Any URDF arm at the run's rate (wire contract v3).
    Robot(Box<robot_cmd::RobotArgs>),
}

fn parse_fault(s: &str) -> Result<(u32, f64, f64), String> {
    let f: Vec<&str> = s.split(':').collect();
    if f.len() != 3 {
        return Err(format!("'{s}' must be joint:alpha:start_time"));
    }
    let joint = f[0]
        .parse()
        .map_err(|_| format!("joint '{}' is not 1 or 2", f[0]))?;
    let alpha = f[1]
        .parse()
        .map_err(|_| format!("alpha '{}' is not a number", f[1]))?;
    let start = f[2]
        .parse()
        .map_err(|_| format!("start time '{}' is not a number", f[2]))?;
    Ok((joint, alpha, start))
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    if let Some(Cmd::Robot(r)) = &a.cmd {
        return robot_cmd::run(r);
    }
    a.common.setup("plant").map_err(anyhow::Error::msg)?;
    limits::uncertainty(a.uncertainty).map_err(|e| anyhow::anyhow!("--uncertainty {e}"))?;
    limits::substeps(a.substeps).map_err(|e| anyhow::anyhow!("--substeps {e}"))?;
    limits::budget_us(a.budget_us).map_err(|e| anyhow::anyhow!("--budget-us {e}"))?;
    let mut profile =
        plant::PlantProfile::named(&a.profile).map_err(|e| anyhow::anyhow!("--profile: {e}"))?;
    profile.seed = a.profile_seed;
    let cfg = PlantProcessConfig {
        namespace: a.common.namespace.clone(),
        wake: a.common.wake,
        clock: a.common.clock,
        sim: PlantConfig {
            q0: a.q0,
            uncertainty_seed: a.seed,
            uncertainty_bound: a.uncertainty,
            substeps: a.substeps,
            safety: plant::safety::SafetyPolicy {
                hold_ticks: a.hold_ticks,
                ..Default::default()
            },
            profile,
            ..Default::default()
        },
        budget_ns: a.budget_us * 1000,
        await_ack: a.await_ack,
        stall_timeout: Duration::from_millis(a.stall_timeout_ms),
        wait_subscribers: a.wait_subscribers,
        max_ticks: a.max_ticks,
        resume: a.start_tick.map(|t| (t, a.q0, a.qd0)),
        faults: a.faults.clone(),
    };
    let stats = process::run(&cfg).context("plant failed")?;
    eprintln!(
        "plant: {} ticks, {} deadline misses, {} late torques, {} rejected samples, \
         {} ticks with the plant off its core > 1 ms (host stalls)",
        stats.ticks, stats.misses, stats.late_torques, stats.rejected, stats.stalls
    );
    Ok(())
}

node::no_clashing_arguments!(Args);
