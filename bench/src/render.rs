//! The text output: the table, the ratios, the processes, refusals and outliers.

use crate::host::Env;
use crate::json::{BenchJson, Variant, RSS_FLAT_KB};
use crate::meter::{Kind, Outlier};
use crate::witness::HostWitness;
use crate::{Ctx, OUTLIER_CAP};
use report::metrics::Percentiles;
use std::fmt::Write as _;

fn row(s: &mut String, what: &str, sched: &str, p: &Percentiles, n_out: u64) {
    let _ = writeln!(
        s,
        "| {what:<40} | {sched:<7} | {:>8.1} | {:>8.1} | {:>8.1} | {:>8.1} | {:>6} |",
        p.p50, p.p99, p.p999, p.max, n_out
    );
}

fn fmt_ratio(r: Option<f64>, bar: f64) -> String {
    match r {
        Some(r) => format!(
            "{r:.2} (bar ≤ {bar}: {})",
            if r <= bar { "met" } else { "MISSED" }
        ),
        None => "-".into(),
    }
}

/// The host witness's lines under a stack's outliers.
fn witness_block(w: &HostWitness) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "          host witness ({} ms sleeper at {} on each core, same time):",
        w.period_us as f64 / 1000.0,
        w.scheduling
    );
    let cores: Vec<String> = w
        .cores
        .iter()
        .map(|c| {
            format!(
                "core {}: {} late > 1 ms ({} stall{}), max {:.1} ms, p99 {:.0} µs{}",
                c.core,
                c.late_over_1ms,
                c.stalls_over_1ms,
                if c.stalls_over_1ms == 1 { "" } else { "s" },
                c.wake_late_us.max / 1000.0,
                c.wake_late_us.p99,
                c.cpu_pct
                    .map(|p| format!(", CPU {p:.2} %"))
                    .unwrap_or_default()
            )
        })
        .collect();
    let _ = writeln!(s, "            {}", cores.join("; "));
    for e in &w.errors {
        let _ = writeln!(s, "            witness FAILED: {e}");
    }
    let a = &w.attribution;
    let same = match w.plant_core {
        Some(c) => format!(
            "{} coincide with a witness stall on the plant's core {c} (host{}), ",
            a.seen_by_witness_same_core,
            if a.same_core_guest_busy > 0 {
                format!(
                    "; in {} of them the witness had been woken and waited in the guest's run \
                     queue: guest work at FIFO ≥ {} or a vCPU preempted after the wake-up, which \
                     the guest cannot tell apart",
                    a.same_core_guest_busy,
                    w.fifo_priority.unwrap_or(0)
                )
            } else {
                String::new()
            }
        ),
        None => "(the plant is not pinned) ".into(),
    };
    let _ = writeln!(
        s,
        "            stack outliers > 1 ms: {}, of which {same}{} with one on any core, {} \
         not seen by the witness (the stack's own, or a stall under ~1.5 ms between its wake-ups){}",
        a.stack_outliers,
        a.seen_by_witness_any_core,
        a.unexplained,
        if a.not_covered > 0 {
            format!(", {} outside the witness's time", a.not_covered)
        } else {
            String::new()
        }
    );
    let _ = writeln!(
        s,
        "            deadline misses: {}, {} seen by the witness ({} on the plant's core), {} \
         unexplained",
        a.misses_total,
        a.misses_seen_by_witness,
        a.misses_seen_by_witness_same_core,
        a.misses_unexplained
    );
    s
}

pub(crate) fn render(j: &BenchJson, ctx: &Ctx) -> String {
    let mut s = String::new();
    let variants: Vec<(&str, &Variant)> = j
        .default_sched
        .iter()
        .map(|v| ("default", v))
        .chain(j.rt.iter().map(|v| ("rt", v)))
        .collect();
    let _ = writeln!(
        s,
        "\nbench {} — {} s per measurement ({} ticks at 100 Hz), pinning plant {:?} controller {:?} \
         fdi {:?} supervisor {:?}",
        j.date_utc,
        j.duration_s,
        j.ticks_per_measurement,
        ctx.pinning.plant,
        ctx.pinning.controller,
        ctx.pinning.fdi,
        ctx.pinning.supervisor
    );
    let _ = writeln!(
        s,
        "timer floor: {}",
        variants
            .first()
            .map(|(_, v)| v.timer_floor.tool.as_str())
            .unwrap_or("-")
    );
    let _ = writeln!(s, "\nAll values in µs. >1ms = values above 1 ms.\n");
    let _ = writeln!(
        s,
        "| {:<40} | {:<7} | {:>8} | {:>8} | {:>8} | {:>8} | {:>6} |",
        "measurement", "sched", "p50", "p99", "p99.9", "max", ">1ms"
    );
    let _ = writeln!(
        s,
        "|{:-<42}|{:-<9}|{:->10}|{:->10}|{:->10}|{:->10}|{:->8}|",
        "", "", "", "", "", "", ""
    );
    let count = |o: &[Outlier], k: Kind| -> u64 {
        o.iter()
            .filter(|x| x.kind == k)
            .map(|x| x.count.unwrap_or(1))
            .sum()
    };
    for (tag, v) in &variants {
        let f = &v.timer_floor;
        row(
            &mut s,
            "timer floor: wake − deadline",
            tag,
            &f.jitter_us,
            f.outliers_total,
        );
    }
    for (tag, v) in &variants {
        let b = &v.bare_iceoryx2;
        row(
            &mut s,
            "bare iceoryx2: round trip",
            tag,
            &b.round_trip_us,
            count(&b.outliers, Kind::RoundTrip),
        );
        row(
            &mut s,
            "  forward (ping pub → pong pub)",
            tag,
            &b.forward_us,
            0,
        );
        row(
            &mut s,
            "  pinger tick jitter",
            tag,
            &b.tick_jitter_us,
            count(&b.outliers, Kind::TickJitter),
        );
    }
    for (tag, v) in &variants {
        if let Some(b) = &v.bare_iceoryx2_socket {
            row(
                &mut s,
                "bare iceoryx2, socket wake: round trip",
                tag,
                &b.round_trip_us,
                count(&b.outliers, Kind::RoundTrip),
            );
        }
    }
    for (tag, v) in &variants {
        let u = &v.uds;
        row(
            &mut s,
            "Unix socket: round trip",
            tag,
            &u.round_trip_us,
            count(&u.outliers, Kind::RoundTrip),
        );
    }
    for (tag, v) in &variants {
        if let Some(st) = &v.stack {
            row(
                &mut s,
                "stack: state→torque",
                tag,
                &st.state_to_torque_us,
                count(&st.outliers, Kind::RoundTrip),
            );
            row(
                &mut s,
                "  forward (state pub → torque pub)",
                tag,
                &st.forward_us,
                0,
            );
            row(
                &mut s,
                "stack: tick jitter",
                tag,
                &st.tick_jitter_us,
                count(&st.outliers, Kind::TickJitter),
            );
            if let Some(f) = &st.state_to_fdi_us {
                row(&mut s, "stack: state→fdi", tag, f, 0);
            }
        }
        if let Some(st) = &v.stack_socket {
            row(
                &mut s,
                "stack, socket wake: state→torque",
                tag,
                &st.state_to_torque_us,
                count(&st.outliers, Kind::RoundTrip),
            );
        }
    }
    for inv in &j.investigation {
        let tag = if inv.sched.starts_with("SCHED_FIFO") {
            "rt"
        } else {
            "default"
        };
        for (mode, label) in [
            ("bare", "interleaved: pair-only notify"),
            ("stack_fanout", "interleaved: stack fan-out"),
            ("deferred_fanout", "interleaved: deferred fan-out"),
        ] {
            if let Some(f) = inv.interleaved.get(mode) {
                row(
                    &mut s,
                    label,
                    tag,
                    &f.round_trip_us,
                    count(&f.outliers, Kind::RoundTrip),
                );
                row(&mut s, "  forward", tag, &f.forward_us, 0);
            }
        }
        let sp = &inv.split_cores;
        row(
            &mut s,
            &format!("investigate: iceoryx2, pong on core {}", inv.split_core),
            tag,
            &sp.round_trip_us,
            count(&sp.outliers, Kind::RoundTrip),
        );
        if let Some(st) = &inv.stack_split {
            row(
                &mut s,
                &format!("investigate: stack, ctrl on core {}", inv.split_core),
                tag,
                &st.state_to_torque_us,
                count(&st.outliers, Kind::RoundTrip),
            );
            row(
                &mut s,
                "  stack tick jitter",
                tag,
                &st.tick_jitter_us,
                count(&st.outliers, Kind::TickJitter),
            );
        }
    }
    let _ = writeln!(s, "\nRatios (like with like):");
    for (tag, v) in &variants {
        let _ = writeln!(
            s,
            "  {tag:<7} stack state→torque p99 / bare iceoryx2 p99 = {}",
            fmt_ratio(v.ratios.stack_vs_bare_p99, 1.2)
        );
        let _ = writeln!(
            s,
            "  {tag:<7} stack tick jitter p99.9 / timer floor p99.9 = {}{}",
            fmt_ratio(v.ratios.jitter_vs_floor_p999, 1.5),
            if *tag == "rt" {
                ""
            } else {
                "  (the bar is defined with --rt)"
            }
        );
        if let (Some(a), Some(b)) = (v.ratios.stack_vs_uds_p50, v.ratios.stack_vs_uds_p99) {
            let _ = writeln!(
                s,
                "  {tag:<7} stack state→torque / Unix socket round trip = {a:.2} (p50), {b:.2} (p99) \
                 ({} wake-ups; goal ≤ 1 both: {})",
                v.wake,
                if a <= 1.0 && b <= 1.0 { "met" } else { "MISSED" }
            );
        }
        let _ = writeln!(
            s,
            "  {tag:<7} bare iceoryx2 p99 / Unix socket p99 = {}",
            v.ratios
                .bare_vs_uds_p99
                .map(|r| format!("{r:.2}"))
                .unwrap_or("-".into())
        );
        if let Some(st) = &v.stack {
            let _ = writeln!(
                s,
                "  {tag:<7} stack max state→torque = {:.0} µs (bar < 1000: {}), deadline misses {}, lost samples {}",
                st.state_to_torque_us.max,
                if st.state_to_torque_us.max < 1000.0 { "met" } else { "MISSED" },
                st.deadline_misses,
                st.lost_samples
            );
        }
    }
    let _ = writeln!(
        s,
        "\nProcesses of the stack (CPU % of one core; RSS kB first → last, growth after 5 s):"
    );
    for (tag, v) in &variants {
        if let Some(st) = &v.stack {
            let _ = writeln!(s, "  {tag} (fdi: {}):", st.fdi);
            for (name, p) in &st.processes {
                let _ = writeln!(
                    s,
                    "    {name:<11} CPU {:>5.2} % {}  RSS {} → {} kB (growth {:+} kB {}){}",
                    p.cpu_pct,
                    if p.cpu_pct < 1.0 {
                        "(<1 %: met)   "
                    } else {
                        "(<1 %: MISSED)"
                    },
                    p.rss_kb_first,
                    p.rss_kb_last,
                    p.rss_growth_kb,
                    if p.rss_growth_kb <= RSS_FLAT_KB {
                        "flat"
                    } else {
                        "GROWING"
                    },
                    p.compute_us
                        .map(|c| format!(", compute p99 {:.1} µs", c.p99))
                        .unwrap_or_default()
                );
            }
            if st.rt_refusals.is_empty() {
                let _ = writeln!(s, "    pinning / SCHED_FIFO / mlockall: nothing refused");
            } else {
                for r in &st.rt_refusals {
                    let _ = writeln!(s, "    refused: {r}");
                }
            }
        }
    }
    let _ = writeln!(s, "\nPinning, SCHED_FIFO and mlockall as asked:");
    for (tag, v) in &variants {
        if v.refused.is_empty() {
            let _ = writeln!(s, "  {tag:<7} all granted");
        } else {
            let _ = writeln!(
                s,
                "  {tag:<7} REFUSED ({} warnings): these figures are not {}",
                v.refused.len(),
                v.sched
            );
            for r in &v.refused {
                let _ = writeln!(s, "            {r}");
            }
        }
    }
    let _ = writeln!(s, "\nOutliers above 1 ms (with the host's steal time and the cores' busy % during each measurement):");
    for (tag, v) in &variants {
        let list = |s: &mut String, what: &str, o: &[Outlier], total: u64, env: &Env| {
            let _ = write!(
                s,
                "  {tag:<7} {what:<14} {total:>4} | steal {:?} ms, busy {:?} %, load {:.2}→{:.2}",
                env.steal_ms, env.busy_pct, env.load_before[0], env.load_after[0]
            );
            let items: Vec<String> = o
                .iter()
                .take(12)
                .map(|x| {
                    if let Some(n) = x.count {
                        format!("{:.0} µs ×{n}", x.us)
                    } else {
                        let legs = match (x.forward_us, x.back_us) {
                            (Some(f), Some(b)) => format!(" [fwd {f:.0} / back {b:.0}]"),
                            _ => String::new(),
                        };
                        let k = match x.kind {
                            Kind::RoundTrip => "rtt",
                            Kind::TickJitter => "wake",
                            Kind::Miss => "MISS",
                        };
                        format!("{k} {:.0} µs at {:.1} s{legs}", x.us, x.at_s.unwrap_or(0.0))
                    }
                })
                .collect();
            if !items.is_empty() {
                let _ = write!(s, "\n            {}", items.join("; "));
                if o.len() > 12 {
                    let _ = write!(s, "; … (bench.json has up to {OUTLIER_CAP})");
                }
            }
            let _ = writeln!(s);
        };
        list(
            &mut s,
            "timer floor",
            &v.timer_floor.outliers,
            v.timer_floor.outliers_total,
            &v.timer_floor.env,
        );
        list(
            &mut s,
            "bare iceoryx2",
            &v.bare_iceoryx2.outliers,
            v.bare_iceoryx2.outliers_total,
            &v.bare_iceoryx2.env,
        );
        list(
            &mut s,
            "Unix socket",
            &v.uds.outliers,
            v.uds.outliers_total,
            &v.uds.env,
        );
        if let Some(st) = &v.stack {
            list(&mut s, "stack", &st.outliers, st.outliers_total, &st.env);
            if let Some(w) = &st.host_witness {
                s.push_str(&witness_block(w));
            }
            if let Some(wr) = &st.witnessed_run {
                list(
                    &mut s,
                    "stack+witness",
                    &wr.outliers,
                    wr.outliers_total,
                    &wr.env,
                );
                let _ = writeln!(
                    s,
                    "          (the stack again, with the witness: tick jitter p99.9 {:.0} µs, max \
                     {:.0} µs; state→torque p99 {:.1} µs, max {:.0} µs; {} deadline misses)",
                    wr.tick_jitter_us.p999,
                    wr.tick_jitter_us.max,
                    wr.state_to_torque_us.p99,
                    wr.state_to_torque_us.max,
                    wr.deadline_misses
                );
                if let Some(w) = &wr.host_witness {
                    s.push_str(&witness_block(w));
                }
            }
        }
    }
    if !j.notes.is_empty() {
        let _ = writeln!(s, "\nNotes:");
        for n in &j.notes {
            let _ = writeln!(s, "  - {n}");
        }
    }
    s
}
