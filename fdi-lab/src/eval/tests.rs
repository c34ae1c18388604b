//! Tests of the evaluation: isolation's definition, the recovery time, a small evaluation's
//! figures, the gains reaching every run, the paper-literal check, and method lists.

use super::case::TrackingAcc;
use super::*;
use fdi::model_file::ModelFile;
use ftc::FtcRule;
use ipc_types::DT;
use sim::TickRecord;

fn case(fault: Option<(u32, f64)>, d: Diagnosis) -> CaseResult {
    CaseResult {
        trajectory: 0,
        fault,
        rule: "none",
        diagnosis: d,
        tracking: Tracking::default(),
    }
}

#[test]
fn isolation_needs_the_faulty_joint_and_never_the_healthy_one() {
    let ok = Diagnosis {
        alarm_tick: Some(2401),
        on_tick: [Some(2800), None],
        isolated_joint_end: 1,
        isolation_tick: Some(2800),
        ..Default::default()
    };
    assert!(case(Some((1, 0.5)), ok).detected());
    assert!(case(Some((1, 0.5)), ok).isolated());
    assert!(!case(Some((2, 0.5)), ok).isolated(), "wrong joint");
    let late_wrong = Diagnosis {
        on_tick: [Some(2800), Some(4000)],
        ..ok
    };
    assert!(
        !case(Some((1, 0.5)), late_wrong).isolated(),
        "healthy joint on later"
    );
    let early = Diagnosis {
        alarm_tick: Some(2000),
        ..ok
    };
    let c = case(Some((1, 0.5)), early);
    assert!(c.false_alarm() && !c.detected() && !c.isolated());
    let healthy = case(None, Diagnosis::default());
    assert!(!healthy.false_alarm() && !healthy.detected());
    assert!(case(None, ok).false_alarm());
}

#[test]
fn recovery_is_the_end_of_the_last_excursion_outside_the_band() {
    let mut acc = TrackingAcc::default();
    let mut rec = |t: f64, e: f64| {
        let mut r = TickRecord {
            state: Default::default(),
            torque: Default::default(),
            fdi: None,
            gains: Default::default(),
        };
        r.state.t = t;
        r.torque.q_ref = [e, 0.0];
        acc.add(&r);
    };
    for k in 500..4800 {
        let t = k as f64 * DT;
        let e = if t < 24.0 {
            0.001
        } else if t < 30.0 {
            0.05
        } else {
            0.0005
        };
        rec(t, e);
    }
    let tr = acc.finish();
    assert_eq!(tr.band, 0.001);
    assert!((tr.recovery_s.unwrap() - 6.0).abs() < 1e-6, "{tr:?}");
    assert!((tr.recovery_fixed_s.unwrap() - 6.0).abs() < 1e-6);
    assert!((tr.peak - 0.05).abs() < 1e-12);
}

#[test]
fn a_small_evaluation_has_the_documented_figures() {
    let model = ModelFile::from_bytes(fdi::methods::DEFAULT_MODEL, "default").unwrap();
    let cfg = EvalConfig {
        methods: vec![Method::Manfis, Method::Observer],
        rules: vec![FtcRule::Comp],
        test: 106..108,
        ..EvalConfig::standard(
            crate::protocol::DEFAULT_SEED,
            &crate::protocol::DEFAULT_ALPHAS,
        )
    };
    let r = evaluate(&cfg, &model, "default");
    assert_eq!((r.cases, r.method), (12, "manfis"));
    assert_eq!(r.methods.len(), 2);
    for m in &r.methods {
        assert_eq!(m.healthy_runs, 2);
        assert_eq!(m.false_alarms, 0, "{}", m.method);
        assert_eq!(m.detected_cases, 12, "{}", m.method);
        assert_eq!(m.isolation_pct, 100.0, "{}", m.method);
        assert!(m.detection_delay_s.max < 0.5, "{}", m.method);
        assert!(m.alpha_abs_err_mean < 0.1, "{}", m.method);
        let keys: Vec<&str> = m.tracking_rms_after_fault_rad.keys().copied().collect();
        assert_eq!(keys, ["comp", "none"]);
        assert_eq!(m.tracking_rms_after_fault_rad["comp"].cases, 12);
        assert_eq!(m.default_scenario.len(), 2);
        assert!(m.default_scenario.iter().all(|d| d.isolated_joint == 1));
    }
    // M-ANFIS isolates after the paper's 3.2 s + 0.8 s; the observer much sooner.
    assert!(r.methods[0].isolation_delay_s.mean >= 4.0);
    assert!(r.methods[1].isolation_delay_s.mean < 1.0);
    let e = &r.estimator_rmse["qd1"];
    assert!(e.anfis < e.euler, "{e:?}");
    let json = serde_json::to_value(&r).unwrap();
    for k in [
        "cases",
        "isolation_pct",
        "detection_rate",
        "detection_delay_s",
        "false_alarms",
        "alpha_abs_err_mean",
        "estimator_rmse",
        "tracking_rms_after_fault_rad",
    ] {
        assert!(json.get(k).is_some(), "eval.json lacks {k}");
    }
    assert_eq!(r.runs.len(), 2 * (12 + 2 + 1 + 12 + 1));
}

#[test]
fn the_gains_reach_every_run_of_the_evaluation() {
    // The paper's printed gains track far worse (docs/CONTROL.md): the healthy runs and the
    // default scenario must show it, or a like-for-like row would silently run damped
    // (measured: default scenario RMS after the fault 8.4e-2 against 3.8e-2 rad).
    let model = ModelFile::from_bytes(fdi::methods::DEFAULT_MODEL, "default").unwrap();
    let run = |gains| {
        let cfg = EvalConfig {
            methods: vec![Method::Observer],
            rules: vec![],
            test: 106..107,
            gains,
            ..EvalConfig::standard(crate::protocol::DEFAULT_SEED, &[0.5])
        };
        evaluate(&cfg, &model, "default")
    };
    let damped = run(controller::Gains::damped());
    let literal = run(controller::Gains::paper_literal());
    assert!(literal.healthy_tracking_rms_rad > 10.0 * damped.healthy_tracking_rms_rad);
    let rms = |r: &EvalReport| r.methods[0].default_scenario[0].rms_after_fault_rad;
    assert!(rms(&literal) > 1.5 * rms(&damped));
}

#[test]
fn paper_literal_evaluation_needs_a_model_trained_on_the_paper_gains() {
    let mut model = ModelFile::from_bytes(fdi::methods::DEFAULT_MODEL, "default").unwrap();
    let e = check_paper_literal_model(&model).unwrap_err();
    assert!(e.contains("fdi train --paper-literal"), "{e}");
    model
        .meta
        .protocol
        .push_str("; gains paper-literal; estimator target raw");
    check_paper_literal_model(&model).unwrap();
}

#[test]
fn method_lists_parse() {
    assert_eq!(parse_methods("all").unwrap().len(), Method::ALL.len());
    assert_eq!(parse_methods("cusum").unwrap(), vec![Method::Cusum]);
    assert_eq!(
        parse_methods("observer,manfis,observer").unwrap(),
        vec![Method::Observer, Method::Manfis]
    );
    assert!(parse_methods("manfis,nope").unwrap_err().contains("nope"));
}
