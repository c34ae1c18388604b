//! Nuisance events that are not actuator faults (issue 25), on the n-joint stack in process:
//! encoder outliers, contacts at the tip, friction drift. Bands fitted on healthy runs without
//! any nuisance (seeds 2–6), the watched runs on seed 1 or held-out seeds. Every figure is
//! measured by the run and pinned; docs/ROBOTS.md, "Nuisances", gives them.

use fdi::robot_observer::RobotObserverModel;
use plant::robot_nuisance::{EncoderSpike, FrictionDrift};
use robot::Robot;
use sim::robot_calibrate::calibrate_observer;
use sim::robot_loop::{run_robot, run_robot_probed, DiagnosisRun, RobotLoopConfig};
use sim::robot_nuisance::{draw_contact, ContactRanges};

use crate::common;
use common::{friction_panda, loop_config, robot, Arm, PANDA, UR5};

/// The contact hypothesis's force bound in these tests (N): above the family's 30 N.
const CONTACT_MAX_N: f64 = 50.0;

fn diagnose(r: &Robot, cfg: &RobotLoopConfig) -> DiagnosisRun {
    run_robot(r.clone(), r.clone(), cfg)
        .unwrap()
        .diagnosis
        .unwrap()
}

/// (alarm times, (time, 1-based joint) per isolation): what a comparison of two runs needs.
type Events = (Vec<f64>, Vec<(f64, usize)>);

fn events(d: &DiagnosisRun) -> Events {
    let iso = d.isolations.iter().map(|i| (i.0, i.1 + 1)).collect();
    (d.alarms_s.clone(), iso)
}

const SPIKES_MRAD: [f64; 6] = [0.5, 1.0, 2.0, 3.0, 4.0, 5.0];

/// A single encoder outlier of 0.5–5 mrad, either sign, on any joint: never an alarm on the
/// healthy Panda. The largest residual it leaves, in units of the band edge on its side, is
/// pinned (measured 0.392: −5 mrad on joint 2, seen on joint 1) to ±0.005 and bounded by 0.5,
/// so the margin to an alarm is visible. The n-joint plant reports the drive's velocity, not a
/// difference of positions, so the spike enters the residual through M(q)q̇ and h(q) and the
/// controller's one-tick answer to it only.
#[test]
fn a_single_encoder_outlier_never_raises_an_alarm_on_the_healthy_panda() {
    let arm = &PANDA;
    let m = common::nominal_bands(arm);
    let r = robot(arm);
    let mut worst = (0.0f64, 0usize, 0.0f64, 0usize);
    for joint in 0..7 {
        for mrad in SPIKES_MRAD.iter().flat_map(|m| [-m, *m]) {
            let mut cfg = loop_config(arm, 1, 7.0, None);
            cfg.plant.nuisance.spikes = vec![EncoderSpike {
                joint,
                rad: mrad * 1e-3,
                at_s: 6.0,
            }];
            cfg.fdi = Some(m.clone());
            let run = run_robot_probed(r.clone(), r.clone(), &cfg, |t, d| {
                if t + 1e-9 >= 6.0 {
                    for j in 0..7 {
                        let (lo, hi) = m.bands[j];
                        let x = if d.r[j] > 0.0 {
                            d.r[j] / hi
                        } else {
                            d.r[j] / lo
                        };
                        if x > worst.0 {
                            worst = (x, joint, mrad, j);
                        }
                    }
                }
            })
            .unwrap();
            let d = run.diagnosis.unwrap();
            assert!(
                d.alarms_s.is_empty() && d.isolations.is_empty(),
                "{mrad} mrad on joint {}: {:?}",
                joint + 1,
                events(&d)
            );
        }
    }
    let (x, joint, mrad, seen) = worst;
    eprintln!(
        "largest residual after a spike: {x:.3} of the band edge ({mrad} mrad on joint {}, on joint {})",
        joint + 1,
        seen + 1
    );
    assert!(x < 0.5, "{x}");
    assert!((x - 0.392).abs() < 0.005, "{x}");
}

/// With a 50 % loss on joint 4 from 5 s (alarm 5.010 s, isolated 5.110 s), one outlier of
/// any size and sign on any joint, inside the isolation window (5.05 s) or with the isolation
/// standing (7 s), changes neither the alarms nor the isolations.
#[test]
fn a_single_encoder_outlier_never_drops_or_moves_an_alarm_during_a_real_fault() {
    let arm = &PANDA;
    let m = common::nominal_bands(arm);
    let r = robot(arm);
    let faulty = |spike: Option<EncoderSpike>| {
        let mut cfg = loop_config(arm, 1, 8.0, None);
        cfg.plant.faults = common::faults(Some((3, 0.5)), 5.0);
        cfg.plant.nuisance.spikes = spike.into_iter().collect();
        cfg.fdi = Some(m.clone());
        events(&diagnose(&r, &cfg))
    };
    let clean = faulty(None);
    assert_eq!(clean.0.len(), 1, "{clean:?}");
    assert_eq!(clean.1.iter().map(|i| i.1).collect::<Vec<_>>(), [4]);
    for at_s in [5.05, 7.0] {
        for joint in 0..7 {
            for mrad in SPIKES_MRAD.iter().flat_map(|m| [-m, *m]) {
                let got = faulty(Some(EncoderSpike {
                    joint,
                    rad: mrad * 1e-3,
                    at_s,
                }));
                assert_eq!(got, clean, "{mrad} mrad on joint {} at {at_s} s", joint + 1);
            }
        }
    }
}

/// How a run with one contact ended: (classified as a contact with nothing isolated, a joint
/// isolated, no alarm at all).
fn classify(arm: &Arm, m: &RobotObserverModel, contact_max_n: f64) -> (usize, usize, usize) {
    let r = robot(arm);
    let (mut contact, mut isolated, mut quiet) = (0, 0, 0);
    for seed in 1000..1020 {
        let ev = draw_contact(seed, &ContactRanges::issue25(4.0, 9.0));
        let mut cfg = loop_config(arm, 1, 11.0, None);
        cfg.plant.nuisance.contacts = vec![ev];
        let mut model = m.clone();
        model.contact_max_n = contact_max_n;
        cfg.fdi = Some(model);
        let d = diagnose(&r, &cfg);
        eprintln!(
            "{} contact seed {seed} ({:.1?} N at {:.3} s for {:.3} s): {:?}, contacts {:?}",
            arm.name,
            ev.force,
            ev.start_s,
            ev.duration_s,
            events(&d),
            d.contacts
        );
        if !d.isolations.is_empty() {
            isolated += 1;
        } else if !d.contacts.is_empty() {
            contact += 1;
        } else if d.alarms_s.is_empty() {
            quiet += 1;
        }
    }
    (contact, isolated, quiet)
}

/// 20 contacts per arm (seeds 1000–1019: 50–500 ms, 5–30 N, any direction, from 4–9 s):
/// without the hypothesis every one isolates a healthy joint; with it, the Panda takes all 20
/// for contacts and the UR5 18 (2 still isolate joint 1). Pinned exactly.
#[test]
fn contacts_at_the_tip_are_contacts_with_the_hypothesis_and_faults_without() {
    for (arm, on) in [(&PANDA, (20, 0, 0)), (&UR5, (18, 2, 0))] {
        let m = common::nominal_bands(arm);
        let off = classify(arm, &m, 0.0);
        let with = classify(arm, &m, CONTACT_MAX_N);
        eprintln!(
            "{}: contact / isolated / no alarm: off {off:?}, on {with:?}",
            arm.name
        );
        assert_eq!(off, (0, 20, 0), "{}", arm.name);
        assert_eq!(with, on, "{}", arm.name);
    }
}

/// The fault tables of tests/robot_diagnosis.rs (every joint, α 0.2 and 0.5, from 5 s, seed 1)
/// with the contact hypothesis on: every case the same alarms and isolations as without it, and
/// no contact recognized.
#[test]
fn real_losses_are_not_taken_for_contacts() {
    // (arm, 1-based joint, α): the cases that change.
    let mut changed = Vec::new();
    for arm in [&PANDA, &UR5] {
        let m = common::nominal_bands(arm);
        let r = robot(arm);
        for alpha in [0.2, 0.5] {
            for j in 0..arm.home.len() {
                let run = |contact_max_n| {
                    let mut cfg = loop_config(arm, 1, 12.0, Some(5.0));
                    cfg.plant.faults = common::faults(Some((j, alpha)), 5.0);
                    let mut model = m.clone();
                    model.contact_max_n = contact_max_n;
                    cfg.fdi = Some(model);
                    diagnose(&r, &cfg)
                };
                let (off, on) = (run(0.0), run(CONTACT_MAX_N));
                if events(&off) != events(&on) {
                    eprintln!(
                        "{} joint {} α {alpha}: off {:?}, on {:?} contacts {:?}",
                        arm.name,
                        j + 1,
                        events(&off),
                        events(&on),
                        on.contacts
                    );
                    changed.push((arm.name, j + 1, alpha));
                } else {
                    assert!(on.contacts.is_empty(), "{} joint {}", arm.name, j + 1);
                }
            }
        }
    }
    // Before CONTACT_MIN_N three weak (α = 0.2) losses changed: Panda joint 1 (taken for a
    // contact, never isolated), Panda joint 5's second episode and UR5 joint 1 (isolated 1.1 s
    // late, after CONTACT_MAX_S), their fitted forces 0.01–0.02 N.
    assert!(changed.is_empty(), "{changed:?}");
}

/// On `common::friction_panda`, the diagnosis's model and bands fitted on that arm. Held-out
/// healthy runs (seeds 7–16), friction drifting smoothly by `change` over the 12 s run: the runs
/// that alarm, pinned.
#[test]
fn friction_drift_of_30_percent_leaves_the_bands_and_10_percent_does_not() {
    let arm = &PANDA;
    let r = friction_panda();
    assert!(r
        .joints()
        .iter()
        .all(|j| j.friction == 0.5 && j.damping == 0.1));
    let base = RobotObserverModel::uncalibrated(&r, arm.rate_hz);
    let cal = loop_config(arm, 1, 12.0, None);
    let m = calibrate_observer(&r, &r, &cal, &base, &[2, 3, 4, 5, 6], 0.5, 0.05)
        .unwrap()
        .model;
    for (change, alarmed) in [
        (None, 0),
        (Some(-0.1), 0),
        (Some(-0.3), 10),
        (Some(0.3), 10),
    ] {
        let mut n_alarmed = 0;
        let mut joints = Vec::new();
        for seed in 7..=16 {
            let mut cfg = loop_config(arm, seed, 12.0, None);
            cfg.plant.nuisance.friction_drift = change.map(|change| FrictionDrift {
                change,
                over_s: 12.0,
            });
            cfg.fdi = Some(m.clone());
            let d = diagnose(&r, &cfg);
            if !d.alarms_s.is_empty() {
                n_alarmed += 1;
            }
            joints.extend(d.isolations.iter().map(|i| i.1 + 1));
            eprintln!("friction drift {change:?} seed {seed}: {:?}", events(&d));
        }
        eprintln!(
            "friction drift {change:?}: {n_alarmed} of 10 healthy runs alarm, isolating {joints:?}"
        );
        assert_eq!(n_alarmed, alarmed, "drift {change:?}");
        assert!(
            joints.iter().all(|j| *j == 1),
            "drift {change:?}: {joints:?}"
        );
    }
}
