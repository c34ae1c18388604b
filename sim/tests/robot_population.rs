//! Diagnosis on arms it was not fitted on: held-out instances of the Panda (1 kHz) and the UR5
//! (500 Hz), each
//! body's mass and inertia ±10 % around the URDF's, the controller and the observer keeping the
//! URDF's nominal model. Bands fitted on the nominal arm alone, against bands fitted on a train
//! population drawn from other seeds.

use fdi::robot_observer::RobotObserverModel;
use plant::robot_plant::JointFault;
use robot::Robot;
use sim::robot_calibrate::calibrate_observer_on;
use sim::robot_loop::{run_robot, DiagnosisRun, RobotLoopConfig};
use sim::robot_population::{draw, Instance};

use crate::common;
use common::{loop_config, Arm, PANDA, UR5};

const SPREAD: f64 = 0.10;

fn config(arm: &Arm, seed: u64) -> RobotLoopConfig {
    loop_config(arm, seed, 12.0, Some(5.0))
}

fn run(
    arm: &Arm,
    m: &RobotObserverModel,
    truth: &Robot,
    seed: u64,
    fault: Option<(usize, f64)>,
) -> DiagnosisRun {
    let mut cfg = config(arm, seed);
    cfg.fdi = Some(m.clone());
    cfg.plant.faults = common::faults(fault, 5.0);
    run_robot(truth.clone(), common::robot(arm), &cfg)
        .unwrap()
        .diagnosis
        .unwrap()
}

/// The joint the diagnosis holds responsible for a fault from 5 s: one isolated at the onset
/// (a false isolation still latched hides the fault), else the first isolated after it.
fn first_isolation(
    arm: &Arm,
    m: &RobotObserverModel,
    truth: &Robot,
    seed: u64,
    (joint, alpha): (usize, f64),
) -> Option<usize> {
    let mut cfg = config(arm, seed);
    cfg.fdi = Some(m.clone());
    cfg.plant.faults = vec![JointFault {
        joint,
        alpha,
        start_s: 5.0,
    }];
    let mut blamed = None;
    sim::robot_loop::run_robot_probed(truth.clone(), common::robot(arm), &cfg, |t, d| {
        if blamed.is_none() && t + 1e-9 >= 5.0 {
            blamed = d.isolated;
        }
    })
    .unwrap();
    blamed
}

fn instances(arm: &Arm, seeds: std::ops::RangeInclusive<u64>) -> Vec<Instance> {
    let nominal = common::robot(arm);
    seeds.map(|s| draw(&nominal, s, SPREAD).unwrap()).collect()
}

/// What one set of bands does on the held-out instances 200–209 (uncertainty seeds 7–16): the
/// healthy instances with any alarm, and per α the faults on joints 2, 4 and 6 (from 5 s)
/// isolated on their joint, on another joint, or not at all.
#[derive(Debug, PartialEq)]
struct Score {
    false_alarms: usize,
    /// (α, right, wrong, missed)
    faults: Vec<(f64, usize, usize, usize)>,
}

fn score(arm: &Arm, m: &RobotObserverModel) -> Score {
    let test = instances(arm, 200..=209);
    let mut false_alarms = 0;
    let mut faults = Vec::new();
    for (i, inst) in test.iter().enumerate() {
        if !run(arm, m, &inst.robot, 7 + i as u64, None)
            .alarms_s
            .is_empty()
        {
            false_alarms += 1;
        }
    }
    for alpha in [0.2, 0.5] {
        let (mut right, mut wrong, mut missed) = (0, 0, 0);
        for (i, inst) in test.iter().enumerate() {
            for j in [1usize, 3, 5] {
                match first_isolation(arm, m, &inst.robot, 7 + i as u64, (j, alpha)) {
                    Some(k) if k == j => right += 1,
                    Some(_) => wrong += 1,
                    None => missed += 1,
                }
            }
        }
        faults.push((alpha, right, wrong, missed));
    }
    Score {
        false_alarms,
        faults,
    }
}

/// The two sets of bands on one arm: fitted on the nominal arm (seeds 2–6), and on 20 train
/// instances (seeds 100–119, each with its own uncertainty seed 20–39).
fn both_bands(arm: &Arm) -> (Score, Score) {
    let nominal = common::robot(arm);
    let base = RobotObserverModel::uncalibrated(&nominal, arm.rate_hz);
    let cfg = config(arm, 1);
    let nominal_bands = common::nominal_bands(arm);
    let train = instances(arm, 100..=119);
    let runs: Vec<(&Robot, u64)> = train
        .iter()
        .enumerate()
        .map(|(i, t)| (&t.robot, 20 + i as u64))
        .collect();
    let pop_bands = calibrate_observer_on(&runs, &nominal, &cfg, &base, 0.5, 0.05)
        .unwrap()
        .model;
    let (a, b) = (score(arm, &nominal_bands), score(arm, &pop_bands));
    eprintln!(
        "{} nominal bands {:.3?}: {a:?}",
        arm.name, nominal_bands.bands
    );
    eprintln!(
        "{} population bands {:.3?}: {b:?}",
        arm.name, pop_bands.bands
    );
    (a, b)
}

/// Bands fitted on the nominal arm alone (seeds 2–6) do not transfer: 6 of 10 healthy
/// instances alarm, and a latched false isolation then blames another joint for 14 of 30
/// real faults. Bands fitted on 20 train instances raise no alarm on any held-out instance
/// and isolate every 50 % loss; the price of their width is the weak faults they miss. Every
/// count is pinned exactly (in-process, deterministic).
#[test]
fn panda_bands_fitted_on_a_population_transfer_and_nominal_ones_do_not() {
    let (a, b) = both_bands(&PANDA);
    assert_eq!(
        a,
        Score {
            false_alarms: 6,
            faults: vec![(0.2, 16, 14, 0), (0.5, 16, 14, 0)]
        }
    );
    assert_eq!(
        b,
        Score {
            false_alarms: 0,
            faults: vec![(0.2, 23, 0, 7), (0.5, 30, 0, 0)]
        }
    );
}

/// On the UR5 the mass errors stay inside the nominal bands: no false alarm with either set,
/// and the population's wider bands cost 2 of the 30 weak losses. Joint 6 (wrist 3, about
/// 0.01 N·m on this motion) is never seen: 10 of the misses at each α.
#[test]
fn ur5_nominal_bands_already_hold_and_a_population_costs_two_weak_faults() {
    let (a, b) = both_bands(&UR5);
    assert_eq!(
        a,
        Score {
            false_alarms: 0,
            faults: vec![(0.2, 12, 0, 18), (0.5, 20, 0, 10)]
        }
    );
    assert_eq!(
        b,
        Score {
            false_alarms: 0,
            faults: vec![(0.2, 10, 0, 20), (0.5, 20, 0, 10)]
        }
    );
}
