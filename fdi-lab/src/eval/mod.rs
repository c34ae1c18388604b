//! `fdi eval`: the paper's protocol on the test trajectories (docs/FDI.md, "The protocol and the results").
//!
//! Per method, every faulty test case (40 trajectories × the fault set) and every healthy test
//! run goes through the in-process closed loop with the fdi in the loop:
//! - without FTC, for detection, isolation, α̂ and the untreated tracking error;
//! - with each further FTC rule, driven by that fdi's output, for the tracking error.
//!
//! Definitions (also in the JSON):
//! - detected: an alarm at or after the fault tick; delay = alarm tick − fault tick. An alarm
//!   before the fault tick counts as a false alarm of that case, not as a detection.
//! - isolated: the faulty joint's filtered fault-function output (`f_hat`, after the continuity
//!   filter) turned on at some tick, the healthy joint's never did, and `isolated_joint` names
//!   the faulty joint at the end of the run.
//! - α̂ error: |α̂ − α| of the faulty joint at the end of the run, over isolated cases (and, as a
//!   second figure, at the tick of isolation: that is the value the paper's GS rule acts on).
//! - false alarms: healthy test runs with any alarm.
//! - tracking after the fault: RMS of the error of both joints over [24, 48) s; peak |e| over
//!   [24, 48); recovery time: from the fault until the error of both joints is back inside the
//!   healthy band for good, the band being max |e| over [5, 24) s of the same run (its healthy
//!   part); a run still outside the band in its last second counts as not recovered.
//!
//! The pieces: this module holds the options, the methods and the paper-literal check; [`case`]
//! (one case under one method and rule: its tracking and what the fdi said), [`report`] (what
//! eval.json holds), [`summarize`] (a method's cases into its summary, the estimators' RMSEs),
//! [`evaluate`] (the whole protocol) and [`render`] (the printed tables).

use crate::protocol::TEST;
use fdi::model_file::ModelFile;
use ftc::FtcRule;
use std::ops::Range;

mod case;
mod evaluate;
mod render;
mod report;
mod summarize;

#[cfg(test)]
mod tests;

pub use case::{run_case, CaseResult, Diagnosis, Tracking};
pub use evaluate::evaluate;
pub use render::render;
pub use report::{
    EstimatorRmse, EvalReport, FaultSummary, MeanMax, MethodSummary, RuleSummary, ScenarioResult,
};

pub use fdi::methods::Method;

/// Parses a comma-separated list of method names, `all` standing for every method; order is
/// kept, duplicates are dropped.
pub fn parse_methods(s: &str) -> Result<Vec<Method>, String> {
    let mut out: Vec<Method> = Vec::new();
    for part in s.split(',').map(str::trim) {
        let add: Vec<Method> = if part == "all" {
            Method::ALL.to_vec()
        } else {
            vec![Method::parse(part).map_err(|e| format!("{e}, or all"))?]
        };
        for m in add {
            if !out.contains(&m) {
                out.push(m);
            }
        }
    }
    Ok(out)
}

pub use fdi::methods::diagnoser;

#[derive(Debug, Clone)]
pub struct EvalConfig {
    pub seed: u64,
    pub alphas: Vec<f64>,
    pub methods: Vec<Method>,
    /// FTC rules to run besides `none` (which always runs).
    pub rules: Vec<FtcRule>,
    pub test: Range<usize>,
    /// Controller gains of every run, the default scenario's too (damped unless a like-for-like
    /// reproduction asks for the paper's printed gains).
    pub gains: controller::Gains,
    /// The smallest |A| of the trajectory draw (ours 0.3; the paper's text: 0).
    pub min_amplitude: f64,
    pub threads: usize,
    pub progress: bool,
}

impl EvalConfig {
    pub fn standard(seed: u64, alphas: &[f64]) -> Self {
        Self {
            seed,
            alphas: alphas.to_vec(),
            methods: vec![Method::Manfis],
            rules: FtcRule::ALL.to_vec(),
            test: TEST,
            gains: controller::Gains::damped(),
            min_amplitude: controller::trajectory::FAMILY_MIN_AMPLITUDE,
            threads: 2,
            progress: false,
        }
    }
}

/// The fixed error band of the second recovery time (rad): about a plotting line at the 1 rad
/// scale of the paper's Figure 3.
pub const FIXED_BAND_RAD: f64 = 0.01;

/// `fdi eval --paper-literal` runs the paper's printed gains; a model trained under other gains
/// (the built-in one: damped) would be judged on a loop it never saw.
pub fn check_paper_literal_model(model: &ModelFile) -> Result<(), String> {
    if model.meta.protocol.contains("; gains paper-literal") {
        Ok(())
    } else {
        Err(format!(
            "--paper-literal needs a model trained with the paper's gains (`fdi train \
             --paper-literal --out M.fdim`, then --model M.fdim); this one was trained on: {}",
            model.meta.protocol
        ))
    }
}
