//! `plant robot`: the n-joint plant process (wire contract v3) for any URDF arm.

use anyhow::Context;
use node::cli::CommonArgs;
use node::robot_args::{parse_list, ModelArgs};
use plant::robot_nuisance::{EncoderSpike, FrictionDrift, TipContact};
use plant::robot_plant::{JointFault, RobotPlantConfig, TipPayload};
use plant::robot_process::{self, period_ns, RobotProcessConfig};
use std::time::Duration;

#[derive(Debug, clap::Args)]
pub struct RobotArgs {
    #[command(flatten)]
    common: CommonArgs,
    #[command(flatten)]
    model: ModelArgs,
    /// Tick rate (Hz), 50 to 1000.
    #[arg(long)]
    rate: f64,
    /// Initial joint positions, one per joint (rad or m).
    #[arg(long, value_parser = parse_list, allow_hyphen_values = true)]
    q0: ::std::vec::Vec<f64>,
    /// Initial joint velocities, one per joint (default: at rest).
    #[arg(long, value_parser = parse_list, allow_hyphen_values = true)]
    qd0: Option<::std::vec::Vec<f64>>,
    /// Eq. (8)'s uncertainty bound.
    #[arg(long, default_value_t = 0.05)]
    uncertainty: f64,
    /// Seed of eq. (8)'s uncertainty draw.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A torque loss `JOINT:ALPHA@T` (joint 1-based), repeatable.
    #[arg(long = "fault", value_parser = JointFault::parse)]
    faults: Vec<JointFault>,
    /// A point mass picked up at the tip, `KG@T`.
    #[arg(long, value_parser = TipPayload::parse)]
    payload: Option<TipPayload>,
    /// One sample of a joint's encoder off, `JOINT:MRAD@T`, repeatable.
    #[arg(long = "encoder-spike", value_parser = EncoderSpike::parse, allow_hyphen_values = true)]
    encoder_spikes: Vec<EncoderSpike>,
    /// A force at the tip, `FX,FY,FZ@T:DUR_S` (N, root frame), repeatable.
    #[arg(long = "contact", value_parser = TipContact::parse, allow_hyphen_values = true)]
    contacts: Vec<TipContact>,
    /// The friction's relative change reached at a time, `CHANGE@OVER_S`.
    #[arg(long, value_parser = FrictionDrift::parse, allow_hyphen_values = true)]
    friction_drift: Option<FrictionDrift>,
    /// Torque budget after the deadline (µs; default half a tick).
    #[arg(long)]
    budget_us: Option<u64>,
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
}

pub fn run(a: &RobotArgs) -> anyhow::Result<()> {
    a.common.setup("plant").map_err(anyhow::Error::msg)?;
    let robot = a.model.load()?;
    let mut plant = RobotPlantConfig::at(a.rate, &a.q0);
    plant.qd0 = a.qd0.clone().unwrap_or_default();
    plant.uncertainty_bound = a.uncertainty;
    plant.uncertainty_seed = a.seed;
    plant.faults = a.faults.clone();
    plant.payload = a.payload;
    plant.nuisance.spikes = a.encoder_spikes.clone();
    plant.nuisance.contacts = a.contacts.clone();
    plant.nuisance.friction_drift = a.friction_drift;
    let cfg = RobotProcessConfig {
        namespace: a.common.namespace.clone(),
        wake: a.common.wake,
        clock: a.common.clock,
        robot,
        budget_ns: a
            .budget_us
            .map_or(period_ns(a.rate) / 2, |us| us.saturating_mul(1000)),
        plant,
        await_ack: a.await_ack,
        stall_timeout: Duration::from_millis(a.stall_timeout_ms),
        wait_subscribers: a.wait_subscribers,
        max_ticks: a.max_ticks,
    };
    let stats = robot_process::run(&cfg).context("plant failed")?;
    eprintln!(
        "plant: {} ticks, {} deadline misses, {} late torques, {} rejected samples, \
         {} ticks with the plant off its core > 1 ms (host stalls)",
        stats.ticks, stats.misses, stats.late_torques, stats.rejected, stats.stalls
    );
    Ok(())
}
