//! `fdi eval --protocol v2`: the shipped methods on protocol v2's test split
//! ([`crate::protocol_v2`]), on the ideal or the realistic plant.
//!
//! Definitions (docs/FDI.md, "Protocol v2"):
//! - **alarm rise**: a valid output with `alarm` = 1 after a valid output with `alarm` = 0 (or
//!   as the first valid output). M-ANFIS latches its alarm, so it rises at most once per run;
//!   the observer clears its alarm after 3 s quiet and can rise again.
//! - **false alarm**: a rise in a healthy run, or a rise before the onset tick of a fault case
//!   (the first tick t_k ≥ T of the first fault). The false-alarm rate is the rises of the
//!   healthy runs per hour of healthy simulated time (the runs' whole length), with the exact
//!   95 % Poisson upper bound.
//! - **detected**: a rise at or after the onset tick. An alarm that rose before the onset and is
//!   still up is a false alarm, not a detection (for M-ANFIS, which latches, the case is then
//!   never detected). Detection delay = time of that rise − T.
//! - **isolated** (one fault): the first change of `isolated_joint` to a joint at or after the
//!   detecting rise names the faulty joint. That is the decision the FTC rule acts on. Isolation
//!   delay = its time − T. For the **two-joint** family: the first fault's joint isolated as
//!   above, and the second joint's own output turning on at or after the second onset (M-ANFIS:
//!   its filtered fault function f̂ non-zero; the observer: `isolated_joint` naming it). Both in
//!   order; `first_fault_isolation` reports the first half alone.
//! - **tracking after the fault**: RMS over both joints of q_ref − q_true over [T, end) (the true
//!   arm, from the recording's ground truth), per FTC rule with the method's output driving the
//!   rule, on the abrupt family.
//!
//! Without an FTC rule the fdi cannot change the run (the gains never move), so every method
//! rides the same simulation of a case: one run per case, not one per method (a test checks
//! that this equals a run with the fdi in the loop).
//!
//! The pieces: [`verdict`] (what a method said over a run and the verdict on it), [`runs`] (one
//! case's simulation, with every method riding along or one in the loop, and the true tracking
//! error), [`curve`] (the detection curve per family and α bin, the minimum detectable α, the
//! family summaries), [`report`] (what eval.json and cases.json hold), [`evaluate`] (the whole
//! protocol over a split) and [`render`] (the printed tables).

/// Level a bin's detection rate must reach for the minimum detectable α.
pub const MIN_DETECTABLE_LEVEL: f64 = 0.95;

/// Tracking RMS after the fault above which a run counts as lost (rad): 50× the healthy
/// realistic-plant RMS, and far outside anything a recovered arm shows.
pub const LOST_TRACKING_RAD: f64 = 0.1;

mod curve;
mod evaluate;
mod render;
mod report;
mod runs;
mod verdict;

#[cfg(test)]
mod tests;

pub use curve::{
    alpha_at, detection_curve, family_summary, min_detectable_alpha, Ci95, CurvePoint,
    FamilySummary, EARLY_ALPHA,
};
pub use evaluate::{evaluate_v2, evaluate_v2_models, EvalV2Config};
pub use render::render_v2;
pub use report::{CaseRecord, EvalV2Report, MethodV2, RuleV2};
pub use runs::Tracked;
pub(crate) use runs::TrueRms;
pub use verdict::{judge, Outcome, Trace};
