//! `fdi-lab`: the paper's protocol around M-ANFIS, offline: `train`, `eval`, `dataset`, and
//! MATLAB-style `anfis fit` / `anfis predict` on CSV files. `fdi train …` forwards here.

mod cli_v3;
mod recordings_cli;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use fdi::anfis_file::AnfisFile;
use fdi_lab::anfis_train::{self, Dataset, RidgeToward, TrainOptions};
use fdi_lab::bench_v2::{evaluate_v2, render_v2, EvalV2Config};
use fdi_lab::dataset::{healthy_rows, par_map, simulate, write_csv, Row, Table};
use fdi_lab::eval::{evaluate, parse_methods, render, EvalConfig};
use fdi_lab::eval_plots::render_v2_plots;
use fdi_lab::protocol::{Protocol, DEFAULT_SEED, FAULT_TIME, TRAIN};
use fdi_lab::protocol_v2;
use fdi_lab::training::{train, Bars, TrainConfig};
use ftc::FtcRule;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "fdi-lab",
    version,
    about = "Offline training and evaluation of fault detection and isolation for the two-link arm"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Train the M-ANFIS estimators and approximators, calibrate them and the observer, write a
    /// model file.
    Train(TrainArgs),
    /// Evaluate on a protocol's test split (writes DIR/eval.json, DIR/eval.txt and
    /// DIR/cases.json; v2 also the figures).
    Eval(Box<EvalArgs>),
    /// Export the estimators' training data as CSV.
    Dataset(DatasetArgs),
    /// Fit or apply a single ANFIS on CSV data (like MATLAB's anfis / evalfis).
    Anfis {
        #[command(subcommand)]
        cmd: AnfisCmd,
    },
}

#[derive(Args)]
struct ProtocolArgs {
    /// Seed of the 146-trajectory draw (default 2024; with train --profile, of protocol v2's
    /// splits, default 271828).
    #[arg(long)]
    seed: Option<u64>,
    /// Torque-loss levels of the fault set (joint 1 then joint 2, each level in order; default
    /// 0.7,0.5,0.3).
    #[arg(long)]
    alphas: Option<String>,
}

impl ProtocolArgs {
    fn alphas(&self) -> Result<Vec<f64>> {
        parse_alphas(self.alphas.as_deref().unwrap_or("0.7,0.5,0.3"))
    }

    fn seed(&self) -> u64 {
        self.seed.unwrap_or(DEFAULT_SEED)
    }
}

fn parse_alphas(s: &str) -> Result<Vec<f64>> {
    let mut out = Vec::new();
    for a in s.split(',').map(str::trim) {
        let v: f64 = a
            .parse()
            .with_context(|| format!("--alphas: '{a}' is not a number"))?;
        if !(v > 0.0 && v < 1.0) {
            bail!("--alphas: {v} is outside (0, 1)");
        }
        out.push(v);
    }
    if out.is_empty() {
        bail!("--alphas is empty");
    }
    Ok(out)
}

#[derive(Args)]
struct TrainArgs {
    /// Model file to write.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    protocol: ProtocolArgs,
    /// Hybrid-learning epochs of every ANFIS (default: MATLAB's 10).
    #[arg(long)]
    epochs: Option<usize>,
    /// Widening of the healthy residual extremes into the M-ANFIS bands, as a fraction of
    /// each band's half-width (default: the value the shipped model uses, 0 with
    /// --paper-literal; with --profile, a floor under the margin chosen on the validate split,
    /// default 0).
    #[arg(long, visible_alias = "band-margin")]
    detect_margin: Option<f64>,
    /// The same for the observer's bands.
    #[arg(long)]
    observer_margin: Option<f64>,
    /// Controller gains of every run: damped (the shipped model) or paper-literal (the paper's
    /// printed Kp 20, Kv 100, Ki 500, for a like-for-like reproduction; the default with
    /// --paper-literal).
    #[arg(long)]
    gains: Option<String>,
    /// The paper's text read literally (docs/FDI.md, "The like-for-like paper row"): gains
    /// paper-literal, --estimator-target raw, --normalize no, --band-margin 0, --arm-at 0. Each
    /// can still be overridden by its own option.
    #[arg(long)]
    paper_literal: bool,
    /// What the four state estimators are fitted to: residual (over the Euler predictor; the
    /// shipped model) or raw (q(t), q̇(t) themselves, as the paper's text has it).
    #[arg(long, value_parser = ["raw", "residual"])]
    estimator_target: Option<String>,
    /// z-score every ANFIS's inputs (yes: the shipped model) or not (no: MATLAB's anfis).
    #[arg(long, value_parser = ["yes", "no"])]
    normalize: Option<String>,
    /// M-ANFIS residuals are checked from this time on (s; the shipped model: 3, --paper-literal:
    /// 0). The estimators' training rows then start at the earlier of this and 1 s.
    #[arg(long)]
    arm_at: Option<f64>,
    /// The smallest |A| of the 146 trajectories (rad; ours 0.3, --paper-literal 0: the text's
    /// "amplitudes between ±1"). Shapes, signs, ω and φ stay those of the default draw.
    #[arg(long)]
    min_amplitude: Option<f64>,
    /// Train on protocol v2's splits on this plant profile (ideal or realistic) instead of the
    /// paper's protocol: train split for the ANFIS, validate split for their epochs (checking
    /// data), the band margin and the on-thresholds, calibrate split for the bands (docs/FDI.md,
    /// "Retrained on the realistic plant").
    #[arg(long)]
    profile: Option<String>,
    /// Worker threads (the result does not depend on it).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Also write the training report (metrics and wall times) as JSON here.
    #[arg(long)]
    report: Option<PathBuf>,
    /// No progress bars.
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
struct EvalArgs {
    /// Output directory (with --recordings default out/eval-recordings).
    #[arg(
        long,
        // Derive makes a field without a default required; --recordings gives it one.
        required = false,
        required_unless_present = "recordings",
        default_value_if(
            "recordings",
            clap::builder::ArgPredicate::IsPresent,
            "out/eval-recordings"
        )
    )]
    out: PathBuf,
    /// Score the n-joint diagnosis over every ROS 2 bag (.mcap) in DIR and below, against the
    /// ground truth each carries (docs/ROBOTS.md, "Scoring a directory of recordings"); the
    /// model is --model or the fdi-model.json beside each bag.
    #[arg(long, value_name = "DIR")]
    recordings: Option<PathBuf>,
    /// --recordings: the robot (a shipped name; default: the diagnosis model's).
    #[arg(
        long,
        value_name = "NAME",
        conflicts_with = "urdf",
        requires = "recordings"
    )]
    robot: Option<String>,
    /// --recordings: the robot's URDF file.
    #[arg(long, value_name = "FILE", requires = "recordings")]
    urdf: Option<PathBuf>,
    /// --recordings: seconds after the onset past which an undetected or unisolated case counts
    /// as missed (default 2).
    #[arg(long, value_name = "S", requires = "recordings")]
    miss_after: Option<f64>,
    /// --recordings: topic of the sensor_msgs/msg/JointState stream (default /joint_states).
    #[arg(long, value_name = "TOPIC", requires = "recordings")]
    joint_states: Option<String>,
    /// --recordings: topic of the std_msgs/msg/Float64MultiArray commands (default
    /// /effort_command).
    #[arg(long, value_name = "TOPIC", requires = "recordings")]
    effort_command: Option<String>,
    /// paper: the paper's protocol (146 trajectories, faults at 24 s, ideal plant); v2: disjoint
    /// splits, 10 h of healthy runs, four fault families with α in bins (docs/FDI.md); v3: the
    /// FTC benchmark under misdiagnosis, raw and guarded rules against the oracle (docs/FTC.md).
    #[arg(long, default_value = "paper", value_parser = ["paper", "v2", "v3"])]
    protocol: String,
    /// Seed of the draw (default: 2024 for paper, 271828 for v2; another seed is a fresh draw).
    #[arg(long)]
    seed: Option<u64>,
    /// paper only: torque-loss levels of the fault set (joint 1 then joint 2, each level in
    /// order; default 0.7,0.5,0.3).
    #[arg(long)]
    alphas: Option<String>,
    /// Controller gains of every run, damped (default) or paper-literal (the paper's printed
    /// Kp 20, Kv 100, Ki 500). paper: use a model trained with the same gains; v2: the fdi models
    /// stay the ones fitted under the damped gains (docs/FTC.md).
    #[arg(long)]
    gains: Option<String>,
    /// paper only: the like-for-like reproduction of the paper's row: the paper's printed
    /// gains, method manfis-paper by default, and a model trained with `fdi train
    /// --paper-literal` (or at least with the paper's gains) is required.
    #[arg(long)]
    paper_literal: bool,
    /// paper only: the smallest |A| of the trajectory draw (rad; default 0.3, with
    /// --paper-literal 0; use the model's own).
    #[arg(long)]
    min_amplitude: Option<f64>,
    /// v2 only: plant profile, ideal or realistic (docs/PLANT-PROFILES.md).
    #[arg(long)]
    profile: Option<String>,
    /// v2 only: the split to run, test (default: the figures) or validate (for choosing a
    /// method's settings without looking at the test split).
    #[arg(long, value_parser = ["test", "validate"])]
    split: Option<String>,
    /// v2 only: time constant of the FTC compensation ramp (s; default 1, made for the paper's
    /// 4 s isolation).
    #[arg(long)]
    ftc_ramp: Option<f64>,
    /// v2 only: re-apply the FTC rule with the newest α̂ every this many seconds (default: once).
    #[arg(long)]
    ftc_period: Option<f64>,
    /// v2 only: hours of healthy operation for the false-alarm rate (default 10).
    #[arg(long)]
    hours: Option<f64>,
    /// v2 only: abrupt cases per α bin (default 32; half as many of each other family).
    #[arg(long)]
    per_bin: Option<usize>,
    /// manfis, manfis-paper, observer, a comma-separated list, or all (default: manfis for
    /// paper, all for v2).
    #[arg(long)]
    method: Option<String>,
    /// Model file (default: the model built into this binary, trained on the default seed).
    #[arg(long)]
    model: Option<PathBuf>,
    /// FTC rules to run with the fdi in the loop besides none: a comma-separated list of
    /// gs-sudden, gs, gs-iso, comp, or all (paper default: all; v2 default: comp,gs); `--ftc none`
    /// skips the FTC runs.
    #[arg(long, num_args = 0..=1, default_missing_value = "all")]
    ftc: Option<String>,
    /// v3 only: the safety monitor's settings, key=value,… (keys of docs/FTC.md's guard table,
    /// e.g. alpha_min=0.1,over=0.05).
    #[arg(long)]
    guard: Option<String>,
    #[arg(long, default_value_t = 2)]
    threads: usize,
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
struct DatasetArgs {
    /// CSV file to write.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    protocol: ProtocolArgs,
    /// Every n-th tick (the estimators are trained on every 5th, from 1 s on).
    #[arg(long, default_value_t = 5)]
    stride: u64,
    /// Also export the faulty runs (f1..f6) of the training trajectories.
    #[arg(long)]
    faulty: bool,
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
struct FitArgs {
    #[arg(long)]
    data: PathBuf,
    /// Comma-separated input columns.
    #[arg(long)]
    inputs: String,
    #[arg(long)]
    target: String,
    /// Membership functions per input.
    #[arg(long, default_value_t = 2)]
    mfs: usize,
    #[arg(long, default_value_t = 10)]
    epochs: usize,
    /// Checking data (MATLAB anfis's chkData): a CSV with the same input and target columns. Its
    /// RMSE is evaluated after every epoch and the model of the epoch with the lowest checking
    /// error is written (without it: the lowest training error's).
    #[arg(long)]
    check: Option<PathBuf>,
    /// Initial MF centres per input: grid (evenly over the input's range, MATLAB genfis1),
    /// quantile (at the input's quantiles) or kmeans (1-D k-means clusters).
    #[arg(long, default_value = "grid")]
    init: String,
    /// λ of the consequents' least squares: auto (with --check: at every epoch the one of lowest
    /// checking error of λ = s·tr(AᵀA)/P, s = 1e-8, 1e-7, …, 1e2; without: 1e-6, MATLAB's
    /// anfis) or a fixed λ ≥ 0.
    #[arg(long, default_value = "auto")]
    ridge: String,
    /// What the ridge pulls the consequents toward: linear (every rule the affine least-squares
    /// fit; the default with --ridge auto and --check) or zero (MATLAB's anfis; the default
    /// otherwise).
    #[arg(long, value_parser = ["zero", "linear"])]
    ridge_toward: Option<String>,
    /// With --check: write the linear fit (as an ANFIS whose every rule has its affine
    /// consequent) when it checks better than the ANFIS (yes), or the ANFIS anyway (no).
    #[arg(long, value_parser = ["yes", "no"], default_value = "yes")]
    fallback: String,
    /// z-score the inputs inside the model (yes) or fit on the raw inputs as MATLAB's anfis (no).
    #[arg(long, value_parser = ["yes", "no"], default_value = "yes")]
    normalize: String,
    #[arg(long)]
    out: PathBuf,
}

#[derive(Subcommand)]
enum AnfisCmd {
    /// Train an ANFIS (grid partition, gbell MFs, hybrid learning) on CSV columns.
    Fit(Box<FitArgs>),
    /// Apply an ANFIS model to CSV data: RMSE if the target column is present, else predictions.
    Predict {
        #[arg(long)]
        model: PathBuf,
        #[arg(long)]
        data: PathBuf,
    },
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = dispatch(cli.cmd) {
        // One line: the error and its causes joined.
        eprintln!("fdi-lab: error: {e:#}");
        std::process::exit(1);
    }
}

fn dispatch(cmd: Cmd) -> Result<()> {
    match cmd {
        Cmd::Train(a) => cmd_train(a),
        Cmd::Eval(a) => cmd_eval(*a),
        Cmd::Dataset(a) => cmd_dataset(a),
        Cmd::Anfis { cmd } => match cmd {
            AnfisCmd::Fit(a) => cmd_fit(*a),
            AnfisCmd::Predict { model, data } => cmd_predict(model, data),
        },
    }
}

fn cmd_train(a: TrainArgs) -> Result<()> {
    let alphas = a.protocol.alphas()?;
    let mut cfg = match &a.profile {
        None if a.paper_literal => TrainConfig::paper_literal(a.protocol.seed(), &alphas),
        None => TrainConfig::standard(a.protocol.seed(), &alphas),
        Some(p) => {
            plant::PlantProfile::named(p).map_err(anyhow::Error::msg)?;
            if a.protocol.alphas.is_some() {
                bail!("--alphas belongs to the paper's protocol (protocol v2 draws α in bins)");
            }
            if a.gains.as_deref().is_some_and(|g| g != "damped") {
                bail!(
                    "--gains belongs to the paper's protocol (protocol v2 runs the damped gains)"
                );
            }
            if a.paper_literal {
                bail!("--paper-literal belongs to the paper's protocol, not to --profile");
            }
            TrainConfig::v2(a.protocol.seed.unwrap_or(protocol_v2::DEFAULT_SEED), p)
        }
    };
    if let Some(t) = &a.estimator_target {
        cfg.estimator_target =
            fdi::manfis::EstimatorTarget::parse(t).map_err(anyhow::Error::msg)?;
    }
    if let Some(n) = &a.normalize {
        cfg.normalize_inputs = n == "yes";
    }
    if let Some(t) = a.arm_at {
        if !(t.is_finite() && t >= 0.0) {
            bail!("--arm-at must be a number of seconds >= 0, got {t}");
        }
        cfg.arm_after_s = t;
    }
    if let Some(m) = a.min_amplitude {
        if a.profile.is_some() {
            bail!("--min-amplitude belongs to the paper's protocol, not to --profile");
        }
        cfg.min_amplitude = check_min_amplitude(m)?;
    }
    if let Some(e) = a.epochs {
        if e == 0 {
            bail!("--epochs must be at least 1");
        }
        cfg.estimator_epochs = e;
        cfg.approximator_epochs = e;
    }
    for (name, v, field) in [
        ("--detect-margin", a.detect_margin, &mut cfg.detect_margin),
        (
            "--observer-margin",
            a.observer_margin,
            &mut cfg.observer_margin,
        ),
    ] {
        if let Some(v) = v {
            if !(v.is_finite() && v >= 0.0) {
                bail!("{name} must be a number >= 0, got {v}");
            }
            *field = v;
        }
    }
    if let Some(g) = &a.gains {
        (cfg.gains, cfg.gains_name) = gains_preset(g)?;
    }
    cfg.threads = a.threads.max(1);
    cfg.progress = !a.quiet;
    let start = Instant::now();
    let trained = train(&cfg)?;
    let total = start.elapsed().as_secs_f64();
    trained
        .file
        .save(&a.out)
        .map_err(anyhow::Error::msg)
        .context("saving the model")?;
    let meta = &trained.file.meta;
    println!("wrote {} ({})", a.out.display(), meta.protocol);
    println!("\nestimators: RMSE, ANFIS beside the Euler predictor");
    println!(
        "  {:<5} {:>11} {:>11} {:>13} {:>13}",
        "", "train", "train Euler", "held-out", "held-out Euler"
    );
    for n in ["q1", "q2", "qd1", "qd2"] {
        let m = |k: &str| meta.metrics[&format!("estimator.{n}.{k}")];
        println!(
            "  {:<5} {:>11.3e} {:>11.3e} {:>13.3e} {:>13.3e}",
            n,
            m("train_rmse"),
            m("train_euler_rmse"),
            m("heldout_rmse"),
            m("heldout_euler_rmse")
        );
    }
    println!("\nfault-function approximators (N·m)");
    println!(
        "  {:<16} {:>11} {:>15} {:>15} {:>13}",
        "", "train RMSE", "healthy level", "faulty level", "on-threshold"
    );
    for v in ["manfis", "manfis-paper"] {
        for j in 1..=2 {
            let m = |k: &str| meta.metrics[&format!("approximator.{v}.f{j}.{k}")];
            println!(
                "  {:<16} {:>11.3} {:>15.3} {:>15.3} {:>13.3}",
                format!("{v} f{j}"),
                m("train_rmse"),
                m("healthy_sustained_max"),
                m("faulty_sustained_min"),
                m("on_threshold")
            );
        }
    }
    let c = &trained.file.cusum;
    println!("\ncusum: momentum residual (N·m RMS) before and after its healthy-residual model");
    for j in 1..=2 {
        let m = |k: &str| meta.metrics[&format!("cusum.j{j}.{k}")];
        println!(
            "  joint {j}: {:.3} -> {:.3}; sigma0 {:.3} N·m, sigma1 {:.4} of the torque",
            m("raw_rms"),
            m("corrected_rms"),
            c.sigma[j - 1][0],
            c.sigma[j - 1][1]
        );
    }
    println!("  {:<10} {:>12} {:>12}", "alpha1", "h", "max healthy");
    for (b, a1) in c.bank.iter().enumerate() {
        println!(
            "  {:<10} {:>12.2} {:>12.2}",
            a1,
            c.h[b],
            meta.metrics[&format!("cusum.h{b}.max_healthy")]
        );
    }
    if meta.metrics.contains_key("estimator.q1.epoch") {
        // Protocol v2: the epochs the checking data chose, and the linear baseline there.
        println!("\nchecking data (validate split): ANFIS beside the affine least-squares fit");
        println!(
            "  {:<16} {:>6} {:>13} {:>13}",
            "", "epoch", "ANFIS RMSE", "linear RMSE"
        );
        for n in ["q1", "q2", "qd1", "qd2"] {
            let m = |k: &str| meta.metrics[&format!("estimator.{n}.{k}")];
            println!(
                "  {:<16} {:>6} {:>13.3e} {:>13.3e}",
                format!("estimator {n}"),
                m("epoch"),
                m("heldout_rmse"),
                m("heldout_linear_rmse")
            );
        }
        for v in ["manfis", "manfis-paper"] {
            for j in 1..=2 {
                let m = |k: &str| meta.metrics[&format!("approximator.{v}.f{j}.{k}")];
                println!(
                    "  {:<16} {:>6} {:>13.3} {:>13.3}",
                    format!("{v} f{j}"),
                    m("epoch"),
                    m("check_rmse"),
                    m("check_linear_rmse")
                );
            }
        }
        let m = |k: &str| meta.metrics[k];
        println!(
            "\nband margins: M-ANFIS {:.3} (validate runs need {:.3}), observer {:.3} (need {:.3})",
            m("detect_margin"),
            m("validate.detect_margin_needed"),
            m("observer_margin"),
            m("validate.observer_margin_needed")
        );
    }
    println!("\nwall time");
    for (k, v) in &trained.timings {
        println!("  {k:<28} {v:>7.1} s");
    }
    println!("  {:<28} {total:>7.1} s", "total");
    if let Some(p) = a.report {
        let report = serde_json::json!({
            "model": a.out.display().to_string(),
            "meta": meta,
            "timings_s": trained.timings.iter().map(|(k, v)| (k.clone(), *v)).collect::<std::collections::BTreeMap<_, _>>(),
            "total_s": total,
        });
        std::fs::write(&p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(())
}

fn check_min_amplitude(m: f64) -> Result<f64> {
    if !(0.0..1.0).contains(&m) {
        bail!("--min-amplitude must be in [0, 1) rad, got {m}");
    }
    Ok(m)
}

fn gains_preset(name: &str) -> Result<(controller::Gains, &'static str)> {
    match name {
        "damped" => Ok((controller::Gains::damped(), "damped")),
        "paper-literal" => Ok((controller::Gains::paper_literal(), "paper-literal")),
        other => bail!("unknown gain preset '{other}' (damped, paper-literal)"),
    }
}

fn parse_rules(s: &str) -> Result<Vec<FtcRule>> {
    let mut rules = Vec::new();
    for r in s.split(',').map(str::trim) {
        if r == "all" {
            rules.extend(FtcRule::ALL);
        } else {
            rules.push(FtcRule::parse(r).map_err(anyhow::Error::msg)?);
        }
    }
    Ok(rules)
}

fn cmd_eval(a: EvalArgs) -> Result<()> {
    if let Some(dir) = a.recordings.clone() {
        return cmd_eval_recordings(a, dir);
    }
    if a.protocol == "v2" {
        return cmd_eval_v2(a);
    }
    if a.protocol == "v3" {
        return cli_v3::cmd_eval_v3(a);
    }
    for (name, given) in [
        ("--profile", a.profile.is_some()),
        ("--hours", a.hours.is_some()),
        ("--per-bin", a.per_bin.is_some()),
        ("--split", a.split.is_some()),
        ("--ftc-ramp", a.ftc_ramp.is_some()),
        ("--ftc-period", a.ftc_period.is_some()),
    ] {
        if given {
            bail!("{name} belongs to --protocol v2 (the paper's protocol runs the ideal plant)");
        }
    }
    let gains = match (a.paper_literal, a.gains.as_deref()) {
        (true, Some(g)) if g != "paper-literal" => {
            bail!("--paper-literal runs the paper's printed gains, not --gains {g}")
        }
        (true, _) => "paper-literal",
        (false, g) => g.unwrap_or("damped"),
    };
    let alphas = parse_alphas(a.alphas.as_deref().unwrap_or("0.7,0.5,0.3"))?;
    let seed = a.seed.unwrap_or(DEFAULT_SEED);
    let default_method = if a.paper_literal {
        "manfis-paper"
    } else {
        "manfis"
    };
    let methods =
        parse_methods(a.method.as_deref().unwrap_or(default_method)).map_err(anyhow::Error::msg)?;
    let rules = parse_rules(a.ftc.as_deref().unwrap_or("all"))?;
    let (model, model_name) = eval_inputs(&a)?;
    if a.paper_literal {
        fdi_lab::eval::check_paper_literal_model(&model).map_err(anyhow::Error::msg)?;
    }
    let mut cfg = EvalConfig::standard(seed, &alphas);
    cfg.gains = gains_preset(gains)?.0;
    cfg.min_amplitude = match a.min_amplitude {
        Some(m) => check_min_amplitude(m)?,
        None if a.paper_literal => 0.0,
        None => cfg.min_amplitude,
    };
    cfg.methods = methods;
    cfg.rules = rules;
    cfg.threads = a.threads.max(1);
    cfg.progress = !a.quiet;
    let report = evaluate(&cfg, &model, &model_name);
    let text = render(&report);
    print!("{text}");
    let write = |name: &str, body: String| -> Result<()> {
        let p = a.out.join(name);
        std::fs::write(&p, body).with_context(|| format!("cannot write {}", p.display()))
    };
    write("eval.json", serde_json::to_string_pretty(&report)?)?;
    write("eval.txt", text)?;
    let runs: Vec<serde_json::Value> = report
        .runs
        .iter()
        .map(|(m, r)| {
            let mut v = serde_json::to_value(r).unwrap_or_default();
            v["method"] = serde_json::json!(m);
            v["isolated"] = serde_json::json!(r.isolated());
            v["detected"] = serde_json::json!(r.detected());
            v
        })
        .collect();
    write("cases.json", serde_json::to_string(&runs)?)?;
    Ok(())
}

/// The model an eval runs (`--model`, or the built-in one) with its name, and the created --out.
fn cmd_eval_recordings(a: EvalArgs, dir: PathBuf) -> Result<()> {
    for (name, given) in [
        ("--seed", a.seed.is_some()),
        ("--alphas", a.alphas.is_some()),
        ("--gains", a.gains.is_some()),
        ("--paper-literal", a.paper_literal),
        ("--min-amplitude", a.min_amplitude.is_some()),
        ("--profile", a.profile.is_some()),
        ("--split", a.split.is_some()),
        ("--ftc-ramp", a.ftc_ramp.is_some()),
        ("--ftc-period", a.ftc_period.is_some()),
        ("--hours", a.hours.is_some()),
        ("--per-bin", a.per_bin.is_some()),
        ("--ftc", a.ftc.is_some()),
        ("--guard", a.guard.is_some()),
        ("--protocol", a.protocol != "paper"),
    ] {
        if given {
            bail!("{name} belongs to the simulated protocols, not to --recordings (which scores the bags as recorded)");
        }
    }
    let d = fdi_lab::recordings::RecordingsConfig::default();
    recordings_cli::cmd_eval_recordings(recordings_cli::RecordingsArgs {
        dir,
        robot: a.robot,
        urdf: a.urdf,
        model: a.model,
        method: a.method,
        out: a.out,
        cfg: fdi_lab::recordings::RecordingsConfig {
            joint_states: a.joint_states.unwrap_or(d.joint_states),
            effort_command: a.effort_command.unwrap_or(d.effort_command),
            miss_after_s: a.miss_after.unwrap_or(d.miss_after_s),
        },
    })
}

fn eval_inputs(a: &EvalArgs) -> Result<(fdi::model_file::ModelFile, String)> {
    let model = fdi::methods::load_model(a.model.as_deref())?;
    let name = a
        .model
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_else(|| "built-in default".into());
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    Ok((model, name))
}

fn cmd_eval_v2(a: EvalArgs) -> Result<()> {
    if a.alphas.is_some() {
        bail!("--alphas belongs to --protocol paper (v2 draws α continuously in bins)");
    }
    if a.paper_literal || a.min_amplitude.is_some() {
        bail!(
            "--paper-literal and --min-amplitude belong to --protocol paper (v2 runs its own \
             draw; --gains works on both)"
        );
    }
    let profile = a.profile.clone().unwrap_or_else(|| "ideal".into());
    let mut cfg = EvalV2Config::standard(a.seed.unwrap_or(protocol_v2::DEFAULT_SEED), &profile);
    // Refuse an unknown profile before any simulation runs.
    plant::PlantProfile::named(&profile).map_err(anyhow::Error::msg)?;
    let hours = a.hours.unwrap_or(10.0);
    if !(hours.is_finite() && hours > 0.0) {
        bail!("--hours must be a positive number, got {hours}");
    }
    let per_bin = a.per_bin.unwrap_or(32);
    if per_bin == 0 {
        bail!("--per-bin must be at least 1");
    }
    cfg.plan = protocol_v2::SplitPlan::test(per_bin, hours);
    for (name, v) in [("--ftc-ramp", a.ftc_ramp), ("--ftc-period", a.ftc_period)] {
        if let Some(v) = v {
            if !(v.is_finite() && v > 0.0) {
                bail!("{name} must be a positive number of seconds, got {v}");
            }
        }
    }
    (cfg.gains, cfg.gains_name) = gains_preset(a.gains.as_deref().unwrap_or("damped"))?;
    cfg.ftc_ramp_s = a.ftc_ramp.unwrap_or(cfg.ftc_ramp_s);
    cfg.ftc_period_s = a.ftc_period;
    if a.split.as_deref() == Some("validate") {
        cfg.split = protocol_v2::Split::Validate;
    }
    cfg.methods =
        parse_methods(a.method.as_deref().unwrap_or("all")).map_err(anyhow::Error::msg)?;
    cfg.rules = parse_rules(a.ftc.as_deref().unwrap_or("comp,gs"))?;
    cfg.threads = a.threads.max(1);
    cfg.progress = !a.quiet;
    let (model, model_name) = eval_inputs(&a)?;
    let report = evaluate_v2(&cfg, &model, &model_name).map_err(anyhow::Error::msg)?;
    let mut text = render_v2(&report);
    let write = |name: &str, body: &str| -> Result<()> {
        let p = a.out.join(name);
        std::fs::write(&p, body).with_context(|| format!("cannot write {}", p.display()))
    };
    // Files first: a reader that closes stdout early (`| head`) must not cost the results.
    write("eval.json", &serde_json::to_string_pretty(&report)?)?;
    write("eval.txt", &text)?;
    write("cases.json", &serde_json::to_string(&report.cases)?)?;
    for f in render_v2_plots(&report, &a.out)? {
        text.push_str(&format!("wrote {}\n", f.display()));
    }
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

fn cmd_dataset(a: DatasetArgs) -> Result<()> {
    let alphas = a.protocol.alphas()?;
    if a.stride == 0 {
        bail!("--stride must be at least 1");
    }
    let protocol = Protocol::new(a.protocol.seed(), &alphas);
    let bars = Bars::new(!a.quiet);
    let faulty = if a.faulty {
        protocol.faulty_cases(TRAIN)
    } else {
        vec![]
    };
    let pb = bars.bar((TRAIN.len() + faulty.len()) as u64, "simulate");
    let mut rows = healthy_rows(&protocol, TRAIN, 1.0, a.stride, 2, || pb.inc(1));
    let stride = a.stride;
    let more: Vec<Vec<Row>> = par_map(
        &faulty,
        2,
        |_, c| {
            simulate(&protocol, c, None, |r, _| {
                (r.t >= 1.0 && r.tick % stride == 0).then_some(*r)
            })
        },
        || pb.inc(1),
    );
    pb.finish_and_clear();
    rows.extend(more.into_iter().flatten());
    let f = std::fs::File::create(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let mut w = std::io::BufWriter::new(f);
    write_csv(&mut w, &rows).with_context(|| format!("cannot write {}", a.out.display()))?;
    w.flush()?;
    println!(
        "wrote {} rows to {} (healthy runs of trajectories {}-{}{}, every {} ticks from 1 s; faults at {} s)",
        rows.len(),
        a.out.display(),
        TRAIN.start,
        TRAIN.end - 1,
        if a.faulty { " and their faulty runs" } else { "" },
        a.stride,
        FAULT_TIME
    );
    Ok(())
}

fn split_cols(s: &str) -> Vec<String> {
    s.split(',')
        .map(|c| c.trim().to_string())
        .filter(|c| !c.is_empty())
        .collect()
}

/// The named columns of a CSV file as a data set; `what` names the option in errors.
fn read_dataset(
    path: &std::path::Path,
    cols: &[String],
    target: &str,
    what: &str,
) -> Result<Dataset> {
    let name = path.display().to_string();
    let load = || -> Result<Dataset> {
        let table = Table::read(path)?;
        let x = table.select(cols, &name)?;
        let y = table.select(&[target.to_string()], &name)?;
        Ok(Dataset::new(x, cols.len(), y)?)
    };
    load().with_context(|| format!("{what} {name}"))
}

fn cmd_fit(a: FitArgs) -> Result<()> {
    let cols = split_cols(&a.inputs);
    if cols.is_empty() {
        bail!("--inputs names no column");
    }
    let init = anfis_train::Init::parse(&a.init).map_err(anyhow::Error::msg)?;
    let d = read_dataset(&a.data, &cols, &a.target, "--data")?;
    let check = a
        .check
        .as_deref()
        .map(|p| read_dataset(p, &cols, &a.target, "--check"))
        .transpose()?;
    let auto = a.ridge == "auto";
    let ridge = if auto {
        TrainOptions::default().ridge
    } else {
        match a.ridge.parse::<f64>() {
            Ok(v) if v.is_finite() && v >= 0.0 => v,
            _ => bail!(
                "--ridge '{}' is neither auto nor a finite number ≥ 0",
                a.ridge
            ),
        }
    };
    let select = auto && check.is_some();
    let toward = match &a.ridge_toward {
        Some(t) => RidgeToward::parse(t).map_err(anyhow::Error::msg)?,
        None if select => RidgeToward::Linear,
        None => RidgeToward::Zero,
    };
    let opts = TrainOptions {
        mfs: a.mfs,
        epochs: a.epochs,
        init,
        ridge,
        ridge_grid: if select {
            anfis_train::RIDGE_GRID.to_vec()
        } else {
            Vec::new()
        },
        ridge_toward: toward,
        normalize: a.normalize == "yes",
        ..TrainOptions::default()
    };
    let start = Instant::now();
    let (trained, report) = anfis_train::train(&d, check.as_ref(), &opts, &mut |e, r| {
        eprintln!("epoch {:>3}: rmse {r:.6e}", e + 1);
    })?;
    let secs = start.elapsed().as_secs_f64();
    let epoch = report.chosen_epoch();
    let model = report.chosen_model(&trained).clone();
    let mut train_rmse = report.epoch_rmse[epoch];

    println!("epoch  training RMSE  checking RMSE");
    for (e, tr) in report.epoch_rmse.iter().enumerate() {
        let ck = report
            .check_rmse
            .get(e)
            .map_or_else(|| "-".to_string(), |c| format!("{c:.6e}"));
        let mark = if e == epoch { "  <- chosen" } else { "" };
        let lambda = report
            .ridge_scales
            .get(e)
            .map_or_else(String::new, |s| format!("  ridge s {s:.0e}"));
        println!("{:>5}  {tr:>13.6e}  {ck:>13}{lambda}{mark}", e + 1);
    }
    let curve = |v: &[f64]| {
        let (imin, min) = v
            .iter()
            .copied()
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |b, (i, x)| if x < b.1 { (i, x) } else { b },
            );
        format!(
            "first {:.6e}, lowest {min:.6e} (epoch {}), last {:.6e}",
            v[0],
            imin + 1,
            v[v.len() - 1]
        )
    };
    println!("training RMSE: {}", curve(&report.epoch_rmse));
    if check.is_some() {
        println!("checking RMSE: {}", curve(&report.check_rmse));
    }
    let rule = if check.is_some() {
        "lowest checking error"
    } else {
        "lowest training error"
    };
    println!(
        "chosen epoch {} ({rule}); least squares: {}",
        epoch + 1,
        match (report.ridge_scales.get(epoch), report.ridges.get(epoch)) {
            (Some(s), Some(l)) => format!(
                "ridge λ = {s:.0e}·tr(AᵀA)/P = {l:.3e} toward {} (s of 1e-8 … 1e2 chosen on the \
                 checking data)",
                toward.name()
            ),
            _ => format!("ridge λ = {ridge:.1e} toward {}", toward.name()),
        }
    );

    // The affine baseline on the same data the choice was made on.
    let linear = anfis_train::LinearFit::fit(&d)?;
    let (on, eval) = match &check {
        Some(c) => ("checking", c),
        None => ("training", &d),
    };
    let anfis_rmse = anfis_train::rmse(&model, eval)?;
    let linear_rmse = linear.rmse(eval)?;
    println!(
        "{on} data, {} rows: ANFIS RMSE {anfis_rmse:.6e}, linear least squares (y = w·x + b) RMSE \
         {linear_rmse:.6e}{}",
        eval.len(),
        if anfis_rmse > linear_rmse {
            " — the ANFIS is worse than the linear fit"
        } else {
            ""
        }
    );

    // With checking data the file gets whichever of the ANFIS and the linear fit checks better,
    // so that what is written never checks worse than the baseline printed above.
    let mut model = model;
    if let (Some(c), true) = (&check, a.fallback == "yes") {
        let (chosen, v) = anfis_train::against_linear(&model, &linear, c)?;
        if v.linear_chosen {
            train_rmse = anfis_train::rmse(&chosen, &d)?;
            println!(
                "written: the linear fit (every rule y = w·x + b): checking RMSE {:.6e} against \
                 the ANFIS's {:.6e}, which is worse",
                v.linear_rmse, v.anfis_rmse
            );
        } else {
            println!(
                "written: the ANFIS of epoch {}: checking RMSE {:.6e}, not worse than the linear \
                 fit's {:.6e}",
                epoch + 1,
                v.anfis_rmse,
                v.linear_rmse
            );
        }
        model = chosen;
    }

    let file = AnfisFile {
        inputs: cols,
        target: a.target,
        model,
        epochs: a.epochs,
        train_rmse,
        rows: d.len() as u64,
    };
    file.save(&a.out)?;
    println!(
        "fitted {} rules on {} rows in {secs:.2} s ({} MFs per input, init {}): training RMSE \
         {train_rmse:.6e} at epoch {}; wrote {}",
        file.model.n_rules(),
        d.len(),
        a.mfs,
        init.name(),
        epoch + 1,
        a.out.display()
    );
    Ok(())
}

fn cmd_predict(model: PathBuf, data: PathBuf) -> Result<()> {
    let f = AnfisFile::load(&model)?;
    let name = data.display().to_string();
    let table = Table::read(&data)?;
    let x = table.select(&f.inputs, &name)?;
    let n = f.inputs.len();
    let mut pred = vec![0.0; x.len() / n];
    f.model.predict_batch(&x, &mut pred)?;
    if let Some(bad) = pred.iter().position(|p| !p.is_finite()) {
        bail!(
            "{name} row {}: no rule fires (the inputs are far outside the model's training range)",
            bad + 1
        );
    }
    if table.column_index(&f.target, &name).is_ok() {
        let y = table.select(std::slice::from_ref(&f.target), &name)?;
        let sse: f64 = y.iter().zip(&pred).map(|(a, b)| (a - b) * (a - b)).sum();
        println!(
            "rmse {:.6e} over {} rows (target {})",
            (sse / y.len() as f64).sqrt(),
            y.len(),
            f.target
        );
    } else {
        let mut out = std::io::BufWriter::new(std::io::stdout().lock());
        writeln!(out, "{}", f.target)?;
        for p in pred {
            writeln!(out, "{p:?}")?;
        }
    }
    Ok(())
}
