//! A payload is not a fault: the Panda (1 kHz) and the UR5 (500 Hz) pick up 20 % of their rated
//! payload at the tip with every joint healthy. The momentum diagnosis without the payload
//! hypothesis takes the payload's weight for a torque loss on a healthy joint; with it, it
//! recognizes the change, estimates the mass and isolates nothing, and it still isolates a
//! real fault, on the loaded arm too. Bands from healthy unloaded runs on other seeds.

use fdi::robot_observer::RobotObserverModel;
use ftc::robot_comp::RobotCompConfig;
use plant::robot_plant::{JointFault, TipPayload};
use sim::robot_loop::{run_robot, DiagnosisRun, RobotLoopConfig};

use crate::common;
use common::{loop_config, robot, Arm, PANDA, UR5};

/// 20 % of the maker's rated payload: Panda 0.6 of 3 kg, UR5 1.0 of 5 kg.
fn payload_kg(arm: &Arm) -> f64 {
    0.2 * arm.rated_kg
}

fn config(arm: &Arm, seed: u64, duration_s: f64) -> RobotLoopConfig {
    loop_config(arm, seed, duration_s, None)
}

struct Case {
    seed: u64,
    duration_s: f64,
    payload_at: Option<f64>,
    fault: Option<(usize, f64, f64)>,
    payload_max: f64,
    comp: bool,
}

fn run(arm: &Arm, m: &RobotObserverModel, c: Case) -> (DiagnosisRun, f64) {
    let mut cfg = config(arm, c.seed, c.duration_s);
    cfg.plant.payload = c.payload_at.map(|start_s| TipPayload {
        mass_kg: payload_kg(arm),
        com: [0.0; 3],
        start_s,
    });
    cfg.plant.faults = c
        .fault
        .map(|(joint, alpha, start_s)| JointFault {
            joint,
            alpha,
            start_s,
        })
        .into_iter()
        .collect();
    let mut model = m.clone();
    model.payload_max_kg = c.payload_max;
    cfg.fdi = Some(model);
    cfg.comp = c.comp.then(RobotCompConfig::default);
    cfg.split_s = c.payload_at.or(c.fault.map(|f| f.2));
    let r = robot(arm);
    let run = run_robot(r.clone(), r, &cfg).unwrap();
    let rms = run.after.rms.iter().map(|x| x * x).sum::<f64>().sqrt();
    (run.diagnosis.unwrap(), rms)
}

fn fmt(d: &DiagnosisRun) -> String {
    format!(
        "alarms {:?} isolations {:?} payload {:?} fits {:?}",
        d.alarms_s,
        d.isolations
            .iter()
            .map(|(t, j, a)| format!("j{} at {t:.3} α̂ {a:.3}", j + 1))
            .collect::<Vec<_>>(),
        d.payload_changes,
        d.fits
    )
}

fn case(payload_at: Option<f64>, fault: Option<(usize, f64, f64)>, payload_max: f64) -> Case {
    Case {
        seed: 1,
        duration_s: 12.0,
        payload_at,
        fault,
        payload_max,
        comp: false,
    }
}

/// (joint 1-based, α̂) of every isolation.
fn isolated(d: &DiagnosisRun) -> Vec<(usize, f64)> {
    d.isolations.iter().map(|i| (i.1 + 1, i.2)).collect()
}

/// The payload picked up at 5 s on a healthy arm. Without the hypothesis: one healthy joint
/// isolated with a large α̂, and `comp` then boosts it (on the UR5 the tracking gets worse).
/// With it: one payload change at the end of the alarm's window, its mass within 2.5 % of the
/// truth, nothing isolated, and the tracking exactly that of the uncompensated arm.
/// `expected`: (isolated joint, its α̂, its fit's lowest R², RMS with comp / without, change
/// time s, mass kg), all
/// measured; α̂, the ratio and the mass to ±5e-4, a tenth of the smallest difference a claim
/// rests on (the UR5's +15 % from comp, the mass 1.5–2.4 % low).
fn payload_is_not_a_fault(arm: &Arm, expected: (usize, f64, f64, f64, f64, f64)) {
    let (joint, a_hat, fit, comp_ratio, change_s, kg) = expected;
    let m = common::nominal_bands(arm);
    let (off, rms_off) = run(arm, &m, case(Some(5.0), None, 0.0));
    eprintln!("{} payload, hypothesis off: {}", arm.name, fmt(&off));
    let got = isolated(&off);
    assert_eq!(got.len(), 1, "{}: {got:?}", arm.name);
    assert_eq!(
        got[0].0, joint,
        "{}: the payload isolates a healthy joint",
        arm.name
    );
    assert!(
        (got[0].1 - a_hat).abs() < 5e-4,
        "{}: α̂ {}",
        arm.name,
        got[0].1
    );
    // How well f̂ = α̂·τ fits that wrong isolation: the lowest R² from 0.5 s after it.
    let low_fit = off.fits[0].1;
    eprintln!("{} wrong isolation: lowest fit R² {low_fit:.4}", arm.name);
    assert!((low_fit - fit).abs() < 5e-4, "{}: {low_fit}", arm.name);
    let (_, rms_comp) = run(
        arm,
        &m,
        Case {
            comp: true,
            ..case(Some(5.0), None, 0.0)
        },
    );
    let ratio = rms_comp / rms_off;
    eprintln!("{} comp on the wrong joint: RMS ratio {ratio:.4}", arm.name);
    assert!((ratio - comp_ratio).abs() < 5e-4, "{}: {ratio}", arm.name);

    let on = Case {
        comp: true,
        ..case(Some(5.0), None, arm.rated_kg)
    };
    let (d, rms_on) = run(arm, &m, on);
    eprintln!("{} payload, hypothesis on: {}", arm.name, fmt(&d));
    assert!(d.isolations.is_empty(), "{}: {}", arm.name, fmt(&d));
    assert_eq!(d.payload_changes.len(), 1, "{}: {}", arm.name, fmt(&d));
    let (t, est) = d.payload_changes[0];
    assert_eq!(
        (t * arm.rate_hz).round(),
        (change_s * arm.rate_hz).round(),
        "{}",
        arm.name
    );
    assert!((est - kg).abs() < 5e-4, "{}: {est} kg", arm.name);
    assert!(
        (est / payload_kg(arm) - 1.0).abs() < 0.025,
        "{}: {est} kg",
        arm.name
    );
    // Nothing isolated, so comp never acted: the same arithmetic as no compensation at all.
    assert_eq!(rms_on, rms_off, "{}", arm.name);
}

#[test]
fn the_panda_takes_its_payload_for_a_payload_with_the_hypothesis_and_for_a_fault_without() {
    payload_is_not_a_fault(&PANDA, (5, 0.3160, 0.3408, 0.7625, 5.114, 0.5856));
}

#[test]
fn the_ur5_takes_its_payload_for_a_payload_with_the_hypothesis_and_for_a_fault_without() {
    payload_is_not_a_fault(&UR5, (4, 0.7705, 0.9877, 1.1547, 5.104, 0.9852));
}

/// A payload at 4 s, then a 50 % loss on joint 4 at 8 s: the payload is recognized, and the
/// fault on the loaded arm is isolated on its joint with its α̂. With the hypothesis on, a fault
/// alone is never taken for a payload (every joint at α = 0.5, the isolations of
/// tests/robot_diagnosis.rs), and 10 held-out healthy runs raise nothing.
fn faults_still_isolate(arm: &Arm, after_payload: (f64, f64, f64), isolations: &[Option<u64>]) {
    let (change_s, kg, a_hat) = after_payload;
    let m = common::nominal_bands(arm);
    let c = Case {
        duration_s: 14.0,
        ..case(Some(4.0), Some((3, 0.5, 8.0)), arm.rated_kg)
    };
    let (d, _) = run(arm, &m, c);
    eprintln!("{} payload then joint 4: {}", arm.name, fmt(&d));
    assert_eq!(d.payload_changes.len(), 1, "{}", fmt(&d));
    assert_eq!(
        (d.payload_changes[0].0 * arm.rate_hz).round(),
        (change_s * arm.rate_hz).round()
    );
    assert!((d.payload_changes[0].1 - kg).abs() < 5e-4, "{}", fmt(&d));
    let got = isolated(&d);
    assert_eq!(got.len(), 1, "{}", fmt(&d));
    assert_eq!(got[0].0, 4);
    assert!(
        (got[0].1 - a_hat).abs() < 5e-4,
        "α̂ {}: {}",
        got[0].1,
        fmt(&d)
    );
    for (j, want) in isolations.iter().enumerate() {
        let (d, _) = run(arm, &m, case(None, Some((j, 0.5, 5.0)), arm.rated_kg));
        assert!(
            d.payload_changes.is_empty(),
            "{} joint {}: {}",
            arm.name,
            j + 1,
            fmt(&d)
        );
        let alarm = d.alarms_s.first().map(|t| (t * arm.rate_hz).round() as u64);
        assert_eq!(alarm, *want, "{} joint {}", arm.name, j + 1);
        let joints: Vec<usize> = isolated(&d).iter().map(|i| i.0).collect();
        let expect: Vec<usize> = want.map(|_| j + 1).into_iter().collect();
        assert_eq!(joints, expect, "{} joint {}", arm.name, j + 1);
    }
    for seed in 7..=16 {
        let (d, _) = run(
            arm,
            &m,
            Case {
                seed,
                ..case(None, None, arm.rated_kg)
            },
        );
        assert!(
            d.alarms_s.is_empty() && d.payload_changes.is_empty(),
            "{} healthy seed {seed}: {}",
            arm.name,
            fmt(&d)
        );
    }
}

#[test]
fn the_panda_still_isolates_faults_with_the_payload_hypothesis_on() {
    let alarms = [
        Some(5056),
        Some(5015),
        Some(5007),
        Some(5010),
        Some(5008),
        Some(5024),
        None,
    ];
    faults_still_isolate(&PANDA, (4.125, 0.5919, 0.5187), &alarms);
}

#[test]
fn the_ur5_still_isolates_faults_with_the_payload_hypothesis_on() {
    let alarms = [
        Some(2883),
        Some(2940),
        Some(2506),
        Some(3156),
        Some(2519),
        None,
    ];
    faults_still_isolate(&UR5, (4.104, 0.9888, 0.5140), &alarms);
}
