use super::*;
use crate::sim::{PlantConfig, PlantSim};
use robot::Options;

fn panda() -> Robot {
    Robot::shipped("panda", &Options::default()).unwrap()
}

/// A pose inside every Panda joint's limits (joint 4's range is [−3.07, −0.07]).
const PANDA_HOME: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

/// The paper's arm through the URDF path equals the two-link plant (eq. 6's closed forms,
/// the same seeded ±5 % uncertainty) under the same state feedback: the n-joint plant is the
/// two-link plant generalized, not a different model.
#[test]
fn the_paper_arm_through_the_urdf_path_follows_the_two_link_plant() {
    let two = PlantConfig::default();
    let mut a = PlantSim::new(two);
    let cfg = RobotPlantConfig {
        substeps: two.substeps,
        q0: two.q0.to_vec(),
        uncertainty_seed: two.uncertainty_seed,
        uncertainty_bound: two.uncertainty_bound,
        friction: false,
        ..RobotPlantConfig::at(100.0, &two.q0)
    };
    let mut b = RobotPlant::new(
        Robot::shipped("paper-2link", &Options::default()).unwrap(),
        &cfg,
    )
    .unwrap();
    let pd = |t: f64, q: [f64; 2], qd: [f64; 2]| {
        let r = [0.5 * t.sin(), 0.3 * (2.0 * t).cos()];
        [
            200.0 * (r[0] - q[0]) - 20.0 * qd[0] + 60.0,
            80.0 * (r[1] - q[1]) - 8.0 * qd[1] + 10.0,
        ]
    };
    let mut worst: f64 = 0.0;
    for _ in 0..1000 {
        let t = a.time();
        let ta = pd(t, a.q(), a.qd());
        let tb = pd(t, [b.q()[0], b.q()[1]], [b.qd()[0], b.qd()[1]]);
        a.advance(Some(ta));
        b.advance(&tb);
        for j in 0..2 {
            worst = worst.max((a.q()[j] - b.q()[j]).abs());
        }
    }
    eprintln!("paper arm, 10 s: URDF plant vs two-link plant, max |Δq| {worst:.3e} rad");
    // Measured 1.7e-16 rad: the closed forms and the RNEA/ABA differ in rounding only. Bound
    // 1e-12: rounding may grow along another trajectory, a modelling difference would not fit.
    assert!(worst < 1e-12, "{worst:e}");
}

/// The Panda without gravity, set moving by a 50 ms push and then let go (no torque), with or
/// without its URDF friction; and its kinetic energy ½q̇ᵀM(q)q̇.
fn coasting_panda(friction: bool) -> (RobotPlant, impl FnMut(&RobotPlant) -> f64) {
    let r = Robot::shipped(
        "panda",
        &Options {
            gravity: [0.0; 3],
            ..Options::default()
        },
    )
    .unwrap();
    let mut cfg = RobotPlantConfig::at(1000.0, &PANDA_HOME);
    cfg.uncertainty_bound = 0.0;
    cfg.friction = friction;
    let mut p = RobotPlant::new(r.clone(), &cfg).unwrap();
    for _ in 0..50 {
        p.advance(&[2.0, -3.0, 1.0, 2.0, 0.5, -0.5, 0.2]);
    }
    let mut ws = Workspace::default();
    let energy = move |p: &RobotPlant| {
        let mut m = [0.0; 49];
        r.mass_matrix(&mut ws, p.q(), &mut m);
        (0..49)
            .map(|k| 0.5 * p.qd()[k / 7] * m[k] * p.qd()[k % 7])
            .sum::<f64>()
    };
    (p, energy)
}

#[test]
fn an_undamped_unforced_arm_without_gravity_keeps_its_energy() {
    let (mut p, mut energy) = coasting_panda(false);
    let e0 = energy(&p);
    let mut worst: f64 = 0.0;
    for _ in 0..2000 {
        p.advance(&[0.0; 7]);
        worst = worst.max(((energy(&p) - e0) / e0).abs());
    }
    eprintln!("panda, 2 s unforced at 1 kHz RK4: energy drift {worst:.3e} of {e0:.3} J");
    // Measured 6.0e-15 relative (RK4 at h = 1 ms on a slow, smooth motion): rounding, not
    // truncation. Bound 1e-12, about 170× that.
    assert!(e0 > 0.01 && worst < 1e-12, "{worst:e} of {e0}");
}

/// The URDF's damping and friction only take energy out: with gravity off and no torque, the
/// kinetic energy never rises and ends below where it started.
#[test]
fn friction_only_takes_energy_out() {
    let (mut p, mut energy) = coasting_panda(true);
    assert!(p.robot().joints().iter().all(|j| j.damping > 0.0));
    let e0 = energy(&p);
    let mut prev = e0;
    for _ in 0..2000 {
        p.advance(&[0.0; 7]);
        let e = energy(&p);
        // RK4's own error (1e-12 relative, the test above) is the only allowed rise.
        assert!(e <= prev * (1.0 + 1e-12), "energy rose from {prev} to {e}");
        prev = e;
    }
    eprintln!("panda with its URDF damping (0.003 N·m·s/rad): energy {e0:.4} → {prev:.4} J in 2 s");
    assert!(prev < e0 * 0.999, "{e0} → {prev}");
}

#[test]
fn a_fault_scales_its_joint_from_its_start_and_the_drive_clamps_to_the_effort_limit() {
    let mut cfg = RobotPlantConfig::at(1000.0, &PANDA_HOME);
    cfg.faults = vec![JointFault {
        joint: 3,
        alpha: 0.4,
        start_s: 0.005,
    }];
    let mut p = RobotPlant::new(panda(), &cfg).unwrap();
    let tau = [1.0, 2.0, 3.0, 10.0, 1.0, 500.0, 1.0];
    p.advance(&tau);
    // The Panda's joint 6 is limited to 12 N·m by its URDF.
    assert_eq!(p.tau_applied(), &[1.0, 2.0, 3.0, 10.0, 1.0, 12.0, 1.0]);
    for _ in 0..5 {
        p.advance(&tau);
    }
    let a = p.tau_applied();
    assert_eq!(a[3], 10.0 * 0.6);
    assert_eq!([a[0], a[1], a[2], a[4], a[6]], [1.0, 2.0, 3.0, 1.0, 1.0]);
}

#[test]
fn bad_configs_are_refused_naming_the_value() {
    let err = |cfg: RobotPlantConfig| RobotPlant::new(panda(), &cfg).unwrap_err().to_string();
    let ok = RobotPlantConfig::at(1000.0, &PANDA_HOME);
    assert!(err(RobotPlantConfig {
        rate_hz: 2000.0,
        ..ok.clone()
    })
    .contains("2000 Hz"));
    assert!(err(RobotPlantConfig {
        q0: vec![0.0; 6],
        ..ok.clone()
    })
    .contains("6 entries"));
    let mut q0 = PANDA_HOME.to_vec();
    q0[3] = 0.5;
    let e = err(RobotPlantConfig { q0, ..ok.clone() });
    assert!(
        e.contains("joint 4") && e.contains("panda_joint4") && e.contains("0.5"),
        "{e}"
    );
    let f = |joint, alpha, start_s| RobotPlantConfig {
        faults: vec![JointFault {
            joint,
            alpha,
            start_s,
        }],
        ..ok.clone()
    };
    let e = err(f(8, 0.5, 1.0));
    assert!(e.contains("joint 9") && e.contains("1..=7"), "{e}");
    assert!(err(f(2, 1.5, 1.0)).contains("alpha 1.5"));
    assert!(err(f(2, 0.5, f64::NAN)).contains("NaN"));
}

/// A payload picked up at its start time loads the arm from then on: held by the unloaded
/// gravity torque the arm stays put before the pick-up and sags after it; held by the loaded
/// one it stays put after it.
#[test]
fn a_payload_loads_the_arm_from_its_pick_up_on() {
    let r = panda();
    let mut cfg = RobotPlantConfig::at(1000.0, &PANDA_HOME);
    cfg.uncertainty_bound = 0.0;
    cfg.payload = Some(TipPayload {
        mass_kg: 0.6,
        com: [0.0; 3],
        start_s: 0.05,
    });
    let mut ws = Workspace::default();
    let (mut g, mut gl) = ([0.0; 7], [0.0; 7]);
    r.gravity_torque(&mut ws, &PANDA_HOME, &mut g);
    r.with_tip_payload(0.6, [0.0; 3])
        .unwrap()
        .gravity_torque(&mut ws, &PANDA_HOME, &mut gl);
    let moved = |p: &RobotPlant| {
        p.q()
            .iter()
            .zip(PANDA_HOME)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    };
    let mut unloaded = RobotPlant::new(r.clone(), &cfg).unwrap();
    let mut loaded = RobotPlant::new(r, &cfg).unwrap();
    for _ in 0..50 {
        unloaded.advance(&g);
        loaded.advance(&g);
    }
    assert!(
        moved(&unloaded) < 1e-12,
        "before the pick-up: {}",
        moved(&unloaded)
    );
    for _ in 0..100 {
        unloaded.advance(&g);
        loaded.advance(&gl);
    }
    assert!(
        moved(&loaded) < 1e-12,
        "held by the loaded g: {}",
        moved(&loaded)
    );
    assert!(
        moved(&unloaded) > 1e-4,
        "the payload's weight: {}",
        moved(&unloaded)
    );
    let bad = RobotPlantConfig {
        payload: Some(TipPayload {
            mass_kg: -1.0,
            com: [0.0; 3],
            start_s: 1.0,
        }),
        ..cfg
    };
    let e = RobotPlant::new(panda(), &bad).unwrap_err().to_string();
    assert!(e.starts_with("payload: ") && e.contains("-1 kg"), "{e}");
}

/// An encoder outlier is one sample of one joint's reading: the arm itself does not move
/// differently, and the tick before and after read the true angle.
#[test]
fn an_encoder_spike_corrupts_one_reading_and_not_the_arm() {
    use crate::robot_nuisance::EncoderSpike;
    let r = panda();
    let mut g = [0.0; 7];
    r.gravity_torque(&mut Workspace::default(), &PANDA_HOME, &mut g);
    let mut cfg = RobotPlantConfig::at(1000.0, &PANDA_HOME);
    let mut clean = RobotPlant::new(r.clone(), &cfg).unwrap();
    cfg.nuisance.spikes = vec![EncoderSpike {
        joint: 2,
        rad: 4e-3,
        at_s: 0.05,
    }];
    let mut spiked = RobotPlant::new(r, &cfg).unwrap();
    for k in 0..100u64 {
        assert_eq!(spiked.q(), clean.q(), "tick {k}: the arm moved differently");
        for j in 0..7 {
            let d = spiked.q_measured()[j] - spiked.q()[j];
            let want = if k == 50 && j == 2 { 4e-3 } else { 0.0 };
            assert_eq!(d, want, "tick {k} joint {}", j + 1);
        }
        assert_eq!(clean.q_measured(), clean.q());
        spiked.advance(&g);
        clean.advance(&g);
    }
}

/// A contact acts through J_vᵀF: an arm held against gravity by g − J_vᵀF stays put while the
/// force pushes (and only then), and sags once it is gone; held by g alone it moves under it.
#[test]
fn a_tip_contact_loads_the_joints_through_the_jacobian_transpose() {
    use crate::robot_nuisance::TipContact;
    let r = panda();
    let mut ws = Workspace::default();
    let mut g = [0.0; 7];
    r.gravity_torque(&mut ws, &PANDA_HOME, &mut g);
    let mut jv = [0.0; 21];
    r.tip_jacobian_linear(&mut ws, &PANDA_HOME, &mut jv);
    let force = [5.0, -8.0, 20.0];
    let mut held = g;
    for j in 0..7 {
        held[j] -= (0..3).map(|k| jv[k * 7 + j] * force[k]).sum::<f64>();
    }
    let mut cfg = RobotPlantConfig::at(1000.0, &PANDA_HOME);
    cfg.uncertainty_bound = 0.0;
    cfg.friction = false;
    cfg.nuisance.contacts = vec![TipContact {
        force,
        start_s: 0.0,
        duration_s: 0.1,
    }];
    let moved = |p: &RobotPlant| {
        p.q()
            .iter()
            .zip(PANDA_HOME)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    };
    let mut a = RobotPlant::new(r.clone(), &cfg).unwrap();
    let mut b = RobotPlant::new(r.clone(), &cfg).unwrap();
    for _ in 0..100 {
        a.advance(&held);
        b.advance(&g);
    }
    // Only round-off: J_v is evaluated at the stage's q, which stays the home pose.
    assert!(moved(&a) < 1e-12, "held through the contact: {}", moved(&a));
    assert!(moved(&b) > 1e-4, "the contact's push: {}", moved(&b));
    for _ in 0..50 {
        a.advance(&held);
    }
    assert!(moved(&a) > 1e-5, "after the contact: {}", moved(&a));
    cfg.nuisance.contacts[0].duration_s = -0.1;
    let e = RobotPlant::new(r, &cfg).unwrap_err().to_string();
    assert!(e.contains("duration -0.1"), "{e}");
}

/// Friction that drifts scales the URDF's friction torque: a coasting Panda whose friction has
/// fallen by half loses less energy to it than the one with its URDF friction.
#[test]
fn friction_drift_scales_the_friction_the_arm_feels() {
    use crate::robot_nuisance::FrictionDrift;
    let r = Robot::shipped(
        "panda",
        &Options {
            gravity: [0.0; 3],
            ..Options::default()
        },
    )
    .unwrap();
    let mut cfg = RobotPlantConfig::at(1000.0, &PANDA_HOME);
    cfg.uncertainty_bound = 0.0;
    cfg.qd0 = vec![0.5; 7];
    let energy = |p: &RobotPlant| {
        let mut m = [0.0; 49];
        p.robot()
            .mass_matrix(&mut Workspace::default(), p.q(), &mut m);
        let qd = p.qd();
        (0..7)
            .map(|i| {
                (0..7)
                    .map(|k| 0.5 * qd[i] * m[i * 7 + k] * qd[k])
                    .sum::<f64>()
            })
            .sum::<f64>()
    };
    let mut urdf = RobotPlant::new(r.clone(), &cfg).unwrap();
    cfg.nuisance.friction_drift = Some(FrictionDrift {
        change: -0.5,
        over_s: 0.01,
    });
    let mut warm = RobotPlant::new(r, &cfg).unwrap();
    let e0 = energy(&urdf);
    for _ in 0..1000 {
        urdf.advance(&[0.0; 7]);
        warm.advance(&[0.0; 7]);
    }
    let (lost_urdf, lost_warm) = (e0 - energy(&urdf), e0 - energy(&warm));
    eprintln!("energy lost in 1 s: URDF friction {lost_urdf:.5} J, half of it {lost_warm:.5} J");
    assert!(lost_warm > 0.0 && lost_warm < 0.6 * lost_urdf && lost_warm > 0.4 * lost_urdf);
}
