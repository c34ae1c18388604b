//! The types of bench.json, and the ratios and bars judged from them.

use crate::host::Env;
use crate::meter::{Outlier, RtInfo};
use crate::witness::HostWitness;
use report::metrics::Percentiles;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Debug, Clone, Serialize)]
pub(crate) struct PingPong {
    pub(crate) round_trip_us: Percentiles,
    /// Publish of the ping → the ponger's publish of its answer (across the two processes).
    pub(crate) forward_us: Percentiles,
    /// The ponger's publish → the pinger's receipt.
    pub(crate) back_us: Percentiles,
    /// The pinger's wake − deadline, while ping-ponging.
    pub(crate) tick_jitter_us: Percentiles,
    pub(crate) ticks: u64,
    pub(crate) misses: u64,
    pub(crate) outliers: Vec<Outlier>,
    pub(crate) outliers_total: u64,
    pub(crate) rt: BTreeMap<String, RtInfo>,
    pub(crate) env: Env,
}

#[derive(Debug, Clone, Serialize)]
pub(crate) struct Floor {
    /// "cyclictest …" or "built-in".
    pub(crate) tool: String,
    pub(crate) command: String,
    pub(crate) jitter_us: Percentiles,
    /// cyclictest's own average (µs), where it ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) avg_us: Option<f64>,
    pub(crate) ticks: u64,
    pub(crate) outliers: Vec<Outlier>,
    pub(crate) outliers_total: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) rt: Option<RtInfo>,
    pub(crate) env: Env,
    /// Why cyclictest was not used although installed (it fails where SCHED_FIFO is refused).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) fallback_reason: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub(crate) struct ProcSummary {
    pub(crate) cpu_pct: f64,
    pub(crate) rss_kb_first: u64,
    pub(crate) rss_kb_last: u64,
    pub(crate) rss_kb_max: u64,
    /// RSS growth from the first sample at or after 5 s to the last (kB).
    pub(crate) rss_growth_kb: i64,
    pub(crate) compute_us: Option<Percentiles>,
}

#[derive(Debug, Clone, Serialize)]
pub(crate) struct Stack {
    pub(crate) command: String,
    /// The fdi that ran: the config's active variant, or "none" after a fallback.
    pub(crate) fdi: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) fdi_fallback_reason: Option<String>,
    pub(crate) state_to_torque_us: Percentiles,
    pub(crate) tick_jitter_us: Percentiles,
    /// From recording.csv: state publish → the controller's torque publish, and the rest.
    pub(crate) forward_us: Percentiles,
    pub(crate) back_us: Percentiles,
    pub(crate) state_to_fdi_us: Option<Percentiles>,
    pub(crate) ticks: u64,
    pub(crate) deadline_misses: u64,
    pub(crate) lost_samples: u64,
    /// Warnings of the stack's processes about pinning, SCHED_FIFO or mlockall.
    pub(crate) rt_refusals: Vec<String>,
    pub(crate) processes: BTreeMap<String, ProcSummary>,
    pub(crate) outliers: Vec<Outlier>,
    pub(crate) outliers_total: u64,
    pub(crate) report: PathBuf,
    pub(crate) env: Env,
    /// A 1 ms sleeper per core during the run, and which stack outliers it saw too.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) host_witness: Option<HostWitness>,
    /// The same stack run again with the host witness (the witness costs each core 2–3 % and
    /// makes the host preempt the VM more, so the figures and bars above come from the run
    /// without it; this one says what caused the outliers of a run like it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) witnessed_run: Option<Box<Stack>>,
}

#[derive(Debug, Clone, Default, Serialize)]
pub(crate) struct Ratios {
    /// Stack state→torque p99 / bare iceoryx2 round trip p99 (bar: ≤ 1.2).
    pub(crate) stack_vs_bare_p99: Option<f64>,
    /// Stack tick jitter p99.9 / timer floor p99.9 (bar with --rt: ≤ 1.5).
    pub(crate) jitter_vs_floor_p999: Option<f64>,
    /// Bare iceoryx2 round trip p99 / Unix socket round trip p99.
    pub(crate) bare_vs_uds_p99: Option<f64>,
    /// Stack state→torque p50 / bare iceoryx2 p50.
    pub(crate) stack_vs_bare_p50: Option<f64>,
    /// Stack state→torque p50 and p99 / the Unix socket pair's round trip p50 and p99 (goal:
    /// both ≤ 1).
    pub(crate) stack_vs_uds_p50: Option<f64>,
    pub(crate) stack_vs_uds_p99: Option<f64>,
}

#[derive(Debug, Clone, Default, Serialize)]
pub(crate) struct Bars {
    stack_vs_bare_p99_le_1_2: Option<bool>,
    jitter_vs_floor_p999_le_1_5: Option<bool>,
    max_state_to_torque_lt_1ms: Option<bool>,
    stack_le_uds_p50_and_p99: Option<bool>,
    cpu_lt_1pct: BTreeMap<String, bool>,
    rss_flat: BTreeMap<String, bool>,
}

#[derive(Debug, Clone, Serialize)]
pub(crate) struct Variant {
    pub(crate) sched: String,
    /// How `bare_iceoryx2` and `stack` woke each other (`--wake`): futex or socket.
    pub(crate) wake: String,
    pub(crate) timer_floor: Floor,
    pub(crate) bare_iceoryx2: PingPong,
    /// The same pair on iceoryx2's default socket wake-ups (beside a futex bench).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) bare_iceoryx2_socket: Option<PingPong>,
    pub(crate) uds: PingPong,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) stack: Option<Stack>,
    /// The stack with `--wake socket` (`--compare-wake`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) stack_socket: Option<Stack>,
    pub(crate) ratios: Ratios,
    pub(crate) bars: Bars,
    /// Everything of this variant that did not get the asked pinning, SCHED_FIFO or mlockall
    /// (empty: all granted). Where SCHED_FIFO was refused, the figures are default-scheduling
    /// figures.
    pub(crate) refused: Vec<String>,
}

/// Where the stack's extra round-trip time goes (`--investigate`).
#[derive(Debug, Clone, Serialize)]
pub(crate) struct Investigation {
    pub(crate) sched: String,
    /// Whether an fdi sink stood in for an fdi (as in the stack run of the same scheduling).
    pub(crate) with_fdi: bool,
    /// One iceoryx2 ping-pong with sinks standing in for the fdi and the supervisor (so state
    /// has the stack's subscribers) whose ticks take turns (k mod 3), all under the same load:
    /// `bare`: the pair notify only each other; `stack_fanout`: as the stack today, the pinger
    /// notifies pong, fdi and supervisor before it waits and the ponger notifies pinger, then
    /// supervisor; `deferred_fanout`: the pair notify only each other inside the round trip and
    /// the pinger notifies fdi and supervisor after the answer.
    pub(crate) interleaved: BTreeMap<String, PingPong>,
    /// The bare ping-pong with the ponger on `split_core`.
    pub(crate) split_cores: PingPong,
    pub(crate) split_core: usize,
    /// The stack with the controller on `split_core`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) stack_split: Option<Stack>,
}

#[derive(Debug, Clone, Serialize)]
pub(crate) struct BenchJson {
    pub(crate) date_utc: String,
    pub(crate) command: String,
    pub(crate) host: BTreeMap<String, String>,
    pub(crate) duration_s: f64,
    pub(crate) ticks_per_measurement: u64,
    pub(crate) pinning: BTreeMap<String, Option<usize>>,
    /// The rt variant (SCHED_FIFO + mlockall): the bars are defined with --rt.
    #[serde(flatten)]
    pub(crate) rt: Option<Variant>,
    pub(crate) default_sched: Option<Variant>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub(crate) investigation: Vec<Investigation>,
    pub(crate) notes: Vec<String>,
}

fn ratio(a: f64, b: f64) -> Option<f64> {
    (a > 0.0 && b > 0.0).then(|| (a / b * 1000.0).round() / 1000.0)
}

/// RSS is "flat" when it grows by at most this after the first 5 s (kB).
pub(crate) const RSS_FLAT_KB: i64 = 256;

pub(crate) fn judge(v: &mut Variant) {
    let mut refused = vec![];
    let pairs = [
        ("iceoryx2", Some(&v.bare_iceoryx2)),
        ("socket", Some(&v.uds)),
    ]
    .into_iter()
    .chain([(
        "iceoryx2 (socket wake-ups)",
        v.bare_iceoryx2_socket.as_ref(),
    )])
    .filter_map(|(w, p)| p.map(|p| (w, p)));
    for (what, pp) in pairs {
        for (who, r) in &pp.rt {
            refused.extend(r.warnings.iter().map(|w| format!("{what} {who}: {w}")));
        }
    }
    if let Some(r) = &v.timer_floor.rt {
        refused.extend(r.warnings.iter().map(|w| format!("timer floor: {w}")));
    }
    if let Some(r) = &v.timer_floor.fallback_reason {
        refused.push(format!("cyclictest: {r}"));
    }
    if let Some(s) = &v.stack {
        refused.extend(s.rt_refusals.iter().map(|w| format!("stack {w}")));
        let witnessed = s.witnessed_run.as_deref();
        if let Some(w) = witnessed {
            refused.extend(w.rt_refusals.iter().map(|x| format!("witnessed stack {x}")));
        }
        let witnesses = s
            .host_witness
            .iter()
            .chain(witnessed.and_then(|w| w.host_witness.as_ref()));
        for c in witnesses.flat_map(|h| &h.cores) {
            refused.extend(
                c.rt.warnings
                    .iter()
                    .map(|w| format!("host witness core {}: {w}", c.core)),
            );
        }
    }
    v.refused = refused;
    let bare = &v.bare_iceoryx2.round_trip_us;
    v.ratios.bare_vs_uds_p99 = ratio(bare.p99, v.uds.round_trip_us.p99);
    if let Some(s) = &v.stack {
        v.ratios.stack_vs_bare_p99 = ratio(s.state_to_torque_us.p99, bare.p99);
        v.ratios.stack_vs_bare_p50 = ratio(s.state_to_torque_us.p50, bare.p50);
        let uds = &v.uds.round_trip_us;
        v.ratios.stack_vs_uds_p50 = ratio(s.state_to_torque_us.p50, uds.p50);
        v.ratios.stack_vs_uds_p99 = ratio(s.state_to_torque_us.p99, uds.p99);
        v.bars.stack_le_uds_p50_and_p99 =
            match (v.ratios.stack_vs_uds_p50, v.ratios.stack_vs_uds_p99) {
                (Some(a), Some(b)) => Some(a <= 1.0 && b <= 1.0),
                _ => None,
            };
        v.ratios.jitter_vs_floor_p999 = ratio(s.tick_jitter_us.p999, v.timer_floor.jitter_us.p999);
        v.bars.stack_vs_bare_p99_le_1_2 = v.ratios.stack_vs_bare_p99.map(|r| r <= 1.2);
        v.bars.jitter_vs_floor_p999_le_1_5 = v.ratios.jitter_vs_floor_p999.map(|r| r <= 1.5);
        v.bars.max_state_to_torque_lt_1ms = Some(s.state_to_torque_us.max < 1000.0);
        for (name, p) in &s.processes {
            v.bars.cpu_lt_1pct.insert(name.clone(), p.cpu_pct < 1.0);
            v.bars
                .rss_flat
                .insert(name.clone(), p.rss_growth_kb <= RSS_FLAT_KB);
        }
    }
}
