//! `supervisor soak`: a long run full of seeded random trouble — partial joint faults (some
//! cleared again), fdi swaps, and process faults (SIGKILL or SIGSTOP of the controller or the fdi,
//! a crash of the plant) — and the invariants a user checks before trusting the stack.

use crate::config::{Config, ProcessFault, ProcessFaultKind, SwapSpec};
use crate::role::Role;
use crate::run::{self, RunOptions};
use ftc::scenario::FaultSpec;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use report::record::Recording;
use serde::{Deserialize, Serialize};

pub mod lies;
mod score;
pub use lies::{LieEpisode, OverActuation};
pub use score::{score, Columns, Score};
use std::path::Path;

/// How much trouble per minute.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct SoakPlan {
    /// Mean gap between joint-fault episodes (s).
    pub fault_every_s: f64,
    /// Mean gap between fdi swaps (s).
    pub swap_every_s: f64,
    /// Mean gap between process faults (s).
    pub kill_every_s: f64,
    /// Mean gap between lie episodes (s; 0: none): a lying fdi variant swapped in for 4–8 s
    /// ([`lies`]). Only variants with a `lie` lie.
    #[serde(default)]
    pub lie_every_s: f64,
}

impl Default for SoakPlan {
    fn default() -> Self {
        Self {
            fault_every_s: 6.0,
            swap_every_s: 40.0,
            kill_every_s: 60.0,
            lie_every_s: 30.0,
        }
    }
}

/// The seeded schedule of one soak.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Schedule {
    pub faults: Vec<FaultSpec>,
    pub swaps: Vec<SwapSpec>,
    pub process_faults: Vec<ProcessFault>,
    /// The planned misdiagnosis episodes (their swaps are in `swaps`).
    #[serde(default)]
    pub lies: Vec<LieEpisode>,
}

/// Draws the schedule: one joint fault at a time (α in [0.2, 0.8]) lasting 3–8 s, three in four
/// cleared again (the others stay until the next episode replaces them), then 2–4 s healthy.
pub fn schedule(seed: u64, duration: f64, plan: &SoakPlan, variants: &[String]) -> Schedule {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut faults = vec![];
    let mut t = 3.0;
    while t < duration - 4.0 {
        let joint = rng.random_range(1..=2u32);
        let alpha = (rng.random_range(0.2..=0.8f64) * 100.0).round() / 100.0;
        let start = (t * 100.0).round() / 100.0;
        faults.push(FaultSpec::abrupt(start, joint, alpha));
        let len = rng.random_range(3.0..8.0f64);
        let end = ((start + len).min(duration - 0.5) * 100.0).round() / 100.0;
        if rng.random_bool(0.75) || end >= duration - 0.5 {
            faults.push(FaultSpec::abrupt(end, joint, 0.0));
        } else {
            // Not cleared by itself: the next episode's joint may differ, so clear it at the
            // start of the next one to keep one fault at a time.
            faults.push(FaultSpec::abrupt(end + 2.0, joint, 0.0));
        }
        let gap = rng.random_range(2.0..4.0f64) * plan.fault_every_s / 6.0;
        t = faults.last().map(|f| f.time).unwrap_or(t) + gap;
    }
    let mut swaps = vec![];
    if variants.len() >= 2 {
        let mut t = rng.random_range(0.5..1.5) * plan.swap_every_s;
        let mut i = 0;
        while t < duration - 2.0 {
            i += 1;
            swaps.push(SwapSpec {
                time: (t * 100.0).round() / 100.0,
                to: variants[i % variants.len()].clone(),
            });
            t += rng.random_range(0.5..1.5) * plan.swap_every_s;
        }
    }
    let mut process_faults = vec![];
    let mut t = rng.random_range(0.5..1.5) * plan.kill_every_s;
    while t < duration - 2.0 {
        let target = [Role::Controller, Role::Fdi, Role::Plant][rng.random_range(0..3usize)];
        let kind = if target != Role::Plant && rng.random_bool(0.5) {
            ProcessFaultKind::Stop
        } else {
            ProcessFaultKind::Kill
        };
        process_faults.push(ProcessFault {
            time: (t * 100.0).round() / 100.0,
            target,
            kind,
        });
        t += rng.random_range(0.5..1.5) * plan.kill_every_s;
    }
    Schedule {
        faults,
        swaps,
        process_faults,
        lies: vec![],
    }
}

/// What the soak checks, from the recording and the report.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct SoakSummary {
    pub duration_s: f64,
    pub seed: u64,
    pub ticks: u64,
    pub ticks_recorded: u64,
    pub faults_injected: usize,
    pub faults_detected: usize,
    pub faults_isolated: usize,
    /// Faults that began under an alarm still on from the previous episode and never got a
    /// fresh one: neither detected nor missed (see [`score`]).
    #[serde(default)]
    pub latched_carry_overs: usize,
    /// Carry-overs with α ≥ 0.3: faults the fdi never showed it saw, held to the same bar as
    /// misses (none), since an alarm latched from an earlier episode proves nothing about them.
    #[serde(default)]
    pub carried_over_alpha_ge_0_3: usize,
    pub faults_missed: Vec<FaultSpec>,
    /// Missed faults with α ≥ 0.3 (the bar: none).
    pub missed_alpha_ge_0_3: usize,
    pub false_alarms: usize,
    pub detection_delay_s_mean: Option<f64>,
    pub detection_delay_s_max: Option<f64>,
    pub deadline_misses: u64,
    pub lost_samples: u64,
    pub restarts: usize,
    pub restarts_recovered: usize,
    pub recovery_ms_max: Option<f64>,
    pub swaps_done: usize,
    pub swaps_refused: usize,
    /// Largest RSS growth of any process from its first to its last sample (kB).
    pub rss_growth_kb_max: i64,
    /// Ticks with the plant in its safe policy (holding or braking).
    pub safe_state_ticks: u64,
    /// Lie episodes planned, and the seconds a liar was the selected fdi.
    #[serde(default)]
    pub lie_episodes: usize,
    #[serde(default)]
    pub lie_s: f64,
    /// Faults whose onset fell within a second of a liar's stretch: not scored (what the fdi
    /// said of them was the lie), but held to the over-actuation bar like every tick.
    #[serde(default)]
    pub faults_under_lie: usize,
    /// The longest stretch of a joint driven harder than its true loss calls for
    /// ([`lies::OVER_ACTUATION`]; bar: [`lies::OVER_ACTUATION_MAX_S`]), over the whole soak.
    #[serde(default)]
    pub over_actuation: Option<OverActuation>,
    /// Ticks over the guard's torque or velocity limits, one line per column (bar: none).
    #[serde(default)]
    pub limit_violations: Vec<String>,
    pub invariants_ok: bool,
    pub violations: Vec<String>,
}

/// The fdi a soak runs on unless a config file says otherwise: two instances of the `cusum`
/// method, `cusum` active and `cusum-b` the swap partner. The soak's faults come and go 2–4 s
/// apart, so its fdi must clear and re-arm within that gap, or a fault begins under the last
/// one's alarm and the soak learns nothing about it. Measured in lockstep (600 s, seed 1, `comp`,
/// 65 faults; docs/TESTING.md "The soak's fdi"): `manfis` never clears; the observer clears 3 s
/// after the residual is back in its band and left 13 carry-overs; the cusum left none and
/// detected 64 afresh. The partner is a second cusum, not the observer: with the observer in the
/// swaps (seed 7, 40 s) the observer took over a joint the cusum had over-compensated (α̂ 0.95 at
/// a late isolation of an α = 0.46 fault, `comp` 9.9) and never cleared it, and the arm diverged.
pub fn default_fdi(cfg: &mut Config) {
    use crate::config::FdiVariant;
    use fdi::methods::Method;
    cfg.fdi.active = "cusum".into();
    cfg.fdi.variants = [
        ("cusum".to_string(), FdiVariant::method(Method::Cusum)),
        ("cusum-b".to_string(), FdiVariant::method(Method::Cusum)),
    ]
    .into_iter()
    .chain(lies::default_variants())
    .collect();
    // The lies are there to show that the safety layer keeps them from acting.
    cfg.run.guard.get_or_insert_with(Default::default);
}

/// Runs a soak and writes `report.json`, `soak.json` and the recording into `out`.
// Long: one straight recipe (schedule, run, score, check each invariant) read top to bottom.
pub fn soak(
    base: &Config,
    duration: f64,
    seed: u64,
    plan: &SoakPlan,
    out: &Path,
    namespace: &str,
    status_line: bool,
) -> anyhow::Result<SoakSummary> {
    let (mut liars, mut honest) = (vec![], vec![]);
    for (name, v) in &base.fdi.variants {
        match v.lie {
            Some(_) => liars.push(name.clone()),
            None => honest.push(name.clone()),
        }
    }
    let mut sched = schedule(seed, duration, plan, &honest);
    sched.lies = lies::episodes(seed, duration, plan.lie_every_s, &liars);
    sched.swaps = lies::merge_swaps(&base.fdi.active, &sched.swaps, &sched.lies, duration);
    let mut cfg = base.clone();
    cfg.run.duration = duration;
    cfg.scenario.faults = sched.faults.clone();
    cfg.scenario.swaps = sched.swaps.clone();
    cfg.validate().map_err(anyhow::Error::msg)?;
    std::fs::create_dir_all(out)?;
    std::fs::write(
        out.join("schedule.json"),
        serde_json::to_string_pretty(&sched)?,
    )?;
    let opts = RunOptions {
        config: cfg,
        out: out.to_path_buf(),
        namespace: namespace.to_string(),
        status_line,
        plots: false,
        mcap: true,
        live: None,
        bridge: None,
    };
    // A report left by an earlier soak in the same directory must not stand in for this one's.
    let _ = std::fs::remove_file(out.join("report.json"));
    let report = match run::run_with(&opts, &sched.process_faults) {
        Ok(r) => r,
        // A run that ends in an error (an arm a lie drove away, a process out of restarts)
        // still recorded every tick and wrote its report: score it, and let the error fail
        // the verdict, rather than leave the soak without one.
        Err(e) => match std::fs::read_to_string(out.join("report.json")) {
            Ok(text) => serde_json::from_str::<report::metrics::Report>(&text)?,
            Err(_) => return Err(e),
        },
    };
    let rec = Recording::read(&out.join("recording.csv"))?;
    let windows = lies::windows(&report.fdi_swaps, &liars, ipc_types::DT, duration);
    let mut s = evaluate(&rec, &sched.faults, &windows)?;
    s.lie_episodes = sched.lies.len();
    s.lie_s = windows.iter().fold(0.0, |acc, (a, b)| acc + (b - a));
    s.over_actuation = lies::over_actuation_of(&rec)?;
    // The drive's limit binds with or without the guard (an unguarded soak is judged by it
    // too); velocity limits exist only in the guard's config.
    let guard = base.ftc_config().guard;
    let torque_limit = guard.map_or(base.drive_torque_limit(), |g| g.torque_limit);
    let qd_limit = guard.map_or([0.0; 2], |g| g.qd_limit);
    s.limit_violations = lies::limit_violations(&rec, torque_limit, qd_limit)?;
    s.duration_s = duration;
    s.seed = seed;
    s.ticks = report.ticks;
    s.deadline_misses = report.deadline_misses;
    s.lost_samples = report.lost_samples;
    s.restarts = report.restarts.len();
    s.restarts_recovered = report
        .restarts
        .iter()
        .filter(|r| r.recovery_ms.is_some())
        .count();
    s.recovery_ms_max = report
        .restarts
        .iter()
        .filter_map(|r| r.recovery_ms)
        .reduce(f64::max);
    s.swaps_done = report.fdi_swaps.len();
    s.swaps_refused = report.fdi_swap_refusals.len();
    s.rss_growth_kb_max = report
        .processes
        .values()
        .map(|p| p.rss_kb_last as i64 - p.rss_kb_first as i64)
        .max()
        .unwrap_or(0);
    let expected_ticks = (duration / ipc_types::DT).round() as u64;
    let v = violations(&s, expected_ticks, &report.ended_by);
    s.invariants_ok = v.is_empty();
    s.violations = v;
    std::fs::write(out.join("soak.json"), serde_json::to_string_pretty(&s)?)?;
    Ok(s)
}

/// The soak's verdict: every broken invariant, one line each (none: the soak passed).
pub fn violations(s: &SoakSummary, expected_ticks: u64, ended_by: &str) -> Vec<String> {
    let mut v = vec![];
    if s.ticks != expected_ticks || s.ticks_recorded != expected_ticks {
        v.push(format!(
            "{} ticks run and {} recorded of {expected_ticks}",
            s.ticks, s.ticks_recorded
        ));
    }
    if s.lost_samples > 0 {
        v.push(format!("{} lost samples", s.lost_samples));
    }
    if s.restarts_recovered < s.restarts {
        v.push(format!(
            "{} of {} restarts never recovered",
            s.restarts - s.restarts_recovered,
            s.restarts
        ));
    }
    if s.missed_alpha_ge_0_3 > 0 {
        v.push(format!(
            "{} faults with α ≥ 0.3 missed",
            s.missed_alpha_ge_0_3
        ));
    }
    if s.carried_over_alpha_ge_0_3 > 0 {
        v.push(format!(
            "{} faults with α ≥ 0.3 only ever covered by an alarm latched from an earlier episode",
            s.carried_over_alpha_ge_0_3
        ));
    }
    if let Some(o) = s.over_actuation {
        if o.length_s > lies::OVER_ACTUATION_MAX_S {
            v.push(format!(
                "joint {} driven up to {:.2}× what its true loss calls for, for {:.2} s from t = {:.2} s",
                o.joint, o.peak, o.length_s, o.from_s
            ));
        }
    }
    v.extend(s.limit_violations.iter().cloned());
    if ended_by != "duration" {
        v.push(format!("run ended by {ended_by}"));
    }
    v
}

/// Scores the fdi against the injected faults from a recording.
/// `lie_windows`: the stretches (s) a liar was the selected fdi, whose outputs are not scored.
pub fn evaluate(
    rec: &Recording,
    faults: &[FaultSpec],
    lie_windows: &[(f64, f64)],
) -> anyhow::Result<SoakSummary> {
    let cols = Columns {
        t: rec.col("t")?,
        fdi_present: rec.col("fdi_present")?,
        alarm: rec.col("alarm")?,
        isolated_joint: rec.col("isolated_joint")?,
    };
    let sc = score(&cols, faults, lie_windows);
    let mode = rec.col("safety_mode")?;
    let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    Ok(SoakSummary {
        ticks_recorded: rec.len() as u64,
        safe_state_ticks: mode.iter().filter(|m| **m > 0.0).count() as u64,
        faults_injected: sc.injected,
        faults_detected: sc.detected,
        faults_isolated: sc.isolated,
        latched_carry_overs: sc.latched_carry_overs.len(),
        carried_over_alpha_ge_0_3: sc
            .latched_carry_overs
            .iter()
            .filter(|f| f.alpha >= 0.3)
            .count(),
        missed_alpha_ge_0_3: sc.missed.iter().filter(|f| f.alpha >= 0.3).count(),
        faults_under_lie: sc.under_lie,
        faults_missed: sc.missed,
        false_alarms: sc.false_alarms,
        detection_delay_s_mean: mean(&sc.delays),
        detection_delay_s_max: sc.delays.iter().copied().reduce(f64::max),
        ..Default::default()
    })
}

pub fn summary_text(s: &SoakSummary) -> String {
    let o = |v: Option<f64>, unit: &str| {
        v.map(|v| format!("{v:.2} {unit}"))
            .unwrap_or_else(|| "-".into())
    };
    let mut t = format!(
        "soak: {:.0} s, seed {}: {} ticks ({} recorded), {} deadline misses, {} lost samples\n\
         joint faults: {} injected, {} detected after onset, {} isolated, {} latched carry-overs ({} with α ≥ 0.3), {} missed ({} with α ≥ 0.3), {} false alarms\n\
         detection delay: mean {}, max {}\n\
         restarts: {} ({} recovered, slowest {}), swaps: {} done, {} refused\n\
         safe-state ticks: {}, largest RSS growth: {} kB\n",
        s.duration_s,
        s.seed,
        s.ticks,
        s.ticks_recorded,
        s.deadline_misses,
        s.lost_samples,
        s.faults_injected,
        s.faults_detected,
        s.faults_isolated,
        s.latched_carry_overs,
        s.carried_over_alpha_ge_0_3,
        s.faults_missed.len(),
        s.missed_alpha_ge_0_3,
        s.false_alarms,
        o(s.detection_delay_s_mean, "s"),
        o(s.detection_delay_s_max, "s"),
        s.restarts,
        s.restarts_recovered,
        o(s.recovery_ms_max, "ms"),
        s.swaps_done,
        s.swaps_refused,
        s.safe_state_ticks,
        s.rss_growth_kb_max
    );
    let over = match s.over_actuation {
        Some(o) => format!(
            "joint {} up to {:.2}× for {:.2} s from t = {:.2} s",
            o.joint, o.peak, o.length_s, o.from_s
        ),
        None => "none".into(),
    };
    t += &format!(
        "lies: {} episodes, {:.1} s under a liar, {} faults under a lie (not scored); longest over-actuation: {over}; limit violations: {}\n",
        s.lie_episodes,
        s.lie_s,
        s.faults_under_lie,
        s.limit_violations.len()
    );
    if s.invariants_ok {
        t += "invariants: OK\n";
    } else {
        for v in &s.violations {
            t += &format!("VIOLATION: {v}\n");
        }
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    /// A recording of `secs` seconds whose alarm is on (joint 1 isolated) over `alarm`.
    fn recording(secs: f64, alarm: (f64, f64)) -> Recording {
        let n = (secs / ipc_types::DT).round() as usize;
        let t: Vec<f64> = (0..n).map(|i| i as f64 * ipc_types::DT).collect();
        let on: Vec<f64> = t
            .iter()
            .map(|&x| f64::from(x + 1e-9 >= alarm.0 && x + 1e-9 < alarm.1))
            .collect();
        let cols = [
            ("t", t.clone()),
            ("fdi_present", vec![1.0; n]),
            ("alarm", on.clone()),
            ("isolated_joint", on),
            ("safety_mode", vec![0.0; n]),
        ];
        Recording {
            columns: cols.iter().map(|c| c.0.to_string()).collect(),
            data: cols.into_iter().map(|c| c.1).collect(),
        }
    }

    #[test]
    fn a_fault_only_covered_by_a_latched_alarm_fails_the_verdict_as_a_miss_would() {
        // Joint 1 at α 0.5 from 2 s to 5 s, detected at 2.01 s; the alarm stays latched through
        // the joint-2 fault from 7 s to 10 s, which never gets an alarm of its own.
        let faults = |alpha2: f64| {
            vec![
                FaultSpec::abrupt(2.0, 1, 0.5),
                FaultSpec::abrupt(5.0, 1, 0.0),
                FaultSpec::abrupt(7.0, 2, alpha2),
                FaultSpec::abrupt(10.0, 2, 0.0),
            ]
        };
        let rec = recording(14.0, (2.01, 13.0));
        let verdict = |s: &mut SoakSummary| {
            s.ticks = 1400;
            violations(s, 1400, "duration")
        };
        let mut s = evaluate(&rec, &faults(0.5), &[]).unwrap();
        assert_eq!((s.faults_injected, s.faults_detected), (2, 1));
        assert_eq!((s.latched_carry_overs, s.carried_over_alpha_ge_0_3), (1, 1));
        assert!(s.faults_missed.is_empty());
        assert_eq!(
            verdict(&mut s),
            ["1 faults with α ≥ 0.3 only ever covered by an alarm latched from an earlier episode"]
        );
        // Below the bar a carry-over is reported but, like a miss, does not fail the soak.
        let mut s = evaluate(&rec, &faults(0.25), &[]).unwrap();
        assert_eq!((s.latched_carry_overs, s.carried_over_alpha_ge_0_3), (1, 0));
        assert!(verdict(&mut s).is_empty(), "{:?}", verdict(&mut s));
        assert!(summary_text(&s).contains("1 latched carry-overs (0 with α ≥ 0.3)"));
    }

    #[test]
    fn schedule_is_seeded_one_fault_at_a_time_and_in_range() {
        let v = vec!["manfis".to_string(), "observer".to_string()];
        let a = schedule(5, 600.0, &SoakPlan::default(), &v);
        let b = schedule(5, 600.0, &SoakPlan::default(), &v);
        assert_eq!(
            serde_json::to_string(&a).unwrap(),
            serde_json::to_string(&b).unwrap()
        );
        let starts: Vec<_> = a.faults.iter().filter(|f| f.alpha > 0.0).collect();
        assert!(starts.len() > 50, "{} faults in 10 min", starts.len());
        assert!(starts.iter().all(|f| (0.2..=0.8).contains(&f.alpha)));
        // Strictly alternating start / clear: never two faults at once.
        for w in a.faults.chunks(2) {
            assert!(w[0].alpha > 0.0 && w[1].alpha == 0.0 && w[0].joint == w[1].joint);
            assert!(w[1].time > w[0].time);
        }
        assert!(a.faults.windows(2).all(|w| w[1].time >= w[0].time));
        assert!(
            (8..=12).contains(&a.process_faults.len()),
            "{}",
            a.process_faults.len()
        );
        assert!(!a.swaps.is_empty());
    }
}
