//! `fdi robot`: the n-joint fdi process (wire contract v3). Wakes once the plant has torque k
//! (so never inside the plant's round trip), runs [`RobotObserver`] on state k and the torque
//! commanded over tick k − 1 (which state k carries), publishes the diagnosis of tick k and wakes
//! the supervisor. The same step function watches the in-process loop (`sim::robot_loop`).

use crate::robot_observer::{RobotDiagnosis, RobotObserver};
use ipc_types::samples_v3::{header_v3, MAX_JOINTS};
use ipc_types::services::{Inbox, Topic};
use ipc_types::validate::TickOrder;
use ipc_types::{validate_v3, FdiSampleV3, StateSampleV3};
use node::bus::{self, Bus};
use node::cli::CommonArgs;
use node::robot_args::ModelArgs;
use node::signals;
use node::time::monotonic_ns;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Debug, Clone, clap::Args)]
pub struct RobotServeArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Tick rate (Hz) of the run.
    #[arg(long)]
    pub rate: f64,
    /// The diagnosis model (`ftc.robot-observer.v1`, from `supervisor robot sim --save-model`):
    /// it must name this robot, its URDF and the rate.
    #[arg(long = "fdi-model", value_name = "FILE")]
    pub fdi_model: PathBuf,
    /// Misdiagnose on purpose, to test what acts on the diagnosis: `wrong-joint` names the
    /// next joint (the last wraps to the first) with the isolated joint's α̂ and fit.
    #[arg(long, value_name = "KIND", value_parser = ["wrong-joint"])]
    pub lie: Option<String>,
    /// This process's instance in its samples' header: a swap runs two fdi processes side by
    /// side, and the supervisor tells their diagnoses apart by it.
    #[arg(long, default_value_t = 0)]
    pub instance: u32,
}

/// `--lie wrong-joint`: the isolation moved to the next joint, its α̂ and fit with it, so that
/// nothing in the sample itself betrays the lie.
pub fn wrong_joint(d: &RobotDiagnosis, n: usize) -> RobotDiagnosis {
    let mut out = *d;
    if let Some(j) = d.isolated {
        let k = (j + 1) % n;
        out.isolated = Some(k);
        out.alpha_hat = [0.0; MAX_JOINTS];
        out.alpha_fit = [0.0; MAX_JOINTS];
        out.alpha_hat[k] = d.alpha_hat[j];
        out.alpha_fit[k] = d.alpha_fit[j];
    }
    out
}

/// The wire form of a diagnosis.
pub fn to_sample(k: u64, n: usize, d: &RobotDiagnosis) -> FdiSampleV3 {
    let mut s = FdiSampleV3 {
        header: header_v3(k),
        joints: n as u64,
        payload_kg: d.payload_kg,
        alarm: u32::from(d.alarm),
        isolated_joint: d.isolated.map_or(0, |j| j as u32 + 1),
        alarm_s: d.alarm_s.unwrap_or(-1.0),
        payload_change_s: d.payload_change_s.unwrap_or(-1.0),
        ..Default::default()
    };
    s.r[..n].copy_from_slice(&d.r[..n]);
    s.alpha_hat[..n].copy_from_slice(&d.alpha_hat[..n]);
    s.alpha_fit[..n].copy_from_slice(&d.alpha_fit[..n]);
    s
}

/// A diagnosis from its wire form (checked by `validate_v3::fdi` first).
pub fn from_sample(s: &FdiSampleV3) -> RobotDiagnosis {
    let some = |t: f64| (t >= 0.0).then_some(t);
    RobotDiagnosis {
        r: s.r,
        alarm: s.alarm == 1,
        alarm_s: some(s.alarm_s),
        isolated: (s.isolated_joint > 0).then(|| s.isolated_joint as usize - 1),
        alpha_hat: s.alpha_hat,
        alpha_fit: s.alpha_fit,
        payload_kg: s.payload_kg,
        payload_change_s: some(s.payload_change_s),
        // The v3 sample has no field for a contact yet: a process's contact is seen as what it
        // does (no alarm, nothing isolated), not named.
        contact_s: None,
        contact_force: [0.0; 3],
        // Nor for the friction estimate: it is the fdi's own state, already out of `r`.
        friction_delta: [[0.0; 2]; MAX_JOINTS],
    }
}

/// Longest wait on the inbox before the loop checks for termination; an idle wake, not a poll.
const IDLE_WAKE: Duration = Duration::from_millis(200);

pub fn serve(a: &RobotServeArgs) -> anyhow::Result<()> {
    a.common.setup("fdi").map_err(anyhow::Error::msg)?;
    let robot = a.model.load()?;
    let n = robot.dof();
    let (model, _) = crate::robot_model_file::load(&a.fdi_model).map_err(anyhow::Error::msg)?;
    model
        .check(&robot, a.rate)
        .map_err(|e| anyhow::anyhow!("--fdi-model {}: {e}", a.fdi_model.display()))?;
    let mut obs = RobotObserver::new(robot, model, a.rate).map_err(anyhow::Error::msg)?;
    let bus = Bus::with_wake(&a.common.namespace, "fdi", a.common.wake)?;
    // A process joining a running stack (a swap's candidate) says when its ports exist, so the
    // plant and the controller connect to them in their slack, not inside a round trip.
    let announcer = bus.announcer()?;
    let state_sub = bus.subscriber::<StateSampleV3>(Topic::State)?;
    let fdi_out = bus.outlet::<FdiSampleV3>(Topic::Fdi, &[Inbox::Supervisor])?;
    let inbox = bus.listener(Inbox::Fdi)?;
    announcer.announce();
    let mut order = TickOrder::default();
    let (mut ticks, mut rejected, mut restarts) = (0u64, 0u64, 0u64);
    let mut first_refusal = None;
    let mut last_k: Option<u64> = None;
    while !signals::termination_requested() {
        let _ = bus::wait(&inbox, IDLE_WAKE);
        while let Ok(Some(s)) = state_sub.receive() {
            let s = *s;
            if let Err(e) = validate_v3::state(&s, n, a.rate) {
                rejected += 1;
                first_refusal.get_or_insert(e);
                continue;
            }
            let k = s.header.tick;
            if order.accept(k).is_err() {
                rejected += 1;
                continue;
            }
            let c0 = monotonic_ns();
            // A gap (a state this process never saw) restarts the observer: its integral
            // needs every tick's torque.
            let contiguous = k > 0 && last_k == Some(k - 1);
            if k > 0 && !contiguous {
                restarts += 1;
            }
            let mut tau = [0.0; MAX_JOINTS];
            tau[..n].copy_from_slice(&s.tau_cmd_prev[..n]);
            let mut d = obs.step(s.t, &s.q[..n], &s.qd[..n], contiguous.then_some(&tau[..n]));
            if a.lie.is_some() {
                d = wrong_joint(&d, n);
            }
            let mut out = to_sample(k, n, &d);
            out.header.instance = a.instance;
            out.state_stamp_ns = s.header.stamp_ns;
            out.compute_ns = monotonic_ns() - c0;
            fdi_out.send(out).map_err(anyhow::Error::msg)?;
            last_k = Some(k);
            ticks += 1;
        }
    }
    // Leaving (a swap retires this process mid-run): the ports go first, then the plant and
    // the controller are told, so that they release them between ticks.
    drop((state_sub, fdi_out, inbox));
    announcer.announce();
    eprintln!(
        "fdi[{}]: {ticks} ticks, {rejected} rejected samples, {restarts} restarts after a gap{}",
        a.instance,
        first_refusal
            .map(|e| format!(" (first refusal: {e})"))
            .unwrap_or_default()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_diagnosis_survives_its_wire_form() {
        let mut d = RobotDiagnosis {
            alarm: true,
            alarm_s: Some(5.009),
            isolated: Some(3),
            payload_kg: 0.25,
            payload_change_s: None,
            ..Default::default()
        };
        d.r[3] = -11.5;
        d.alpha_hat[3] = 0.507;
        d.alpha_fit[3] = 0.999;
        let s = to_sample(5009, 7, &d);
        assert_eq!(validate_v3::fdi(&s, 7), Ok(()));
        assert_eq!(s.isolated_joint, 4);
        assert_eq!(from_sample(&s), d);
        let healthy = RobotDiagnosis::default();
        assert_eq!(from_sample(&to_sample(0, 7, &healthy)), healthy);
        // The lie moves joint 4's isolation, α̂ and fit to joint 5; the last wraps to the first.
        let lie = wrong_joint(&d, 7);
        assert_eq!(
            (lie.isolated, lie.alpha_hat[4], lie.alpha_fit[4]),
            (Some(4), 0.507, 0.999)
        );
        assert_eq!((lie.alpha_hat[3], lie.r), (0.0, d.r));
        d.isolated = Some(6);
        assert_eq!(wrong_joint(&d, 7).isolated, Some(0));
        assert_eq!(wrong_joint(&healthy, 7), healthy);
    }
}
