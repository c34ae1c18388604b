//! Unit tests of the CUSUM diagnoser (fdi/src/cusum.rs).

use super::*;
use ipc_types::{Header, NO_TICK};
use nalgebra::Vector2;

const Q: [f64; 2] = [0.4, -0.7];

fn model() -> CusumModel {
    CusumModel {
        sigma: [[0.1, 0.0]; 2],
        h: [10.0; BANK],
        h_clear: 10.0,
        arm_after_s: 1.0,
        ..CusumModel::uncalibrated(20.0)
    }
}

fn state(k: u64) -> StateSample {
    StateSample {
        header: Header::new(k, 0),
        t: k as f64 * DT,
        q: Q,
        ..Default::default()
    }
}

/// The arm held at rest at `Q`: the applied torque is the gravity torque, and a joint that
/// lost α of its torque is commanded G/(1 − α) to apply it: the signature the residual sees
/// on a real arm, with no dynamics to simulate.
fn holding(k: u64, alpha: [f64; 2]) -> TorqueSample {
    let g = ArmParams::default().gravity(&Vector2::new(Q[0], Q[1]));
    TorqueSample {
        header: Header::new(k, 0),
        tau: [g[0] / (1.0 - alpha[0]), g[1] / (1.0 - alpha[1])],
        ..Default::default()
    }
}

/// Runs ticks `from..to` with the losses `alpha`; returns the last output.
fn run(d: &mut CusumDiagnoser, from: u64, to: u64, alpha: [f64; 2]) -> FdiSample {
    let mut out = FdiSample::default();
    for k in from..to {
        // The torque of tick k − 1 (the first tick has none: a gap, as in the process).
        let prev = holding(k.wrapping_sub(1), alpha);
        out = d.step(&state(k), &prev);
        assert_eq!(out.valid, u32::from(k > from || from > 0), "tick {k}");
    }
    out
}

#[test]
fn features_are_the_documented_regressors() {
    let mut a = state(0);
    a.qd = [0.2, -0.1];
    let mut b = state(1);
    b.qd = [0.4, -0.3];
    let x = features(&a, &b, [1.5, -2.0]);
    assert_eq!(x[0], 1.0);
    assert!((x[1] - 0.3).abs() < 1e-15 && (x[2] + 0.2).abs() < 1e-15);
    let th = |v: f64, s: f64| 0.5 * ((v / s).tanh() + ((v + 0.2) / s).tanh());
    assert!((x[3] - th(0.2, 0.1)).abs() < 1e-15);
    assert!((x[6] - 0.5 * ((-0.1f64 / 0.4).tanh() + (-0.3f64 / 0.4).tanh())).abs() < 1e-15);
    assert!((x[7] - Q[0].cos()).abs() < 1e-15);
    assert!((x[8] - (Q[0] + Q[1]).cos()).abs() < 1e-15);
    let s2 = Q[1].sin();
    assert!((x[9] - s2 * 0.5 * (0.01 + 0.09)).abs() < 1e-15);
    assert_eq!([x[12], x[13]], [1.5, -2.0]);
    assert!((x[14] - Q[1].cos() * 1.5).abs() < 1e-15);
    assert!((x[15] + Q[1].cos() * 2.0).abs() < 1e-15);
    // Every state term by hand, each the mean over the two ticks (the friction terms of
    // both joints at both scales, the three Coriolis products).
    let mean = |f: &dyn Fn(&StateSample) -> f64| 0.5 * (f(&a) + f(&b));
    let want: [f64; 11] = [
        mean(&|s| s.qd[0]),
        mean(&|s| s.qd[1]),
        mean(&|s| (s.qd[0] / 0.1).tanh()),
        mean(&|s| (s.qd[1] / 0.1).tanh()),
        mean(&|s| (s.qd[0] / 0.4).tanh()),
        mean(&|s| (s.qd[1] / 0.4).tanh()),
        mean(&|s| s.q[0].cos()),
        mean(&|s| (s.q[0] + s.q[1]).cos()),
        mean(&|s| s.q[1].sin() * s.qd[1] * s.qd[1]),
        mean(&|s| s.q[1].sin() * s.qd[0] * s.qd[1]),
        mean(&|s| s.q[1].sin() * s.qd[0] * s.qd[0]),
    ];
    for (i, w) in want.iter().enumerate() {
        assert!(
            (x[1 + i] - w).abs() < 1e-15,
            "x[{}] = {} ≠ {w}",
            1 + i,
            x[1 + i]
        );
    }
    // The inertia terms use the mean of cos q₂ over the two ticks.
    let mut c = state(1);
    c.q[1] = Q[1] + 0.3;
    let y = features(&a, &c, [1.5, -2.0]);
    let c2 = 0.5 * (Q[1].cos() + (Q[1] + 0.3).cos());
    assert!((y[14] - c2 * 1.5).abs() < 1e-15 && (y[15] + c2 * 2.0).abs() < 1e-15);
}

#[test]
fn the_llr_rises_only_for_a_loss_in_the_faults_direction() {
    let m = model();
    let mut g = [0.0; BANK];
    // No residual: every test's LLR is −α₁²τ²/2σ² < 0, so the statistics stay at zero.
    m.advance(0, &mut g, 0.0, 10.0, 10.0);
    assert_eq!(g, [0.0; BANK]);
    // The residual a loss of 0.2 leaves: e = −0.2·τ. The α₁ = 0.2 test gains
    // α₁²τ²/(2σ²) = 0.04·100/0.02 = 200 per tick.
    m.advance(0, &mut g, -2.0, 10.0, 10.0);
    assert!((g[2] - 200.0).abs() < 1e-9, "{g:?}");
    // The α₁ = 0.4 test breaks even on a loss of half its design value, the smaller ones
    // gain.
    assert!(g[..3].iter().all(|&v| v > 0.0) && g[3] == 0.0, "{g:?}");
    // The opposite sign (more torque than commanded) is no loss of effectiveness.
    let mut g = [0.0; BANK];
    m.advance(0, &mut g, 2.0, 10.0, 10.0);
    assert_eq!(g, [0.0; BANK]);
    // σ grows with the torque: σ₁ = 0.1 of τ = 10 gives σ² = 0.01 + 1.
    let m2 = CusumModel {
        sigma: [[0.1, 0.1]; 2],
        ..m
    };
    assert!((m2.variance(1, 10.0) - 1.01).abs() < 1e-12);
}

#[test]
fn a_loss_is_detected_isolated_estimated_cleared_and_the_other_joint_then_isolated() {
    let mut d = CusumDiagnoser::new(model(), 7);
    // Healthy for 3 s: no alarm (the observer settles from zero in the first second).
    let out = run(&mut d, 0, 300, [0.0; 2]);
    assert_eq!((out.alarm, out.isolated_joint), (0, 0));
    assert_eq!(out.header.instance, 7);
    assert_eq!(out.method, METHOD_ID);
    // Joint 1 loses 30 % at tick 300: alarm and isolation within 0.1 s.
    let mut d2 = d.clone();
    let out = run(&mut d2, 300, 310, [0.3, 0.0]);
    assert_eq!((out.alarm, out.isolated_joint), (1, 1), "{out:?}");
    assert!(out.detection_tick >= 300 && out.detection_tick < 310);
    let out = run(&mut d, 300, 400, [0.3, 0.0]);
    assert_eq!(out.isolated_joint, 1);
    assert!(
        (out.alpha_hat[0] - 0.3).abs() < 0.1,
        "α̂ {:?}",
        out.alpha_hat
    );
    assert_eq!(out.alpha_hat[1], 0.0);
    // The fault clears: the clearing test names no joint within a second, and re-arms.
    let out = run(&mut d, 400, 500, [0.0; 2]);
    assert_eq!((out.alarm, out.isolated_joint), (0, 0), "{out:?}");
    assert_eq!(out.detection_tick, NO_TICK);
    // A fault on joint 2 now is isolated to joint 2.
    let out = run(&mut d, 500, 520, [0.0, 0.4]);
    assert_eq!((out.alarm, out.isolated_joint), (1, 2), "{out:?}");
    // And a second fault on joint 1 while joint 2 is isolated names joint 1, both α̂ kept.
    let out = run(&mut d, 520, 560, [0.3, 0.4]);
    assert_eq!(out.isolated_joint, 1, "{out:?}");
    assert!(out.alpha_hat[0] > 0.1 && out.alpha_hat[1] > 0.1, "{out:?}");
}

#[test]
fn nothing_alarms_before_arming_or_on_an_uncalibrated_model() {
    let mut d = CusumDiagnoser::new(model(), 0);
    let out = run(&mut d, 0, 99, [0.5, 0.0]);
    assert_eq!(out.alarm, 0, "armed before arm_after_s");
    let mut d = CusumDiagnoser::new(CusumModel::uncalibrated(20.0), 0);
    let out = run(&mut d, 0, 400, [0.5, 0.5]);
    assert_eq!(out.alarm, 0);
    assert!(
        out.f_hat[0] > 0.0,
        "the residual still shows the lost torque"
    );
}

#[test]
fn validation_names_the_bad_value() {
    let ok = model();
    ok.validate().unwrap();
    CusumModel::uncalibrated(20.0).validate().unwrap();
    let cases: [(CusumModel, &str); 6] = [
        (CusumModel { k_o: 0.0, ..ok }, "gain"),
        (CusumModel { k_o: 150.0, ..ok }, "gain"),
        (
            CusumModel {
                sigma: [[0.0, 0.0], [0.1, 0.0]],
                ..ok
            },
            "σ",
        ),
        (
            CusumModel {
                h: [1.0, f64::NAN, 1.0, 1.0],
                ..ok
            },
            "thresholds",
        ),
        (
            CusumModel {
                bank: [0.05, 0.1, 1.0, 0.4],
                ..ok
            },
            "bank",
        ),
        (
            CusumModel {
                beta: [[f64::INFINITY; FEATURES], [0.0; FEATURES]],
                ..ok
            },
            "coefficient",
        ),
    ];
    for (m, word) in cases {
        let e = m.validate().unwrap_err();
        assert!(e.contains(word), "{e}");
    }
    // Each rule's other edge: σ₁ negative or NaN (σ₁ = 0 is the torque-free noise model),
    // a bank value of 0, a threshold of 0 or below, h_clear, arm_after_s.
    let more: [(CusumModel, &str); 9] = [
        (
            CusumModel {
                sigma: [[0.1, -0.1], [0.1, 0.0]],
                ..ok
            },
            "σ",
        ),
        (
            CusumModel {
                sigma: [[0.1, 0.0], [0.1, f64::NAN]],
                ..ok
            },
            "σ",
        ),
        (
            CusumModel {
                bank: [0.0, 0.1, 0.2, 0.4],
                ..ok
            },
            "bank",
        ),
        (
            CusumModel {
                h: [1.0, 0.0, 1.0, 1.0],
                ..ok
            },
            "thresholds",
        ),
        (
            CusumModel {
                h: [1.0, 1.0, 1.0, -2.0],
                ..ok
            },
            "thresholds",
        ),
        (CusumModel { h_clear: 0.0, ..ok }, "h_clear"),
        (
            CusumModel {
                h_clear: f64::INFINITY,
                ..ok
            },
            "h_clear",
        ),
        (
            CusumModel {
                arm_after_s: -0.1,
                ..ok
            },
            "arm_after_s",
        ),
        (
            CusumModel {
                arm_after_s: f64::NAN,
                ..ok
            },
            "arm_after_s",
        ),
    ];
    for (m, word) in more {
        let e = m.validate().unwrap_err();
        assert!(e.contains(word), "{e}");
    }
    // And the edges that are valid: σ₁ = 0, arm_after_s = 0, a gain just below 1/Δt.
    for m in [
        CusumModel {
            sigma: [[0.1, 0.0]; 2],
            arm_after_s: 0.0,
            ..ok
        },
        CusumModel { k_o: 99.0, ..ok },
    ] {
        m.validate().unwrap();
    }
}

#[test]
fn a_joint_bank_lags_the_torque_from_its_change_point_and_estimates_alpha() {
    let m = model();
    let a = m.k_o * DT; // 0.2
    let mut b = JointBank::default();
    // No residual: every statistic stays at zero, and the lagged torque restarts from zero
    // (no change point yet).
    assert!(!b.step(&m, 0, 0.0, 10.0, 10.0));
    assert_eq!((b.g, b.y, b.num, b.den), ([0.0; BANK], 0.0, 0.0, 0.0));
    // The exact signature of a loss of 0.3 from here on: e = −0.3·y, y the commanded 10 N·m
    // through the lag, y_k = y_(k−1) + a·(τ − y_(k−1)).
    let (mut y, mut g) = (0.0, [0.0; BANK]);
    for k in 0..3 {
        y += a * (10.0 - y);
        let e = -0.3 * y;
        for (gi, ai) in g.iter_mut().zip(m.bank) {
            *gi += (0.3 * ai * y * y - 0.5 * ai * ai * y * y) / 0.01;
        }
        let crossed = b.step(&m, 0, e, 10.0, 10.0);
        assert!((b.y - y).abs() < 1e-12, "tick {k}: y {} ≠ {y}", b.y);
        for i in 0..BANK {
            assert!(
                (b.g[i] - g[i]).abs() < 1e-9 * g[i].max(1.0),
                "tick {k}: {:?} ≠ {g:?}",
                b.g
            );
        }
        // The α₁ = 0.2 test gains 16 on the first tick, over h = 10.
        assert!(crossed, "tick {k}: {:?}", b.g);
        assert!(
            (b.alpha_mle() - 0.3).abs() < 1e-12,
            "tick {k}: α̂ {}",
            b.alpha_mle()
        );
    }
    // 2, 3.6, 4.88: the lag by hand.
    assert!((b.y - 4.88).abs() < 1e-12);
    // A statistic exactly at its threshold has not crossed it: the alarm is g > h.
    let mut g = [0.0; BANK];
    m.advance(0, &mut g, -0.3 * 2.0, 2.0, 10.0);
    let at = CusumModel { h: g, ..m };
    assert!(!JointBank::default().step(&at, 0, -0.3 * 2.0, 10.0, 10.0));
    let below = CusumModel {
        h: g.map(|v| v * (1.0 - 1e-12)),
        ..m
    };
    assert!(JointBank::default().step(&below, 0, -0.3 * 2.0, 10.0, 10.0));
}

#[test]
fn the_signals_are_the_residual_with_the_regressors_and_torque_through_the_lag() {
    let m = CusumModel {
        beta: [
            std::array::from_fn(|i| 0.1 * i as f64),
            std::array::from_fn(|i| -0.05 * i as f64),
        ],
        ..model()
    };
    let a = m.k_o * DT;
    // The reference velocity ramps by (0.01, −0.02) rad/s a tick: q̈_d = (1, −2) rad/s².
    let torque = |k: u64, i: f64| TorqueSample {
        header: Header::new(k, 0),
        tau: [3.0 + i, -1.0 - i],
        qd_ref: [0.01 * i, -0.02 * i],
        ..Default::default()
    };
    let mut d = CusumDiagnoser::new(m, 0);
    let mut twin = d.clone();
    assert!(d.step_signals(&state(0), &torque(u64::MAX, 0.0)).is_none());
    twin.step(&state(0), &torque(u64::MAX, 0.0));
    let (mut x_f, mut tau_f) = ([0.0; FEATURES], [0.0; 2]);
    for k in 1..5u64 {
        let i = (k - 1) as f64;
        let prev = torque(k - 1, i);
        // No earlier reference at tick 1: no acceleration yet; then the ramp's.
        let qdd = if k == 1 { [0.0, 0.0] } else { [1.0, -2.0] };
        let x = features(&state(k - 1), &state(k), qdd);
        for (f, v) in x_f.iter_mut().zip(x) {
            *f += a * (v - *f);
        }
        for (f, t) in tau_f.iter_mut().zip(prev.tau) {
            *f += a * (t - *f);
        }
        let (r, xf, tf) = d.step_signals(&state(k), &prev).expect("signals");
        for (got, want) in xf.iter().zip(&x_f).chain(tf.iter().zip(&tau_f)) {
            assert!((got - want).abs() < 1e-9, "tick {k}: {xf:?} / {tf:?}");
        }
        // The corrected residual subtracts the healthy model β·x_f, and the output's f̂ is
        // minus it.
        let out = twin.step(&state(k), &prev);
        for j in 0..2 {
            let bx: f64 = m.beta[j].iter().zip(&x_f).map(|(b, x)| b * x).sum();
            let e = CusumDiagnoser::corrected(&m, j, r, &xf);
            assert!((e - (r[j] - bx)).abs() < 1e-9, "tick {k} joint {j}");
            assert!(bx.abs() > 1e-3, "the model term is not negligible");
            assert!((out.f_hat[j] + e).abs() < 1e-9, "tick {k}: {out:?}");
        }
    }
}

#[test]
fn alpha_is_the_least_squares_ratio_within_what_the_rule_acts_on() {
    assert!((ls_alpha(3.0, 10.0) - 0.3).abs() < 1e-15);
    assert_eq!(ls_alpha(20.0, 10.0), 0.95);
    assert_eq!(ls_alpha(-1.0, 10.0), 0.0);
    // No excitation yet: no estimate.
    assert_eq!(ls_alpha(1e-10, 1e-9), 0.0);
    assert!((ls_alpha(1e-9, 2e-9) - 0.5).abs() < 1e-12);
}

#[test]
fn an_output_that_overflows_is_marked_invalid() {
    // A model the file accepts (finite coefficients) can still overflow on an input far
    // outside its data: the output says so instead of publishing a finite-looking number.
    let m = CusumModel {
        beta: [[f64::MAX; FEATURES]; 2],
        ..model()
    };
    let mut d = CusumDiagnoser::new(m, 0);
    let out = run_raw(&mut d, 0, 3, [0.0; 2]);
    assert_eq!(out.valid, 0, "{out:?}");
    assert!(out.f_hat.iter().any(|v| !v.is_finite()), "{out:?}");
    // The same run with the healthy model is valid.
    let mut d = CusumDiagnoser::new(model(), 0);
    assert_eq!(run_raw(&mut d, 0, 3, [0.0; 2]).valid, 1);
}

/// As `run`, without its check that every output after the first is valid.
fn run_raw(d: &mut CusumDiagnoser, from: u64, to: u64, alpha: [f64; 2]) -> FdiSample {
    let mut out = FdiSample::default();
    for k in from..to {
        out = d.step(&state(k), &holding(k.wrapping_sub(1), alpha));
    }
    out
}

#[test]
fn a_gap_in_the_states_restarts_the_signals_and_a_lost_torque_does_not() {
    let mut d = CusumDiagnoser::new(model(), 0);
    run_raw(&mut d, 0, 50, [0.3, 0.0]);
    assert!(d
        .step_signals(&state(50), &holding(49, [0.3, 0.0]))
        .is_some());
    // A state gap (tick 52 after 50): no signals, and the lag starts over.
    assert!(d
        .step_signals(&state(52), &holding(51, [0.3, 0.0]))
        .is_none());
    let (_, x_f, tau_f) = d
        .step_signals(&state(53), &holding(52, [0.3, 0.0]))
        .unwrap();
    let a = model().k_o * DT;
    assert!((x_f[0] - a).abs() < 1e-15, "not restarted: {x_f:?}");
    assert!((tau_f[0] - a * holding(52, [0.3, 0.0]).tau[0]).abs() < 1e-12);
    // The torque of another tick than the previous one (lost or late), the states
    // consecutive: not a gap. The lag goes on with the torque the plant says it applied.
    let mut s = state(54);
    s.tau_cmd_prev = [7.0, -3.0];
    let (_, _, after) = d.step_signals(&s, &holding(52, [0.3, 0.0])).unwrap();
    assert_eq!(after[0], tau_f[0] + a * (7.0 - tau_f[0]));
    assert_eq!(after[1], tau_f[1] + a * (-3.0 - tau_f[1]));
}
