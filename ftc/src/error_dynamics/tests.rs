//! Tests of the linearized error dynamics: the textbook PID poles of a healthy ideal arm, how a
//! fault and `gs` scale the decoupled polynomial, the coupled arm `gs` destabilizes, the
//! Routh–Hurwitz limit, the zero-order hold, the integral's equilibrium and the documented table.

use super::*;
use controller::Gains;
use nalgebra::Vector2;

const DT: f64 = 0.01;

/// |z³ + a·z² + b·z + c|: zero at a root of the polynomial worked out by hand.
fn cubic_residual(z: Complex<f64>, a: f64, b: f64, c: f64) -> f64 {
    (z * z * z + z * z * a + z * b + c).norm()
}

fn no_gravity() -> ArmParams {
    ArmParams {
        g: 0.0,
        ..ArmParams::default()
    }
}

/// q2 = π folds link 2 back onto link 1: M = diag(1, 1) for the paper's arm, so the joints
/// decouple; without gravity and at rest the linear error system of each joint is exactly
/// s³ + λ·(kv·s² + kp·s + ki) with λ = what reaches the joint of the scheduled gains.
fn folded() -> Pose {
    Pose::at_rest("folded", [0.3, std::f64::consts::PI])
}

#[test]
fn a_healthy_ideal_arm_has_the_textbook_pid_poles_on_each_joint() {
    // The decoupled 1-DOF PID: s³ + kv·s² + kp·s + ki; docs/CONTROL.md's poles.
    let arm = ArmParams::default();
    for (gains, doc) in [
        (Gains::damped(), [(-15.66, 0.0), (-2.17, 5.22)]),
        (Gains::paper_literal(), [(-99.8, 0.0), (-0.075, 2.24)]),
    ] {
        let fault = FaultCase {
            joint: 0,
            alpha: 0.0,
            remedy: Remedy::None,
        };
        for pose in Pose::representative() {
            let sys = linearize(&arm, &TruePlant::ideal(&arm), &gains, &fault, &pose, DT).unwrap();
            let s = Spectrum::of(&sys);
            for z in s.continuous {
                let r = cubic_residual(z, gains.kv[0], gains.kp[0], gains.ki[0]);
                assert!(r < 1e-4 * gains.ki[0], "{}: {z} residual {r}", pose.name);
            }
            for (re, im) in doc {
                let n = s
                    .continuous
                    .iter()
                    .filter(|z| (z.re - re).abs() < 0.05 && (z.im.abs() - im).abs() < 0.05)
                    .count();
                assert_eq!(
                    n,
                    if im == 0.0 { 2 } else { 4 },
                    "{}: {:?}",
                    pose.name,
                    s.continuous
                );
            }
            // Nothing is missing on the reference: the integral holds nothing but what the
            // feed-forward does not supply (here: nothing).
            assert!(
                sys.z_star.iter().all(|z| z.abs() < 1e-12),
                "{:?}",
                sys.z_star
            );
        }
    }
}

#[test]
fn a_fault_scales_the_decoupled_polynomial_and_gs_scales_it_back_by_one_plus_alpha() {
    let arm = no_gravity();
    let g = Gains::damped();
    for (remedy, alpha, scale) in [
        (Remedy::None, 0.5, 0.5),
        (Remedy::Gs, 0.5, 0.75),
        (Remedy::Comp, 0.5, 1.0),
        (Remedy::None, 0.2, 0.8),
        (Remedy::Gs, 0.7, 0.51),
    ] {
        let fault = FaultCase {
            joint: 0,
            alpha,
            remedy,
        };
        let s = Spectrum::of(
            &linearize(&arm, &TruePlant::ideal(&arm), &g, &fault, &folded(), DT).unwrap(),
        );
        // Joint 1: s³ + scale·(kv s² + kp s + ki); joint 2: the healthy polynomial.
        let faulty = s
            .continuous
            .iter()
            .filter(|z| cubic_residual(**z, scale * 20.0, scale * 100.0, scale * 500.0) < 1e-6)
            .count();
        let healthy = s
            .continuous
            .iter()
            .filter(|z| cubic_residual(**z, 20.0, 100.0, 500.0) < 1e-6)
            .count();
        let want = if scale == 1.0 { (6, 6) } else { (3, 3) };
        assert_eq!(
            (faulty, healthy),
            want,
            "{remedy:?} {alpha}: {:?}",
            s.continuous
        );
    }
}

#[test]
fn gs_on_the_stretched_arm_turns_the_loop_gain_complex_and_the_error_unstable() {
    // Worked out by hand at q = (0, 0), no gravity, at rest: M = [[5, 2], [2, 1]],
    // M⁻¹ = [[1, −2], [−2, 5]]. α = 0.7 on joint 1, Λ = diag(0.3, 1):
    // M⁻¹ΛM = [[−2.5, −1.4], [7, 3.8]] (none: μ = 0.3 and 1);
    // gs, D = diag(1.7, 1): M⁻¹ΛMD = [[−4.25, −1.4], [11.9, 3.8]], trace −0.45, det 0.51,
    // μ = −0.225 ± 0.6778j.
    let arm = no_gravity();
    let plant = TruePlant::ideal(&arm);
    let pose = Pose::at_rest("stretched", [0.0, 0.0]);
    let g = Gains::damped();
    let fault = |remedy| FaultCase {
        joint: 0,
        alpha: 0.7,
        remedy,
    };
    let mut none = loop_gain(&arm, &plant, &g, &fault(Remedy::None), &pose).unwrap();
    none.sort_by(|a, b| a.re.total_cmp(&b.re));
    assert!((none[0] - Complex::new(0.3, 0.0)).norm() < 1e-9, "{none:?}");
    assert!((none[1] - Complex::new(1.0, 0.0)).norm() < 1e-9, "{none:?}");
    let gs_mu = loop_gain(&arm, &plant, &g, &fault(Remedy::Gs), &pose).unwrap();
    let want = Complex::new(-0.225, 1.8375f64.sqrt() / 2.0);
    for m in gs_mu {
        assert!(
            (m - want).norm() < 1e-9 || (m - want.conj()).norm() < 1e-9,
            "{gs_mu:?}"
        );
    }
    let comp = loop_gain(&arm, &plant, &g, &fault(Remedy::Comp), &pose).unwrap();
    assert!(comp
        .iter()
        .all(|m| (m - Complex::new(1.0, 0.0)).norm() < 1e-9));
    // The error system's eigenvalues are the roots of s³ + μ·(kv s² + kp s + ki) for each
    // μ, and gs has one with Re > 0 where none has none.
    let spectrum =
        |remedy| Spectrum::of(&linearize(&arm, &plant, &g, &fault(remedy), &pose, DT).unwrap());
    let s = spectrum(Remedy::Gs);
    for z in s.continuous {
        let r = gs_mu
            .iter()
            .map(|m| (z * z * z + *m * (z * z * 20.0 + z * 100.0 + 500.0)).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(r < 1e-6, "{z}: residual {r}");
    }
    assert!(s.least_stable().re > 1.0, "{:?}", s.continuous);
    assert!(s.spectral_radius() > 1.0);
    let n = spectrum(Remedy::None);
    assert!(
        n.least_stable().re < 0.0 && n.spectral_radius() < 1.0,
        "{:?}",
        n.continuous
    );
}

#[test]
fn the_decoupled_stability_limit_is_routh_hurwitz() {
    // s³ + λ(kv s² + kp s + ki) is stable iff λ·kv·kp > ki: λ > 500/2000 = 1/4 for both gain
    // sets. none: λ = 1 − α, unstable from α = 3/4; gs: λ = 1 − α², from α = √3/2 = 0.866;
    // comp: λ = 1, never.
    let arm = no_gravity();
    let plant = TruePlant::ideal(&arm);
    let poses = [folded()];
    for gains in [Gains::damped(), Gains::paper_literal()] {
        let limit = |remedy| {
            alpha_limit(
                &arm,
                &plant,
                &gains,
                0,
                remedy,
                &poses,
                DT,
                View::Continuous,
                0.001,
                0.99,
            )
            .unwrap()
        };
        let none = limit(Remedy::None).unwrap();
        assert!((none - 0.75).abs() <= 0.0015, "{none}");
        let gs = limit(Remedy::Gs).unwrap();
        assert!((gs - 0.75f64.sqrt()).abs() <= 0.0015, "{gs}");
        assert_eq!(limit(Remedy::Comp), None);
    }
}

#[test]
fn the_sampled_view_is_the_zero_order_hold_of_a_double_integrator() {
    // Without the integral (Ki → 0 contributes nothing) one joint is ë = −u_k held over the
    // tick, u_k = kp·e_k + kv·ė_k: the map [[1 − kp T²/2, T − kv T²/2], [−kp T, 1 − kv T]],
    // trace 2 − kv T − kp T²/2, determinant 1 − kv T + kp T²/2 (worked out by hand); its
    // integrator state adds an eigenvalue 1.
    let arm = no_gravity();
    let (kp, kv, t) = (100.0, 20.0, DT);
    let gains = Gains::uniform(kp, 1e-12, kv);
    let fault = FaultCase {
        joint: 0,
        alpha: 0.0,
        remedy: Remedy::None,
    };
    let s = Spectrum::of(
        &linearize(&arm, &TruePlant::ideal(&arm), &gains, &fault, &folded(), t).unwrap(),
    );
    let (tr, det) = (
        2.0 - kv * t - kp * t * t / 2.0,
        1.0 - kv * t + kp * t * t / 2.0,
    );
    let quad = |z: Complex<f64>| (z * z - z * tr + det).norm();
    assert_eq!(
        s.sampled.iter().filter(|z| quad(**z) < 1e-6).count(),
        4,
        "{:?}",
        s.sampled
    );
    assert_eq!(
        s.sampled
            .iter()
            .filter(|z| (**z - Complex::new(1.0, 0.0)).norm() < 1e-6)
            .count(),
        2
    );
    // And for small ticks it approaches the continuous system: z ≈ e^{λ·dt}.
    let fine = Spectrum::of(
        &linearize(
            &arm,
            &TruePlant::ideal(&arm),
            &Gains::damped(),
            &fault,
            &folded(),
            1e-4,
        )
        .unwrap(),
    );
    for l in fine.continuous {
        assert!(
            fine.sampled
                .iter()
                .any(|z| (z.ln() / 1e-4 - l).norm() < 0.01 * l.norm()),
            "{l}: {:?}",
            fine.sampled
        );
    }
}

#[test]
fn the_mismatch_puts_the_missing_torque_in_the_integral() {
    // The realistic arm is heavier at the tip (payload): at the stretched pose the
    // integral must hold gravity torque the nominal model does not supply, and more of it
    // when a fault takes some torque away (none) than when comp gives it back.
    let arm = ArmParams::default();
    let plant = TruePlant::realistic(&arm);
    let pose = Pose::at_rest("h", [0.0, 0.0]);
    let z = |alpha, remedy| {
        let f = FaultCase {
            joint: 0,
            alpha,
            remedy,
        };
        linearize(&arm, &plant, &Gains::damped(), &f, &pose, DT)
            .unwrap()
            .z_star
    };
    let healthy = z(0.0, Remedy::None);
    assert!(
        healthy[0].abs() > 1e-3 && healthy[1].abs() > 1e-3,
        "{healthy:?}"
    );
    assert!(z(0.5, Remedy::None)[0].abs() > 2.0 * healthy[0].abs());
    let comp = z(0.5, Remedy::Comp);
    assert!((comp[0] - healthy[0]).abs() < 1e-9 && (comp[1] - healthy[1]).abs() < 1e-9);
    // Torque check: what the controller commands at z* is what the true arm needs there.
    let f = FaultCase {
        joint: 0,
        alpha: 0.5,
        remedy: Remedy::None,
    };
    let sys = linearize(&arm, &plant, &Gains::damped(), &f, &pose, DT).unwrap();
    let need = plant.arm.gravity(&Vector2::zeros());
    let u = Vector2::new(500.0 * sys.z_star[0], 500.0 * sys.z_star[1]);
    let tau = arm.inverse(&Vector2::zeros(), &Vector2::zeros(), &u);
    assert!((0.5 * tau[0] - need[0]).abs() < 1e-9 && (tau[1] - need[1]).abs() < 1e-9);
}

/// The figures docs/FTC.md quotes from `cargo run --release -p ftc --example
/// error_eigenvalues` (docs/results/error-eigenvalues.txt): the least stable eigenvalue
/// over the representative poses on the realistic arm with the damped gains, and the α at
/// which each rule loses stability at some pose (sampled view). The model is deterministic;
/// the bounds are the printed digits (±0.005 on Re λ) and one grid step (±0.005) on α.
#[test]
fn the_documented_table_holds() {
    let arm = ArmParams::default();
    let plant = TruePlant::realistic(&arm);
    let poses = Pose::representative();
    let worst = |gains: &Gains, joint, alpha, remedy| {
        let f = FaultCase {
            joint,
            alpha,
            remedy,
        };
        poses
            .iter()
            .map(|p| {
                Spectrum::of(&linearize(&arm, &plant, gains, &f, p, DT).unwrap())
                    .least_stable()
                    .re
            })
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let d = Gains::damped();
    for (joint, alpha, remedy, doc) in [
        (0, 0.0, Remedy::None, -1.438),
        (0, 0.5, Remedy::None, -0.703),
        (0, 0.5, Remedy::Gs, -1.491),
        (0, 0.7, Remedy::None, 0.160),
        (0, 0.7, Remedy::Gs, 8.443),
        (0, 0.7, Remedy::Comp, -1.438),
        (1, 0.5, Remedy::None, -0.519),
        (1, 0.5, Remedy::Gs, -1.145),
        (1, 0.7, Remedy::None, 0.312),
        (1, 0.7, Remedy::Gs, 9.365),
    ] {
        let got = worst(&d, joint, alpha, remedy);
        assert!(
            (got - doc).abs() < 0.005,
            "joint {} alpha {alpha} {remedy:?}: {got}, documented {doc}",
            joint + 1
        );
    }
    for (gains, joint, none, gs) in [
        (Gains::damped(), 0, 0.670, 0.515),
        (Gains::damped(), 1, 0.645, 0.505),
        (Gains::paper_literal(), 0, 0.520, 0.525),
        (Gains::paper_literal(), 1, 0.315, 0.510),
    ] {
        let limit = |remedy| {
            alpha_limit(
                &arm,
                &plant,
                &gains,
                joint,
                remedy,
                &poses,
                DT,
                View::Sampled,
                0.005,
                0.99,
            )
            .unwrap()
        };
        for (remedy, doc) in [(Remedy::None, none), (Remedy::Gs, gs)] {
            let got = limit(remedy).unwrap();
            assert!(
                (got - doc).abs() < 0.0051,
                "{gains:?} joint {joint} {remedy:?}: {got}"
            );
        }
        assert_eq!(limit(Remedy::Comp), None);
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let arm = ArmParams::default();
    let plant = TruePlant::ideal(&arm);
    let pose = Pose::at_rest("p", [0.0, 0.0]);
    let f = |joint, alpha| FaultCase {
        joint,
        alpha,
        remedy: Remedy::Gs,
    };
    let g = Gains::damped();
    assert_eq!(
        linearize(&arm, &plant, &g, &f(0, 1.0), &pose, DT),
        Err(LinearizeError::Alpha(1.0))
    );
    assert_eq!(
        linearize(&arm, &plant, &g, &f(2, 0.1), &pose, DT),
        Err(LinearizeError::Joint(2))
    );
    assert_eq!(
        linearize(
            &arm,
            &plant,
            &Gains::uniform(1.0, 0.0, 1.0),
            &f(0, 0.1),
            &pose,
            DT
        ),
        Err(LinearizeError::Gains)
    );
    assert_eq!(
        linearize(&arm, &plant, &g, &f(0, 0.1), &pose, 0.0),
        Err(LinearizeError::Dt(0.0))
    );
}
