//! `controller robot`: the n-joint computed-torque PID process (wire contract v3).

use anyhow::Context;
use controller::robot_law::{RobotCtPid, RobotGains, RobotTrajectory};
use controller::robot_process::{self, RobotControllerConfig};
use node::cli::CommonArgs;
use node::robot_args::{parse_list, ModelArgs};

#[derive(Debug, clap::Args)]
pub struct RobotArgs {
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    model: ModelArgs,
    /// Tick rate (Hz), 50 to 1000.
    #[arg(long)]
    rate: f64,
    /// Home pose, one value per joint.
    #[arg(long, value_parser = parse_list, allow_hyphen_values = true)]
    home: ::std::vec::Vec<f64>,
    /// Reference per joint around home: `shape:amp:omega[:phase]` or `hold`, comma-separated.
    #[arg(long, allow_hyphen_values = true)]
    traj: String,
    /// Gain preset for every joint: damped or paper-literal (the supervisor's gains sample
    /// replaces them from its effective tick).
    #[arg(long, default_value = "damped")]
    gains: String,
}

pub fn run(a: &RobotArgs) -> anyhow::Result<()> {
    a.common.setup("controller").map_err(anyhow::Error::msg)?;
    let robot = a.model.load()?;
    let n = robot.dof();
    let effort_limit = robot
        .joints()
        .iter()
        .map(|j| j.effort_limit.unwrap_or(f64::INFINITY))
        .collect();
    let specs: Vec<&str> = a.traj.split(',').map(str::trim).collect();
    let trajectory =
        RobotTrajectory::parse(&a.home, &specs).map_err(|e| anyhow::anyhow!("--traj: {e}"))?;
    let preset = controller::Gains::preset(&a.gains).ok_or_else(|| {
        anyhow::anyhow!("unknown gain preset '{}' (damped, paper-literal)", a.gains)
    })?;
    let law = RobotCtPid::new(robot, a.rate, trajectory, &RobotGains::uniform(n, &preset))
        .map_err(anyhow::Error::msg)?;
    let stats = robot_process::run(RobotControllerConfig {
        namespace: a.common.namespace.clone(),
        wake: a.common.wake,
        rate_hz: a.rate,
        law,
        joints: n,
        effort_limit,
    })
    .context("controller failed")?;
    eprintln!(
        "controller: {} ticks, {} rejected samples, {} skipped stale states, {} commands \
         bounded by the compensation's guard{}",
        stats.ticks,
        stats.rejected,
        stats.skipped,
        stats.bounded,
        stats
            .first_refusal
            .map(|e| format!(" (first refusal: {e})"))
            .unwrap_or_default()
    );
    Ok(())
}
