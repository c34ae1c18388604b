//! The whole training, phase by phase: simulate the runs, train the estimators, calibrate the
//! thresholds, train the approximators and their on-thresholds, calibrate the observer and the
//! CUSUM, into one model file.

use super::extremes::{needed_margin, on_levels, residual_extremes, Extremes};
use super::fit::{rmse_of, train_one};
use super::plan::{RunPlan, V2_MARGIN_HEADROOM};
use super::progress::Bars;
use super::rows::{approximator_rows, run_rows};
use super::{TrainConfig, TrainError, Trained};
use crate::anfis_train as anfis;
use crate::anfis_train::Dataset;
use crate::dataset::par_map;
use fdi::detect::{Calibrator, Residuals};
use fdi::manfis::{
    approximator_inputs, open_thresholds, Approximators, Estimator, ManfisModel, TickSignals,
    Variant, ACTIVATION_DELAY_S, CONTINUITY_S, N_INPUTS,
};
use fdi::model_file::{ModelFile, TrainingMeta};
use fdi::observer::ObserverCalibration;
use indicatif::ProgressBar;
use ipc_types::DT;
use std::time::Instant;

/// Trains everything on the paper's protocol, or on protocol v2 with `cfg.profile`; see the
/// module docs.
pub fn train(cfg: &TrainConfig) -> Result<Trained, TrainError> {
    if cfg.estimator_epochs == 0 || cfg.approximator_epochs == 0 {
        return Err(TrainError::Config("epochs must be at least 1".into()));
    }
    let plan = match &cfg.profile {
        None => {
            if cfg.train.is_empty() || cfg.calibrate.is_empty() || cfg.alphas.is_empty() {
                return Err(TrainError::Config(
                    "empty training or calibration range, or no alphas".into(),
                ));
            }
            if !(0.0..1.0).contains(&cfg.min_amplitude) {
                return Err(TrainError::Config(format!(
                    "the smallest trajectory amplitude must be in [0, 1), got {}",
                    cfg.min_amplitude
                )));
            }
            RunPlan::paper(cfg)
        }
        Some(p) => RunPlan::v2(cfg, p)?,
    };
    train_plan(cfg, &plan)
}

/// Trains everything from the runs of `plan`.
pub fn train_plan(cfg: &TrainConfig, plan: &RunPlan) -> Result<Trained, TrainError> {
    if plan.estimator.is_empty() || plan.calibrate.is_empty() || plan.approximator.is_empty() {
        return Err(TrainError::Config(
            "a plan needs estimator, calibration and approximator runs".into(),
        ));
    }
    if plan.on_threshold.iter().any(|r| r.faults.is_empty())
        || plan.approximator.iter().any(|r| r.faults.is_empty())
    {
        return Err(TrainError::Config(
            "approximator and on-threshold runs must be faulty".into(),
        ));
    }
    let bars = Bars::new(cfg.progress);
    let threads = cfg.threads.max(1);
    let mut timings = Vec::new();
    let mut meta = TrainingMeta {
        seed: cfg.seed,
        protocol: plan.protocol_text.clone(),
        created_by: match &cfg.profile {
            None => format!(
                "fdi {} train --seed {} (estimator epochs {}, approximator epochs {})",
                env!("CARGO_PKG_VERSION"),
                cfg.seed,
                cfg.estimator_epochs,
                cfg.approximator_epochs
            ),
            Some(p) => format!(
                "fdi {} train --profile {p} --seed {} (estimator epochs {}, approximator epochs {})",
                env!("CARGO_PKG_VERSION"),
                cfg.seed,
                cfg.estimator_epochs,
                cfg.approximator_epochs
            ),
        },
        ..Default::default()
    };
    let mut clock = Instant::now();
    let mut lap = |name: &str, timings: &mut Vec<(String, f64)>| {
        timings.push((name.to_string(), clock.elapsed().as_secs_f64()));
        clock = Instant::now();
    };

    // 1. Healthy runs: the estimators' rows, and the held-out ones.
    let pb = bars.bar(
        (plan.estimator.len() + plan.estimator_check.len()) as u64,
        "simulate healthy runs",
    );
    let rows = run_rows(
        &plan.estimator,
        cfg.rows_from_s(),
        cfg.estimator_stride,
        threads,
        &pb,
    );
    let held = run_rows(
        &plan.estimator_check,
        cfg.rows_from_s(),
        cfg.estimator_stride,
        threads,
        &pb,
    );
    pb.finish();
    lap("simulate healthy runs", &mut timings);

    // 2. The four estimators, in parallel.
    let sig: Vec<TickSignals> = rows.iter().map(TickSignals::from).collect();
    let held_sig: Vec<TickSignals> = held.iter().map(TickSignals::from).collect();
    let x: Vec<f64> = sig.iter().flat_map(|s| s.estimator_inputs()).collect();
    let held_x: Vec<f64> = held_sig.iter().flat_map(|s| s.estimator_inputs()).collect();
    let outputs = cfg.estimator_target.outputs();
    let est_bars: Vec<ProgressBar> = outputs
        .iter()
        .map(|o| {
            bars.bar(
                cfg.estimator_epochs as u64,
                &format!("estimator {}", o.name()),
            )
        })
        .collect();
    let trained = par_map(
        &outputs,
        threads,
        |i, o| {
            let y = sig.iter().map(|s| o.target(s)).collect();
            let check = (plan.check_epochs && !held_sig.is_empty()).then(|| {
                (
                    held_x.clone(),
                    held_sig.iter().map(|s| o.target(s)).collect(),
                )
            });
            train_one(
                &format!("estimator {}", o.name()),
                x.clone(),
                y,
                check,
                cfg.estimator_epochs,
                cfg.normalize_inputs,
                true,
                &est_bars[i],
            )
        },
        || {},
    );
    let mut estimators = Vec::new();
    for (o, r) in outputs.iter().zip(trained) {
        let fitted = r?;
        let e = Estimator {
            output: *o,
            anfis: fitted.model,
        };
        let n = o.name();
        meta.data_rows
            .insert(format!("estimator.{n}"), sig.len() as u64);
        meta.metrics
            .insert(format!("estimator.{n}.train_rmse"), fitted.train_rmse);
        meta.metrics.insert(
            format!("estimator.{n}.train_euler_rmse"),
            rmse_of(sig.iter().map(|s| o.euler_error(s))),
        );
        meta.metrics.insert(
            format!("estimator.{n}.heldout_rmse"),
            rmse_of(held_sig.iter().map(|s| o.truth(s) - e.predict(s))),
        );
        meta.metrics.insert(
            format!("estimator.{n}.heldout_euler_rmse"),
            rmse_of(held_sig.iter().map(|s| o.euler_error(s))),
        );
        if plan.check_epochs {
            meta.metrics
                .insert(format!("estimator.{n}.epoch"), (fitted.epoch + 1) as f64);
            meta.metrics.insert(
                format!("estimator.{n}.heldout_linear_rmse"),
                fitted.linear_check_rmse,
            );
        }
        // Only when it fires, so that a model it leaves alone keeps its bytes.
        if fitted.linear_fallback {
            meta.metrics
                .insert(format!("estimator.{n}.linear_fallback"), 1.0);
        }
        estimators.push(e);
    }
    drop(x);
    drop(held_x);
    lap("train estimators", &mut timings);

    // Placeholder approximators (never consulted with open thresholds) so that the
    // diagnoser can record residuals for calibration.
    let placeholder = |v: Variant| -> Result<Approximators, TrainError> {
        let zero = Dataset::new(vec![0.0; N_INPUTS], N_INPUTS, vec![0.0])
            .and_then(|d| anfis::initial_model(&d, 2));
        let m = zero.map_err(|source| TrainError::Anfis {
            name: "placeholder".into(),
            source,
        })?;
        Ok(Approximators {
            variant: v,
            anfis: [m.clone(), m],
            on_threshold: [f64::INFINITY; 2],
            domain: [[(0.0, 0.0); N_INPUTS]; 2],
            guard: None,
        })
    };
    let mut model = ManfisModel {
        estimators,
        thresholds: open_thresholds(),
        arm_after_s: cfg.arm_after_s,
        approximators: vec![placeholder(Variant::Best)?, placeholder(Variant::Paper)?],
        activation_delay_s: ACTIVATION_DELAY_S,
        continuity_s: CONTINUITY_S,
        alpha_tau_s: 2.0,
    };

    // 3. Residual bands (M-ANFIS and observer) from the healthy calibration runs.
    let pb = bars.bar(plan.calibrate.len() as u64, "calibrate residual bands");
    let cals = residual_extremes(&plan.calibrate, &model, cfg.arm_after_s, threads, &pb);
    pb.finish();
    let mut cal = Calibrator::default();
    let mut ocal = ObserverCalibration::default();
    // Per-run extremes, merged in case order: the bands equal those of one pass over all
    // samples.
    let (mut all_m, mut all_o) = (Extremes::default(), Extremes::default());
    for (c, o) in &cals {
        all_m.merge(c);
        all_o.merge(o);
        for x in c.samples() {
            cal.add(&Residuals {
                r_q: x.r_q,
                r_qd: x.r_qd,
                r_q_dot: x.r_q_dot,
            });
        }
        for x in o.samples() {
            ocal.add(&x);
        }
    }
    let mut detect_margin = cfg.detect_margin;
    let mut observer_margin = cfg.observer_margin;
    lap("calibrate residual bands", &mut timings);
    if !plan.validate.is_empty() {
        // The margin each family of bands needs on the validate runs: M-ANFIS alarms on
        // r_q, r_q̇, (r_q)' (fields 0–5), the observer on those and its momentum residual
        // (fields 6–7, −f̂).
        let pb = bars.bar(plan.validate.len() as u64, "validate residual bands");
        let vals = residual_extremes(&plan.validate, &model, cfg.arm_after_s, threads, &pb);
        pb.finish();
        let (mut vm, mut vo) = (Extremes::default(), Extremes::default());
        for (c, o) in &vals {
            vm.merge(c);
            vo.merge(o);
        }
        let need_m = needed_margin(&all_m, &vm)[..6]
            .iter()
            .fold(0.0f64, |a, &b| a.max(b));
        let need_o = needed_margin(&all_o, &vo)
            .iter()
            .fold(0.0f64, |a, &b| a.max(b));
        detect_margin = detect_margin.max(V2_MARGIN_HEADROOM * need_m);
        observer_margin = observer_margin.max(V2_MARGIN_HEADROOM * need_o);
        meta.metrics
            .insert("validate.detect_margin_needed".into(), need_m);
        meta.metrics
            .insert("validate.observer_margin_needed".into(), need_o);
        meta.data_rows
            .insert("validate_runs".into(), plan.validate.len() as u64);
        lap("validate residual bands", &mut timings);
    }
    model.thresholds = cal.thresholds(detect_margin);
    let observer = ocal.model(observer_margin);
    meta.metrics.insert("detect_margin".into(), detect_margin);
    meta.metrics
        .insert("observer_margin".into(), observer_margin);
    meta.data_rows
        .insert("calibration_runs".into(), plan.calibrate.len() as u64);

    // 4. Approximator rows from the faulty training runs (and the checking ones).
    let pb = bars.bar(
        (plan.approximator.len() + plan.approximator_check.len()) as u64,
        "simulate faulty runs",
    );
    let approx_rows = approximator_rows(&plan.approximator, cfg, plan.lost_rad, threads, &pb);
    let check_rows = approximator_rows(&plan.approximator_check, cfg, plan.lost_rad, threads, &pb);
    pb.finish();
    lap("simulate faulty runs", &mut timings);

    let feats: Vec<TickSignals> = approx_rows.iter().map(TickSignals::from).collect();
    let check_feats: Vec<TickSignals> = check_rows.iter().map(TickSignals::from).collect();
    let jobs: Vec<(Variant, usize)> = Variant::ALL
        .iter()
        .flat_map(|&v| [(v, 0), (v, 1)])
        .collect();
    let ap_bars: Vec<ProgressBar> = jobs
        .iter()
        .map(|(v, j)| {
            bars.bar(
                cfg.approximator_epochs as u64,
                &format!("{} f{}", v.name(), j + 1),
            )
        })
        .collect();
    let trained = par_map(
        &jobs,
        threads,
        |i, &(v, j)| {
            let x: Vec<f64> = feats
                .iter()
                .flat_map(|s| approximator_inputs(v, s))
                .collect();
            let y: Vec<f64> = approx_rows.iter().map(|r| r.f[j]).collect();
            let mut domain = [(f64::INFINITY, f64::NEG_INFINITY); N_INPUTS];
            for row in x.chunks_exact(N_INPUTS) {
                for (d, v) in domain.iter_mut().zip(row) {
                    *d = (d.0.min(*v), d.1.max(*v));
                }
            }
            let check = (plan.check_epochs && !check_rows.is_empty()).then(|| {
                (
                    check_feats
                        .iter()
                        .flat_map(|s| approximator_inputs(v, s))
                        .collect(),
                    check_rows.iter().map(|r| r.f[j]).collect(),
                )
            });
            train_one(
                &format!("{} f{}", v.name(), j + 1),
                x,
                y,
                check,
                cfg.approximator_epochs,
                cfg.normalize_inputs,
                // The paper's approximators stay as the paper describes them, even where a
                // plane checks better (its f1 on the realistic plant, docs/FDI.md).
                v != Variant::Paper,
                &ap_bars[i],
            )
            .map(|f| (f, domain))
        },
        || {},
    );
    let mut fitted = Vec::new();
    for ((v, j), r) in jobs.iter().zip(trained) {
        let (f, domain) = r?;
        let key = format!("approximator.{}.f{}", v.name(), j + 1);
        meta.metrics
            .insert(format!("{key}.train_rmse"), f.train_rmse);
        meta.data_rows.insert(key.clone(), approx_rows.len() as u64);
        if plan.check_epochs {
            meta.metrics
                .insert(format!("{key}.epoch"), (f.epoch + 1) as f64);
            meta.metrics
                .insert(format!("{key}.check_rmse"), f.check_rmse);
            meta.metrics
                .insert(format!("{key}.check_linear_rmse"), f.linear_check_rmse);
            meta.data_rows
                .insert(format!("{key}.check"), check_rows.len() as u64);
        }
        if f.linear_fallback {
            meta.metrics.insert(format!("{key}.linear_fallback"), 1.0);
        }
        fitted.push((f.model, domain));
    }
    let mut fitted = fitted.into_iter();
    for v in Variant::ALL {
        let (m1, d1) = fitted.next().expect("two per variant");
        let (m2, d2) = fitted.next().expect("two per variant");
        model.approximators[v.index()] = Approximators {
            variant: v,
            anfis: [m1, m2],
            on_threshold: [f64::INFINITY; 2],
            domain: [d1, d2],
            guard: (v == Variant::Best).then_some(cfg.domain_guard),
        };
    }
    drop(feats);
    drop(approx_rows);
    drop(check_feats);
    drop(check_rows);
    lap("train approximators", &mut timings);

    // 5. On-thresholds from the faulty calibration runs: the healthy joint's output, from the
    //    approximators' activation on, must never stay above its threshold for the continuity
    //    time.
    let pb = bars.bar(plan.on_threshold.len() as u64, "calibrate on-thresholds");
    let n_cont = (model.continuity_s / DT).round() as usize + 1;
    let levels = par_map(
        &plan.on_threshold,
        threads,
        |_, r| on_levels(r, &model, n_cont, plan.lost_rad),
        || pb.inc(1),
    );
    pb.finish();
    if plan.lost_rad.is_some() {
        meta.data_rows.insert(
            "on_threshold_runs".into(),
            levels.iter().filter(|l| l.is_some()).count() as u64,
        );
        meta.data_rows.insert(
            "on_threshold_runs_lost".into(),
            levels.iter().filter(|l| l.is_none()).count() as u64,
        );
    }
    for v in Variant::ALL {
        let mut healthy = [0.0f64; 2];
        let mut faulty_min = [f64::INFINITY; 2];
        for (run, l) in plan.on_threshold.iter().zip(&levels) {
            let Some(l) = l else { continue };
            let fj = run.faults[0].0 as usize - 1;
            let l = l[v.index()];
            healthy[1 - fj] = healthy[1 - fj].max(l[1 - fj]);
            faulty_min[fj] = faulty_min[fj].min(l[fj]);
        }
        let a = &mut model.approximators[v.index()];
        for j in 0..2 {
            // The geometric mean of the two levels leaves the same ratio margin on both sides:
            // the healthy joint's level may grow by the factor the faulty joint's may shrink.
            a.on_threshold[j] = (healthy[j] * faulty_min[j]).sqrt().max(1e-3);
            let n = v.name();
            meta.metrics.insert(
                format!("approximator.{n}.f{}.healthy_sustained_max", j + 1),
                healthy[j],
            );
            meta.metrics.insert(
                format!("approximator.{n}.f{}.faulty_sustained_min", j + 1),
                faulty_min[j],
            );
            meta.metrics.insert(
                format!("approximator.{n}.f{}.on_threshold", j + 1),
                a.on_threshold[j],
            );
        }
    }
    lap("calibrate on-thresholds", &mut timings);

    // 6. The cusum method, on protocol v2's splits (docs/FDI.md, "The cusum method").
    let mut ccfg = cfg.cusum.clone();
    ccfg.seed = cfg.seed;
    ccfg.threads = threads;
    let (cusum, fit) = crate::cusum_fit::fit(&ccfg)?;
    meta.data_rows
        .insert("cusum.train_runs".into(), ccfg.train_runs as u64);
    meta.data_rows
        .insert("cusum.calibrate_runs".into(), ccfg.calibrate_runs as u64);
    for j in 0..2 {
        let n = j + 1;
        meta.metrics
            .insert(format!("cusum.j{n}.raw_rms"), fit.raw_rms[j]);
        meta.metrics
            .insert(format!("cusum.j{n}.corrected_rms"), fit.corrected_rms[j]);
    }
    for (b, h) in fit.h.iter().enumerate() {
        meta.metrics.insert(format!("cusum.h{b}"), *h);
        meta.metrics
            .insert(format!("cusum.h{b}.max_healthy"), fit.max_healthy[b]);
    }
    lap("fit cusum", &mut timings);

    let file = ModelFile {
        meta,
        manfis: model,
        observer,
        cusum,
    };
    file.validate().map_err(TrainError::Invalid)?;
    Ok(Trained { file, timings })
}
