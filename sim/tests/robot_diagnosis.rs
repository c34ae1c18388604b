//! The n-joint diagnosis and compensation on the shipped 7-joint Panda at 1 kHz and the 6-joint
//! UR5 at 500 Hz: healthy bands fitted per robot on other uncertainty seeds than the runs they
//! watch, no alarm on held-out healthy runs, the faulty joint isolated with its α̂, and the
//! compensation bringing the tracking back. In process, so every figure is exact and pinned.

use fdi::robot_observer::RobotObserverModel;
use ftc::robot_comp::RobotCompConfig;
use plant::robot_plant::JointFault;
use sim::robot_calibrate::calibrate_observer;
use sim::robot_loop::{run_robot, RobotLoopConfig, RobotRun};

use crate::common;
use common::{loop_config, robot, Arm, PANDA, UR5};

const DURATION_S: f64 = 12.0;
const FAULT_S: f64 = 5.0;

fn config(arm: &Arm, seed: u64, faults: Vec<JointFault>) -> RobotLoopConfig {
    let mut c = loop_config(arm, seed, DURATION_S, Some(FAULT_S));
    c.plant.faults = faults;
    c
}

fn calibrated(arm: &Arm) -> RobotObserverModel {
    let m = common::nominal_bands(arm);
    eprintln!("{} bands {:.3?}", arm.name, m.bands);
    m
}

fn run(
    arm: &Arm,
    model: &RobotObserverModel,
    seed: u64,
    fault: Option<(usize, f64)>,
    comp: bool,
) -> RobotRun {
    let faults = fault
        .map(|(joint, alpha)| JointFault {
            joint,
            alpha,
            start_s: FAULT_S,
        })
        .into_iter()
        .collect();
    let mut cfg = config(arm, seed, faults);
    cfg.fdi = Some(model.clone());
    cfg.comp = comp.then(RobotCompConfig::default);
    let r = robot(arm);
    run_robot(r.clone(), r, &cfg).unwrap()
}

/// A row of a table: joint (1-based), α, alarm tick, joints isolated, α̂, RMS comp/none.
type Expected<'a> = (usize, f64, Option<u64>, &'a [usize], f64, f64);

/// One fault case: the alarm's tick, the joints isolated in order, the first isolation's final
/// α̂, and the tracking RMS after the onset with `comp` over that without (all joints, root sum
/// of squares).
#[derive(Debug, Clone, PartialEq)]
struct Row {
    joint: usize,
    alpha: f64,
    alarm_tick: Option<u64>,
    isolated: Vec<usize>,
    alpha_hat: f64,
    rms_ratio: f64,
    fits: Vec<(f64, f64)>,
}

fn case(arm: &Arm, m: &RobotObserverModel, joint: usize, alpha: f64) -> Row {
    let none = run(arm, m, 1, Some((joint, alpha)), false);
    let comp = run(arm, m, 1, Some((joint, alpha)), true);
    let total = |r: &RobotRun| r.after.rms.iter().map(|x| x * x).sum::<f64>().sqrt();
    let d = comp.diagnosis.as_ref().unwrap();
    // The diagnosis sees the same ticks with and without comp until its first isolation.
    assert_eq!(
        none.diagnosis.as_ref().unwrap().alarms_s.first(),
        d.alarms_s.first()
    );
    Row {
        joint,
        alpha,
        alarm_tick: d.alarms_s.first().map(|t| (t * arm.rate_hz).round() as u64),
        isolated: d.isolations.iter().map(|i| i.1).collect(),
        alpha_hat: d.isolations.first().map_or(0.0, |i| i.2),
        rms_ratio: total(&comp) / total(&none),
        fits: d.fits.clone(),
    }
}

/// Held-out healthy runs (seeds the bands never saw) raise no alarm; returns the largest |τ|
/// per joint over them.
fn assert_no_false_alarm(arm: &Arm, m: &RobotObserverModel) -> Vec<f64> {
    let mut peak = vec![0.0f64; arm.home.len()];
    for seed in 7..=16 {
        let r = run(arm, m, seed, None, false);
        for (p, t) in peak.iter_mut().zip(&r.tau_peak) {
            *p = p.max(*t);
        }
        let d = r.diagnosis.unwrap();
        assert!(
            d.alarms_s.is_empty(),
            "{} healthy seed {seed}: alarms at {:?} s",
            arm.name,
            d.alarms_s
        );
    }
    eprintln!("{} healthy peak |τ| {peak:.3?} N·m", arm.name);
    peak
}

/// The table of one robot: every joint at α = 0.2 and 0.5 from 5 s, against the measured rows.
/// Exact where the in-process loop is exact (ticks, joints); α̂ and the RMS ratio to ±5e-4, a
/// tenth of the smallest difference the table's claims rest on (α̂ within 0.02 of α, comp
/// better than none by ≥ 2 % wherever it acts but UR5 joint 3).
fn check_table(arm: &Arm, expected: &[Expected]) -> Vec<f64> {
    let m = calibrated(arm);
    let peak = assert_no_false_alarm(arm, &m);
    for &(joint, alpha, tick, iso, a_hat, ratio) in expected {
        let row = case(arm, &m, joint - 1, alpha);
        eprintln!(
            "ROW ({}, {alpha:.1}, {:?}, &{:?}, {:.4}, {:.4}),",
            joint,
            row.alarm_tick,
            row.isolated.iter().map(|j| j + 1).collect::<Vec<_>>(),
            row.alpha_hat,
            row.rms_ratio
        );
        let got: Vec<usize> = row.isolated.iter().map(|j| j + 1).collect();
        // A real torque loss is what f̂ = α·τ describes: the fit's R² from 0.5 s after each
        // isolation on stays above 0.98 (lowest measured 0.984, Panda joint 3 at α = 0.5).
        for (end, low) in &row.fits {
            assert!(
                *low > 0.98 && *end > 0.98,
                "{} joint {joint} α {alpha}: fit R² {low} … {end}",
                arm.name
            );
        }
        // Never the wrong joint: every isolation is the faulty one.
        assert!(
            got.iter().all(|&j| j == joint),
            "{} joint {joint} α {alpha}: isolated {got:?}",
            arm.name
        );
        assert_eq!(
            (row.alarm_tick, &got[..]),
            (tick, iso),
            "{} joint {joint} α {alpha}",
            arm.name
        );
        assert!(
            (row.alpha_hat - a_hat).abs() < 5e-4,
            "{} joint {joint} α {alpha}: α̂ {}",
            arm.name,
            row.alpha_hat
        );
        assert!(
            (row.rms_ratio - ratio).abs() < 5e-4,
            "{} joint {joint} α {alpha}: RMS ratio {}",
            arm.name,
            row.rms_ratio
        );
    }
    peak
}

/// Panda at 1 kHz. Joint 7 (the flange) carries under 0.05 N·m on this motion, inside its own
/// 0.05 N·m band floor: its loss is invisible, and barely moves the tracking either.
#[test]
fn the_panda_isolates_every_joint_but_the_flange_and_comp_recovers_the_tracking() {
    let peak = check_table(
        &PANDA,
        &[
            (1, 0.2, Some(8324), &[1], 0.2170, 0.9202),
            (1, 0.5, Some(5056), &[1], 0.5083, 0.4244),
            (2, 0.2, Some(5056), &[2], 0.2135, 0.6935),
            (2, 0.5, Some(5015), &[2], 0.5118, 0.5972),
            (3, 0.2, Some(5019), &[3], 0.2153, 0.4242),
            (3, 0.5, Some(5007), &[3], 0.5116, 0.3699),
            (4, 0.2, Some(5029), &[4], 0.2128, 0.8308),
            (4, 0.5, Some(5010), &[4], 0.5085, 0.4118),
            // Joint 5's 20 % loss leaves the band and comes back once: cleared, then isolated again.
            (5, 0.2, Some(5022), &[5, 5], 0.1975, 0.8667),
            (5, 0.5, Some(5008), &[5], 0.5153, 0.8436),
            (6, 0.2, Some(6065), &[6], 0.2127, 0.5078),
            (6, 0.5, Some(5024), &[6], 0.5083, 0.4532),
            (7, 0.2, None, &[], 0.0, 1.0),
            (7, 0.5, None, &[], 0.0, 1.0),
        ],
    );
    assert!(peak[6] < 0.05, "flange |τ| {} N·m", peak[6]);
}

/// UR5 at 500 Hz (ticks of 2 ms: tick 2500 is the onset). Its wrist joints 4–6 carry under
/// 1 N·m on this motion: 20 % of that stays inside their calibrated bands.
#[test]
fn the_ur5_isolates_its_loaded_joints_and_comp_recovers_the_tracking() {
    let peak = check_table(
        &UR5,
        &[
            (1, 0.2, Some(4650), &[1], 0.2152, 0.9782),
            (1, 0.5, Some(2883), &[1], 0.5069, 0.7643),
            (2, 0.2, Some(3559), &[2], 0.2139, 0.6109),
            (2, 0.5, Some(2940), &[2], 0.5097, 0.3189),
            // The one case where comp does not help: α̂ 0.213 on a joint the PID already holds.
            (3, 0.2, Some(2517), &[3], 0.2131, 1.0192),
            (3, 0.5, Some(2506), &[3], 0.5080, 0.9611),
            (4, 0.2, None, &[], 0.0, 1.0),
            (4, 0.5, Some(3156), &[4], 0.5085, 0.7058),
            (5, 0.2, None, &[], 0.0, 1.0),
            (5, 0.5, Some(2519), &[5], 0.5200, 0.7698),
            (6, 0.2, None, &[], 0.0, 1.0),
            (6, 0.5, None, &[], 0.0, 1.0),
        ],
    );
    assert!(peak[3..].iter().all(|&t| t < 1.0), "wrist |τ| {peak:?} N·m");
}

/// Calibration refuses to fit on the watched run's own seed or on nothing.
#[test]
fn calibration_refuses_the_watched_seed_and_an_empty_seed_list() {
    let r = robot(&PANDA);
    let base = RobotObserverModel::uncalibrated(&r, PANDA.rate_hz);
    let cfg = config(&PANDA, 1, vec![]);
    let e = calibrate_observer(&r, &r, &cfg, &base, &[2, 1], 0.5, 0.05).unwrap_err();
    assert!(e.contains("seed 1"), "{e}");
    assert!(calibrate_observer(&r, &r, &cfg, &base, &[], 0.5, 0.05)
        .unwrap_err()
        .contains("no seeds"));
}
