//! `fdi-lab train`: its options and the training run (the paper's protocol or protocol v2),
//! writing the model file and its report.

use super::{check_min_amplitude, gains_preset, ProtocolArgs};
use anyhow::{bail, Context, Result};
use clap::Args;
use fdi_lab::protocol_v2;
use fdi_lab::training::{train, TrainConfig};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args)]
pub(crate) struct TrainArgs {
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

pub(crate) fn cmd_train(a: TrainArgs) -> Result<()> {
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
