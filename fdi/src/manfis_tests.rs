//! The M-ANFIS model's small pure pieces, each against its documented definition: the method
//! names, the estimators' and approximators' inputs, what an estimator's output measures, the
//! approximators' trusted domain, and the estimate's assembly from the four estimators. Written
//! against the mutants `cargo mutants -p fdi -f fdi/src/manfis.rs` found that fdi's own tests
//! let live (docs/TESTING.md): the closed-loop checks in fdi-lab see them, fdi's did not.

use super::tests::constant;
use super::*;

/// Every field distinct, so that a swapped or dropped term shows.
fn signals() -> TickSignals {
    TickSignals {
        tau: [3.0, -1.5],
        q_prev: [0.5, -0.25],
        qd_prev: [2.0, 4.0],
        q: [0.52, -0.21],
        qd: [2.1, 3.9],
    }
}

#[test]
fn method_names_are_the_cli_s_and_parse_back() {
    assert_eq!(Variant::Best.name(), "manfis");
    assert_eq!(Variant::Paper.name(), "manfis-paper");
    for v in Variant::ALL {
        assert_eq!(Variant::parse(v.name()), Ok(v));
    }
    let e = Variant::parse("anfis").unwrap_err();
    assert!(e.contains("'anfis'") && e.contains("manfis-paper"), "{e}");
}

#[test]
fn the_estimators_see_the_torque_and_the_previous_state() {
    let s = signals();
    assert_eq!(s.estimator_inputs(), [3.0, -1.5, 0.5, -0.25, 2.0, 4.0]);
}

#[test]
fn each_estimator_output_names_and_measures_its_own_quantity() {
    let s = signals();
    let want = [
        ("q1", s.q[0], s.q_prev[0] + DT * s.qd_prev[0]),
        ("q2", s.q[1], s.q_prev[1] + DT * s.qd_prev[1]),
        ("qd1", s.qd[0], s.qd_prev[0]),
        ("qd2", s.qd[1], s.qd_prev[1]),
    ];
    for (o, (name, truth, base)) in EstimatorOutput::ALL.into_iter().zip(want) {
        for o in [o, o.raw()] {
            assert_eq!(o.name(), name, "{o:?}");
            assert_eq!(o.truth(&s), truth, "{o:?}");
            // The Euler predictor's error is the yardstick whatever the target.
            assert_eq!(o.euler_error(&s), truth - base, "{o:?}");
        }
        assert_eq!(o.target(&s), truth - base, "{o:?}");
        assert_eq!(o.raw().target(&s), truth, "{o:?}");
    }
}

#[test]
fn approximator_inputs_are_the_variant_s() {
    let s = signals();
    assert_eq!(
        approximator_inputs(Variant::Paper, &s),
        [3.0, -1.5, 0.52, -0.21, 2.1, 3.9]
    );
    // The best variant's last two are the measured acceleration over the tick.
    let a = approximator_inputs(Variant::Best, &s);
    assert_eq!(a[..4], [3.0, -1.5, 0.52, -0.21]);
    assert_eq!(a[4], (2.1 - 2.0) / DT);
    assert_eq!(a[5], (3.9 - 4.0) / DT);
}

#[test]
fn an_approximator_is_trusted_exactly_within_its_guarded_domain() {
    // Joint 1's domain is [0, 1] on every input, joint 2's [10, 20]; guard 10 %: joint 1
    // trusts [−0.1, 1.1] (edges included) and joint 2 [9, 21].
    let a = Approximators {
        variant: Variant::Best,
        anfis: [constant(0.0), constant(0.0)],
        on_threshold: [1.0; 2],
        domain: [[(0.0, 1.0); N_INPUTS], [(10.0, 20.0); N_INPUTS]],
        guard: Some(0.1),
    };
    let at = |i: usize, v: f64, base: f64| {
        let mut x = [base; N_INPUTS];
        x[i] = v;
        x
    };
    for i in [0, N_INPUTS - 1] {
        assert!(a.trusted(0, &at(i, 0.5, 0.5)));
        assert!(a.trusted(0, &at(i, -0.1, 0.5)), "low edge");
        assert!(a.trusted(0, &at(i, 1.1, 0.5)), "high edge");
        assert!(!a.trusted(0, &at(i, -0.1001, 0.5)), "below");
        assert!(!a.trusted(0, &at(i, 1.1001, 0.5)), "above");
        // The joint picks its own domain.
        assert!(a.trusted(1, &at(i, 9.0, 15.0)) && a.trusted(1, &at(i, 21.0, 15.0)));
        assert!(!a.trusted(1, &at(i, 8.99, 15.0)) && !a.trusted(1, &at(i, 21.01, 15.0)));
        assert!(!a.trusted(1, &at(i, 0.5, 0.5)));
    }
    // Without a guard (the paper's variant) every input is trusted.
    let paper = Approximators { guard: None, ..a };
    assert!(paper.trusted(0, &[1e9; N_INPUTS]));
}

#[test]
fn the_estimate_is_each_estimator_s_base_plus_its_own_correction() {
    let (c, outputs) = ([1e-3, 2e-3, 3e-3, 4e-3], EstimatorOutput::ALL);
    let model = ManfisModel {
        estimators: outputs
            .iter()
            .zip(c)
            .map(|(&output, c)| Estimator {
                output,
                anfis: constant(c),
            })
            .collect(),
        thresholds: Thresholds {
            r_q: [(-1.0, 1.0); 2],
            r_qd: [(-1.0, 1.0); 2],
            r_q_dot: [(-1.0, 1.0); 2],
        },
        arm_after_s: 1.0,
        approximators: vec![],
        activation_delay_s: 0.0,
        continuity_s: CONTINUITY_S,
        alpha_tau_s: 1.0,
    };
    let s = signals();
    let (q, qd) = model.estimate(&s);
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    let base = |o: EstimatorOutput| o.base(&s);
    assert!(close(q[0], base(outputs[0]) + c[0]), "{q:?}");
    assert!(close(q[1], base(outputs[1]) + c[1]), "{q:?}");
    assert!(close(qd[0], base(outputs[2]) + c[2]), "{qd:?}");
    assert!(close(qd[1], base(outputs[3]) + c[3]), "{qd:?}");
}
