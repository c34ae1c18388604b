//! The evaluation itself: the options, the runs of every case of the split (in parallel), and
//! the summary of each method over them.

use super::curve::{detection_curve, family_summary, mean, min_detectable_alpha};
use super::report::{CaseRecord, EvalV2Report, MethodV2, RuleV2};
use super::runs::{in_loop, ride_along, tracking_from, Tracked};
use super::verdict::{judge, Outcome, Trace};
use super::LOST_TRACKING_RAD;
use crate::dataset::par_map;
use crate::eval::{diagnoser, Method};
use crate::protocol_v2::{CaseV2, Family, ProtocolV2, Split, SplitPlan, ALPHA_BINS};
use crate::stats::{AlarmRate, Spread};
use fdi::model_file::ModelFile;
use fdi::Diagnoser;
use ftc::FtcRule;
use ipc_types::DT;
use std::collections::BTreeMap;

#[derive(Debug, Clone)]
pub struct EvalV2Config {
    pub seed: u64,
    /// The split evaluated: test for the figures, validate while choosing a method's settings.
    pub split: Split,
    pub profile: String,
    pub plan: SplitPlan,
    pub methods: Vec<Method>,
    /// FTC rules run with each method in the loop on the abrupt family, besides none.
    pub rules: Vec<FtcRule>,
    pub threads: usize,
    pub progress: bool,
    /// The FTC rule's compensation ramp and update period (FtcConfig's `ramp_s`, `period_s`).
    pub ftc_ramp_s: f64,
    pub ftc_period_s: Option<f64>,
    /// Controller gains of every run (the FTC rules' base gains too) and their preset's name.
    pub gains: controller::Gains,
    pub gains_name: &'static str,
}

impl EvalV2Config {
    pub fn standard(seed: u64, profile: &str) -> Self {
        Self {
            seed,
            split: Split::Test,
            profile: profile.to_string(),
            plan: Split::Test.plan(),
            methods: Method::ALL.to_vec(),
            rules: vec![FtcRule::Comp, FtcRule::Gs],
            threads: 2,
            progress: false,
            ftc_ramp_s: ftc::FtcConfig::DEFAULT_RAMP_S,
            ftc_period_s: None,
            gains: controller::Gains::damped(),
            gains_name: "damped",
        }
    }
}

/// Runs protocol v2's `cfg.split` (the test split for the figures).
pub fn evaluate_v2(
    cfg: &EvalV2Config,
    model: &ModelFile,
    model_name: &str,
) -> Result<EvalV2Report, String> {
    let mut r = evaluate_v2_models(cfg, &[(model, model_name)])?;
    Ok(r.remove(0))
}

/// [`evaluate_v2`] for several model files on one set of runs: the plant runs without an FTC
/// rule do not depend on the diagnosis, so every model's methods ride along the same run (the
/// plant is most of a run's cost), and each model's report is the one it gets alone.
pub fn evaluate_v2_models(
    cfg: &EvalV2Config,
    models: &[(&ModelFile, &str)],
) -> Result<Vec<EvalV2Report>, String> {
    let start = std::time::Instant::now();
    if cfg.methods.is_empty() {
        return Err("no method to evaluate".into());
    }
    if models.is_empty() {
        return Err("no model to evaluate".into());
    }
    let mut protocol = ProtocolV2::new(cfg.seed, &cfg.profile).map_err(|e| e.to_string())?;
    protocol.ftc_ramp_s = cfg.ftc_ramp_s;
    protocol.ftc_period_s = cfg.ftc_period_s;
    protocol.gains = cfg.gains;
    let mut cases = protocol.healthy(cfg.split, &cfg.plan);
    cases.extend(protocol.faulty(cfg.split, &cfg.plan));
    let rules: Vec<FtcRule> = cfg
        .rules
        .iter()
        .copied()
        .filter(|r| *r != FtcRule::None)
        .collect();

    #[derive(Clone, Copy)]
    enum Job {
        Shared(usize),
        /// Model, method, rule, case.
        Ftc(usize, usize, FtcRule, usize),
    }
    let mut jobs: Vec<Job> = (0..cases.len()).map(Job::Shared).collect();
    for (i, c) in cases.iter().enumerate() {
        if c.family == Some(Family::Abrupt) {
            for k in 0..models.len() {
                for m in 0..cfg.methods.len() {
                    for &r in &rules {
                        jobs.push(Job::Ftc(k, m, r, i));
                    }
                }
            }
        }
    }
    enum Done {
        Shared(Vec<Trace>, Tracked),
        Ftc(Tracked),
    }
    let bars = crate::training::Bars::new(cfg.progress);
    let pb = bars.bar(jobs.len() as u64, "closed-loop runs");
    let done = par_map(
        &jobs,
        cfg.threads,
        |_, job| match *job {
            Job::Shared(i) => {
                let c = &cases[i];
                // Model-major: the traces of model k are methods.len() long from k·methods.len().
                let mut diags: Vec<Box<dyn Diagnoser + Send>> = models
                    .iter()
                    .flat_map(|(model, _)| cfg.methods.iter().map(|&m| diagnoser(m, model, 0)))
                    .collect();
                let lc = protocol.loop_config(c, FtcRule::None);
                let (t, rms) = ride_along(&lc, &mut diags, tracking_from(c));
                Done::Shared(t, rms)
            }
            Job::Ftc(k, m, r, i) => {
                let c = &cases[i];
                let mut d = diagnoser(cfg.methods[m], models[k].0, 0);
                let lc = protocol.loop_config(c, r);
                Done::Ftc(in_loop(&lc, d.as_mut(), tracking_from(c)).1)
            }
        },
        || pb.inc(1),
    );
    pb.finish_and_clear();

    let names: Vec<&'static str> = cfg.methods.iter().map(|m| m.name()).collect();
    let blank: Vec<CaseRecord> = cases
        .iter()
        .map(|c| CaseRecord {
            case: c.clone(),
            outcomes: BTreeMap::new(),
            traces: BTreeMap::new(),
            rms_none: f64::NAN,
            rms_ftc: BTreeMap::new(),
            peak_none: f64::NAN,
            peak_ftc: BTreeMap::new(),
            saturated_none: f64::NAN,
            saturated_ftc: BTreeMap::new(),
        })
        .collect();
    let mut records: Vec<Vec<CaseRecord>> = vec![blank; models.len()];
    for (job, d) in jobs.iter().zip(done) {
        match (*job, d) {
            (Job::Shared(i), Done::Shared(traces, rms)) => {
                let mut traces = traces.into_iter();
                for model_records in records.iter_mut() {
                    let rec = &mut model_records[i];
                    rec.rms_none = rms.rms;
                    rec.peak_none = rms.peak;
                    rec.saturated_none = rms.saturated;
                    for (name, t) in names.iter().zip(traces.by_ref().take(names.len())) {
                        rec.outcomes.insert(*name, judge(&rec.case.faults, &t));
                        rec.traces.insert(*name, t);
                    }
                }
            }
            (Job::Ftc(k, m, r, i), Done::Ftc(rms)) => {
                let rec = &mut records[k][i];
                rec.rms_ftc
                    .entry(names[m])
                    .or_default()
                    .insert(r.name(), rms.rms);
                rec.peak_ftc
                    .entry(names[m])
                    .or_default()
                    .insert(r.name(), rms.peak);
                rec.saturated_ftc
                    .entry(names[m])
                    .or_default()
                    .insert(r.name(), rms.saturated);
            }
            _ => unreachable!("each job returns its own kind"),
        }
    }

    let mut by_family = BTreeMap::new();
    for f in Family::ALL {
        by_family.insert(
            f.name(),
            cases.iter().filter(|c| c.family == Some(f)).count(),
        );
    }
    let wall_time_s = start.elapsed().as_secs_f64();
    Ok(models
        .iter()
        .zip(records)
        .map(|((model, model_name), records)| {
            let mut methods = BTreeMap::new();
            for &name in &names {
                methods.insert(
                    name,
                    summarize_method(name, &records, &rules, cfg.plan.healthy_hours()),
                );
            }
            let healthy_rms = mean(
                &records
                    .iter()
                    .filter(|r| r.case.family.is_none())
                    .map(|r| r.rms_none)
                    .collect::<Vec<_>>(),
            );
            EvalV2Report {
                protocol: "v2",
                profile: cfg.profile.clone(),
                seed: cfg.seed,
                split: cfg.split.name(),
                model: model_name.to_string(),
                model_seed: model.meta.seed,
                model_protocol: model.meta.protocol.clone(),
                gains: cfg.gains_name,
                healthy_runs: cfg.plan.healthy_runs,
                healthy_hours: cfg.plan.healthy_hours(),
                run_s: crate::protocol_v2::DURATION,
                alpha_bins: ALPHA_BINS.iter().map(|&(a, b)| [a, b]).collect(),
                cases_by_family: by_family.clone(),
                healthy_tracking_rms_rad: healthy_rms,
                first: methods[names[0]].clone(),
                method_order: names.clone(),
                methods,
                threads: cfg.threads,
                wall_time_s,
                cases: records,
            }
        })
        .collect())
}

pub(super) fn summarize_method(
    name: &'static str,
    records: &[CaseRecord],
    rules: &[FtcRule],
    hours: f64,
) -> MethodV2 {
    let healthy: Vec<&Outcome> = records
        .iter()
        .filter(|r| r.case.family.is_none())
        .map(|r| &r.outcomes[name])
        .collect();
    let alarms: u64 = healthy.iter().map(|o| o.false_alarms).sum();
    let far = AlarmRate::new(alarms, hours);
    let faulty: Vec<(&CaseV2, &Outcome)> = records
        .iter()
        .filter(|r| r.case.family.is_some())
        .map(|r| (&r.case, &r.outcomes[name]))
        .collect();
    let curve = detection_curve(faulty.iter().copied());
    let mut families = BTreeMap::new();
    for f in Family::ALL {
        let rs: Vec<(&CaseV2, &Outcome)> = faulty
            .iter()
            .copied()
            .filter(|(c, _)| c.family == Some(f))
            .collect();
        if !rs.is_empty() {
            families.insert(f.name(), family_summary(f, &rs));
        }
    }
    let abrupt: Vec<&CaseRecord> = records
        .iter()
        .filter(|r| r.case.family == Some(Family::Abrupt))
        .collect();
    let mut tracking = BTreeMap::new();
    let lost = |v: &[f64]| {
        v.iter()
            .filter(|x| x.is_nan() || **x > LOST_TRACKING_RAD)
            .count()
    };
    let none: Vec<f64> = abrupt.iter().map(|r| r.rms_none).collect();
    let none_peak: Vec<f64> = abrupt.iter().map(|r| r.peak_none).collect();
    let held = |r: &&&CaseRecord| r.rms_none <= LOST_TRACKING_RAD;
    let held_none = abrupt.iter().filter(held).count();
    let none_sat: Vec<f64> = abrupt.iter().map(|r| r.saturated_none).collect();
    let none_sat_held: Vec<f64> = abrupt
        .iter()
        .filter(held)
        .map(|r| r.saturated_none)
        .collect();
    tracking.insert(
        FtcRule::None.name(),
        RuleV2 {
            cases: none.len(),
            rms_mean: mean(&none),
            rms: Spread::of(&none),
            lost_tracking: lost(&none),
            beats_none: 0,
            rms_ratio_mean: 1.0,
            peak_mean: mean(&none_peak),
            peak_ratio_mean: 1.0,
            rms_ratio_mean_held: 1.0,
            peak_ratio_mean_held: 1.0,
            held_cases: held_none,
            lost_of_held: 0,
            saturated_mean: mean(&none_sat),
            saturated_mean_held: mean(&none_sat_held),
        },
    );
    for r in rules {
        // (rms, rms none, peak, peak none, saturated)
        let v: Vec<[f64; 5]> = abrupt
            .iter()
            .filter_map(|c| {
                let rms = c.rms_ftc.get(name).and_then(|m| m.get(r.name()))?;
                let peak = c.peak_ftc.get(name).and_then(|m| m.get(r.name()))?;
                let sat = c
                    .saturated_ftc
                    .get(name)
                    .and_then(|m| m.get(r.name()))
                    .copied()
                    .unwrap_or(f64::NAN);
                Some([*rms, c.rms_none, *peak, c.peak_none, sat])
            })
            .collect();
        let is_held = |x: &&[f64; 5]| x[1] <= LOST_TRACKING_RAD;
        let is_lost = |rms: f64| rms.is_nan() || rms > LOST_TRACKING_RAD;
        let rms: Vec<f64> = v.iter().map(|x| x[0]).collect();
        let peaks: Vec<f64> = v.iter().map(|x| x[2]).collect();
        let ratio = |a: usize, b: usize, held: bool| {
            mean(
                &v.iter()
                    .filter(|x| !held || x[1] <= LOST_TRACKING_RAD)
                    .map(|x| x[a] / x[b])
                    .collect::<Vec<_>>(),
            )
        };
        tracking.insert(
            r.name(),
            RuleV2 {
                cases: v.len(),
                rms_mean: mean(&rms),
                rms: Spread::of(&rms),
                lost_tracking: lost(&rms),
                beats_none: v.iter().filter(|x| x[0] < x[1]).count(),
                rms_ratio_mean: ratio(0, 1, false),
                peak_mean: mean(&peaks),
                peak_ratio_mean: ratio(2, 3, false),
                rms_ratio_mean_held: ratio(0, 1, true),
                peak_ratio_mean_held: ratio(2, 3, true),
                held_cases: v.iter().filter(is_held).count(),
                lost_of_held: v.iter().filter(is_held).filter(|x| is_lost(x[0])).count(),
                saturated_mean: mean(&v.iter().map(|x| x[4]).collect::<Vec<_>>()),
                saturated_mean_held: mean(
                    &v.iter().filter(is_held).map(|x| x[4]).collect::<Vec<_>>(),
                ),
            },
        );
    }
    let abrupt_summary = families.get(Family::Abrupt.name());
    MethodV2 {
        method: name,
        far_per_hour: far.per_hour,
        far_per_hour_upper95: far.per_hour_upper95,
        false_alarms: alarms,
        healthy_hours: hours,
        healthy_runs_with_alarm: healthy.iter().filter(|o| o.false_alarms > 0).count() as u64,
        first_false_alarm_t_s: Spread::of(
            &records
                .iter()
                .filter(|r| r.case.family.is_none())
                .filter_map(|r| r.traces[name].alarm_rises.first())
                .map(|&k| k as f64 * DT)
                .collect::<Vec<_>>(),
        ),
        min_detectable_alpha: min_detectable_alpha(&curve, Family::Abrupt),
        detection_curve: curve,
        detection_delay_s: abrupt_summary.map_or(Spread::of(&[]), |s| s.detection_delay_s),
        isolation_delay_s: abrupt_summary.map_or(Spread::of(&[]), |s| s.isolation_delay_s),
        families,
        tracking_rms_after_fault_rad: tracking,
        invalid_ticks: records.iter().map(|r| r.traces[name].invalid_ticks).sum(),
    }
}
