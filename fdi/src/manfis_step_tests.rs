//! The M-ANFIS diagnoser's step, stage by stage, on a scripted model (estimators that say
//! q̂ = q̂̇ = 0, approximators that output a constant), and its model's validation rule by rule.
//! Written against the mutants `cargo mutants -p fdi -f fdi/src/manfis.rs` found that fdi's
//! own tests let live (docs/TESTING.md): the activation delay, the continuity filter, the
//! isolation between two joints, α̂ and its forgetting, the lost state, and each validation rule
//! were held only by the closed-loop checks in fdi-lab.

use super::tests::constant;
use super::*;
use crate::anfis::{Bell, Normalizer};
use crate::methods::DEFAULT_MODEL;
use crate::model_file::ModelFile;

fn shipped() -> ManfisModel {
    ModelFile::from_bytes(DEFAULT_MODEL, "default")
        .unwrap()
        .manfis
}

/// The shipped model made scriptable: raw estimators that say q̂ = q̂̇ = 0, so the arm's state
/// is the residual and alarms at once (bands of ±1e-9, armed from t = 0); approximators that
/// output `f` on each joint, trusted everywhere and "on" above `on`; no activation delay,
/// continuity filter or forgetting unless a test sets them.
fn scripted(f: [f64; 2], on: [f64; 2]) -> ManfisModel {
    let mut m = shipped();
    for e in &mut m.estimators {
        e.output = e.output.raw();
        e.anfis = constant(0.0);
    }
    m.thresholds = Thresholds {
        r_q: [(-1e-9, 1e-9); 2],
        r_qd: [(-1e-9, 1e-9); 2],
        r_q_dot: [(-1e9, 1e9); 2],
    };
    m.arm_after_s = 0.0;
    m.activation_delay_s = 0.0;
    m.continuity_s = 0.0;
    m.alpha_tau_s = 1e6;
    for a in &mut m.approximators {
        a.anfis = [constant(f[0]), constant(f[1])];
        a.on_threshold = on;
        a.guard = None;
    }
    m
}

/// The arm at tick k: joint 1 moving at 0.1 rad/s, so the position residual's derivative is
/// 0.1 rad/s once it has a previous residual.
fn state(k: u64) -> StateSample {
    let mut s = StateSample::default();
    s.header.tick = k;
    s.t = k as f64 * DT;
    s.q = [0.3 + 0.001 * k as f64, -0.2];
    s
}

fn torque(k: u64, tau: [f64; 2]) -> TorqueSample {
    let mut t = TorqueSample::default();
    t.header.tick = k;
    t.tau = tau;
    t
}

/// Ticks `from..to` under the torque `tau`: every output and the approximators' raw outputs.
fn run(d: &mut ManfisDiagnoser, from: u64, to: u64, tau: [f64; 2]) -> Vec<(FdiSample, [f64; 2])> {
    (from..to)
        .map(|k| {
            let out = d.step(&state(k), &torque(k.wrapping_sub(1), tau));
            (out, d.raw_f)
        })
        .collect()
}

fn first(out: &[(FdiSample, [f64; 2])], p: impl Fn(&(FdiSample, [f64; 2])) -> bool) -> usize {
    out.iter().position(p).expect("never")
}

/// Armed from `arm_after_s`: the first residual outside its band at or after it raises the
/// alarm (tick 0 has no previous state, so tick 1 is the first with residuals).
#[test]
fn armed_from_zero_the_first_residual_outside_its_band_raises_the_alarm() {
    let alarm_tick = |arm: f64| {
        let mut m = scripted([0.0; 2], [1.0; 2]);
        m.arm_after_s = arm;
        let mut d = ManfisDiagnoser::new(&m, Variant::Paper, 0);
        let out = run(&mut d, 0, 400, [4.0, 1.0]);
        out.iter().position(|(f, _)| f.alarm == 1)
    };
    assert_eq!(alarm_tick(0.0), Some(1));
    assert_eq!(alarm_tick(3.0), Some(300));
}

/// The paper's chain with its times shortened: the alarm at tick 1 (tick 0 has no previous
/// state), the approximators from the alarm plus the activation delay, f̂ and the isolation from
/// then plus the continuity filter, each to the tick.
#[test]
fn the_approximators_start_after_the_delay_and_pass_after_the_continuity_filter() {
    let mut m = scripted([2.0, 0.0], [1.0, 1.0]);
    m.activation_delay_s = 0.5;
    m.continuity_s = 0.2;
    let mut d = ManfisDiagnoser::new(&m, Variant::Paper, 0);
    let out = run(&mut d, 0, 120, [4.0, 1.0]);
    assert_eq!(first(&out, |(f, _)| f.alarm == 1), 1);
    assert_eq!(out[1].0.detection_tick, 1);
    assert_eq!(first(&out, |(_, raw)| raw[0] != 0.0), 51);
    assert!((out[51].1[0] - 2.0).abs() < 1e-12 && out[51].1[1] == 0.0);
    assert_eq!(first(&out, |(f, _)| f.f_hat[0] != 0.0), 71);
    assert_eq!(first(&out, |(f, _)| f.isolated_joint != 0), 71);
    assert_eq!(out[71].0.f_hat, out[71].1);
    assert!(out[71..].iter().all(|(f, _)| f.isolated_joint == 1));
}

/// Each joint on alone isolates itself, one below its threshold isolates nothing, and two
/// joints on together go to the one further above its own threshold (a tie to joint 1: the two
/// approximators are the same ANFIS on the same inputs).
#[test]
fn the_isolated_joint_is_the_one_on_or_the_one_further_above_its_threshold() {
    let isolated = |f: [f64; 2], on: [f64; 2]| {
        let mut d = ManfisDiagnoser::new(&scripted(f, on), Variant::Best, 0);
        run(&mut d, 0, 10, [4.0, 1.0])
            .pop()
            .unwrap()
            .0
            .isolated_joint
    };
    assert_eq!(isolated([2.0, 0.0], [1.0, 1.0]), 1);
    assert_eq!(isolated([0.0, -2.0], [1.0, 1.0]), 2);
    assert_eq!(isolated([0.9, -0.9], [1.0, 1.0]), 0);
    // |f̂1| is larger, but f̂2 is further above its threshold: 1.5 against 2.
    assert_eq!(isolated([3.0, 2.0], [2.0, 1.0]), 2);
    assert_eq!(isolated([2.0, 2.0], [1.0, 1.0]), 1, "a tie");
}

/// An output outside its approximator's guarded domain is not trusted: not "on", so nothing is
/// isolated, and no α̂.
#[test]
fn an_output_outside_the_guarded_domain_isolates_nothing() {
    let mut m = scripted([2.0, 2.0], [1.0, 1.0]);
    for a in &mut m.approximators {
        a.guard = Some(0.0);
        a.domain = [[(10.0, 11.0); N_INPUTS]; 2];
    }
    let mut d = ManfisDiagnoser::new(&m, Variant::Paper, 0);
    let out = run(&mut d, 0, 50, [4.0, 1.0]);
    assert!(out[1..]
        .iter()
        .all(|(f, raw)| f.alarm == 1 && raw[0] != 0.0));
    assert!(out
        .iter()
        .all(|(f, _)| f.isolated_joint == 0 && f.f_hat == [0.0; 2] && f.alpha_hat == [0.0; 2]));
}

/// "On" is strictly above the threshold: an output exactly at it is off.
#[test]
fn an_output_exactly_at_its_threshold_is_off() {
    let m = scripted([2.0, 0.0], [1.0, 1.0]);
    let mut d = ManfisDiagnoser::new(&m, Variant::Paper, 0);
    let at = run(&mut d, 0, 2, [4.0, 1.0])[1].1[0];
    let m = scripted([2.0, 0.0], [at, 1.0]);
    let mut d = ManfisDiagnoser::new(&m, Variant::Paper, 0);
    let out = run(&mut d, 0, 2, [4.0, 1.0]);
    assert_eq!(out[1].1[0], at, "the same output on the same inputs");
    assert_eq!((out[1].0.isolated_joint, out[1].0.f_hat), (0, [0.0; 2]));
}

/// α̂ = Σ f̂τ / Σ τ² with forgetting of the model's time constant: 0.5 under a steady torque,
/// the new ratio 1 s (ten time constants) after the torque changes, clamped to 0.95, and none
/// for the joint not isolated.
#[test]
fn alpha_hat_is_the_ratio_of_f_to_the_torque_with_forgetting() {
    let mut m = scripted([2.0, 0.0], [1.0, 1.0]);
    m.alpha_tau_s = 0.1;
    let mut d = ManfisDiagnoser::new(&m, Variant::Paper, 0);
    let (steady, _) = run(&mut d, 0, 150, [4.0, 1.0]).pop().unwrap();
    assert_eq!(steady.isolated_joint, 1);
    assert_eq!(steady.alpha_hat, [0.5, 0.0]);
    let (after, _) = run(&mut d, 150, 250, [5.0, 1.0]).pop().unwrap();
    assert!((after.alpha_hat[0] - 0.4).abs() < 1e-4, "{after:?}");
    assert_eq!(after.alpha_hat[1], 0.0);
    let mut d = ManfisDiagnoser::new(&scripted([10.0, 0.0], [1.0, 1.0]), Variant::Paper, 0);
    assert_eq!(
        run(&mut d, 0, 20, [4.0, 1.0]).pop().unwrap().0.alpha_hat[0],
        0.95
    );
}

/// A lost state: the output of the tick after the gap is not valid but keeps the alarm and the
/// isolation, and the residual's derivative starts over (0 on the first tick back, 0.1 rad/s on
/// the next).
#[test]
fn a_lost_state_keeps_the_alarm_and_restarts_the_derivative() {
    let m = scripted([2.0, 0.0], [1.0, 1.0]);
    let mut d = ManfisDiagnoser::new(&m, Variant::Paper, 0);
    let before = run(&mut d, 0, 10, [4.0, 1.0]);
    assert!(
        (before[9].0.r_q_dot[0] - 0.1).abs() < 1e-9,
        "{:?}",
        before[9].0
    );
    let gap = d.step(&state(11), &torque(10, [4.0, 1.0]));
    assert_eq!((gap.valid, gap.alarm, gap.detection_tick), (0, 1, 1));
    assert_eq!(gap.isolated_joint, 1);
    let back = run(&mut d, 12, 14, [4.0, 1.0]);
    assert_eq!(back[0].0.valid, 1);
    assert_eq!(back[0].0.r_q_dot, [0.0; 2]);
    assert!((back[1].0.r_q_dot[0] - 0.1).abs() < 1e-9, "{:?}", back[1].0);
    assert_eq!(back[1].0.detection_tick, 1);
}

/// Each rule of the model's validation refuses its bad value by name, and each rule's edge that
/// is allowed passes (an empty domain range, a guard of 0, times of 0).
#[test]
fn each_model_rule_refuses_its_bad_value_and_admits_its_edge() {
    shipped().validate().unwrap();
    type Edit = Box<dyn Fn(&mut ManfisModel)>;
    let bad: Vec<(Edit, &str)> = vec![
        (
            Box::new(|m| drop(m.estimators.pop())),
            "3 state estimators, expected 4",
        ),
        (
            Box::new(|m| drop(m.approximators.pop())),
            "1 approximator sets, expected 2",
        ),
        (Box::new(|m| m.approximators.swap(0, 1)), "out of place"),
        (
            Box::new(|m| m.approximators[1].domain[0][2] = (1.0, 0.0)),
            "manfis-paper approximator domain is invalid",
        ),
        (
            Box::new(|m| m.approximators[0].domain[1][5] = (0.0, -1e-9)),
            "manfis approximator domain is invalid",
        ),
        (
            Box::new(|m| m.approximators[0].guard = Some(-0.1)),
            "domain is invalid",
        ),
        (
            Box::new(|m| m.approximators[0].guard = Some(f64::NAN)),
            "domain is invalid",
        ),
        (
            Box::new(|m| m.approximators[0].guard = Some(f64::INFINITY)),
            "domain is invalid",
        ),
        (
            Box::new(|m| m.approximators[1].on_threshold[1] = 0.0),
            "manfis-paper on-thresholds",
        ),
        (
            Box::new(|m| m.approximators[0].on_threshold[0] = f64::NAN),
            "on-thresholds",
        ),
        (
            Box::new(|m| m.approximators[0].on_threshold[0] = f64::INFINITY),
            "on-thresholds",
        ),
        (
            Box::new(|m| m.approximators[1].anfis[1] = five_inputs()),
            "manfis-paper f2: 5 inputs, expected 6",
        ),
        (
            Box::new(|m| m.thresholds.r_qd[1] = (0.2, 0.2)),
            "not ordered",
        ),
        (
            Box::new(|m| m.thresholds.r_q_dot[0] = (f64::NAN, 1.0)),
            "not ordered",
        ),
        (
            Box::new(|m| m.thresholds.r_q[1] = (0.0, f64::NAN)),
            "not ordered",
        ),
        (Box::new(|m| m.arm_after_s = -1.0), "arm_after_s = -1"),
        (
            Box::new(|m| m.activation_delay_s = f64::NAN),
            "activation_delay_s = NaN",
        ),
        (
            Box::new(|m| m.continuity_s = f64::INFINITY),
            "continuity_s = inf",
        ),
        (Box::new(|m| m.alpha_tau_s = -0.5), "alpha_tau_s = -0.5"),
    ];
    for (edit, want) in bad {
        let mut m = shipped();
        edit(&mut m);
        let e = m.validate().unwrap_err();
        assert!(e.contains(want), "{e:?} does not name {want:?}");
    }
    let edges: Vec<Edit> = vec![
        Box::new(|m| m.approximators[0].domain[0][0] = (0.25, 0.25)),
        Box::new(|m| m.approximators[0].guard = Some(0.0)),
        Box::new(|m| m.approximators[1].guard = None),
        Box::new(|m| {
            m.arm_after_s = 0.0;
            m.activation_delay_s = 0.0;
            m.continuity_s = 0.0;
            m.alpha_tau_s = 0.0;
        }),
    ];
    for edit in edges {
        let mut m = shipped();
        edit(&mut m);
        m.validate().unwrap();
    }
}

/// A valid ANFIS of five inputs, one short of what the approximators take.
fn five_inputs() -> Anfis {
    let n = 5;
    let mfs = vec![vec![Bell::new(1.0, 2.0, -1.0), Bell::new(1.0, 2.0, 1.0)]; n];
    let theta = vec![0.0; (1 << n) * (n + 1)];
    Anfis::new(Normalizer::identity(n), mfs, theta).unwrap()
}
