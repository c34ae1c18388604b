//! `fdi-lab eval --protocol v3`: the FTC benchmark of the safety layer (docs/FTC.md).

use super::{eval_inputs, parse_rules, EvalArgs};
use anyhow::{bail, Context, Result};
use fdi_lab::ftc_bench::{self, summary, BenchConfig};
use fdi_lab::protocol_v2;
use std::io::Write;

pub fn cmd_eval_v3(a: EvalArgs) -> Result<()> {
    for (name, given) in [
        ("--alphas", a.alphas.is_some()),
        ("--paper-literal", a.paper_literal),
        ("--min-amplitude", a.min_amplitude.is_some()),
        ("--hours", a.hours.is_some()),
        ("--split", a.split.is_some()),
        ("--gains", a.gains.is_some()),
        ("--ftc-ramp", a.ftc_ramp.is_some()),
        ("--ftc-period", a.ftc_period.is_some()),
    ] {
        if given {
            bail!("{name} does not apply to --protocol v3 (the test split of v2, damped gains, default ramp)");
        }
    }
    let profile = a.profile.clone().unwrap_or_else(|| "realistic".into());
    let mut cfg = BenchConfig::standard(a.seed.unwrap_or(protocol_v2::DEFAULT_SEED), &profile)
        .map_err(anyhow::Error::msg)?;
    let per_bin = a.per_bin.unwrap_or(32);
    if per_bin < 2 {
        bail!("--per-bin must be at least 2 for protocol v3 (two-joint cases are half as many)");
    }
    cfg.per_bin = per_bin;
    // The misdiagnosis family scales with the plan: 4 cases per bin and lie, 20 false alarms
    // at the default 32.
    cfg.mis_per_bin = (per_bin / 8).max(1);
    cfg.false_alarm_runs = (per_bin * 5 / 8).max(2);
    let method = a.method.as_deref().unwrap_or("cusum");
    cfg.method = fdi::methods::Method::parse(method).map_err(anyhow::Error::msg)?;
    cfg.rules = parse_rules(a.ftc.as_deref().unwrap_or("comp,gs"))?;
    if let Some(set) = &a.guard {
        cfg.guard = guard_with(cfg.guard, set)?;
    }
    cfg.threads = a.threads.max(1);
    cfg.progress = !a.quiet;
    let (model, _) = eval_inputs(&a)?;
    let runs = ftc_bench::run_all(&cfg, &model).map_err(anyhow::Error::msg)?;
    let report = summary::summarize(&cfg, runs);
    let mut text = summary::render(&report);
    let write = |name: &str, body: &str| -> Result<()> {
        let p = a.out.join(name);
        std::fs::write(&p, body).with_context(|| format!("cannot write {}", p.display()))
    };
    write("eval.json", &serde_json::to_string_pretty(&report)?)?;
    write("eval.txt", &text)?;
    let rule = cfg.rules[0];
    if let Some(case) = ftc_bench::plot::worst_case(&report, rule) {
        let png = a.out.join("misdiagnosis.png");
        ftc_bench::plot::render(&cfg, &model, case, rule, &png)
            .map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", png.display()))?;
        text.push_str(&format!("wrote {}\n", png.display()));
    }
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

/// The monitor's settings with `key=value,…` applied (keys of `ftc::GuardConfig`).
fn guard_with(g: ftc::GuardConfig, set: &str) -> Result<ftc::GuardConfig> {
    let mut v = serde_json::to_value(g)?;
    for kv in set.split(',').filter(|s| !s.is_empty()) {
        let (k, val) = kv
            .split_once('=')
            .with_context(|| format!("--guard '{kv}' must be key=value"))?;
        let slot = v
            .get_mut(k)
            .with_context(|| format!("--guard: unknown key '{k}'"))?;
        *slot = serde_json::from_str(val)
            .with_context(|| format!("--guard {k}: '{val}' is not a number or [a, b]"))?;
    }
    let g: ftc::GuardConfig = serde_json::from_value(v).context("--guard")?;
    g.validate().map_err(anyhow::Error::msg)?;
    Ok(g)
}
