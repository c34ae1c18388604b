//! Protocol v3's figures per rule (eval.json's `ftc.RULE`) and their table (eval.txt).

use super::{BenchConfig, BenchRuns, Group, RunOut, Variant};
use ftc::FtcRule;
use serde::Serialize;
use std::collections::BTreeMap;

#[derive(Debug, Clone, Serialize)]
pub struct LieFigures {
    pub cases: usize,
    pub worst_rms_ratio_vs_none: f64,
    pub median_rms_ratio_vs_none: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Misdiagnosis {
    /// The cases of the misdiagnosis family (lies over real faults and false alarms) that
    /// `none` holds (peak error ≤ [`LOST_PEAK_RAD`]); the ratios are over these.
    pub cases: usize,
    /// Cases whose fault `none` itself does not survive (α near 1): a ratio of two lost arms
    /// says nothing, so they are counted here instead.
    pub lost_by_none: usize,
    pub worst_rms_ratio_vs_none: f64,
    /// The case behind the worst ratio.
    pub worst_case: String,
    pub by_lie: BTreeMap<&'static str, LieFigures>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RuleFigures {
    /// Share of the abrupt cases whose RMS after the onset is below `none`'s.
    pub beats_none_rate: f64,
    /// The rule's mean RMS improvement over `none` on the abrupt cases divided by the oracle's;
    /// the improvement of a case is 1 − RMS/RMS_none (a loss is negative, at most −9).
    pub rms_improvement_vs_oracle: f64,
    pub mean_rms_improvement: f64,
    pub two_joint_beats_none_rate: f64,
    /// Share of two-joint cases whose second faulty joint is compensated at the end of the run.
    pub second_joint_compensated: f64,
    pub misdiagnosis: Misdiagnosis,
    /// Ticks with a torque, velocity or position limit exceeded, over every case.
    pub limit_violations: u64,
    /// Mean RMS ratio over `none` minus 1 during false alarms on healthy arms.
    pub false_alarm_rms_cost: f64,
    pub monitor: Monitor,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct Monitor {
    pub allowed: u64,
    pub vetoed: u64,
    pub reverted: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub protocol: &'static str,
    pub profile: String,
    pub seed: u64,
    pub method: &'static str,
    pub cases_by_group: BTreeMap<String, usize>,
    pub alpha_bins: Vec<[f64; 2]>,
    pub limits: super::Limits,
    pub guard: ftc::GuardConfig,
    /// `none`'s limit violations over every case (what the baseline alone does).
    pub none_limit_violations: u64,
    /// Keyed `RULE` (raw), `RULE+guard` and `RULE oracle`.
    pub ftc: BTreeMap<String, RuleFigures>,
    pub threads: usize,
    pub wall_time_s: f64,
    pub cases: Vec<CaseRow>,
}

#[derive(Debug, Clone, Serialize)]
pub struct CaseRow {
    #[serde(flatten)]
    pub case: super::BenchCase,
    pub runs: BTreeMap<String, RunOut>,
}

/// A run whose tracking error peaks beyond this has lost the arm (rad).
pub const LOST_PEAK_RAD: f64 = 0.5;

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// A ratio with a diverged arm (NaN) counting as infinitely worse.
fn ratio(a: f64, b: f64) -> f64 {
    if a.is_nan() {
        f64::INFINITY
    } else {
        a / b
    }
}

pub fn summarize(cfg: &BenchConfig, b: BenchRuns) -> BenchReport {
    let mut rows: Vec<CaseRow> = b
        .cases
        .iter()
        .map(|c| CaseRow {
            case: c.clone(),
            runs: BTreeMap::new(),
        })
        .collect();
    for ((i, v, r), out) in &b.runs {
        rows[*i].runs.insert(v.label(*r), *out);
    }
    let mut ftc = BTreeMap::new();
    for &rule in &cfg.rules {
        for v in [Variant::Raw, Variant::Guarded, Variant::Oracle] {
            ftc.insert(v.label(rule), figures(&rows, rule, v));
        }
    }
    let none_limit_violations = rows
        .iter()
        .filter_map(|r| r.runs.get("none"))
        .map(|o| o.violations)
        .sum();
    let mut cases_by_group = BTreeMap::new();
    for r in &rows {
        let g = serde_json::to_value(r.case.group).unwrap_or_default();
        *cases_by_group
            .entry(g.as_str().unwrap_or("?").to_string())
            .or_insert(0) += 1;
    }
    BenchReport {
        protocol: "v3",
        profile: cfg.profile.clone(),
        seed: cfg.seed,
        method: cfg.method.name(),
        cases_by_group,
        alpha_bins: super::alpha_bins(),
        limits: super::Limits::of(&cfg.guard),
        guard: cfg.guard,
        none_limit_violations,
        ftc,
        threads: cfg.threads,
        wall_time_s: b.wall_time_s,
        cases: rows,
    }
}

fn figures(rows: &[CaseRow], rule: FtcRule, v: Variant) -> RuleFigures {
    let me = v.label(rule);
    let oracle = Variant::Oracle.label(rule);
    let pair = |r: &CaseRow, other: &str| -> Option<(f64, f64)> {
        Some((r.runs.get(&me)?.rms, r.runs.get(other)?.rms))
    };
    let group = |g: Group| rows.iter().filter(move |r| r.case.group == g);
    let beats = |g: Group| {
        let v: Vec<bool> = group(g)
            .filter_map(|r| pair(r, "none"))
            .map(|(a, n)| a < n)
            .collect();
        v.iter().filter(|b| **b).count() as f64 / v.len().max(1) as f64
    };
    // Per case relative, so that the few arms `none` loses (RMS of radians) do not outweigh
    // every other case; a rule that diverges where none held counts its full loss.
    let gain = |name: &str| {
        mean(
            &group(Group::Abrupt)
                .filter_map(|r| {
                    let n = r.runs.get("none")?.rms;
                    let x = r.runs.get(name)?.rms;
                    Some(1.0 - ratio(x, n).min(10.0))
                })
                .collect::<Vec<_>>(),
        )
    };
    let (mine, best) = (gain(&me), gain(&oracle));
    let second = {
        let v: Vec<bool> = group(Group::TwoJoint)
            .filter_map(|r| {
                let o = r.runs.get(&me)?;
                let j = r.case.case.faults.get(1)?.joint as usize - 1;
                Some(o.comp_end[j] > 1.01 || o.k_end[j] > 1.01)
            })
            .collect();
        v.iter().filter(|b| **b).count() as f64 / v.len().max(1) as f64
    };
    let mut by_lie: BTreeMap<&'static str, Vec<(f64, String)>> = BTreeMap::new();
    let mis = || {
        rows.iter()
            .filter(|r| matches!(r.case.group, Group::Misdiagnosis | Group::FalseAlarm))
    };
    let held = |r: &&CaseRow| r.runs.get("none").is_some_and(|n| n.peak <= LOST_PEAK_RAD);
    let lost_by_none = mis().filter(|r| !held(r)).count();
    for r in mis().filter(held) {
        if let (Some(lie), Some((a, n))) = (r.case.lie, pair(r, "none")) {
            let name = format!(
                "{} {} #{} (α {:.2})",
                lie, r.case.family, r.case.index, r.case.alpha
            );
            by_lie.entry(lie).or_default().push((ratio(a, n), name));
        }
    }
    let all: Vec<&(f64, String)> = by_lie.values().flatten().collect();
    let worst = all
        .iter()
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|w| (w.0, w.1.clone()))
        .unwrap_or((f64::NAN, String::new()));
    let false_alarm_rms_cost = mean(
        &group(Group::FalseAlarm)
            .filter_map(|r| pair(r, "none"))
            .map(|(a, n)| ratio(a, n) - 1.0)
            .collect::<Vec<_>>(),
    );
    let mut monitor = Monitor::default();
    let mut limit_violations = 0;
    for o in rows.iter().filter_map(|r| r.runs.get(&me)) {
        limit_violations += o.violations;
        monitor.allowed += o.allowed as u64;
        monitor.vetoed += o.vetoed as u64;
        monitor.reverted += o.reverted as u64;
    }
    RuleFigures {
        beats_none_rate: beats(Group::Abrupt),
        rms_improvement_vs_oracle: mine / best,
        mean_rms_improvement: mine,
        two_joint_beats_none_rate: beats(Group::TwoJoint),
        second_joint_compensated: second,
        misdiagnosis: Misdiagnosis {
            cases: all.len(),
            lost_by_none,
            worst_rms_ratio_vs_none: worst.0,
            worst_case: worst.1,
            by_lie: by_lie
                .into_iter()
                .map(|(k, v)| {
                    let r: Vec<f64> = v.iter().map(|x| x.0).collect();
                    (
                        k,
                        LieFigures {
                            cases: r.len(),
                            worst_rms_ratio_vs_none: r.iter().copied().fold(f64::NAN, f64::max),
                            median_rms_ratio_vs_none: median(r),
                        },
                    )
                })
                .collect(),
        },
        limit_violations,
        false_alarm_rms_cost,
        monitor,
    }
}

pub fn render(r: &BenchReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Protocol v3 (FTC under misdiagnosis), profile {}, seed {}, fdi {}; cases {:?}",
        r.profile, r.seed, r.method, r.cases_by_group
    );
    let _ = writeln!(
        s,
        "none exceeds a limit in {} ticks over every case\n",
        r.none_limit_violations
    );
    let _ = writeln!(
        s,
        "{:<14} {:>9} {:>10} {:>9} {:>9} {:>11} {:>11} {:>10} {:>9}",
        "rule",
        "beats",
        "vs oracle",
        "2-joint",
        "2nd comp",
        "worst lie",
        "false-alarm",
        "limit ticks",
        "reverts"
    );
    for (name, f) in &r.ftc {
        let _ = writeln!(
            s,
            "{:<14} {:>8.1}% {:>9.1}% {:>8.1}% {:>8.1}% {:>10.3}x {:>+10.1}% {:>10} {:>9}",
            name,
            100.0 * f.beats_none_rate,
            100.0 * f.rms_improvement_vs_oracle,
            100.0 * f.two_joint_beats_none_rate,
            100.0 * f.second_joint_compensated,
            f.misdiagnosis.worst_rms_ratio_vs_none,
            100.0 * f.false_alarm_rms_cost,
            f.limit_violations,
            f.monitor.reverted
        );
    }
    let _ = writeln!(s, "\nPer lie: worst / median RMS ratio over none");
    for (name, f) in r.ftc.iter().filter(|(n, _)| !n.ends_with("oracle")) {
        let parts: Vec<String> = f
            .misdiagnosis
            .by_lie
            .iter()
            .map(|(lie, l)| {
                format!(
                    "{lie} {:.3}/{:.3}",
                    l.worst_rms_ratio_vs_none, l.median_rms_ratio_vs_none
                )
            })
            .collect();
        let _ = writeln!(s, "  {name:<12} {}", parts.join(", "));
        let _ = writeln!(
            s,
            "  {:<12} worst: {}; {} of {} cases left out, lost by none too",
            "",
            f.misdiagnosis.worst_case,
            f.misdiagnosis.lost_by_none,
            f.misdiagnosis.cases + f.misdiagnosis.lost_by_none
        );
    }
    s
}
