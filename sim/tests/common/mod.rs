//! The arms and motions the n-joint tests share: the shipped Panda at 1 kHz and UR5 at 500 Hz,
//! each on a motion of every joint around a home pose inside its limits, and the loop around
//! them with the two-link damped gains on every joint.

#![allow(dead_code)] // each test file uses its own part

use controller::robot_law::{RobotGains, RobotTrajectory};
use controller::Gains;
use fdi::robot_observer::RobotObserverModel;
use plant::robot_plant::{JointFault, RobotPlantConfig};
use robot::{Options, Robot};
use sim::robot_calibrate::calibrate_observer;
use sim::robot_loop::RobotLoopConfig;

pub struct Arm {
    pub name: &'static str,
    pub rate_hz: f64,
    pub home: &'static [f64],
    pub traj: &'static [&'static str],
    /// The maker's rated payload (kg).
    pub rated_kg: f64,
}

pub const PANDA: Arm = Arm {
    name: "panda",
    rate_hz: 1000.0,
    // Joint 4's range is [−3.07, −0.07]: the home pose is the usual "ready" pose.
    home: &[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
    traj: &[
        "sin:0.4:0.8",
        "cos:0.3:0.6",
        "sin:0.4:1.0",
        "sin:0.5:0.7",
        "cos:0.6:1.2",
        "sin:0.5:0.9",
        "sin:0.8:1.5",
    ],
    rated_kg: 3.0,
};

pub const UR5: Arm = Arm {
    name: "ur5",
    rate_hz: 500.0,
    home: &[0.0, -1.57, 1.57, -1.57, -1.57, 0.0],
    traj: &[
        "sin:0.4:0.8",
        "cos:0.3:0.6",
        "sin:0.3:1.0",
        "sin:0.5:0.7",
        "cos:0.5:1.2",
        "sin:0.6:0.9",
    ],
    rated_kg: 5.0,
};

pub fn robot(arm: &Arm) -> Robot {
    Robot::shipped(arm.name, &Options::default()).unwrap()
}

/// The healthy loop: uncertainty seed `seed`, no diagnosis, tracking split at `split_s`.
pub fn loop_config(arm: &Arm, seed: u64, duration_s: f64, split_s: Option<f64>) -> RobotLoopConfig {
    let mut plant = RobotPlantConfig::at(arm.rate_hz, arm.home);
    plant.uncertainty_seed = seed;
    RobotLoopConfig {
        plant,
        trajectory: RobotTrajectory::parse(arm.home, arm.traj).unwrap(),
        gains: RobotGains::uniform(arm.home.len(), &Gains::damped()),
        duration_s,
        split_s,
        settle_s: 1.0,
        fdi: None,
        comp: None,
        trace: false,
        swap: None,
    }
}

/// The diagnosis's bands fitted on the URDF's arm: healthy 12 s runs under uncertainty seeds
/// 2–6 (the watched runs use seed 1 or held-out ones), the CLI's margin 0.5 and floor 0.05 N·m.
pub fn nominal_bands(arm: &Arm) -> RobotObserverModel {
    let r = robot(arm);
    let base = RobotObserverModel::uncalibrated(&r, arm.rate_hz);
    let cfg = loop_config(arm, 1, 12.0, None);
    calibrate_observer(&r, &r, &cfg, &base, &[2, 3, 4, 5, 6], 0.5, 0.05)
        .unwrap()
        .model
}

/// One torque loss (0-based joint, α) from `start_s`, or none.
pub fn faults(fault: Option<(usize, f64)>, start_s: f64) -> Vec<JointFault> {
    fault
        .map(|(joint, alpha)| JointFault {
            joint,
            alpha,
            start_s,
        })
        .into_iter()
        .collect()
}

/// The Panda with friction a real drive has to an order of magnitude (0.5 N·m Coulomb, 0.1
/// N·m·s/rad viscous on every joint, in its URDF): the shipped file's 0.003 N·m·s/rad and no
/// Coulomb friction would make any friction drift invisible.
pub fn friction_panda() -> Robot {
    let text = robot::shipped::find("panda").unwrap().urdf.replace(
        r#"damping="0.003" friction="0.0""#,
        r#"damping="0.1" friction="0.5""#,
    );
    let opts = Options {
        tip: Some("panda_hand_tcp".into()),
        ..Options::default()
    };
    Robot::from_urdf_str(&text, "panda-friction.urdf", &opts).unwrap()
}
