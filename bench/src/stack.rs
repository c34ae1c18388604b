//! The full stack (`supervisor run`): its config, the run, its report.json and recording.csv.

use crate::host::{env_between, round2, snapshot, Env};
use crate::json::{ProcSummary, Stack};
use crate::kid::Kid;
use crate::meter::{Kind, Outlier};
use crate::witness::{start_witness, Span, StackEvent};
use crate::{tag, Ctx, OUTLIER_CAP, OUTLIER_NS};
use anyhow::{bail, Context, Result};
use ipc_types::TICK_NS;
use report::metrics::{Hist, Percentiles};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

fn pct_from(v: &Value) -> Option<Percentiles> {
    serde_json::from_value(v.clone()).ok()
}

/// What the bench reads from a stack run's recording.csv.
pub(crate) struct StackRec {
    forward: Hist,
    back: Hist,
    /// Tick jitter and round trips above 1 ms (the first [`OUTLIER_CAP`]).
    outliers: Vec<Outlier>,
    outliers_total: u64,
    /// Every such outlier and every deadline miss, with its CLOCK_MONOTONIC interval.
    pub(crate) events: Vec<StackEvent>,
    /// The recording's first deadline (ns): `at_s` counts from here.
    pub(crate) start_ns: u64,
}

/// Reads the legs and the outliers of a stack run from its recording.csv. The `deadline_misses`
/// column is the plant's count before the row's tick advanced, so a miss of tick k shows as the
/// increment in the row after it.
fn stack_recording(path: &Path, budget_ns: u64) -> Result<StackRec> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .context("empty recording")?
        .split(',')
        .collect();
    let col = |n: &str| {
        header
            .iter()
            .position(|h| *h == n)
            .with_context(|| format!("recording.csv has no column {n}"))
    };
    let (c_tick, c_dl, c_wake, c_ss, c_ts, c_rtt, c_tp) = (
        col("tick")?,
        col("deadline_ns")?,
        col("wake_ns")?,
        col("state_stamp_ns")?,
        col("torque_stamp_ns")?,
        col("rtt_prev_ns")?,
        col("torque_present")?,
    );
    let c_miss = col("deadline_misses").ok();
    let (mut fwd, mut back) = (Hist::default(), Hist::default());
    let mut outliers = vec![];
    let mut events = vec![];
    let mut total = 0u64;
    let mut prev: Option<(u64, u64, u64, bool)> = None; // tick, state stamp, torque stamp, present
    let mut prev_misses: Option<u64> = None;
    let mut start = None;
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let g = |i: usize| f.get(i).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
        let tick = g(c_tick);
        let (dl, wake, rtt, ss) = (g(c_dl), g(c_wake), g(c_rtt), g(c_ss));
        let start_ns = *start.get_or_insert(dl);
        let at = |ns: u64| ns.saturating_sub(start_ns) as f64 / 1e9;
        let j = wake.saturating_sub(dl);
        if j > OUTLIER_NS {
            total += 1;
            outliers.push(Outlier {
                tick,
                kind: Kind::TickJitter,
                us: j as f64 / 1000.0,
                forward_us: None,
                back_us: None,
                at_s: Some(at(wake)),
                count: None,
                deadline_ns: Some(dl),
                wake_ns: Some(wake),
                runq_us: None,
            });
            events.push(StackEvent {
                kind: Kind::TickJitter,
                tick,
                at_s: at(dl),
                us: j as f64 / 1000.0,
                span: Span { from: dl, to: wake },
                count: 1,
            });
        }
        // rtt_prev of tick k is tick k−1's round trip.
        if let Some((pt, pss, pts, present)) = prev {
            if rtt > 0 && pt + 1 == tick && present && pts >= pss {
                let fw = pts - pss;
                fwd.record_ns(fw);
                back.record_ns(rtt.saturating_sub(fw));
                if rtt > OUTLIER_NS {
                    total += 1;
                    outliers.push(Outlier {
                        tick: pt,
                        kind: Kind::RoundTrip,
                        us: rtt as f64 / 1000.0,
                        forward_us: Some(fw as f64 / 1000.0),
                        back_us: Some(rtt.saturating_sub(fw) as f64 / 1000.0),
                        at_s: Some(at(pss)),
                        count: None,
                        deadline_ns: None,
                        wake_ns: None,
                        runq_us: None,
                    });
                    events.push(StackEvent {
                        kind: Kind::RoundTrip,
                        tick: pt,
                        at_s: at(pss),
                        us: rtt as f64 / 1000.0,
                        span: Span {
                            from: pss,
                            to: pss + rtt,
                        },
                        count: 1,
                    });
                }
            }
        }
        if let Some(c) = c_miss {
            let n = g(c);
            // A smaller count is a restarted plant: a new baseline, no miss.
            if let (Some(pn), Some((pt, pss, _, _))) = (prev_misses, prev) {
                if n > pn {
                    // Consecutive rows: tick pt missed; a gap: one of the ticks up to this one.
                    let to = if pt + 1 == tick {
                        pss + budget_ns
                    } else {
                        ss.max(pss + budget_ns)
                    };
                    events.push(StackEvent {
                        kind: Kind::Miss,
                        tick: pt,
                        at_s: at(pss),
                        us: to.saturating_sub(pss) as f64 / 1000.0,
                        span: Span { from: pss, to },
                        count: n - pn,
                    });
                }
            }
            prev_misses = Some(n);
        }
        prev = Some((tick, ss, g(c_ts), g(c_tp) == 1));
    }
    outliers.truncate(OUTLIER_CAP);
    Ok(StackRec {
        forward: fwd,
        back,
        outliers,
        outliers_total: total,
        events,
        start_ns: start.unwrap_or(0),
    })
}

/// The stack's config for one run: the user's (or none) with, where asked, the controller moved
/// to `controller_core` and the fdi turned off (`[fdi] active = "none"`).
fn stack_config(
    ctx: &Ctx,
    name: &str,
    controller_core: Option<usize>,
    no_fdi: bool,
) -> Result<Option<PathBuf>> {
    let mut sets = vec![];
    if let Some(c) = controller_core {
        sets.push(("pinning", "controller", toml::Value::Integer(c as i64)));
    }
    if no_fdi {
        sets.push(("fdi", "active", toml::Value::String("none".into())));
    }
    config_with(ctx, name, &sets)
}

/// The user's config (or none) with `sets` (table, key, value) applied, written as
/// `raw/NAME.toml`; the user's own file where there is nothing to set.
pub(crate) fn config_with(
    ctx: &Ctx,
    name: &str,
    sets: &[(&str, &str, toml::Value)],
) -> Result<Option<PathBuf>> {
    if sets.is_empty() {
        return Ok(ctx.opts.config.clone());
    }
    let mut t: toml::Table = match &ctx.opts.config {
        Some(p) => std::fs::read_to_string(p)?.parse()?,
        None => toml::Table::new(),
    };
    for (table, key, v) in sets {
        let e = t
            .entry(*table)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(f) = e {
            f.insert((*key).into(), v.clone());
        }
    }
    let p = ctx.raw.join(format!("{name}.toml"));
    std::fs::write(&p, toml::to_string(&t)?)?;
    Ok(Some(p))
}

/// The supervisor binary beside the bench.
pub(crate) fn supervisor_bin(ctx: &Ctx) -> Result<PathBuf> {
    let sup = ctx
        .exe
        .parent()
        .context("bench has no directory")?
        .join("supervisor");
    if !sup.is_file() {
        bail!(
            "the supervisor binary is missing at {} (cargo build --release --workspace --bins)",
            sup.display()
        );
    }
    Ok(sup)
}

pub(crate) fn run_stack(
    ctx: &Ctx,
    rt: bool,
    active_fdi: &str,
    name: &str,
    controller_core: Option<usize>,
    witness: bool,
) -> Result<Stack> {
    let sup = supervisor_bin(ctx)?;
    let dir = ctx.opts.out.join(format!("{name}-{}", tag(rt)));
    let ns = format!("bench-stack-{}", std::process::id());
    let duration = ctx.ticks as f64 * TICK_NS as f64 / 1e9;
    let mut base: Vec<String> = vec![
        "run".into(),
        "--duration".into(),
        format!("{duration}"),
        "--out".into(),
        dir.display().to_string(),
        "--namespace".into(),
        ns,
        "--no-plots".into(),
        "--quiet".into(),
        "--wake".into(),
        ctx.wake.get().as_str().into(),
    ];
    if rt {
        base.push("--rt".into());
    }
    let timeout = Duration::from_secs_f64(duration + 90.0);
    // The witness spans both attempts (a retry without fdi) and is stopped once the stack exits.
    let mut witness = if !witness {
        None
    } else {
        let w = start_witness(ctx, rt, name, 2.0 * (duration + 90.0) + 10.0)?;
        // Let every witness reach its first recorded tick before the stack starts.
        std::thread::sleep(Duration::from_millis(300));
        Some(w)
    };
    let attempt = |config: Option<&Path>, log: &str| -> Result<(Env, Vec<String>)> {
        let mut args = base.clone();
        if let Some(c) = config {
            args.extend(["--config".into(), c.display().to_string()]);
        }
        let _ = std::fs::remove_file(dir.join("report.json"));
        let a0 = snapshot();
        let mut k = Kid::spawn(
            "supervisor run",
            &sup,
            &args,
            &ctx.raw.join(log),
            None,
            false,
        )?;
        k.wait_ok(timeout)?;
        Ok((env_between(&a0, &snapshot()), args))
    };
    let cfg = stack_config(ctx, &format!("{name}-{}", tag(rt)), controller_core, false)?;
    let (env, args, fdi, fallback) =
        match attempt(cfg.as_deref(), &format!("{name}-{}.log", tag(rt))) {
            Ok((env, args)) => (env, args, active_fdi.to_string(), None),
            Err(e) => {
                let msg = format!("{e:#}");
                let fdi_related = active_fdi != "none"
                    && ["fdi", "manfis", "model"]
                        .iter()
                        .any(|w| msg.to_lowercase().contains(w));
                if !fdi_related {
                    return Err(e);
                }
                eprintln!(
                    "bench: the stack with fdi '{active_fdi}' failed; retrying without fdi \
                 ([fdi] active = \"none\")"
                );
                let cfg = stack_config(
                    ctx,
                    &format!("{name}-{}-no-fdi", tag(rt)),
                    controller_core,
                    true,
                )?;
                let (env, args) =
                    attempt(cfg.as_deref(), &format!("{name}-{}-no-fdi.log", tag(rt)))
                        .context("the stack failed without fdi too")?;
                let reason: String = msg.lines().take(6).collect::<Vec<_>>().join(" | ");
                (env, args, "none".to_string(), Some(reason))
            }
        };
    if let Some(w) = witness.as_mut() {
        w.stop();
    }
    let mut st = read_stack(
        ctx,
        &dir,
        format!("{} {}", sup.display(), args.join(" ")),
        fdi,
        fallback,
        env,
    )?;
    if let Some(w) = witness {
        let rec = stack_recording(&dir.join("recording.csv"), ctx.budget_ns)?;
        st.host_witness = Some(w.finish(ctx, &rec));
    }
    Ok(st)
}

/// Reads what a finished `supervisor run --out DIR` left behind: report.json, the processes'
/// logs (refusals) and recording.csv (legs and outliers).
pub(crate) fn read_stack(
    ctx: &Ctx,
    dir: &Path,
    command: String,
    fdi: String,
    fallback: Option<String>,
    env: Env,
) -> Result<Stack> {
    let report_path = dir.join("report.json");
    let text = std::fs::read_to_string(&report_path)
        .with_context(|| format!("cannot read {}", report_path.display()))?;
    let r: Value = serde_json::from_str(&text)
        .with_context(|| format!("{} is not JSON", report_path.display()))?;
    let p = |v: &Value| pct_from(v).unwrap_or_default();
    let mut processes = BTreeMap::new();
    if let Some(ps) = r["processes"].as_object() {
        for (name, v) in ps {
            let samples: Vec<(f64, f64, u64)> =
                serde_json::from_value(v["samples"].clone()).unwrap_or_default();
            let last = v["rss_kb_last"].as_u64().unwrap_or(0);
            let base_rss = samples
                .iter()
                .find(|s| s.0 >= 5.0)
                .map(|s| s.2)
                .unwrap_or(v["rss_kb_first"].as_u64().unwrap_or(0));
            processes.insert(
                name.clone(),
                ProcSummary {
                    cpu_pct: round2(v["cpu_pct"].as_f64().unwrap_or(f64::NAN)),
                    rss_kb_first: v["rss_kb_first"].as_u64().unwrap_or(0),
                    rss_kb_last: last,
                    rss_kb_max: v["rss_kb_max"].as_u64().unwrap_or(0),
                    rss_growth_kb: last as i64 - base_rss as i64,
                    compute_us: pct_from(&v["compute_us"]).filter(|c| c.count > 0),
                },
            );
        }
    }
    let mut refusals = vec![];
    if let Ok(rd) = std::fs::read_dir(dir.join("logs")) {
        let mut files: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
        files.sort();
        for f in files {
            for l in std::fs::read_to_string(&f).unwrap_or_default().lines() {
                if l.contains("warning") || l.contains("refused") {
                    refusals.push(l.trim().to_string());
                }
            }
        }
    }
    let rec = stack_recording(&dir.join("recording.csv"), ctx.budget_ns)?;
    let s2f = p(&r["latency_us"]["state_to_fdi"]);
    Ok(Stack {
        command,
        fdi,
        fdi_fallback_reason: fallback,
        state_to_torque_us: p(&r["latency_us"]["state_to_torque"]),
        tick_jitter_us: p(&r["tick_jitter_us"]),
        forward_us: rec.forward.percentiles(),
        back_us: rec.back.percentiles(),
        state_to_fdi_us: (s2f.count > 0).then_some(s2f),
        ticks: r["ticks"].as_u64().unwrap_or(0),
        deadline_misses: r["deadline_misses"].as_u64().unwrap_or(0),
        lost_samples: r["lost_samples"].as_u64().unwrap_or(0),
        rt_refusals: refusals,
        processes,
        outliers: rec.outliers,
        outliers_total: rec.outliers_total,
        report: report_path,
        env,
        host_witness: None,
        witnessed_run: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::BUDGET_NS;

    fn span(from: u64, to: u64) -> Span {
        Span { from, to }
    }

    #[test]
    fn recording_gives_intervals_of_outliers_and_misses() {
        let dir = std::env::temp_dir().join(format!("bench-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("recording.csv");
        // tick, deadline, wake, state stamp, torque stamp, rtt_prev, misses, torque_present
        let rows = [
            (0, 1_000_000, 1_010_000, 1_020_000, 1_030_000, 0, 0, 1),
            (
                1, 11_000_000, 13_000_000, 13_010_000, 13_020_000, 10_000, 0, 1,
            ), // late wake
            (2, 21_000_000, 21_010_000, 21_020_000, 0, 2_000_000, 0, 0), // tick 1's rtt 2 ms
            (3, 31_000_000, 31_010_000, 31_020_000, 31_030_000, 0, 1, 1), // tick 2 missed
        ];
        let mut text = "tick,deadline_ns,wake_ns,state_stamp_ns,torque_stamp_ns,rtt_prev_ns,\
                        deadline_misses,torque_present\n"
            .to_string();
        for r in rows {
            text += &format!(
                "{},{},{},{},{},{},{},{}\n",
                r.0, r.1, r.2, r.3, r.4, r.5, r.6, r.7
            );
        }
        std::fs::write(&p, text).unwrap();
        let rec = stack_recording(&p, BUDGET_NS).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(rec.start_ns, 1_000_000);
        assert_eq!(rec.outliers_total, 2);
        let got: Vec<(Kind, u64, Span)> = rec
            .events
            .iter()
            .map(|e| (e.kind, e.tick, e.span))
            .collect();
        assert_eq!(
            got,
            vec![
                (Kind::TickJitter, 1, span(11_000_000, 13_000_000)),
                (Kind::RoundTrip, 1, span(13_010_000, 15_010_000)),
                (Kind::Miss, 2, span(21_020_000, 26_020_000)),
            ]
        );
    }
}
