//! The subcommands of `fdi-lab`, one module each ([`train`], [`eval`], [`dataset`], [`anfis`]),
//! and the option parsing they share: the protocol's seed and fault levels, the gain presets,
//! the FTC rule lists and the reference amplitude's bound.

use anyhow::{bail, Context, Result};
use clap::Args;
use fdi_lab::protocol::DEFAULT_SEED;
use ftc::FtcRule;

pub mod anfis;
pub mod dataset;
pub mod eval;
pub mod train;

#[derive(Args)]
pub(crate) struct ProtocolArgs {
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
    pub(crate) fn alphas(&self) -> Result<Vec<f64>> {
        parse_alphas(self.alphas.as_deref().unwrap_or("0.7,0.5,0.3"))
    }

    pub(crate) fn seed(&self) -> u64 {
        self.seed.unwrap_or(DEFAULT_SEED)
    }
}

pub(crate) fn parse_alphas(s: &str) -> Result<Vec<f64>> {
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

pub(crate) fn check_min_amplitude(m: f64) -> Result<f64> {
    if !(0.0..1.0).contains(&m) {
        bail!("--min-amplitude must be in [0, 1) rad, got {m}");
    }
    Ok(m)
}

pub(crate) fn gains_preset(name: &str) -> Result<(controller::Gains, &'static str)> {
    match name {
        "damped" => Ok((controller::Gains::damped(), "damped")),
        "paper-literal" => Ok((controller::Gains::paper_literal(), "paper-literal")),
        other => bail!("unknown gain preset '{other}' (damped, paper-literal)"),
    }
}

pub(crate) fn parse_rules(s: &str) -> Result<Vec<FtcRule>> {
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
