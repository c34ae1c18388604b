//! A method's case results into its summary (detection, isolation, α̂ error, false alarms,
//! tracking per rule), and the estimators' RMSEs on the healthy test runs.

use super::case::CaseResult;
use super::report::{
    EstimatorRmse, FaultSummary, MeanMax, MethodSummary, RuleSummary, ScenarioResult,
};
use super::Method;
use crate::dataset::par_map;
use crate::protocol::{Case, Protocol, FAULT_TIME};
use fdi::manfis::{ManfisDiagnoser, Variant};
use fdi::model_file::ModelFile;
use fdi::observer::Observer;
use fdi::Diagnoser;
use ftc::FtcRule;
use ipc_types::DT;
use sim::{run, TickRecord};
use std::collections::BTreeMap;

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

pub(super) fn summarize(
    method: Method,
    faulty: &[CaseResult],
    healthy: &[CaseResult],
    rules: &BTreeMap<&'static str, Vec<CaseResult>>,
    scenario: Vec<ScenarioResult>,
    faults: &[(u32, f64)],
) -> MethodSummary {
    let iso: Vec<&CaseResult> = faulty.iter().filter(|c| c.isolated()).collect();
    let det: Vec<&CaseResult> = faulty.iter().filter(|c| c.detected()).collect();
    let alpha_err = |c: &CaseResult, at_iso: bool| {
        let (j, a) = c.fault.expect("faulty");
        let est = if at_iso {
            c.diagnosis.alpha_hat_at_isolation
        } else {
            c.diagnosis.alpha_hat_end[j as usize - 1]
        };
        (est - a).abs()
    };
    let mean = |v: Vec<f64>| {
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let fault_tick = (FAULT_TIME / DT).round() as u64;
    let none = &rules["none"];
    let tracking = rules
        .iter()
        .map(|(name, cs)| {
            let rec: Vec<f64> = cs.iter().filter_map(|c| c.tracking.recovery_s).collect();
            let rec_fixed: Vec<f64> = cs
                .iter()
                .filter_map(|c| c.tracking.recovery_fixed_s)
                .collect();
            (
                *name,
                RuleSummary {
                    rms_mean: mean(cs.iter().map(|c| c.tracking.rms).collect()),
                    rms_median: median(cs.iter().map(|c| c.tracking.rms).collect()),
                    peak_mean: mean(cs.iter().map(|c| c.tracking.peak).collect()),
                    recovery_s_mean: mean(rec.clone()),
                    not_recovered: cs.len() - rec.len(),
                    recovery_fixed_s_mean: mean(rec_fixed.clone()),
                    not_recovered_fixed: cs.len() - rec_fixed.len(),
                    beats_none: cs
                        .iter()
                        .zip(none)
                        .filter(|(c, n)| c.tracking.rms < n.tracking.rms)
                        .count(),
                    cases: cs.len(),
                },
            )
        })
        .collect();
    MethodSummary {
        method: method.name(),
        cases: faulty.len(),
        isolation_pct: 100.0 * iso.len() as f64 / faulty.len().max(1) as f64,
        isolated_cases: iso.len(),
        wrong_joint_cases: faulty
            .iter()
            .filter(|c| {
                let j = c.fault.expect("faulty").0 as usize;
                c.diagnosis.on_tick[2 - j].is_some()
            })
            .count(),
        unisolated_cases: det
            .iter()
            .filter(|c| c.diagnosis.on_tick.iter().all(Option::is_none))
            .count(),
        detection_rate: det.len() as f64 / faulty.len().max(1) as f64,
        detected_cases: det.len(),
        detection_delay_s: MeanMax::of(
            det.iter()
                .map(|c| (c.diagnosis.alarm_tick.expect("detected") - fault_tick) as f64 * DT),
        ),
        isolation_delay_s: MeanMax::of(iso.iter().filter_map(|c| {
            c.diagnosis
                .isolation_tick
                .map(|k| (k.saturating_sub(fault_tick)) as f64 * DT)
        })),
        false_alarms: healthy.iter().filter(|c| c.false_alarm()).count(),
        healthy_runs: healthy.len(),
        early_alarms: faulty.iter().filter(|c| c.false_alarm()).count(),
        alpha_abs_err_mean: mean(iso.iter().map(|c| alpha_err(c, false)).collect()),
        alpha_abs_err_at_isolation_mean: mean(iso.iter().map(|c| alpha_err(c, true)).collect()),
        invalid_ticks: faulty
            .iter()
            .chain(healthy)
            .map(|c| c.diagnosis.invalid_ticks)
            .sum(),
        by_fault: faults
            .iter()
            .map(|&(joint, alpha)| {
                let cs: Vec<&CaseResult> = faulty
                    .iter()
                    .filter(|c| c.fault == Some((joint, alpha)))
                    .collect();
                let det: Vec<&&CaseResult> = cs.iter().filter(|c| c.detected()).collect();
                let iso: Vec<&&CaseResult> = cs.iter().filter(|c| c.isolated()).collect();
                FaultSummary {
                    joint,
                    alpha,
                    cases: cs.len(),
                    isolated: iso.len(),
                    detected: det.len(),
                    detection_delay_s_mean: mean(
                        det.iter()
                            .map(|c| {
                                (c.diagnosis.alarm_tick.expect("detected") - fault_tick) as f64 * DT
                            })
                            .collect(),
                    ),
                    alpha_abs_err_mean: mean(iso.iter().map(|c| alpha_err(c, false)).collect()),
                }
            })
            .collect(),
        tracking_rms_after_fault_rad: tracking,
        default_scenario: scenario,
    }
}

/// Estimator RMSEs on the healthy test runs, from 1 s on.
pub(super) fn estimator_rmse(
    protocol: &Protocol,
    model: &ModelFile,
    cases: &[Case],
    threads: usize,
) -> BTreeMap<&'static str, EstimatorRmse> {
    // Per run: sums of squares of [anfis; euler; nominal] × [q1, q2, qd1, qd2] and the count.
    let sums = par_map(
        cases,
        threads,
        |_, case| {
            let cfg = protocol.loop_config(case, FtcRule::None);
            let mut manfis = ManfisDiagnoser::new(&model.manfis, Variant::Best, 0);
            let mut obs = Observer::new(model.observer, 0);
            let mut prev: Option<TickRecord> = None;
            let mut s = [[0.0f64; 4]; 3];
            let mut n = 0u64;
            run(&cfg, None, |r| {
                let pt = prev.map(|p| p.torque).unwrap_or_else(fdi::no_torque);
                let m = manfis.step(&r.state, &pt);
                let o = obs.step(&r.state, &pt);
                if let (Some(p), true) = (&prev, r.state.t + 1e-9 >= 1.0) {
                    let st = &r.state;
                    let ps = &p.state;
                    let euler = [
                        st.q[0] - ps.q[0] - DT * ps.qd[0],
                        st.q[1] - ps.q[1] - DT * ps.qd[1],
                        st.qd[0] - ps.qd[0],
                        st.qd[1] - ps.qd[1],
                    ];
                    let an = [m.r_q[0], m.r_q[1], m.r_qd[0], m.r_qd[1]];
                    let no = [o.r_q[0], o.r_q[1], o.r_qd[0], o.r_qd[1]];
                    for (row, e) in s.iter_mut().zip([an, euler, no]) {
                        for i in 0..4 {
                            row[i] += e[i] * e[i];
                        }
                    }
                    n += 1;
                }
                prev = Some(*r);
            });
            (s, n)
        },
        || {},
    );
    let mut tot = [[0.0f64; 4]; 3];
    let mut n = 0u64;
    for (s, k) in &sums {
        for a in 0..3 {
            for i in 0..4 {
                tot[a][i] += s[a][i];
            }
        }
        n += k;
    }
    let r = |a: usize, i: usize| (tot[a][i] / n.max(1) as f64).sqrt();
    ["q1", "q2", "qd1", "qd2"]
        .iter()
        .enumerate()
        .map(|(i, name)| {
            (
                *name,
                EstimatorRmse {
                    anfis: r(0, i),
                    euler: r(1, i),
                    nominal: r(2, i),
                },
            )
        })
        .collect()
}
