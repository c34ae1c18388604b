//! The detection / isolation curve over the α bins of each family with Wilson intervals, the
//! minimum detectable α read from it, and each family's summary of its outcomes.

use super::verdict::Outcome;
use super::MIN_DETECTABLE_LEVEL;
use crate::protocol_v2::{CaseV2, Family, ALPHA_BINS};
use crate::stats::{Rate, Spread};
use ftc::scenario::FaultSpec;
use serde::Serialize;
use std::collections::BTreeMap;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ci95 {
    pub detection: [f64; 2],
    pub isolation: [f64; 2],
}

/// One point of the detection / isolation curve: a family and an α bin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CurvePoint {
    pub family: Family,
    pub alpha_lo: f64,
    pub alpha_hi: f64,
    pub cases: u64,
    pub detected: u64,
    pub isolated: u64,
    pub detection_rate: f64,
    pub isolation_rate: f64,
    pub ci95: Ci95,
}

/// The curve over `results` (case, outcome): every family and bin that has cases, in
/// [`Family::ALL`] and bin order.
pub fn detection_curve<'a>(
    results: impl Iterator<Item = (&'a CaseV2, &'a Outcome)>,
) -> Vec<CurvePoint> {
    let mut counts: BTreeMap<(Family, usize), [u64; 3]> = BTreeMap::new();
    for (c, o) in results {
        let Some(f) = c.family else { continue };
        let e = counts.entry((f, c.bin)).or_default();
        e[0] += 1;
        e[1] += o.detected as u64;
        e[2] += o.isolated as u64;
    }
    counts
        .into_iter()
        .map(|((family, bin), [n, d, i])| {
            let (det, iso) = (Rate::new(d, n), Rate::new(i, n));
            CurvePoint {
                family,
                alpha_lo: ALPHA_BINS[bin].0,
                alpha_hi: ALPHA_BINS[bin].1,
                cases: n,
                detected: d,
                isolated: i,
                detection_rate: det.rate,
                isolation_rate: iso.rate,
                ci95: Ci95 {
                    detection: det.ci95,
                    isolation: iso.ci95,
                },
            }
        })
        .collect()
}

/// The smallest bin edge α_lo of `family` from which every bin at or above it has a detection
/// rate ≥ [`MIN_DETECTABLE_LEVEL`]; None when even the top bin falls short (or has no cases).
pub fn min_detectable_alpha(curve: &[CurvePoint], family: Family) -> Option<f64> {
    let mut bins: Vec<&CurvePoint> = curve.iter().filter(|p| p.family == family).collect();
    bins.sort_by(|a, b| a.alpha_lo.total_cmp(&b.alpha_lo));
    let mut edge = None;
    for p in bins.iter().rev() {
        if p.cases > 0 && p.detection_rate >= MIN_DETECTABLE_LEVEL {
            edge = Some(p.alpha_lo);
        } else {
            break;
        }
    }
    edge
}

#[derive(Debug, Clone, Serialize)]
pub struct FamilySummary {
    pub cases: u64,
    pub detection: Rate,
    pub isolation: Rate,
    /// Cases with α ≥ 0.2 (bins from [0.2, 0.3) up).
    pub isolation_alpha_ge_0_2: Rate,
    /// Detected cases whose first isolation named another joint.
    pub wrong_joint: u64,
    /// Detected cases never isolated.
    pub not_isolated: u64,
    /// Cases with a false alarm before the onset.
    pub early_alarm_cases: u64,
    pub detection_delay_s: Spread,
    pub isolation_delay_s: Spread,
    /// Two-joint family only: the first fault isolated (whatever became of the second).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_fault_isolation: Option<Rate>,
    /// Incipient family only: cases detected while the ramping α was still below
    /// [`EARLY_ALPHA`] (a case whose final α stays below it counts once detected at all).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detected_before_alpha_0_2: Option<Rate>,
}

/// The α an incipient fault must not have reached when it is detected (issue goal: ≥ 90 %).
pub const EARLY_ALPHA: f64 = 0.2;

/// The fault's α at `delay_s` after its onset.
pub fn alpha_at(f: &FaultSpec, delay_s: f64) -> f64 {
    match f.family {
        plant::fault::FaultFamily::Incipient if f.ramp_s > 0.0 => {
            f.alpha * (delay_s / f.ramp_s).clamp(0.0, 1.0)
        }
        _ => f.alpha,
    }
}

pub(super) fn mean(v: &[f64]) -> f64 {
    let v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Summary of one family from its (case, outcome) pairs.
pub fn family_summary(family: Family, rs: &[(&CaseV2, &Outcome)]) -> FamilySummary {
    let n = rs.len() as u64;
    let count =
        |f: &dyn Fn(&CaseV2, &Outcome) -> bool| rs.iter().filter(|(c, o)| f(c, o)).count() as u64;
    let ge02: Vec<&(&CaseV2, &Outcome)> = rs
        .iter()
        .filter(|(c, _)| ALPHA_BINS[c.bin].0 >= 0.2 - 1e-12)
        .collect();
    FamilySummary {
        cases: n,
        detection: Rate::new(count(&|_, o| o.detected), n),
        isolation: Rate::new(count(&|_, o| o.isolated), n),
        isolation_alpha_ge_0_2: Rate::new(
            ge02.iter().filter(|(_, o)| o.isolated).count() as u64,
            ge02.len() as u64,
        ),
        wrong_joint: count(&|c, o| {
            o.detected && o.isolated_joint != 0 && o.isolated_joint != c.faults[0].joint
        }),
        not_isolated: count(&|_, o| o.detected && o.isolated_joint == 0),
        early_alarm_cases: count(&|_, o| o.false_alarms > 0),
        detection_delay_s: Spread::of(
            &rs.iter()
                .filter_map(|(_, o)| o.detection_delay_s)
                .collect::<Vec<_>>(),
        ),
        isolation_delay_s: Spread::of(
            &rs.iter()
                .filter_map(|(_, o)| o.isolation_delay_s)
                .collect::<Vec<_>>(),
        ),
        first_fault_isolation: (family == Family::TwoJoint)
            .then(|| Rate::new(count(&|_, o| o.first_fault_isolated), n)),
        detected_before_alpha_0_2: (family == Family::Incipient).then(|| {
            Rate::new(
                count(&|c, o| {
                    o.detection_delay_s
                        .is_some_and(|d| alpha_at(&c.faults[0], d) < EARLY_ALPHA)
                }),
                n,
            )
        }),
    }
}
