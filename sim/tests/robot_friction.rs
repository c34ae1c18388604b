//! Friction that drifts is not a fault (issue 25): the diagnosis with and without the online
//! friction adaptation (`fdi::robot_friction`) on the Panda and the UR5 with friction a real
//! drive has to an order of magnitude (0.5 N·m Coulomb, 0.1 N·m·s/rad viscous on every joint,
//! in their URDFs: the shipped files carry next to none, and the adaptation is bounded by the
//! URDF's own friction). Bands fitted on seeds 2–6 without drift, with the adaptation as the
//! watched run has it; held-out healthy runs on seeds 7–16, the fault tables on seed 1. Every
//! figure is measured by the run and pinned; docs/ROBOTS.md, "Friction drift", gives them.

use fdi::robot_friction::FrictionAdaptConfig;
use fdi::robot_observer::RobotObserverModel;
use plant::robot_nuisance::FrictionDrift;
use robot::{Options, Robot};
use sim::robot_calibrate::calibrate_observer;
use sim::robot_loop::{run_robot_probed, DiagnosisRun};

use crate::common;
use common::{loop_config, Arm, PANDA, UR5};

/// The shipped arm with 0.5 N·m Coulomb and 0.1 N·m·s/rad viscous friction on every joint.
pub fn friction_robot(arm: &Arm) -> Robot {
    let shipped = robot::shipped::find(arm.name).unwrap();
    let from = match arm.name {
        "panda" => r#"damping="0.003" friction="0.0""#,
        _ => r#"damping="0.0" friction="0.0""#,
    };
    let text = shipped
        .urdf
        .replace(from, r#"damping="0.1" friction="0.5""#);
    let opts = Options {
        tip: Some(shipped.tip.into()),
        ..Options::default()
    };
    let r = Robot::from_urdf_str(&text, &format!("{}-friction.urdf", arm.name), &opts).unwrap();
    assert!(r
        .joints()
        .iter()
        .all(|j| j.friction == 0.5 && j.damping == 0.1));
    r
}

/// Bands on seeds 2–6 (12 s, no drift, no fault), the adaptation on or off.
fn bands(arm: &Arm, r: &Robot, adapt: bool) -> RobotObserverModel {
    let mut base = RobotObserverModel::uncalibrated(r, arm.rate_hz);
    base.friction_adapt = adapt.then(FrictionAdaptConfig::default);
    let cal = loop_config(arm, 1, 12.0, None);
    calibrate_observer(r, r, &cal, &base, &[2, 3, 4, 5, 6], 0.5, 0.05)
        .unwrap()
        .model
}

fn run(
    arm: &Arm,
    r: &Robot,
    m: &RobotObserverModel,
    seed: u64,
    drift: Option<f64>,
    fault: Option<(usize, f64, f64)>,
) -> (DiagnosisRun, f64) {
    let mut cfg = loop_config(arm, seed, 12.0, fault.map(|f| f.2));
    cfg.plant.nuisance.friction_drift = drift.map(|change| FrictionDrift {
        change,
        over_s: 12.0,
    });
    if let Some((j, a, t)) = fault {
        cfg.plant.faults = common::faults(Some((j, a)), t);
    }
    cfg.fdi = Some(m.clone());
    // The largest residual after arming, as a share of its band's edge on its side.
    let mut worst = 0.0f64;
    let run = run_robot_probed(r.clone(), r.clone(), &cfg, |t, d| {
        if t + 1e-9 >= m.arm_after_s {
            for (j, &(lo, hi)) in m.bands.iter().enumerate() {
                worst = worst.max(if d.r[j] > 0.0 {
                    d.r[j] / hi
                } else {
                    d.r[j] / lo
                });
            }
        }
    })
    .unwrap();
    (run.diagnosis.unwrap(), worst)
}

const DRIFTS: [Option<f64>; 4] = [None, Some(-0.3), Some(-0.1), Some(0.3)];

/// Held-out healthy runs (seeds 7–16) per drift of [`DRIFTS`]: how many alarm, the joints
/// isolated, and the largest residual over the ten runs as a share of its band's edge.
fn healthy(arm: &Arm, adapt: bool) -> Vec<(usize, Vec<usize>, f64)> {
    let r = friction_robot(arm);
    let m = bands(arm, &r, adapt);
    DRIFTS
        .iter()
        .map(|&drift| {
            let (mut alarmed, mut joints, mut worst) = (0, Vec::new(), 0.0f64);
            for seed in 7..=16 {
                let (d, w) = run(arm, &r, &m, seed, drift, None);
                alarmed += usize::from(!d.alarms_s.is_empty());
                joints.extend(d.isolations.iter().map(|i| i.1 + 1));
                worst = worst.max(w);
            }
            eprintln!(
                "{} adapt {adapt} drift {drift:?}: {alarmed} of 10 alarm, isolating {joints:?}, \
                 largest residual {worst:.3} of the band edge",
                arm.name
            );
            (alarmed, joints, worst)
        })
        .collect()
}

/// Per drift of [`DRIFTS`]: (healthy runs that alarm of 10, joints isolated, largest residual
/// over the ten as a share of its band edge).
type Row = (usize, &'static [usize], f64);
const PANDA_OFF: [Row; 4] = [
    (0, &[], 0.625),
    (10, &[1; 10], 2.469),
    (0, &[], 0.966),
    (10, &[1; 10], 2.619),
];
const PANDA_ON: [Row; 4] = [
    (0, &[], 0.736),
    (0, &[], 0.892),
    (0, &[], 0.789),
    (0, &[], 0.728),
];
const UR5_OFF: [Row; 4] = [
    (0, &[], 0.634),
    (10, &[5, 4, 4, 4, 4, 5, 4, 4, 4, 4], 2.724),
    (1, &[5], 1.043),
    (10, &[4, 4, 4, 4, 4, 4, 4, 4, 5, 1], 2.782),
];
const UR5_ON: [Row; 4] = [
    (0, &[], 0.634),
    (0, &[], 0.936),
    (0, &[], 0.625),
    (1, &[6], 1.227),
];

/// Without the adaptation ±30 % drift alarms on every held-out run and isolates a healthy
/// joint; with it none does on the Panda and one UR5 run of ten does at +30 % (joint 6, the
/// wrist that carries least). Counts and joints pinned exactly, the largest residual's share of
/// the band edge to ±0.01 (the margin to an alarm, 1.0).
#[test]
fn friction_drift_is_not_a_fault_with_the_adaptation() {
    // Per drift of DRIFTS (none, −30 %, −10 %, +30 %): (alarmed runs, joints isolated, largest
    // residual / band edge), without and with the adaptation.
    let want: [(&Arm, [Row; 4], [Row; 4]); 2] =
        [(&PANDA, PANDA_OFF, PANDA_ON), (&UR5, UR5_OFF, UR5_ON)];
    for (arm, off, on) in want {
        for (adapt, rows) in [(false, off), (true, on)] {
            let got = healthy(arm, adapt);
            for ((alarmed, joints, worst), (w_alarmed, w_joints, w_worst)) in got.iter().zip(rows) {
                let what = format!("{} adapt {adapt}", arm.name);
                assert_eq!(
                    (*alarmed, joints.as_slice()),
                    (w_alarmed, w_joints),
                    "{what}"
                );
                assert!(
                    (worst - w_worst).abs() < 0.01,
                    "{what}: {worst} vs {w_worst}"
                );
            }
        }
    }
}

/// (drift %, 1-based joint, α; first alarm (ms) and joints isolated without the adaptation;
/// the same with it). Drift 0: the fault tables (loss from 5 s); ±30: a loss from 8 s while the
/// friction drifts over the 12 s run.
type Case = (
    i32,
    usize,
    f64,
    (Option<u64>, &'static [usize]),
    (Option<u64>, &'static [usize]),
);

const PANDA_FAULTS: &[Case] = &[
    (-30, 2, 0.2, (Some(5252), &[1]), (Some(8162), &[2])),
    (-30, 4, 0.2, (Some(5252), &[1]), (Some(8027), &[4])),
    (-30, 6, 0.2, (Some(5252), &[1]), (Some(8057), &[6])),
    (-30, 2, 0.5, (Some(5252), &[1]), (Some(8027), &[2])),
    (-30, 4, 0.5, (Some(5252), &[1]), (Some(8009), &[4])),
    (-30, 6, 0.5, (Some(5252), &[1]), (Some(8015), &[6])),
    (0, 1, 0.2, (Some(5078), &[1]), (Some(5079), &[1])),
    (0, 2, 0.2, (Some(5067), &[2]), (Some(5080), &[2])),
    (0, 3, 0.2, (Some(5016), &[3]), (Some(5019), &[3])),
    (0, 4, 0.2, (Some(5031), &[4]), (Some(5034), &[4])),
    (0, 5, 0.2, (Some(5017), &[5]), (Some(5027), &[5, 5])),
    (0, 6, 0.2, (Some(5820), &[6]), (Some(5815), &[6])),
    (0, 7, 0.2, (None, &[]), (None, &[])),
    (0, 1, 0.5, (Some(5019), &[1]), (Some(5018), &[1])),
    (0, 2, 0.5, (Some(5017), &[2]), (Some(5019), &[2])),
    (0, 3, 0.5, (Some(5006), &[3]), (Some(5007), &[3])),
    (0, 4, 0.5, (Some(5010), &[4]), (Some(5011), &[4])),
    (0, 5, 0.5, (Some(5006), &[5]), (Some(5009), &[5])),
    (0, 6, 0.5, (Some(5092), &[6]), (Some(5131), &[6])),
    (0, 7, 0.5, (None, &[]), (None, &[])),
    (30, 2, 0.2, (Some(6111), &[1]), (Some(8240), &[2])),
    (30, 4, 0.2, (Some(6111), &[1]), (Some(8025), &[4])),
    (30, 6, 0.2, (Some(6111), &[1]), (Some(8032), &[6])),
    (30, 2, 0.5, (Some(6111), &[1]), (Some(8032), &[2])),
    (30, 4, 0.5, (Some(6111), &[1]), (Some(8009), &[4])),
    (30, 6, 0.5, (Some(6111), &[1]), (Some(8010), &[6])),
];

const UR5_FAULTS: &[Case] = &[
    (-30, 2, 0.2, (Some(4940), &[4]), (Some(8050), &[2])),
    (-30, 4, 0.2, (Some(4940), &[4]), (Some(11598), &[4])),
    (-30, 6, 0.2, (Some(4940), &[4]), (None, &[])),
    (-30, 2, 0.5, (Some(4940), &[4]), (Some(8014), &[2])),
    (-30, 4, 0.5, (Some(4940), &[4]), (Some(8052), &[4])),
    (-30, 6, 0.5, (Some(4940), &[4]), (Some(8120), &[6])),
    (0, 1, 0.2, (Some(5030), &[1]), (Some(5030), &[1])),
    (0, 2, 0.2, (Some(7202), &[2]), (Some(7326), &[2])),
    (0, 3, 0.2, (Some(5036), &[3]), (Some(5040), &[3])),
    (0, 4, 0.2, (Some(5036), &[4]), (Some(5036), &[4])),
    (0, 5, 0.2, (Some(5070), &[5]), (Some(5074), &[5])),
    (0, 6, 0.2, (None, &[]), (None, &[])),
    (0, 1, 0.5, (Some(5010), &[1]), (Some(5010), &[1])),
    (0, 2, 0.5, (Some(6066), &[2]), (Some(6084), &[2])),
    (0, 3, 0.5, (Some(5012), &[3]), (Some(5012), &[3])),
    (0, 4, 0.5, (Some(5012), &[4]), (Some(5012), &[4])),
    (0, 5, 0.5, (Some(5018), &[5]), (Some(5018), &[5])),
    (0, 6, 0.5, (Some(5090), &[6]), (Some(5086), &[6])),
    (30, 2, 0.2, (Some(5204), &[1]), (Some(8056), &[2])),
    (30, 4, 0.2, (Some(5204), &[1]), (Some(8014), &[4])),
    (30, 6, 0.2, (Some(5204), &[1]), (None, &[])),
    (30, 2, 0.5, (Some(5204), &[1]), (Some(8016), &[2])),
    (30, 4, 0.5, (Some(5204), &[1]), (Some(8006), &[4])),
    (30, 6, 0.5, (Some(5204), &[1]), (Some(8028), &[6])),
];

/// The fault tables (every joint, α 0.2 and 0.5 from 5 s, seed 1) and a loss on joints 2, 4
/// and 6 at 8 s during ±30 % drift, with and without the adaptation: every alarm tick and
/// every isolated joint pinned exactly. The adaptation never isolates another joint than the
/// faulty one; without it the drift's false isolation latches and hides every later loss.
#[test]
fn real_losses_are_isolated_with_the_adaptation_on_and_under_drift() {
    for (arm, cases) in [(&PANDA, PANDA_FAULTS), (&UR5, UR5_FAULTS)] {
        let r = friction_robot(arm);
        let (off, on) = (bands(arm, &r, false), bands(arm, &r, true));
        for &(drift, joint, alpha, want_off, want_on) in cases {
            let (start, drift) = match drift {
                0 => (5.0, None),
                d => (8.0, Some(d as f64 / 100.0)),
            };
            for (m, want) in [(&off, want_off), (&on, want_on)] {
                let (d, _) = run(arm, &r, m, 1, drift, Some((joint - 1, alpha, start)));
                let first = d.alarms_s.first().map(|t| (t * 1000.0).round() as u64);
                let joints: Vec<usize> = d.isolations.iter().map(|i| i.1 + 1).collect();
                eprintln!(
                    "{} drift {drift:?} joint {joint} α {alpha} adapt {}: {first:?} {joints:?}",
                    arm.name,
                    m.friction_adapt.is_some()
                );
                assert_eq!(
                    (first, joints.as_slice()),
                    want,
                    "{} drift {drift:?} joint {joint} α {alpha} adapt {}",
                    arm.name,
                    m.friction_adapt.is_some()
                );
            }
        }
    }
}
