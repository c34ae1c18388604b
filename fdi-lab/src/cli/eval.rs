//! `fdi-lab eval`: its options, the model an evaluation runs, and protocol v1 and v2 (v3 is in
//! `cli_v3`, `--recordings` in `recordings_cli`).

use super::{check_min_amplitude, gains_preset, parse_alphas, parse_rules};
use crate::{cli_v3, recordings_cli};
use anyhow::{bail, Context, Result};
use clap::Args;
use fdi_lab::bench_v2::{evaluate_v2, render_v2, EvalV2Config};
use fdi_lab::eval::{evaluate, parse_methods, render, EvalConfig};
use fdi_lab::eval_plots::render_v2_plots;
use fdi_lab::protocol::DEFAULT_SEED;
use fdi_lab::protocol_v2;
use std::io::Write;
use std::path::PathBuf;

#[derive(Args)]
pub(crate) struct EvalArgs {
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
    pub(crate) out: PathBuf,
    /// Score the n-joint diagnosis over every ROS 2 bag (.mcap) in DIR and below, against the
    /// ground truth each carries (docs/ROBOTS.md, "Scoring a directory of recordings"); the
    /// model is --model or the fdi-model.json beside each bag.
    #[arg(long, value_name = "DIR")]
    pub(crate) recordings: Option<PathBuf>,
    /// --recordings: the robot (a shipped name; default: the diagnosis model's).
    #[arg(
        long,
        value_name = "NAME",
        conflicts_with = "urdf",
        requires = "recordings"
    )]
    pub(crate) robot: Option<String>,
    /// --recordings: the robot's URDF file.
    #[arg(long, value_name = "FILE", requires = "recordings")]
    pub(crate) urdf: Option<PathBuf>,
    /// --recordings: seconds after the onset past which an undetected or unisolated case counts
    /// as missed (default 2).
    #[arg(long, value_name = "S", requires = "recordings")]
    pub(crate) miss_after: Option<f64>,
    /// --recordings: topic of the sensor_msgs/msg/JointState stream (default /joint_states).
    #[arg(long, value_name = "TOPIC", requires = "recordings")]
    pub(crate) joint_states: Option<String>,
    /// --recordings: topic of the std_msgs/msg/Float64MultiArray commands (default
    /// /effort_command).
    #[arg(long, value_name = "TOPIC", requires = "recordings")]
    pub(crate) effort_command: Option<String>,
    /// paper: the paper's protocol (146 trajectories, faults at 24 s, ideal plant); v2: disjoint
    /// splits, 10 h of healthy runs, four fault families with α in bins (docs/FDI.md); v3: the
    /// FTC benchmark under misdiagnosis, raw and guarded rules against the oracle (docs/FTC.md).
    #[arg(long, default_value = "paper", value_parser = ["paper", "v2", "v3"])]
    pub(crate) protocol: String,
    /// Seed of the draw (default: 2024 for paper, 271828 for v2; another seed is a fresh draw).
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// paper only: torque-loss levels of the fault set (joint 1 then joint 2, each level in
    /// order; default 0.7,0.5,0.3).
    #[arg(long)]
    pub(crate) alphas: Option<String>,
    /// Controller gains of every run, damped (default) or paper-literal (the paper's printed
    /// Kp 20, Kv 100, Ki 500). paper: use a model trained with the same gains; v2: the fdi models
    /// stay the ones fitted under the damped gains (docs/FTC.md).
    #[arg(long)]
    pub(crate) gains: Option<String>,
    /// paper only: the like-for-like reproduction of the paper's row: the paper's printed
    /// gains, method manfis-paper by default, and a model trained with `fdi train
    /// --paper-literal` (or at least with the paper's gains) is required.
    #[arg(long)]
    pub(crate) paper_literal: bool,
    /// paper only: the smallest |A| of the trajectory draw (rad; default 0.3, with
    /// --paper-literal 0; use the model's own).
    #[arg(long)]
    pub(crate) min_amplitude: Option<f64>,
    /// v2 only: plant profile, ideal or realistic (docs/PLANT-PROFILES.md).
    #[arg(long)]
    pub(crate) profile: Option<String>,
    /// v2 only: the split to run, test (default: the figures) or validate (for choosing a
    /// method's settings without looking at the test split).
    #[arg(long, value_parser = ["test", "validate"])]
    pub(crate) split: Option<String>,
    /// v2 only: time constant of the FTC compensation ramp (s; default 1, made for the paper's
    /// 4 s isolation).
    #[arg(long)]
    pub(crate) ftc_ramp: Option<f64>,
    /// v2 only: re-apply the FTC rule with the newest α̂ every this many seconds (default: once).
    #[arg(long)]
    pub(crate) ftc_period: Option<f64>,
    /// v2 only: hours of healthy operation for the false-alarm rate (default 10).
    #[arg(long)]
    pub(crate) hours: Option<f64>,
    /// v2 only: abrupt cases per α bin (default 32; half as many of each other family).
    #[arg(long)]
    pub(crate) per_bin: Option<usize>,
    /// manfis, manfis-paper, observer, a comma-separated list, or all (default: manfis for
    /// paper, all for v2).
    #[arg(long)]
    pub(crate) method: Option<String>,
    /// Model file (default: the model built into this binary, trained on the default seed).
    #[arg(long)]
    pub(crate) model: Option<PathBuf>,
    /// FTC rules to run with the fdi in the loop besides none: a comma-separated list of
    /// gs-sudden, gs, gs-iso, comp, or all (paper default: all; v2 default: comp,gs); `--ftc none`
    /// skips the FTC runs.
    #[arg(long, num_args = 0..=1, default_missing_value = "all")]
    pub(crate) ftc: Option<String>,
    /// v3 only: the safety monitor's settings, key=value,… (keys of docs/FTC.md's guard table,
    /// e.g. alpha_min=0.1,over=0.05).
    #[arg(long)]
    pub(crate) guard: Option<String>,
    #[arg(long, default_value_t = 2)]
    pub(crate) threads: usize,
    #[arg(long)]
    pub(crate) quiet: bool,
}

pub(crate) fn cmd_eval(a: EvalArgs) -> Result<()> {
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
pub(crate) fn cmd_eval_recordings(a: EvalArgs, dir: PathBuf) -> Result<()> {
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

pub(crate) fn eval_inputs(a: &EvalArgs) -> Result<(fdi::model_file::ModelFile, String)> {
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

pub(crate) fn cmd_eval_v2(a: EvalArgs) -> Result<()> {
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
