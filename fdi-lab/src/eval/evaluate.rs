//! The whole evaluation: every case of every method under every rule, in parallel, merged in
//! order.

use super::case::{run_case, run_config, CaseResult};
use super::report::{EvalReport, ScenarioResult};
use super::summarize::{estimator_rmse, summarize};
use super::{EvalConfig, Method};
use crate::dataset::par_map;
use crate::protocol::{Case, Protocol};
use fdi::model_file::ModelFile;
use ftc::FtcRule;
use ipc_types::DT;
use sim::LoopConfig;
use std::collections::BTreeMap;

/// Runs the whole evaluation.
pub fn evaluate(cfg: &EvalConfig, model: &ModelFile, model_name: &str) -> EvalReport {
    let start = std::time::Instant::now();
    let mut protocol = Protocol::with_min_amplitude(cfg.seed, &cfg.alphas, cfg.min_amplitude);
    protocol.gains = cfg.gains;
    let faulty = protocol.faulty_cases(cfg.test.clone());
    let healthy = protocol.healthy_cases(cfg.test.clone());
    let mut rules = vec![FtcRule::None];
    rules.extend(cfg.rules.iter().copied().filter(|r| *r != FtcRule::None));

    // Every (method, rule, case) run is one job; the healthy runs only without FTC.
    #[derive(Clone, Copy)]
    enum Job {
        Case(Method, FtcRule, Case),
        Scenario(Method, FtcRule),
    }
    let mut jobs = Vec::new();
    for &m in &cfg.methods {
        for &r in &rules {
            for c in &faulty {
                jobs.push(Job::Case(m, r, *c));
            }
            if r == FtcRule::None {
                for c in &healthy {
                    jobs.push(Job::Case(m, r, *c));
                }
            }
            jobs.push(Job::Scenario(m, r));
        }
    }
    let bars = crate::training::Bars::new(cfg.progress);
    let pb = bars.bar(jobs.len() as u64, "closed-loop runs");
    let results = par_map(
        &jobs,
        cfg.threads,
        |_, job| match *job {
            Job::Case(m, r, c) => run_case(&protocol, model, m, &c, r),
            Job::Scenario(m, r) => {
                let mut lc = LoopConfig::paper(1, r);
                lc.gains = cfg.gains;
                lc.ftc = ftc::FtcConfig::new(r, cfg.gains);
                let fault = lc.scenario.faults.first().map(|f| (f.joint, f.alpha));
                run_config(&lc, model, m, usize::MAX, fault, r)
            }
        },
        || pb.inc(1),
    );
    pb.finish();
    let pb = bars.bar(healthy.len() as u64, "estimator RMSE");
    let est = estimator_rmse(&protocol, model, &healthy, cfg.threads);
    pb.finish();

    let mut methods = Vec::new();
    for &m in &cfg.methods {
        let mut faulty_none = Vec::new();
        let mut healthy_none = Vec::new();
        let mut by_rule: BTreeMap<&'static str, Vec<CaseResult>> = BTreeMap::new();
        let mut scenario = Vec::new();
        for (job, res) in jobs.iter().zip(&results) {
            match *job {
                Job::Case(jm, r, c) if jm == m => {
                    if c.fault.is_none() {
                        healthy_none.push(*res);
                        continue;
                    }
                    if r == FtcRule::None {
                        faulty_none.push(*res);
                    }
                    by_rule.entry(r.name()).or_default().push(*res);
                }
                Job::Scenario(jm, r) if jm == m => {
                    let d = &res.diagnosis;
                    let t = |k: Option<u64>| k.map(|k| k as f64 * DT);
                    scenario.push(ScenarioResult {
                        rule: r.name(),
                        detection_t_s: t(d.alarm_tick),
                        isolated_joint: d.isolated_joint_end,
                        isolation_t_s: t(d.isolation_tick),
                        alpha_hat_at_isolation: d.alpha_hat_at_isolation,
                        alpha_hat_end: if d.isolated_joint_end > 0 {
                            d.alpha_hat_end[d.isolated_joint_end as usize - 1]
                        } else {
                            0.0
                        },
                        rms_after_fault_rad: res.tracking.rms,
                        peak_after_fault_rad: res.tracking.peak,
                        recovery_s: res.tracking.recovery_s,
                    });
                }
                _ => {}
            }
        }
        methods.push(summarize(
            m,
            &faulty_none,
            &healthy_none,
            &by_rule,
            scenario,
            &protocol.faults(),
        ));
    }
    let healthy_rms = {
        let h: Vec<f64> = jobs
            .iter()
            .zip(&results)
            .filter_map(|(j, r)| match j {
                Job::Case(m, FtcRule::None, c) if c.fault.is_none() && *m == cfg.methods[0] => {
                    Some(r.tracking.rms)
                }
                _ => None,
            })
            .collect();
        h.iter().sum::<f64>() / h.len().max(1) as f64
    };
    let first = &methods[0];
    EvalReport {
        seed: cfg.seed,
        alphas: cfg.alphas.clone(),
        model: model_name.to_string(),
        model_seed: model.meta.seed,
        test_trajectories: format!("{}-{}", cfg.test.start, cfg.test.end - 1),
        min_amplitude: cfg.min_amplitude,
        method: first.method,
        cases: first.cases,
        isolation_pct: first.isolation_pct,
        detection_rate: first.detection_rate,
        detection_delay_s: first.detection_delay_s,
        false_alarms: first.false_alarms,
        alpha_abs_err_mean: first.alpha_abs_err_mean,
        tracking_rms_after_fault_rad: first.tracking_rms_after_fault_rad.clone(),
        estimator_rmse: est,
        healthy_tracking_rms_rad: healthy_rms,
        methods,
        wall_time_s: start.elapsed().as_secs_f64(),
        runs: jobs
            .iter()
            .zip(&results)
            .map(|(j, r)| {
                let m = match j {
                    Job::Case(m, ..) | Job::Scenario(m, _) => m.name(),
                };
                (m, *r)
            })
            .collect(),
    }
}
