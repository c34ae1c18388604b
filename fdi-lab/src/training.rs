//! `fdi train`: the M-ANFIS estimators and approximators, their thresholds, and the observer's
//! calibration, all from the protocol's training and calibration runs, into one [`ModelFile`].
//!
//! Deterministic by construction: every simulation is a pure function of (seed, case), batches
//! run through [`par_map`] (results merged in index order), each ANFIS is trained by one thread
//! from fixed data, and nothing iterates a hash map. The same seed and options give the same
//! bytes on any machine with IEEE doubles and the same libm.

use crate::anfis_train::{self as anfis, Dataset, TrainOptions};
use crate::cusum_fit::{CusumFitConfig, CusumFitError};
use crate::dataset::{healthy_rows, par_map, simulate, Row};
use crate::protocol::{Case, Protocol, CALIBRATE, FAULT_TIME, TRAIN};
use controller::Gains;
use fdi::anfis::{Anfis, AnfisError};
use fdi::detect::{Calibrator, Residuals};
use fdi::manfis::{
    approximator_inputs, open_thresholds, Approximators, Estimator, EstimatorOutput,
    ManfisDiagnoser, ManfisModel, TickSignals, Variant, ACTIVATION_DELAY_S, CONTINUITY_S, N_INPUTS,
};
use fdi::model_file::{ModelFile, TrainingMeta};
use fdi::observer::{Observer, ObserverCalibration, ObserverModel};
use fdi::{no_torque, Diagnoser};
use ftc::FtcRule;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use ipc_types::FdiSample;
use ipc_types::DT;
use sim::run;
use std::ops::Range;
use std::time::Instant;

#[derive(Debug, Clone, PartialEq)]
pub struct TrainConfig {
    /// Seed of the protocol's trajectory draw.
    pub seed: u64,
    pub alphas: Vec<f64>,
    /// Trajectories whose runs train the estimators and approximators.
    pub train: Range<usize>,
    /// Trajectories whose healthy runs calibrate the residual bands (and the observer), and
    /// whose faulty runs calibrate the approximators' on-thresholds.
    pub calibrate: Range<usize>,
    /// Hybrid-learning epochs of each estimator / approximator.
    pub estimator_epochs: usize,
    pub approximator_epochs: usize,
    /// Every n-th tick of a run becomes a training row (after `skip_s`).
    pub estimator_stride: u64,
    pub approximator_stride: u64,
    /// Start-up time left out of the estimators' training rows (s).
    pub skip_s: f64,
    /// Residual checking starts here (s); see [`ManfisModel::arm_after_s`].
    pub arm_after_s: f64,
    /// Widening of the healthy residual extremes, as a fraction of the band's half-width.
    pub detect_margin: f64,
    /// The same for the observer's bands.
    pub observer_margin: f64,
    /// Approximator rows after the fault start this long after it (s).
    pub post_fault_skip_s: f64,
    /// [`Approximators::guard`] of the best variant.
    pub domain_guard: f64,
    /// Controller gains of every run (the shipped model: damped).
    pub gains: Gains,
    /// Name of `gains` for the model's metadata (a preset of [`Gains::preset`]).
    pub gains_name: &'static str,
    /// The `cusum` method's fit: protocol v2's train and calibrate splits of a plant profile
    /// (its seed is this config's `seed`, its threads this config's).
    pub cusum: CusumFitConfig,
    pub threads: usize,
    pub progress: bool,
}

impl TrainConfig {
    /// What `fdi train` uses (and what built `models/default.fdim` with the default seed).
    pub fn standard(seed: u64, alphas: &[f64]) -> Self {
        Self {
            seed,
            alphas: alphas.to_vec(),
            train: TRAIN,
            calibrate: CALIBRATE,
            estimator_epochs: 10,
            approximator_epochs: 10,
            estimator_stride: 5,
            approximator_stride: 20,
            skip_s: 1.0,
            // The start transient from q(0) = (0.1, 0) decays with the loop's slowest poles
            // (−2.17 ± 5.22j): an initial error of up to ~1.1 rad is down to the healthy
            // tracking level (~1e-3 rad) only after ~3 s, and until then the estimators
            // extrapolate (residuals up to 30× the steady-state extremes at 1–2 s).
            arm_after_s: 3.0,
            // Band = healthy extreme ± 3 half-widths (4× a symmetric extreme). Extremes of one
            // half of the calibration runs differ from the other half's by up to 1.9×, and the
            // derivative residual of a fresh draw of trajectories reached 3.5× the calibrated
            // extreme (seed 99), while a fault's residuals exceed the healthy extremes ≥ 50×
            // within 0.5 s: the wide band costs no detection delay (every fault is still
            // caught on its first tick).
            detect_margin: 3.0,
            observer_margin: 1.0,
            post_fault_skip_s: 2.0,
            domain_guard: 0.25,
            gains: Gains::damped(),
            gains_name: "damped",
            cusum: CusumFitConfig::standard(seed, "ideal"),
            threads: 2,
            progress: false,
        }
    }

    pub fn protocol_text(&self) -> String {
        let text = format!(
            "{} trajectories (seed {}), alphas {:?}; train {}-{}, calibrate {}-{}, test {}-{}",
            crate::protocol::TRAJECTORIES,
            self.seed,
            self.alphas,
            self.train.start,
            self.train.end - 1,
            self.calibrate.start,
            self.calibrate.end - 1,
            crate::protocol::TEST.start,
            crate::protocol::TEST.end - 1
        );
        let text = format!(
            "{text}; cusum on protocol v2 {} (seed {}): {} train + {} calibrate healthy runs",
            self.cusum.profile, self.seed, self.cusum.train_runs, self.cusum.calibrate_runs
        );
        // The damped gains say nothing.
        if self.gains == Gains::damped() {
            text
        } else {
            format!("{text}; gains {}", self.gains_name)
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("training {name}: {source}")]
    Anfis { name: String, source: AnfisError },
    #[error("invalid training configuration: {0}")]
    Config(String),
    #[error("the trained model is invalid: {0}")]
    Invalid(String),
    #[error("fitting the cusum method: {0}")]
    Cusum(#[from] CusumFitError),
}

/// The model file plus what is not part of it (wall times vary from run to run, and the file
/// must be reproducible bit for bit).
#[derive(Debug, Clone)]
pub struct Trained {
    pub file: ModelFile,
    /// Wall time of each phase (s), in order.
    pub timings: Vec<(String, f64)>,
}

/// Progress bars, or hidden ones.
pub struct Bars(Option<MultiProgress>);

impl Bars {
    pub fn new(show: bool) -> Self {
        Self(show.then(MultiProgress::new))
    }

    pub fn bar(&self, len: u64, msg: &str) -> ProgressBar {
        let Some(m) = &self.0 else {
            return ProgressBar::hidden();
        };
        let pb = m.add(ProgressBar::new(len));
        pb.set_style(
            ProgressStyle::with_template("{prefix:>28} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        pb.set_prefix(msg.to_string());
        pb
    }
}

/// Per-run extremes of the residual fields of fdi samples (r_q, r_q̇, (r_q)', f̂).
#[derive(Debug, Clone, Copy)]
struct Extremes {
    lo: [f64; 8],
    hi: [f64; 8],
}

impl Default for Extremes {
    fn default() -> Self {
        Self {
            lo: [f64::INFINITY; 8],
            hi: [f64::NEG_INFINITY; 8],
        }
    }
}

impl Extremes {
    fn fields(s: &FdiSample) -> [f64; 8] {
        [
            s.r_q[0],
            s.r_q[1],
            s.r_qd[0],
            s.r_qd[1],
            s.r_q_dot[0],
            s.r_q_dot[1],
            s.f_hat[0],
            s.f_hat[1],
        ]
    }

    fn add(&mut self, s: &FdiSample) {
        for (i, v) in Self::fields(s).into_iter().enumerate() {
            self.lo[i] = self.lo[i].min(v);
            self.hi[i] = self.hi[i].max(v);
        }
    }

    /// Two samples holding the minima and the maxima (none if nothing was added).
    fn samples(&self) -> Vec<FdiSample> {
        if self.lo[0] > self.hi[0] {
            return vec![];
        }
        [self.lo, self.hi]
            .iter()
            .map(|v| FdiSample {
                r_q: [v[0], v[1]],
                r_qd: [v[2], v[3]],
                r_q_dot: [v[4], v[5]],
                f_hat: [v[6], v[7]],
                ..Default::default()
            })
            .collect()
    }
}

/// Largest level |x| stays above for `n` consecutive samples (max over windows of the window's
/// min |x|; 0 if x is shorter than n). A continuity filter that needs n samples above θ never
/// passes iff θ ≥ this.
pub fn sustained_level(x: &[f64], n: usize) -> f64 {
    if n == 0 || x.len() < n {
        return 0.0;
    }
    // Monotonic deque of indices with increasing |x|: the front is the window minimum.
    let mut dq = std::collections::VecDeque::with_capacity(n);
    let mut best: f64 = 0.0;
    for i in 0..x.len() {
        let v = x[i].abs();
        while dq.back().is_some_and(|&b: &usize| x[b].abs() >= v) {
            dq.pop_back();
        }
        dq.push_back(i);
        if dq.front().is_some_and(|&f| f + n <= i) {
            dq.pop_front();
        }
        if i + 1 >= n {
            best = best.max(x[*dq.front().expect("non-empty")].abs());
        }
    }
    best
}

fn rmse_of(errors: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for e in errors {
        s += e * e;
        n += 1;
    }
    if n == 0 {
        f64::NAN
    } else {
        (s / n as f64).sqrt()
    }
}

fn train_one(
    name: &str,
    x: Vec<f64>,
    y: Vec<f64>,
    epochs: usize,
    bar: &ProgressBar,
) -> Result<(Anfis, f64), TrainError> {
    let wrap = |source| TrainError::Anfis {
        name: name.to_string(),
        source,
    };
    let data = Dataset::new(x, N_INPUTS, y).map_err(wrap)?;
    let opts = TrainOptions {
        epochs,
        ..TrainOptions::default()
    };
    let (model, report) = anfis::train(&data, None, &opts, &mut |_, e| {
        bar.set_message(format!("rmse {e:.3e}"));
        bar.inc(1);
    })
    .map_err(wrap)?;
    bar.finish();
    Ok((model, report.epoch_rmse[report.best_epoch]))
}

/// Trains everything; see the module docs.
pub fn train(cfg: &TrainConfig) -> Result<Trained, TrainError> {
    if cfg.train.is_empty() || cfg.calibrate.is_empty() || cfg.alphas.is_empty() {
        return Err(TrainError::Config(
            "empty training or calibration range, or no alphas".into(),
        ));
    }
    if cfg.estimator_epochs == 0 || cfg.approximator_epochs == 0 {
        return Err(TrainError::Config("epochs must be at least 1".into()));
    }
    let mut protocol = Protocol::new(cfg.seed, &cfg.alphas);
    protocol.gains = cfg.gains;
    let bars = Bars::new(cfg.progress);
    let threads = cfg.threads.max(1);
    let mut timings = Vec::new();
    let mut meta = TrainingMeta {
        seed: cfg.seed,
        protocol: cfg.protocol_text(),
        created_by: format!(
            "fdi {} train --seed {} (estimator epochs {}, approximator epochs {})",
            env!("CARGO_PKG_VERSION"),
            cfg.seed,
            cfg.estimator_epochs,
            cfg.approximator_epochs
        ),
        ..Default::default()
    };
    let mut clock = Instant::now();
    let mut lap = |name: &str, timings: &mut Vec<(String, f64)>| {
        timings.push((name.to_string(), clock.elapsed().as_secs_f64()));
        clock = Instant::now();
    };

    // 1. Healthy runs of the training trajectories: the estimators' rows. The calibration
    //    trajectories past the training range are never trained on: held out.
    let held_out = cfg.train.end.max(cfg.calibrate.start)..cfg.calibrate.end;
    let pb = bars.bar(
        (cfg.train.len() + held_out.len()) as u64,
        "simulate healthy runs",
    );
    let rows = healthy_rows(
        &protocol,
        cfg.train.clone(),
        cfg.skip_s,
        cfg.estimator_stride,
        threads,
        || pb.inc(1),
    );
    let held = healthy_rows(
        &protocol,
        held_out.clone(),
        cfg.skip_s,
        cfg.estimator_stride,
        threads,
        || pb.inc(1),
    );
    pb.finish();
    lap("simulate healthy runs", &mut timings);

    // 2. The four estimators, in parallel.
    let sig: Vec<TickSignals> = rows.iter().map(TickSignals::from).collect();
    let held_sig: Vec<TickSignals> = held.iter().map(TickSignals::from).collect();
    let x: Vec<f64> = sig.iter().flat_map(|s| s.estimator_inputs()).collect();
    let est_bars: Vec<ProgressBar> = EstimatorOutput::ALL
        .iter()
        .map(|o| {
            bars.bar(
                cfg.estimator_epochs as u64,
                &format!("estimator {}", o.name()),
            )
        })
        .collect();
    let trained = par_map(
        &EstimatorOutput::ALL,
        threads,
        |i, o| {
            let y = sig.iter().map(|s| o.target(s)).collect();
            train_one(
                &format!("estimator {}", o.name()),
                x.clone(),
                y,
                cfg.estimator_epochs,
                &est_bars[i],
            )
        },
        || {},
    );
    let mut estimators = Vec::new();
    for (o, r) in EstimatorOutput::ALL.iter().zip(trained) {
        let (anfis, train_rmse) = r?;
        let e = Estimator { output: *o, anfis };
        let n = o.name();
        meta.data_rows
            .insert(format!("estimator.{n}"), sig.len() as u64);
        meta.metrics
            .insert(format!("estimator.{n}.train_rmse"), train_rmse);
        meta.metrics.insert(
            format!("estimator.{n}.train_euler_rmse"),
            rmse_of(sig.iter().map(|s| o.target(s))),
        );
        meta.metrics.insert(
            format!("estimator.{n}.heldout_rmse"),
            rmse_of(held_sig.iter().map(|s| o.truth(s) - e.predict(s))),
        );
        meta.metrics.insert(
            format!("estimator.{n}.heldout_euler_rmse"),
            rmse_of(held_sig.iter().map(|s| o.target(s))),
        );
        estimators.push(e);
    }
    drop(x);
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
    let cal_cases = protocol.healthy_cases(cfg.calibrate.clone());
    let pb = bars.bar(cal_cases.len() as u64, "calibrate residual bands");
    let cals = par_map(
        &cal_cases,
        threads,
        |_, case| {
            let mut manfis = ManfisDiagnoser::new(&model, Variant::Best, 0);
            let mut obs = Observer::new(ObserverModel::uncalibrated(), 0);
            let mut cal = Extremes::default();
            let mut ocal = Extremes::default();
            let mut prev = no_torque();
            run(&protocol.loop_config(case, FtcRule::None), None, |r| {
                let m = manfis.step(&r.state, &prev);
                let o = obs.step(&r.state, &prev);
                prev = r.torque;
                if m.valid == 1 && r.state.t + 1e-9 >= cfg.arm_after_s {
                    cal.add(&m);
                }
                if o.valid == 1 && r.state.t + 1e-9 >= fdi::detect::ARM_AFTER_S {
                    ocal.add(&o);
                }
            });
            (cal, ocal)
        },
        || pb.inc(1),
    );
    pb.finish();
    let mut cal = Calibrator::default();
    let mut ocal = ObserverCalibration::default();
    // Per-run extremes, merged in case order: the bands equal those of one pass over all
    // samples.
    for (c, o) in &cals {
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
    model.thresholds = cal.thresholds(cfg.detect_margin);
    let observer = ocal.model(cfg.observer_margin);
    meta.metrics
        .insert("detect_margin".into(), cfg.detect_margin);
    meta.metrics
        .insert("observer_margin".into(), cfg.observer_margin);
    meta.data_rows
        .insert("calibration_runs".into(), cal_cases.len() as u64);
    lap("calibrate residual bands", &mut timings);

    // 4. Approximator rows from the faulty training runs: after the fault (target f_j: α·τ on
    //    the faulty joint, 0 on the other) and before it (target 0).
    let faulty = protocol.faulty_cases(cfg.train.clone());
    let pb = bars.bar(faulty.len() as u64, "simulate faulty runs");
    let stride = cfg.approximator_stride.max(1);
    let post_from = FAULT_TIME + cfg.post_fault_skip_s;
    let approx_rows: Vec<Row> = par_map(
        &faulty,
        threads,
        |_, case| {
            simulate(&protocol, case, None, |r, _| {
                let keep = if r.t + 1e-9 >= post_from {
                    r.tick % stride == 0
                } else {
                    r.t + 1e-9 >= cfg.arm_after_s && r.t < FAULT_TIME && r.tick % (4 * stride) == 0
                };
                keep.then_some(*r)
            })
        },
        || pb.inc(1),
    )
    .into_iter()
    .flatten()
    .collect();
    pb.finish();
    lap("simulate faulty runs", &mut timings);

    let feats: Vec<TickSignals> = approx_rows.iter().map(TickSignals::from).collect();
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
            train_one(
                &format!("{} f{}", v.name(), j + 1),
                x,
                y,
                cfg.approximator_epochs,
                &ap_bars[i],
            )
            .map(|(m, e)| (m, e, domain))
        },
        || {},
    );
    let mut fitted = Vec::new();
    for ((v, j), r) in jobs.iter().zip(trained) {
        let (m, e, domain) = r?;
        meta.metrics.insert(
            format!("approximator.{}.f{}.train_rmse", v.name(), j + 1),
            e,
        );
        meta.data_rows.insert(
            format!("approximator.{}.f{}", v.name(), j + 1),
            approx_rows.len() as u64,
        );
        fitted.push((m, domain));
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
    lap("train approximators", &mut timings);

    // 5. On-thresholds from the faulty calibration runs: the healthy joint's output, from the
    //    approximators' activation on, must never stay above its threshold for the continuity
    //    time.
    let cal_faulty = protocol.faulty_cases(cfg.calibrate.clone());
    let pb = bars.bar(cal_faulty.len() as u64, "calibrate on-thresholds");
    let n_cont = (model.continuity_s / DT).round() as usize + 1;
    let levels = par_map(
        &cal_faulty,
        threads,
        |_, case| on_levels(&protocol, case, &model, n_cont),
        || pb.inc(1),
    );
    pb.finish();
    for v in Variant::ALL {
        let mut healthy = [0.0f64; 2];
        let mut faulty_min = [f64::INFINITY; 2];
        for (case, l) in cal_faulty.iter().zip(&levels) {
            let fj = case.fault.expect("faulty").0 as usize - 1;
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

/// Per variant and joint: the sustained level of the approximator output over the window in
/// which it would be active (from the fault + the activation delay to the end of the run).
fn on_levels(protocol: &Protocol, case: &Case, model: &ManfisModel, n: usize) -> [[f64; 2]; 2] {
    let from = FAULT_TIME + model.activation_delay_s;
    let mut outs: [[Vec<f64>; 2]; 2] = Default::default();
    simulate(protocol, case, None, |r, _| {
        if r.t + 1e-9 >= from {
            let s = TickSignals::from(r);
            for v in Variant::ALL {
                let a = model.approximators(v);
                let x = approximator_inputs(v, &s);
                for (j, out) in outs[v.index()].iter_mut().enumerate() {
                    let f = a.anfis[j].predict(&x);
                    // An untrusted output is off, as in the diagnoser.
                    let f = if f.is_finite() && a.trusted(j, &x) {
                        f
                    } else {
                        0.0
                    };
                    out.push(f);
                }
            }
        }
        None::<()>
    });
    std::array::from_fn(|v| std::array::from_fn(|j| sustained_level(&outs[v][j], n)))
}

#[cfg(test)]
mod tests {
    use super::*;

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
        for o in EstimatorOutput::ALL {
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
}
