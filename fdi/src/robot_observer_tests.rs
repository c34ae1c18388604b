//! The n-joint observer's unit tests (kept apart to keep robot_observer.rs short).

use super::*;
use robot::Workspace;

const Q: [f64; 7] = [0.0, -0.5, 0.0, -2.0, 0.0, 1.6, 0.8];

fn panda() -> Robot {
    Robot::shipped("panda", &robot::Options::default()).unwrap()
}

fn banded(robot: &Robot, w: f64) -> RobotObserverModel {
    let mut m = RobotObserverModel::uncalibrated(robot, 1000.0);
    m.bands = vec![(-w, w); robot.dof()];
    m
}

/// The Panda held at rest by a controller that settled on g/(1 − α) for a joint that lost α:
/// the alarm, the isolated joint and α̂ follow from the residual alone.
fn hold(obs: &mut RobotObserver, from: u64, to: u64, lost: Option<(usize, f64)>) -> RobotDiagnosis {
    let robot = panda();
    let mut g = [0.0; 7];
    robot.gravity_torque(&mut Workspace::default(), &Q, &mut g);
    if let Some((j, a)) = lost {
        g[j] /= 1.0 - a;
    }
    let mut out = RobotDiagnosis::default();
    for k in from..to {
        let tau = if k == 0 { None } else { Some(&g[..]) };
        out = obs.step(k as f64 * 1e-3, &Q, &[0.0; 7], tau);
    }
    out
}

#[test]
fn a_held_panda_isolates_the_joint_that_lost_torque_and_estimates_alpha() {
    let robot = panda();
    let mut obs = RobotObserver::new(robot.clone(), banded(&robot, 0.5), 1000.0).unwrap();
    let healthy = hold(&mut obs, 0, 2000, None);
    assert!(!healthy.alarm);
    let out = hold(&mut obs, 2000, 4000, Some((3, 0.3)));
    assert!(out.alarm);
    let alarm = out.alarm_s.unwrap();
    assert!((2.0..2.05).contains(&alarm), "alarm at {alarm} s");
    assert_eq!(out.isolated, Some(3));
    assert!(
        (out.alpha_hat[3] - 0.3).abs() < 0.01,
        "α̂ {}",
        out.alpha_hat[3]
    );
    assert!(out
        .alpha_hat
        .iter()
        .enumerate()
        .all(|(j, a)| j == 3 || *a == 0.0));
}

#[test]
fn a_fault_that_stops_clears_the_alarm_and_rearms() {
    let robot = panda();
    let mut m = banded(&robot, 0.5);
    m.clear_after_s = 0.5;
    let mut obs = RobotObserver::new(robot, m, 1000.0).unwrap();
    hold(&mut obs, 0, 2000, None);
    assert_eq!(hold(&mut obs, 2000, 3000, Some((1, 0.4))).isolated, Some(1));
    let cleared = hold(&mut obs, 3000, 4000, None);
    assert!(!cleared.alarm && cleared.isolated.is_none());
    assert_eq!(hold(&mut obs, 4000, 5000, Some((3, 0.4))).isolated, Some(3));
}

#[test]
fn no_alarm_before_arm_after_s_however_large_the_residual() {
    let robot = panda();
    let mut obs = RobotObserver::new(robot.clone(), banded(&robot, 0.5), 1000.0).unwrap();
    assert!(!hold(&mut obs, 0, 999, Some((3, 0.5))).alarm);
    assert!(hold(&mut obs, 999, 1100, Some((3, 0.5))).alarm);
}

#[test]
fn a_model_for_another_robot_rate_or_shape_is_refused_with_both_names() {
    let panda = panda();
    let ur5 = Robot::shipped("ur5", &robot::Options::default()).unwrap();
    let m = banded(&panda, 0.5);
    let e = RobotObserver::new(ur5.clone(), m.clone(), 1000.0).unwrap_err();
    assert!(
        e.contains("'panda'") && e.contains(&format!("'{}'", ur5.name())),
        "{e}"
    );
    let e = RobotObserver::new(panda.clone(), m.clone(), 500.0).unwrap_err();
    assert!(e.contains("1000 Hz") && e.contains("500 Hz"), "{e}");
    let mut bad = m.clone();
    bad.bands[2] = (0.3, 0.1);
    let e = RobotObserver::new(panda.clone(), bad, 1000.0).unwrap_err();
    assert!(e.contains("joint 3"), "{e}");
    let mut edited = m.clone();
    edited.urdf_crc32 ^= 1;
    let e = RobotObserver::new(panda.clone(), edited, 1000.0).unwrap_err();
    assert!(e.contains("CRC-32") && e.contains("refit"), "{e}");
    let mut short = m;
    short.bands.pop();
    assert!(RobotObserver::new(panda, short, 1000.0)
        .unwrap_err()
        .contains("6 joint bands"));
}

/// A residual along the unit payload's is a payload of minus the ratio; one on a single
/// joint, or one with no payload signature, is not.
#[test]
fn the_payload_hypothesis_wins_only_for_a_residual_along_the_unit_payload() {
    let r_u = [0.0, 2.0, 0.0, 1.0, 0.0, 0.3, 0.0];
    let mut h = Hypotheses::default();
    for _ in 0..10 {
        let r: Vec<f64> = r_u.iter().map(|u| -0.6 * u).collect();
        h.add(&r, &r_u);
    }
    assert!((h.payload().unwrap() - 0.6).abs() < 1e-12);
    let mut h = Hypotheses::default();
    h.add(&[0.0, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0], &r_u);
    assert_eq!(h.payload(), None, "a loss on joint 2 alone");
    let mut h = Hypotheses::default();
    h.add(&[0.0, 1.5, 0.0, 0.9, 0.0, 0.0, 0.0], &[0.0; 7]);
    assert_eq!(h.payload(), None, "no payload signature (r_u = 0)");
}

/// The held Panda pushed at its tip for 0.3 s (the controller holding it with g − J_vᵀF):
/// with the contact hypothesis a contact, nothing isolated, over once the push ends; the
/// same arm losing 30 % on joint 4 is isolated on joint 4 with the hypothesis on.
#[test]
fn a_push_at_the_tip_is_a_contact_and_a_loss_still_a_joint() {
    let robot = panda();
    let mut m = banded(&robot, 0.5);
    m.contact_max_n = 50.0;
    let mut ws = Workspace::default();
    let mut g = [0.0; 7];
    robot.gravity_torque(&mut ws, &Q, &mut g);
    let mut jv = [0.0; 21];
    robot.tip_jacobian_linear(&mut ws, &Q, &mut jv);
    let force = [0.0, 15.0, -20.0];
    let mut pushed = g;
    for j in 0..7 {
        pushed[j] -= (0..3).map(|i| jv[i * 7 + j] * force[i]).sum::<f64>();
    }
    let mut obs = RobotObserver::new(robot.clone(), m.clone(), 1000.0).unwrap();
    let mut saw = None;
    for k in 0..3000u64 {
        let tau = if (2000..2300).contains(&k) {
            &pushed
        } else {
            &g
        };
        let d = obs.step(k as f64 * 1e-3, &Q, &[0.0; 7], (k > 0).then_some(&tau[..]));
        assert!(d.isolated.is_none(), "tick {k}");
        if let Some(t) = d.contact_s {
            saw.get_or_insert((t, d.contact_force));
        }
        if k == 2999 {
            assert!(d.contact_s.is_none() && !d.alarm, "the contact is over");
        }
    }
    let (t, f) = saw.expect("a contact");
    assert!((2.0..2.2).contains(&t), "recognized at {t}");
    // The window reads the force through the observer's lag, so F̂ points along F but is
    // shorter.
    let dot: f64 = (0..3).map(|i| f[i] * force[i]).sum();
    let (nf, nforce) = (f.iter().map(|x| x * x).sum::<f64>().sqrt(), 25.0);
    assert!(dot / (nf * nforce) > 0.99, "{f:?}");
    let mut obs = RobotObserver::new(robot, m, 1000.0).unwrap();
    hold(&mut obs, 0, 2000, None);
    let out = hold(&mut obs, 2000, 4000, Some((3, 0.3)));
    assert_eq!((out.isolated, out.contact_s), (Some(3), None));
}

#[test]
fn calibration_widens_the_extremes_by_the_margin_and_the_floor() {
    let robot = panda();
    let mut c = RobotCalibration::default();
    c.add(&[0.1, -0.2, 0.0, 0.0, 0.0, 0.0, 0.0]);
    c.add(&[0.3, -0.1, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let m = c.model(&RobotObserverModel::uncalibrated(&robot, 1000.0), 0.5, 0.01);
    assert_eq!(c.samples(), 2);
    assert!((m.bands[0].0 - 0.0).abs() < 1e-15 && (m.bands[0].1 - 0.4).abs() < 1e-15);
    assert!((m.bands[1].0 + 0.25).abs() < 1e-15 && (m.bands[1].1 + 0.05).abs() < 1e-15);
    assert_eq!(m.bands[2], (-0.01, 0.01));
}
