//! Protocol v3: the FTC benchmark of the safety layer (docs/FTC.md, "Protocol v3").
//!
//! Cases come from protocol v2's test split (the same draws, streams and profile):
//! - **abrupt** and **two-joint** cases with the real diagnosis in the loop, each run under
//!   `none`, every rule raw (the paper's single-joint rule), every rule under the safety monitor,
//!   and the **oracle** (the rule with per-joint targets fed the true α and joint from the onset);
//! - the **misdiagnosis** family: abrupt cases with a lying fdi over the real diagnosis
//!   (wrong joint, α̂ × 0.5, α̂ × 2, 5 s late, flipping joints), and healthy runs with a false
//!   alarm isolating a healthy joint (fixed or flipping), each under `none`, raw and guarded.
//!
//! Tracking counts from the fault's onset, or from the false alarm on a healthy run.

pub mod plot;
pub mod summary;

use crate::bench_v2::TrueRms;
use crate::dataset::par_map;
use crate::oracle::Oracle;
use crate::protocol_v2::{CaseV2, Family, ProtocolV2, Split, SplitPlan, ALPHA_BINS, ONSET};
use fdi::lie::{Lie, Lying};
use fdi::methods::{diagnoser, Method};
use fdi::model_file::ModelFile;
use fdi::Diagnoser;
use ftc::{FtcRule, GuardConfig, Reason, Verdict};
use serde::Serialize;
use sim::{run_observed, TickRecord};

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Group {
    Abrupt,
    TwoJoint,
    /// A lie over the real diagnosis of a real abrupt fault.
    Misdiagnosis,
    /// A false alarm isolating a healthy joint of a healthy arm.
    FalseAlarm,
}

/// How a run's FTC is fed and filtered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    None,
    /// The paper's rule (single joint, once), fed the fdi.
    Raw,
    /// The rule under the safety monitor, fed the fdi.
    Guarded,
    /// The rule with per-joint targets fed the truth.
    Oracle,
}

impl Variant {
    pub fn label(self, rule: FtcRule) -> String {
        match self {
            Variant::None => "none".into(),
            Variant::Raw => rule.name().into(),
            Variant::Guarded => format!("{}+guard", rule.name()),
            Variant::Oracle => format!("{} oracle", rule.name()),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchCase {
    pub group: Group,
    #[serde(skip)]
    pub case: CaseV2,
    pub family: &'static str,
    pub index: usize,
    pub alpha: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lie: Option<&'static str>,
    #[serde(skip)]
    pub lie_kind: Option<Lie>,
    /// From when tracking counts (s).
    pub t_from: f64,
}

/// The limits the benchmark counts violations of, and the guard is given.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Limits {
    pub torque: [f64; 2],
    pub qd: [f64; 2],
    pub q_min: [f64; 2],
    pub q_max: [f64; 2],
}

impl Limits {
    pub fn of(g: &GuardConfig) -> Self {
        Self {
            torque: g.torque_limit,
            qd: g.qd_limit,
            q_min: g.q_min,
            q_max: g.q_max,
        }
    }

    /// Whether tick `r` exceeds any limit on any joint (commanded torque, true velocity and
    /// position).
    pub fn exceeded(&self, r: &TickRecord) -> bool {
        (0..2).any(|j| {
            let tq = self.torque[j] > 0.0 && r.torque.tau[j].abs() > self.torque[j];
            let qd = self.qd[j] > 0.0 && r.state.qd_true[j].abs() > self.qd[j];
            let q = self.q_min[j] < self.q_max[j]
                && !(self.q_min[j]..=self.q_max[j]).contains(&r.state.q_true[j]);
            tq || qd || q
        })
    }
}

#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct RunOut {
    pub rms: f64,
    pub peak: f64,
    /// Ticks from `t_from` on with a limit exceeded.
    pub violations: u64,
    pub allowed: u32,
    pub vetoed: u32,
    pub reverted: u32,
    /// Reverts by reason: a tracking error grew, the deficit stayed, near a limit.
    pub reverted_error: u32,
    pub reverted_deficit: u32,
    pub reverted_limit: u32,
    /// Gain and compensation factors in force at the end of the run, per joint.
    pub k_end: [f64; 2],
    pub comp_end: [f64; 2],
}

#[derive(Debug, Clone)]
pub struct BenchConfig {
    pub seed: u64,
    pub profile: String,
    /// Abrupt cases per α bin (two-joint: half as many).
    pub per_bin: usize,
    /// Abrupt cases per α bin under each fault lie.
    pub mis_per_bin: usize,
    /// Healthy runs under each false-alarm lie.
    pub false_alarm_runs: usize,
    pub rules: Vec<FtcRule>,
    pub method: Method,
    pub guard: GuardConfig,
    pub threads: usize,
    pub progress: bool,
}

/// The benchmark's stated limits and monitor settings on `profile`: the drive's torque limit of
/// the realistic profile (87 N·m, the Panda's joints 1–4) and the Panda's joint 1–4 velocity
/// limit (2.175 rad/s); position limits at ±2.8973 rad (the Panda's joint 1). The ideal profile
/// has no torque limit.
pub fn guard_for(profile: &plant::PlantProfile) -> GuardConfig {
    GuardConfig {
        torque_limit: profile.actuator.torque_limit,
        qd_limit: [2.175; 2],
        q_min: [-2.8973; 2],
        q_max: [2.8973; 2],
        ..GuardConfig::default()
    }
}

impl BenchConfig {
    pub fn standard(seed: u64, profile: &str) -> Result<Self, String> {
        let p = plant::PlantProfile::named(profile).map_err(|e| e.to_string())?;
        Ok(Self {
            seed,
            profile: profile.to_string(),
            per_bin: 32,
            mis_per_bin: 4,
            false_alarm_runs: 20,
            rules: vec![FtcRule::Comp, FtcRule::Gs],
            method: Method::Cusum,
            guard: guard_for(&p),
            threads: 2,
            progress: false,
        })
    }
}

/// The lies run over real abrupt faults, and over healthy arms.
pub fn fault_lies() -> [Lie; 5] {
    [
        Lie::WrongJoint,
        Lie::AlphaScale(0.5),
        Lie::AlphaScale(2.0),
        Lie::Late { delay_s: 5.0 },
        Lie::Flip { period_s: 2.0 },
    ]
}

/// The false alarm of healthy run `i`: a time inside the onset window and a joint, both from
/// the run's index (spread evenly, alternating joints).
pub fn false_alarm_lies(i: usize, n: usize) -> [Lie; 2] {
    let at_s = ONSET.0 + (ONSET.1 - ONSET.0) * (i as f64 + 0.5) / n.max(1) as f64;
    [
        Lie::FalseAlarm {
            at_s,
            joint: 1 + (i % 2) as u32,
            alpha: 0.5,
        },
        Lie::FalseFlip {
            at_s,
            period_s: 2.0,
        },
    ]
}

pub fn cases(cfg: &BenchConfig, protocol: &ProtocolV2) -> Vec<BenchCase> {
    let plan = SplitPlan::test(cfg.per_bin, 0.0);
    let mut out = vec![];
    let faulty = protocol.faulty(Split::Test, &plan);
    for c in &faulty {
        let group = match c.family {
            Some(Family::Abrupt) => Group::Abrupt,
            Some(Family::TwoJoint) => Group::TwoJoint,
            _ => continue,
        };
        out.push(BenchCase {
            group,
            family: c.family.map_or("healthy", Family::name),
            index: c.index,
            alpha: c.alpha(),
            lie: None,
            lie_kind: None,
            t_from: c.faults[0].time,
            case: c.clone(),
        });
    }
    // The misdiagnosis family: the first mis_per_bin abrupt cases of each α bin.
    for c in faulty.iter().filter(|c| {
        c.family == Some(Family::Abrupt) && c.index % cfg.per_bin.max(1) < cfg.mis_per_bin
    }) {
        for lie in fault_lies() {
            out.push(BenchCase {
                group: Group::Misdiagnosis,
                family: "abrupt",
                index: c.index,
                alpha: c.alpha(),
                lie: Some(lie.name()),
                lie_kind: Some(lie),
                t_from: c.faults[0].time,
                case: c.clone(),
            });
        }
    }
    let healthy = protocol.healthy(
        Split::Test,
        &SplitPlan {
            healthy_runs: cfg.false_alarm_runs,
            cases_per_bin: [0; 4],
        },
    );
    for (i, c) in healthy.iter().enumerate() {
        for lie in false_alarm_lies(i, healthy.len()) {
            let (Lie::FalseAlarm { at_s, .. } | Lie::FalseFlip { at_s, .. }) = lie else {
                unreachable!("false_alarm_lies returns false alarms")
            };
            out.push(BenchCase {
                group: Group::FalseAlarm,
                family: "healthy",
                index: c.index,
                alpha: 0.0,
                lie: Some(lie.name()),
                lie_kind: Some(lie),
                t_from: at_s,
                case: c.clone(),
            });
        }
    }
    out
}

/// The variants every case of `group` runs under.
pub fn variants(group: Group) -> &'static [Variant] {
    match group {
        Group::Abrupt | Group::TwoJoint => &[
            Variant::None,
            Variant::Raw,
            Variant::Guarded,
            Variant::Oracle,
        ],
        Group::Misdiagnosis | Group::FalseAlarm => &[Variant::None, Variant::Raw, Variant::Guarded],
    }
}

/// One closed-loop run of `case` under (`variant`, `rule`), calling `each` on every tick.
pub fn run_case(
    cfg: &BenchConfig,
    protocol: &ProtocolV2,
    model: &ModelFile,
    case: &BenchCase,
    variant: Variant,
    rule: FtcRule,
    mut each: impl FnMut(&TickRecord, &ftc::FtcSupervisor),
) -> RunOut {
    let rule = if variant == Variant::None {
        FtcRule::None
    } else {
        rule
    };
    let mut lc = protocol.loop_config(&case.case, rule);
    match variant {
        Variant::Guarded => lc.ftc.guard = Some(cfg.guard),
        Variant::Oracle => lc.ftc.retarget = true,
        Variant::None | Variant::Raw => {}
    }
    let mut diag: Option<Box<dyn Diagnoser + Send>> = match variant {
        Variant::None => None,
        Variant::Oracle => Some(Box::new(Oracle::default())),
        Variant::Raw | Variant::Guarded => {
            let d = diagnoser(cfg.method, model, 0);
            Some(match case.lie_kind {
                Some(l) => Box::new(Lying::new(d, l)),
                None => d,
            })
        }
    };
    let limits = Limits::of(&cfg.guard);
    let mut rms = TrueRms::new(case.t_from, &lc);
    let mut out = RunOut::default();
    let d = diag.as_mut().map(|d| d.as_mut() as &mut dyn Diagnoser);
    run_observed(&lc, d, |r, sup| {
        sup.drain_guard_events(|e| match e.verdict {
            Verdict::Allowed => out.allowed += 1,
            Verdict::Vetoed => out.vetoed += 1,
            Verdict::Reverted => {
                out.reverted += 1;
                match e.reason {
                    Reason::ErrorGrew(_) => out.reverted_error += 1,
                    Reason::DeficitStayed => out.reverted_deficit += 1,
                    _ => out.reverted_limit += 1,
                }
            }
            Verdict::Held | Verdict::Released => {}
        });
        each(r, sup);
        let b = &lc.ftc.base;
        out.k_end = [r.gains.kp[0] / b.kp[0], r.gains.kp[1] / b.kp[1]];
        out.comp_end = r.gains.comp;
        rms.add(r);
        if r.state.t + 1e-9 >= case.t_from && limits.exceeded(r) {
            out.violations += 1;
        }
    });
    let t = rms.tracked();
    (out.rms, out.peak) = (t.rms, t.peak);
    out
}

/// Every run of the benchmark: (case index, variant, rule) → outcome.
pub struct BenchRuns {
    pub cases: Vec<BenchCase>,
    pub runs: Vec<((usize, Variant, FtcRule), RunOut)>,
    pub wall_time_s: f64,
}

pub fn run_all(cfg: &BenchConfig, model: &ModelFile) -> Result<BenchRuns, String> {
    let start = std::time::Instant::now();
    cfg.guard.validate()?;
    if cfg.rules.is_empty() || cfg.rules.contains(&FtcRule::None) {
        return Err("protocol v3 needs at least one FTC rule other than none".into());
    }
    let protocol = ProtocolV2::new(cfg.seed, &cfg.profile).map_err(|e| e.to_string())?;
    let cases = cases(cfg, &protocol);
    let mut jobs = vec![];
    for (i, c) in cases.iter().enumerate() {
        for &v in variants(c.group) {
            if v == Variant::None {
                jobs.push((i, v, FtcRule::None));
                continue;
            }
            for &r in &cfg.rules {
                jobs.push((i, v, r));
            }
        }
    }
    let bars = crate::training::Bars::new(cfg.progress);
    let pb = bars.bar(jobs.len() as u64, "closed-loop runs");
    let outs = par_map(
        &jobs,
        cfg.threads,
        |_, &(i, v, r)| run_case(cfg, &protocol, model, &cases[i], v, r, |_, _| {}),
        || pb.inc(1),
    );
    pb.finish_and_clear();
    Ok(BenchRuns {
        cases,
        runs: jobs.into_iter().zip(outs).collect(),
        wall_time_s: start.elapsed().as_secs_f64(),
    })
}

/// α bin edges, for the report.
pub fn alpha_bins() -> Vec<[f64; 2]> {
    ALPHA_BINS.iter().map(|&(a, b)| [a, b]).collect()
}

#[cfg(test)]
mod tests;
