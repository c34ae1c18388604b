//! Tests of the training: the configuration reaches the trainer, the protocol text, determinism
//! whatever the thread count, the linear fallback against the shipped models, bad
//! configurations, and the sustained level.

use super::*;
use fdi::detect::{Calibrator, Residuals};
use fdi::manfis::{open_thresholds, ManfisDiagnoser, ManfisModel, TickSignals, Variant, N_INPUTS};
use fdi::{no_torque, Diagnoser};
use sim::run;

/// A protocol small enough for a unit test: 3 training and 3 calibration trajectories.
fn tiny(threads: usize) -> TrainConfig {
    TrainConfig {
        train: 0..3,
        calibrate: 2..5,
        estimator_epochs: 3,
        approximator_epochs: 3,
        estimator_stride: 10,
        approximator_stride: 40,
        cusum: CusumFitConfig {
            train_runs: 3,
            calibrate_runs: 12,
            ..CusumFitConfig::standard(0, "ideal")
        },
        threads,
        ..TrainConfig::standard(crate::protocol::DEFAULT_SEED, &[0.5])
    }
}

#[test]
fn the_paper_literal_switches_reach_the_trainer() {
    let lit = TrainConfig {
        threads: 2,
        ..TrainConfig::paper_literal(crate::protocol::DEFAULT_SEED, &[0.5])
    };
    let lit = TrainConfig {
        gains: lit.gains,
        gains_name: lit.gains_name,
        min_amplitude: lit.min_amplitude,
        estimator_target: lit.estimator_target,
        normalize_inputs: lit.normalize_inputs,
        detect_margin: lit.detect_margin,
        arm_after_s: lit.arm_after_s,
        ..tiny(2)
    };
    assert_eq!(lit.rows_from_s(), 0.0);
    let f = train(&lit).unwrap().file;
    assert!(
        f.meta.protocol.ends_with(
            "; gains paper-literal; estimator target raw; inputs not normalized; \
                 |A| in [0, 1]; armed at 0 s; band margin 0"
        ),
        "{}",
        f.meta.protocol
    );
    let m = &f.manfis;
    assert_eq!(m.arm_after_s, 0.0);
    let identity = fdi::anfis::Normalizer::identity(N_INPUTS);
    let anfis = m
        .estimators
        .iter()
        .map(|e| &e.anfis)
        .chain(m.approximators.iter().flat_map(|a| a.anfis.iter()));
    assert!(anfis.into_iter().all(|a| a.normalizer == identity));
    // Raw estimators: the ANFIS alone gives q̂(t), q̂̇(t) (a residual one gives a number of
    // order 1e-4 that only the Euler base turns into the state).
    let plan = RunPlan::paper(&lit);
    let (mut err2, mut truth2) = (0.0f64, 0.0f64);
    let mut bands = Calibrator::default();
    for r in &plan.calibrate {
        let mut d = ManfisDiagnoser::new(
            &ManfisModel {
                thresholds: open_thresholds(),
                ..m.clone()
            },
            Variant::Paper,
            0,
        );
        let mut prev = no_torque();
        let mut last: Option<ipc_types::StateSample> = None;
        run(&r.cfg, None, |rec| {
            let out = d.step(&rec.state, &prev);
            if let Some(p) = last {
                let s = TickSignals {
                    tau: prev.tau,
                    q_prev: p.q,
                    qd_prev: p.qd,
                    q: rec.state.q,
                    qd: rec.state.qd,
                };
                for (e, truth) in m.estimators.iter().zip([s.q[0], s.q[1], s.qd[0], s.qd[1]]) {
                    assert_eq!(e.output.target_kind(), EstimatorTarget::Raw);
                    let own = e.anfis.predict(&s.estimator_inputs());
                    err2 += (own - truth).powi(2);
                    truth2 += truth * truth;
                }
            }
            // Every valid residual from the first tick on enters the bands.
            if out.valid == 1 {
                bands.add(&Residuals {
                    r_q: out.r_q,
                    r_qd: out.r_qd,
                    r_q_dot: out.r_q_dot,
                });
            }
            last = Some(rec.state);
            prev = rec.torque;
        });
    }
    // Fitted on 3 runs for 3 epochs the estimate is rough (measured: off by 5.3 % of the
    // state's RMS over these runs, start transient included; bound 4×), while a residual
    // model's ANFIS alone would miss by the whole state (a ratio of 1).
    let ratio = (err2 / truth2).sqrt();
    assert!(
        ratio < 0.2,
        "raw estimate off the state by {ratio} of its RMS"
    );
    // No margin: the bands are the healthy extremes themselves.
    assert_eq!(m.thresholds, bands.thresholds(0.0));
    let t = &m.thresholds;
    assert!(t.r_q[0].0 < 0.0 && t.r_q[0].1 > 0.0);
}

#[test]
fn only_other_gains_enter_the_protocol_text() {
    let d = TrainConfig::standard(crate::protocol::DEFAULT_SEED, &[0.5]);
    assert!(!d.protocol_text().contains("gains"));
    let p = TrainConfig {
        gains: Gains::paper_literal(),
        gains_name: "paper-literal",
        ..d
    };
    assert!(p.protocol_text().ends_with("; gains paper-literal"));
}

#[test]
fn training_is_deterministic_whatever_the_thread_count() {
    let a = train(&tiny(1)).unwrap();
    let b = train(&tiny(2)).unwrap();
    let (ba, bb) = (a.file.to_bytes().unwrap(), b.file.to_bytes().unwrap());
    assert_eq!(ba, bb, "model bytes differ between 1 and 2 threads");
    let f = &a.file;
    f.validate().unwrap();
    assert_eq!(f.meta.data_rows["calibration_runs"], 3);
    // The estimators are trained and scored: every metric is finite.
    for o in fdi::manfis::EstimatorOutput::ALL {
        let k = format!("estimator.{}.heldout_rmse", o.name());
        assert!(
            f.meta.metrics[&k].is_finite() && f.meta.metrics[&k] > 0.0,
            "{k}"
        );
    }
    // Calibrated bands are finite and contain 0.
    let t = &f.manfis.thresholds;
    for (lo, hi) in t.r_q.iter().chain(&t.r_qd).chain(&t.r_q_dot) {
        assert!(lo.is_finite() && hi.is_finite() && *lo < 0.0 && *hi > 0.0);
    }
    assert!(f
        .observer
        .momentum
        .iter()
        .all(|(lo, hi)| lo.is_finite() && hi.is_finite()));
    let round = ModelFile::from_bytes(&ba, "tiny").unwrap();
    assert_eq!(&round, f);
}

#[test]
fn the_v2_plan_never_touches_the_test_split() {
    use crate::protocol_v2::{ProtocolV2, Split, DEFAULT_SEED};
    let cfg = TrainConfig::v2(DEFAULT_SEED, "realistic");
    let plan = RunPlan::v2(&cfg, "realistic").unwrap();
    let p = ProtocolV2::new(DEFAULT_SEED, "realistic").unwrap();
    let test_plan = Split::Test.plan();
    let mut test = p.healthy(Split::Test, &test_plan);
    test.extend(p.faulty(Split::Test, &test_plan));
    let seeds: std::collections::HashSet<u64> = test.iter().map(|c| c.uncertainty_seed).collect();
    let phases = [
        &plan.estimator,
        &plan.estimator_check,
        &plan.calibrate,
        &plan.approximator,
        &plan.approximator_check,
        &plan.on_threshold,
        &plan.validate,
    ];
    for runs in phases {
        assert!(!runs.is_empty());
        for r in runs.iter() {
            assert!(!seeds.contains(&r.cfg.plant.uncertainty_seed), "{r:?}");
            assert!(test
                .iter()
                .all(|c| c.trajectory != r.cfg.scenario.trajectory));
            // The realistic plant (the fdi sees its measured signals), with the run's seed.
            let mut want = plant::PlantProfile::named("realistic").unwrap();
            want.seed = r.cfg.plant.profile.seed;
            assert_eq!(r.cfg.plant.profile, want);
        }
    }
    // Each phase draws from its split: training from train, checking data, margins and
    // on-thresholds from validate, bands from calibrate.
    let traj = |s: Split, healthy: bool| -> Vec<controller::Trajectory> {
        let pl = s.plan();
        let c = if healthy {
            p.healthy(s, &pl)
        } else {
            p.faulty(s, &pl)
        };
        c.iter().map(|c| c.trajectory).collect()
    };
    let within = |runs: &[TrainRun], pool: &[controller::Trajectory]| {
        runs.iter()
            .all(|r| pool.contains(&r.cfg.scenario.trajectory))
    };
    assert!(within(&plan.estimator, &traj(Split::Train, true)));
    assert!(within(&plan.approximator, &traj(Split::Train, false)));
    assert!(within(&plan.calibrate, &traj(Split::Calibrate, true)));
    assert!(within(&plan.estimator_check, &traj(Split::Validate, true)));
    assert!(within(&plan.validate, &traj(Split::Validate, true)));
    assert!(within(
        &plan.approximator_check,
        &traj(Split::Validate, false)
    ));
    assert!(within(&plan.on_threshold, &traj(Split::Validate, false)));
    assert_eq!(plan.estimator_check.len(), V2_ESTIMATOR_CHECK_RUNS);
    assert!(plan
        .on_threshold
        .iter()
        .all(|r| r.faults.len() == 1 && r.cfg.scenario.faults[0].alpha >= 0.2));
    assert!(plan.check_epochs && plan.lost_rad == Some(V2_LOST_RAD));
    // The paper's gains are refused, and so is an unknown profile.
    let pl = TrainConfig {
        gains: Gains::paper_literal(),
        ..cfg.clone()
    };
    assert!(matches!(
        RunPlan::v2(&pl, "realistic"),
        Err(TrainError::Config(_))
    ));
    assert!(matches!(
        RunPlan::v2(&cfg, "lab"),
        Err(TrainError::Config(_))
    ));
}

#[test]
fn the_linear_fallback_leaves_every_shipped_anfis_alone() {
    // The fallback keeps an ANFIS that checks no worse than its linear fit, so it cannot
    // change a model whose every fallback-eligible ANFIS beats the fit on its checking data:
    // realistic.fdim's own recorded figures say so (manfis-paper's f1 is the documented
    // exception the rule skips), and default.fdim had no checking data (paper protocol).
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fdi/models");
    let realistic = ModelFile::load(&dir.join("realistic.fdim")).unwrap();
    let m = &realistic.meta.metrics;
    let mut compared = 0;
    for o in ["q1", "q2", "qd1", "qd2"] {
        let (a, l) = (
            m[&format!("estimator.{o}.heldout_rmse")],
            m[&format!("estimator.{o}.heldout_linear_rmse")],
        );
        assert!(a < 0.95 * l, "estimator {o}: {a} vs the linear fit's {l}");
        compared += 1;
    }
    for j in [1, 2] {
        let key = format!("approximator.manfis.f{j}");
        let (a, l) = (
            m[&format!("{key}.check_rmse")],
            m[&format!("{key}.check_linear_rmse")],
        );
        assert!(a < 0.95 * l, "{key}: {a} vs the linear fit's {l}");
        compared += 1;
    }
    assert_eq!(compared, 6);
    let paper = "approximator.manfis-paper.f1";
    assert!(m[&format!("{paper}.check_rmse")] > m[&format!("{paper}.check_linear_rmse")]);
    assert!(!m.keys().any(|k| k.ends_with("linear_fallback")));
    let default = ModelFile::load(&dir.join("default.fdim")).unwrap();
    assert!(!default.meta.metrics.keys().any(|k| k.contains("check")));
}

#[test]
fn v2_training_is_deterministic_and_uses_its_checking_data() {
    // A few runs of each phase of the realistic plan, 3 epochs.
    let cfg = TrainConfig {
        estimator_epochs: 3,
        approximator_epochs: 3,
        estimator_stride: 10,
        ..TrainConfig::v2(crate::protocol_v2::DEFAULT_SEED, "realistic")
    };
    let mut plan = RunPlan::v2(&cfg, "realistic").unwrap();
    plan.estimator.truncate(3);
    plan.estimator_check.truncate(2);
    plan.calibrate.truncate(3);
    plan.validate.truncate(3);
    // Mid-sized abrupt faults of both joints keep the arm.
    let mid = |runs: &mut Vec<TrainRun>, n: usize| {
        runs.retain(|r| {
            let f = &r.cfg.scenario.faults;
            f.len() == 1 && (0.3..0.5).contains(&f[0].alpha)
        });
        let j1 = runs.iter().position(|r| r.faults[0].0 == 1).unwrap();
        let j2 = runs.iter().position(|r| r.faults[0].0 == 2).unwrap();
        let mut keep = vec![runs[j1].clone(), runs[j2].clone()];
        keep.extend(runs.iter().take(n).cloned());
        *runs = keep;
    };
    mid(&mut plan.approximator, 2);
    mid(&mut plan.approximator_check, 0);
    mid(&mut plan.on_threshold, 0);
    let run = |threads| {
        train_plan(
            &TrainConfig {
                threads,
                ..cfg.clone()
            },
            &plan,
        )
        .unwrap()
    };
    // Side by side: the one-thread run alone leaves a core idle for most of this test, the
    // longest of the unit tests.
    let (a, b) = std::thread::scope(|s| {
        let one = s.spawn(|| run(1));
        let two = run(2);
        (one.join().unwrap(), two)
    });
    assert_eq!(a.file.to_bytes().unwrap(), b.file.to_bytes().unwrap());
    let m = &a.file.meta.metrics;
    // The checking data chose an epoch and scored the linear fit beside each ANFIS.
    for k in [
        "estimator.q1",
        "approximator.manfis.f1",
        "approximator.manfis-paper.f2",
    ] {
        let e = m[&format!("{k}.epoch")];
        assert!((1.0..=3.0).contains(&e), "{k}: epoch {e}");
    }
    assert!(m["estimator.qd1.heldout_linear_rmse"] > 0.0);
    assert!(m["approximator.manfis.f1.check_rmse"].is_finite());
    // The margin is the validate runs' need times the headroom (no floor).
    let need = m["validate.detect_margin_needed"];
    assert!((m["detect_margin"] - V2_MARGIN_HEADROOM * need).abs() < 1e-12);
    assert!(a
        .file
        .meta
        .protocol
        .starts_with("protocol v2, profile realistic"));
    assert!(a.file.meta.created_by.contains("--profile realistic"));
}

#[test]
fn bad_configurations_are_errors() {
    let mut c = tiny(1);
    c.train = 0..0;
    assert!(matches!(train(&c), Err(TrainError::Config(_))));
    let mut c = tiny(1);
    c.estimator_epochs = 0;
    assert!(matches!(train(&c), Err(TrainError::Config(_))));
}

#[test]
fn sustained_level_is_the_best_window_minimum() {
    let x = [0.0, 5.0, 4.0, 6.0, 1.0, 3.0, 3.0, -3.5];
    assert_eq!(sustained_level(&x, 3), 4.0);
    assert_eq!(sustained_level(&x, 1), 6.0);
    assert_eq!(sustained_level(&x, 4), 1.0);
    assert_eq!(sustained_level(&x, 9), 0.0);
    // Brute force on a longer signal.
    let y: Vec<f64> = (0..500)
        .map(|i| ((i * 37 % 101) as f64 - 50.0) / 7.0)
        .collect();
    for n in [1, 2, 5, 17, 80] {
        let brute = y
            .windows(n)
            .map(|w| w.iter().map(|v| v.abs()).fold(f64::INFINITY, f64::min))
            .fold(0.0, f64::max);
        assert_eq!(sustained_level(&y, n), brute);
    }
}
