//! `bench --scale`: how the cost grows with the work (docs/PERFORMANCE.md, "How the cost
//! grows"). Three sections, each point measured in the same run as its baseline and repeated
//! (`--scale-repeats`, points interleaved within each round, the median of the rounds kept):
//!
//! - **subscribers**: the state→torque round trip and the state's delivery to the last
//!   subscriber with N passive viewers, iceoryx2 against the same fan-out over Unix sockets
//!   (0 viewers is each transport's bare pair);
//! - **payload**: one-way latency and CPU per sample of 64 B … 4 MiB at 100 Hz, iceoryx2
//!   zero-copy against a Unix stream socket, every byte written by the sender and read by the
//!   receiver, beside a plain memcpy of each size (the physical limit);
//! - **stacks**: N complete stacks at once, with deadline misses, tick jitter and CPU per
//!   stack, and the bare pair beside the round trip.
//!
//! The result is the `scale` key of `DIR/bench.json` (the file's other keys, from an earlier
//! plain bench run, are kept), tables on stdout and three PNG plots in DIR.

mod fanout;
pub(crate) mod kids;
mod payload;
mod plot;
mod stacks;
pub(crate) mod stats;

use crate::host::{snapshot, utc_now, Env};
use crate::Ctx;
use anyhow::{bail, Context, Result};
use report::metrics::Percentiles;
use serde::Serialize;
use stats::{fmt_bytes, ratio};
use std::fmt::Write as _;
use std::path::PathBuf;

/// A stacks point is saturated when it misses deadlines or when the stacks' own CPU reaches
/// this share of every core together (%). (Tick jitter is reported, not judged: on a shared VM
/// its tail moves with the host from one 10 s run to the next.)
pub(crate) const SATURATED_CPU_PCT: f64 = 90.0;

/// The sections `--scale-sections` accepts.
pub(crate) const SECTIONS: [&str; 3] = ["subscribers", "payload", "stacks"];

#[derive(Debug, Clone, Serialize)]
pub(crate) struct SubPoint {
    pub(crate) viewers: usize,
    /// "iceoryx2" or "unix_socket".
    pub(crate) transport: String,
    /// Median over the rounds of each percentile (max: the largest, count: the sum).
    pub(crate) round_trip_us: Percentiles,
    /// State publish → the last subscriber's receipt, per tick (0 viewers: the ponger's
    /// answer, i.e. the forward leg).
    pub(crate) delivery_last_us: Percentiles,
    /// The round trip's p99 of each round, for the spread.
    pub(crate) round_trip_p99_runs: Vec<f64>,
    /// Ticks some viewer never received (all rounds).
    pub(crate) lost_deliveries: u64,
    /// Ticks without an answer within the 5 ms budget (all rounds).
    pub(crate) misses: u64,
    /// round trip p99 / this transport's 0-viewer (bare pair) p99.
    pub(crate) p99_vs_bare: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub(crate) struct Subscribers {
    pub(crate) viewers: Vec<usize>,
    pub(crate) points: Vec<SubPoint>,
}

#[derive(Debug, Clone, Serialize)]
pub(crate) struct PayloadPoint {
    pub(crate) bytes: usize,
    pub(crate) transport: String,
    /// The send call → the whole payload in the receiver's hands.
    pub(crate) one_way_us: Percentiles,
    /// The start of the sender's write → the receiver's checksum done.
    pub(crate) end_to_end_us: Percentiles,
    pub(crate) write_us: Percentiles,
    pub(crate) read_us: Percentiles,
    pub(crate) cpu_us_per_sample_sender: f64,
    pub(crate) cpu_us_per_sample_receiver: f64,
    pub(crate) cpu_us_per_sample: f64,
    pub(crate) sent: u64,
    pub(crate) lost: u64,
    pub(crate) corrupt: u64,
    /// One plain memcpy of `bytes` on the sender's core, same run (median of the rounds).
    pub(crate) memcpy_us: f64,
    pub(crate) memcpy_gb_per_s: f64,
    pub(crate) one_way_p50_vs_memcpy: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub(crate) struct Payloads {
    pub(crate) sizes: Vec<usize>,
    /// How the socket side moves a sample.
    pub(crate) socket: String,
    pub(crate) points: Vec<PayloadPoint>,
}

#[derive(Debug, Clone, Serialize)]
pub(crate) struct StackOne {
    pub(crate) report: PathBuf,
    pub(crate) deadline_misses: u64,
    pub(crate) lost_samples: u64,
    pub(crate) ticks: u64,
    pub(crate) tick_jitter_us: Percentiles,
    pub(crate) state_to_torque_us: Percentiles,
    /// The stack's processes together, % of one core.
    pub(crate) cpu_pct: f64,
    /// Warnings about pinning, SCHED_FIFO or mlockall.
    pub(crate) rt_refusals: usize,
}

#[derive(Debug, Clone, Serialize)]
pub(crate) struct StackPoint {
    pub(crate) stacks: usize,
    pub(crate) duration_s: f64,
    pub(crate) deadline_misses: u64,
    pub(crate) lost_samples: u64,
    pub(crate) tick_jitter_p99_us_worst: f64,
    pub(crate) tick_jitter_p999_us_worst: f64,
    pub(crate) tick_jitter_max_us_worst: f64,
    pub(crate) state_to_torque_p99_us_worst: f64,
    pub(crate) state_to_torque_p99_vs_bare: Option<f64>,
    pub(crate) cpu_pct_per_stack: f64,
    /// Non-idle % of each core while the stacks ran (everything on the machine).
    pub(crate) busy_pct: Vec<f64>,
    /// Deadline misses, or the stacks' CPU ≥ 90 % of all cores.
    pub(crate) saturated: bool,
    pub(crate) per_stack: Vec<StackOne>,
    pub(crate) env: Env,
}

#[derive(Debug, Clone, Serialize)]
pub(crate) struct Stacks {
    pub(crate) counts: Vec<usize>,
    pub(crate) bare_pair_round_trip_us: Percentiles,
    /// The first count that saturated the machine (none: not within the counts measured).
    pub(crate) saturated_at: Option<usize>,
    /// An extrapolation, not a measurement: the stacks whose CPU, at the last point's CPU per
    /// stack, would reach 90 % of all cores.
    pub(crate) cpu_limit_stacks: Option<usize>,
    pub(crate) points: Vec<StackPoint>,
}

#[derive(Debug, Clone, Serialize)]
pub(crate) struct Goal {
    pub(crate) goal: String,
    pub(crate) measured: String,
    pub(crate) met: bool,
}

#[derive(Debug, Clone, Serialize)]
pub(crate) struct Scale {
    pub(crate) date_utc: String,
    pub(crate) command: String,
    pub(crate) sched: String,
    /// Seconds per point and round (subscribers, payload).
    pub(crate) duration_s: f64,
    pub(crate) repeats: usize,
    pub(crate) stack_duration_s: f64,
    pub(crate) load_before: [f64; 3],
    pub(crate) load_after: [f64; 3],
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) subscribers: Option<Subscribers>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) payload: Option<Payloads>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) stacks: Option<Stacks>,
    pub(crate) goals: Vec<Goal>,
    pub(crate) plots: Vec<PathBuf>,
}

/// What `--scale` was asked to measure, checked before anything runs.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Plan {
    pub(crate) rt: bool,
    pub(crate) subscribers: Option<Vec<usize>>,
    pub(crate) payload: Option<Vec<usize>>,
    pub(crate) stacks: Option<Vec<usize>>,
}

/// Viewers at most: the state service's subscribers less the ponger's.
pub(crate) const MAX_VIEWERS: usize = ipc_types::services::MAX_SUBSCRIBERS - 1;

pub(crate) fn plan(o: &crate::cli::BenchOpts) -> Result<Plan> {
    for s in &o.scale_sections {
        if !SECTIONS.contains(&s.as_str()) {
            bail!("--scale-sections takes {}, not '{s}'", SECTIONS.join(", "));
        }
    }
    if !(o.scale_duration >= 1.0 && o.scale_duration.is_finite()) {
        bail!(
            "--scale-duration must be at least 1 s (got {})",
            o.scale_duration
        );
    }
    if !(o.scale_stack_duration >= 2.0 && o.scale_stack_duration.is_finite()) {
        bail!(
            "--scale-stack-duration must be at least 2 s (got {})",
            o.scale_stack_duration
        );
    }
    if o.scale_repeats == 0 {
        bail!("--scale-repeats must be at least 1");
    }
    if let Some(&v) = o.scale_viewers.iter().find(|&&v| v > MAX_VIEWERS) {
        bail!("--scale-viewers: {v} viewers, the state service takes at most {MAX_VIEWERS}");
    }
    if let Some(&n) = o.scale_stacks.iter().find(|&&n| n == 0 || n > 32) {
        bail!("--scale-stacks: {n} stacks, use 1 to 32");
    }
    let want = |s: &str| o.scale_sections.iter().any(|x| x == s);
    let nonempty = |v: &Vec<usize>, what: &str| -> Result<Option<Vec<usize>>> {
        if v.is_empty() {
            bail!("--scale-{what} needs at least one value");
        }
        Ok(Some(v.clone()))
    };
    let mut sched = o.sched.iter().map(|s| s.trim());
    let rt = sched.clone().any(|s| s == "rt");
    if let Some(s) = sched.find(|s| *s != "rt" && *s != "default") {
        bail!("--sched takes default and/or rt, not '{s}'");
    }
    Ok(Plan {
        rt,
        subscribers: if want("subscribers") {
            nonempty(&o.scale_viewers, "viewers")?
        } else {
            None
        },
        payload: if want("payload") {
            nonempty(&o.scale_payloads, "payloads")?
        } else {
            None
        },
        stacks: if want("stacks") {
            nonempty(&o.scale_stacks, "stacks")?
        } else {
            None
        },
    })
}

pub(crate) fn say(what: &str) {
    eprintln!("bench: scale: {what} (load {:.2})", snapshot().load[0]);
}

/// The goals, judged from what was measured (a section not run judges nothing).
pub(crate) fn goals(s: &Scale) -> Vec<Goal> {
    let mut g = vec![];
    if let Some(sub) = &s.subscribers {
        let iox = |n: usize| {
            sub.points
                .iter()
                .find(|p| p.viewers == n && p.transport == "iceoryx2")
        };
        let most = sub.viewers.iter().copied().max().unwrap_or(0);
        if let (Some(z), Some(m)) = (iox(0), iox(most)) {
            if most > 0 {
                let r = ratio(m.round_trip_us.p99, z.round_trip_us.p99);
                g.push(Goal {
                    goal: format!("iceoryx2 state→torque p99 with {most} viewers ≤ 1.3 × with 0"),
                    measured: format!(
                        "{:.0} / {:.0} µs = {}",
                        m.round_trip_us.p99,
                        z.round_trip_us.p99,
                        r.map_or("-".into(), |r| format!("{r:.2}"))
                    ),
                    met: r.is_some_and(|r| r <= 1.3),
                });
            }
        }
    }
    if let Some(pl) = &s.payload {
        let at = |b: usize, t: &str| pl.points.iter().find(|p| p.bytes == b && p.transport == t);
        let big = pl.sizes.iter().copied().max().unwrap_or(0);
        if let (Some(i), Some(u)) = (at(big, "iceoryx2"), at(big, "unix_socket")) {
            let r50 = ratio(i.one_way_us.p50, u.one_way_us.p50);
            let r99 = ratio(i.one_way_us.p99, u.one_way_us.p99);
            g.push(Goal {
                goal: format!(
                    "iceoryx2 one-way at {} ≤ 0.2 × Unix socket's (p50 and p99)",
                    fmt_bytes(big)
                ),
                measured: format!(
                    "p50 {:.1} / {:.1} µs = {}, p99 {:.1} / {:.1} µs = {}",
                    i.one_way_us.p50,
                    u.one_way_us.p50,
                    r50.map_or("-".into(), |r| format!("{r:.3}")),
                    i.one_way_us.p99,
                    u.one_way_us.p99,
                    r99.map_or("-".into(), |r| format!("{r:.3}"))
                ),
                met: r50.is_some_and(|r| r <= 0.2) && r99.is_some_and(|r| r <= 0.2),
            });
        }
        let iox: Vec<&PayloadPoint> = pl
            .points
            .iter()
            .filter(|p| p.transport == "iceoryx2")
            .collect();
        if iox.len() >= 2 {
            let p50s: Vec<f64> = iox.iter().map(|p| p.one_way_us.p50).collect();
            let (lo, hi) = p50s
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(l, h), &v| (l.min(v), h.max(v)));
            let r = ratio(hi, lo);
            g.push(Goal {
                goal: format!(
                    "iceoryx2 one-way p50 flat within 2 × from {} to {}",
                    fmt_bytes(pl.sizes.iter().copied().min().unwrap_or(0)),
                    fmt_bytes(big)
                ),
                measured: format!(
                    "{lo:.1} … {hi:.1} µs: {}",
                    r.map_or("-".into(), |r| format!("{r:.2} ×"))
                ),
                met: r.is_some_and(|r| r <= 2.0),
            });
        }
    }
    if let Some(st) = &s.stacks {
        if let Some(p) = st.points.iter().find(|p| p.stacks == 4) {
            g.push(Goal {
                goal: format!(
                    "4 stacks at 100 Hz: 0 deadline misses ({} s, {})",
                    p.duration_s, s.sched
                ),
                measured: format!("{} misses", p.deadline_misses),
                met: p.deadline_misses == 0,
            });
        }
    }
    g
}

pub(crate) fn run_scale(ctx: &Ctx) -> Result<()> {
    let o = &ctx.opts;
    let plan = plan(o)?;
    let rt = plan.rt;
    let started = snapshot();
    let subscribers = plan
        .subscribers
        .as_ref()
        .map(|v| fanout::run(ctx, rt, v, o.scale_repeats))
        .transpose()?;
    let payload = plan
        .payload
        .as_ref()
        .map(|v| payload::run(ctx, rt, v, o.scale_repeats))
        .transpose()?;
    let stacks = plan
        .stacks
        .as_ref()
        .map(|v| stacks::run(ctx, rt, v, o.scale_stack_duration))
        .transpose()?;
    let ended = snapshot();
    let mut s = Scale {
        date_utc: utc_now(),
        command: std::env::args().collect::<Vec<_>>().join(" "),
        sched: if rt {
            format!("SCHED_FIFO {} + mlockall", o.rt_priority)
        } else {
            "default scheduling".into()
        },
        duration_s: o.scale_duration,
        repeats: o.scale_repeats,
        stack_duration_s: o.scale_stack_duration,
        load_before: started.load,
        load_after: ended.load,
        subscribers,
        payload,
        stacks,
        goals: vec![],
        plots: vec![],
    };
    s.goals = goals(&s);
    s.plots = plot::render(&s, &o.out)?;
    let path = o.out.join("bench.json");
    write_merged(&path, &s)?;
    print!("{}", table(&s));
    println!("bench.json (key scale): {}", path.display());
    Ok(())
}

/// Sets `scale` in `path`, keeping the other keys of an earlier bench run there.
fn write_merged(path: &std::path::Path, s: &Scale) -> Result<()> {
    let mut doc = std::fs::read_to_string(path)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .filter(|v| v.is_object())
        .unwrap_or_else(|| serde_json::json!({}));
    doc["scale"] = serde_json::to_value(s)?;
    std::fs::write(path, serde_json::to_string_pretty(&doc)?)
        .with_context(|| format!("cannot write {}", path.display()))
}

fn pct_cells(p: &Percentiles) -> String {
    format!("{:>8.1} | {:>8.1} | {:>8.1}", p.p50, p.p99, p.max)
}

/// The tables on stdout (docs/PERFORMANCE.md shows them as measured).
pub(crate) fn table(s: &Scale) -> String {
    let mut t = String::new();
    let _ =
        writeln!(
        t,
        "\nbench --scale {} — {}, {} s × {} rounds per point (stacks {} s), load {:.2} → {:.2}\n",
        s.date_utc, s.sched, s.duration_s, s.repeats, s.stack_duration_s, s.load_before[0],
        s.load_after[0]
    );
    if let Some(sub) = &s.subscribers {
        let _ = writeln!(
            t,
            "Subscribers (µs; median of the rounds; max: of all rounds)"
        );
        let _ = writeln!(
            t,
            "| viewers | transport   | rtt p50  | rtt p99  | rtt max  | last p50 | last p99 | last max | p99/bare | lost |"
        );
        let _ = writeln!(t, "|--:|---|--:|--:|--:|--:|--:|--:|--:|--:|");
        for p in &sub.points {
            let _ = writeln!(
                t,
                "| {:>7} | {:<11} | {} | {} | {:>8} | {:>4} |",
                p.viewers,
                p.transport,
                pct_cells(&p.round_trip_us),
                pct_cells(&p.delivery_last_us),
                p.p99_vs_bare.map_or("-".into(), |r| format!("{r:.2}")),
                p.lost_deliveries
            );
        }
    }
    if let Some(pl) = &s.payload {
        let _ = writeln!(
            t,
            "\nPayload at 100 Hz (µs; one-way = send → whole sample in the receiver's hands; \
             e2e = write start → checksum done; CPU µs per sample, sender + receiver)"
        );
        let _ = writeln!(
            t,
            "| size    | transport   | 1-way p50 | 1-way p99 | e2e p50  | e2e p99  | CPU/sample | memcpy µs | GB/s  | p50/memcpy | lost | bad |"
        );
        let _ = writeln!(t, "|--:|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|");
        for p in &pl.points {
            let _ = writeln!(
                t,
                "| {:>7} | {:<11} | {:>9.1} | {:>9.1} | {:>8.1} | {:>8.1} | {:>10.1} | {:>9.3} | {:>5.1} | {:>10} | {:>4} | {:>3} |",
                fmt_bytes(p.bytes),
                p.transport,
                p.one_way_us.p50,
                p.one_way_us.p99,
                p.end_to_end_us.p50,
                p.end_to_end_us.p99,
                p.cpu_us_per_sample,
                p.memcpy_us,
                p.memcpy_gb_per_s,
                p.one_way_p50_vs_memcpy.map_or("-".into(), |r| format!("{r:.2}")),
                p.lost,
                p.corrupt
            );
        }
    }
    if let Some(st) = &s.stacks {
        let b = &st.bare_pair_round_trip_us;
        let _ = writeln!(
            t,
            "\nStacks at once (worst stack; bare iceoryx2 pair in the same run: p50 {:.1} / p99 {:.1} µs)",
            b.p50, b.p99
        );
        let _ = writeln!(
            t,
            "| stacks | misses | jitter p99 | jitter p99.9 | jitter max | rtt p99 | rtt p99/bare | CPU/stack % | cores busy % |"
        );
        let _ = writeln!(t, "|--:|--:|--:|--:|--:|--:|--:|--:|---|");
        for p in &st.points {
            let _ = writeln!(
                t,
                "| {:>6} | {:>6} | {:>10.1} | {:>12.1} | {:>10.1} | {:>7.1} | {:>12} | {:>11.2} | {:?} |",
                p.stacks,
                p.deadline_misses,
                p.tick_jitter_p99_us_worst,
                p.tick_jitter_p999_us_worst,
                p.tick_jitter_max_us_worst,
                p.state_to_torque_p99_us_worst,
                p.state_to_torque_p99_vs_bare
                    .map_or("-".into(), |r| format!("{r:.2}")),
                p.cpu_pct_per_stack,
                p.busy_pct
            );
        }
        let _ = writeln!(
            t,
            "saturation (misses, or the stacks' CPU ≥ {SATURATED_CPU_PCT} % of all cores): {}; \
             CPU alone would reach it at ≈ {} stacks (extrapolated from the last point)",
            st.saturated_at
                .map_or("not reached".into(), |n| format!("at {n} stacks")),
            st.cpu_limit_stacks.map_or("-".into(), |n| n.to_string())
        );
    }
    let _ = writeln!(t, "\nGoals:");
    for g in &s.goals {
        let _ = writeln!(
            t,
            "  {}: {} — {}",
            g.goal,
            g.measured,
            if g.met { "met" } else { "MISSED" }
        );
    }
    for p in &s.plots {
        let _ = writeln!(t, "plot: {}", p.display());
    }
    t
}

#[cfg(test)]
mod tests;
