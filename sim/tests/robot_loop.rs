//! The n-joint closed loop on the shipped 7-joint Panda at 1 kHz and the 6-joint UR5 at
//! 500 Hz: the computed-torque PID on the nominal model tracks a reference on every joint under
//! eq. (8)'s uncertainty and the URDF's friction, and a torque loss on one joint shows on that
//! joint.

use controller::robot_law::{RobotGains, RobotTrajectory};
use controller::Gains;
use plant::robot_plant::{JointFault, RobotPlantConfig};
use robot::{Options, Robot};
use sim::robot_loop::{run_robot, RobotLoopConfig};

use crate::common;
use common::PANDA;

const PANDA_HOME: &[f64] = PANDA.home;
const PANDA_TRAJ: &[&str] = PANDA.traj;

fn panda_loop(rate_hz: f64, faults: Vec<JointFault>, split_s: Option<f64>) -> RobotLoopConfig {
    let mut plant = RobotPlantConfig::at(rate_hz, PANDA_HOME);
    plant.faults = faults;
    RobotLoopConfig {
        plant,
        trajectory: RobotTrajectory::parse(PANDA_HOME, PANDA_TRAJ).unwrap(),
        gains: RobotGains::uniform(7, &Gains::damped()),
        duration_s: 8.0,
        split_s,
        settle_s: 1.0,
        fdi: None,
        comp: None,
        trace: false,
        swap: None,
    }
}

fn sci(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.2e}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn panda() -> Robot {
    Robot::shipped("panda", &Options::default()).unwrap()
}

#[test]
fn the_panda_tracks_on_every_joint_at_1_khz_and_at_100_hz() {
    for rate in [1000.0, 100.0] {
        let r = run_robot(panda(), panda(), &panda_loop(rate, vec![], None)).unwrap();
        eprintln!(
            "panda {rate} Hz healthy: RMS {} rad, peak τ {:.1?} N·m, {:.1} µs per tick",
            sci(&r.before.rms),
            r.tau_peak,
            r.step_ns / 1e3
        );
        assert_eq!(r.ticks, (8.0 * rate) as u64);
        for (j, (rms, tau)) in r.before.rms.iter().zip(&r.tau_peak).enumerate() {
            // Measured at 1 kHz 3.4e-5 … 1.19e-3 rad, at 100 Hz 8.9e-5 … 1.13e-3 rad; the worst
            // is joint 7, whose URDF damping (0.003 N·m·s/rad) is a tenth of its tiny torque and
            // unknown to the controller. Bound 2e-3 rad: 1.8× the worst, far below the
            // references' 0.3–0.8 rad amplitudes.
            assert!(*rms < 2e-3, "{rate} Hz joint {}: RMS {rms:e}", j + 1);
            let limit = if j < 4 { 87.0 } else { 12.0 };
            assert!(
                *tau < limit,
                "{rate} Hz joint {}: |τ| {tau} at the limit",
                j + 1
            );
        }
    }
}

/// A 50 % torque loss on joint 4 (eq. 4) shows in the command: the PID makes up the loss, so
/// joint 4's peak torque about doubles, and the tracking degrades. It does not stay on joint 4's
/// tracking: the missing torque accelerates every joint through M(q)⁻¹, most the light wrist
/// joints (which is why isolation needs a torque-level residual such as the momentum observer,
/// not tracking errors).
#[test]
fn a_torque_loss_on_joint_4_doubles_its_command_and_degrades_the_tracking() {
    let healthy = run_robot(panda(), panda(), &panda_loop(1000.0, vec![], Some(4.0))).unwrap();
    let fault = JointFault {
        joint: 3,
        alpha: 0.5,
        start_s: 4.0,
    };
    let r = run_robot(
        panda(),
        panda(),
        &panda_loop(1000.0, vec![fault], Some(4.0)),
    )
    .unwrap();
    eprintln!(
        "panda 1 kHz, 50 % loss on joint 4 at 4 s: RMS after 4 s healthy {}, faulty {}; peak τ4 {:.2} → {:.2} N·m",
        sci(&healthy.after.rms),
        sci(&r.after.rms),
        healthy.tau_peak[3],
        r.tau_peak[3]
    );
    // Before the onset the runs are the same run.
    assert_eq!(healthy.before, r.before);
    // Measured 22.33 → 51.79 N·m (2.32×: half the torque is delivered, plus the transient).
    // Bound: at least 1.8× (2× less 10 %), within the drive's 87 N·m.
    let ratio = r.tau_peak[3] / healthy.tau_peak[3];
    assert!(
        (1.8..87.0 / healthy.tau_peak[3]).contains(&ratio),
        "{ratio}"
    );
    // Measured: joint 4's RMS after the onset 1.20e-1 rad against 8.6e-5 healthy (1400×), every
    // joint's at least 105× its healthy value (joint 7), the largest 0.40 rad (joint 6). Bounds:
    // joint 4 ≥ 50×, every joint ≥ 5×, none diverged (< 1 rad).
    let growth: Vec<f64> = (0..7)
        .map(|j| r.after.rms[j] / healthy.after.rms[j])
        .collect();
    assert!(growth[3] > 50.0, "{growth:?}");
    assert!(growth.iter().all(|g| *g > 5.0), "{growth:?}");
    assert!(r.after.rms.iter().all(|e| *e < 1.0), "{:?}", r.after.rms);
}

#[test]
fn the_ur5_tracks_at_500_hz() {
    let ur5 = Robot::shipped("ur5", &Options::default()).unwrap();
    let home = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];
    let traj = [
        "sin:0.5:0.8",
        "cos:0.3:0.6",
        "sin:0.4:1.0",
        "sin:0.5:0.7",
        "cos:0.5:1.2",
        "sin:0.8:1.5",
    ];
    let cfg = RobotLoopConfig {
        plant: RobotPlantConfig::at(500.0, &home),
        trajectory: RobotTrajectory::parse(&home, &traj).unwrap(),
        gains: RobotGains::uniform(6, &Gains::damped()),
        duration_s: 8.0,
        split_s: None,
        settle_s: 1.0,
        fdi: None,
        comp: None,
        trace: false,
        swap: None,
    };
    let r = run_robot(ur5.clone(), ur5, &cfg).unwrap();
    eprintln!(
        "ur5 500 Hz healthy: RMS {} rad, peak τ {:.2?} N·m",
        sci(&r.before.rms),
        r.tau_peak
    );
    for (j, rms) in r.before.rms.iter().enumerate() {
        // Measured 2.4e-5 … 2.4e-4 rad; bound 2e-3 as for the Panda.
        assert!(*rms < 2e-3, "joint {}: RMS {rms:e}", j + 1);
    }
}

#[test]
fn a_reference_outside_the_joint_limits_is_refused_naming_joint_and_limit() {
    let mut cfg = panda_loop(1000.0, vec![], None);
    // Joint 4 lives in [−3.0718, −0.0698]: −2.356 ± 2.5 leaves it on both sides.
    cfg.trajectory = RobotTrajectory::parse(
        PANDA_HOME,
        &["hold", "hold", "hold", "sin:2.5:1", "hold", "hold", "hold"],
    )
    .unwrap();
    let e = run_robot(panda(), panda(), &cfg).unwrap_err();
    assert!(
        e.contains("joint 4") && e.contains("panda_joint4") && e.contains("-3.0718"),
        "{e}"
    );
    let e = RobotTrajectory::parse(PANDA_HOME, &PANDA_TRAJ[..6]).unwrap_err();
    assert!(e.contains("6 trajectory entries for 7 joints"), "{e}");
    let e = RobotTrajectory::parse(&[0.0], &["sin:x:1"]).unwrap_err();
    assert!(e.contains("joint 1") && e.contains("amplitude 'x'"), "{e}");
}
