//! The readable tables `fdi eval --protocol v2` prints.

use super::curve::EARLY_ALPHA;
use super::report::EvalV2Report;
use super::LOST_TRACKING_RAD;
use crate::protocol_v2::Family;
use crate::stats::{Rate, Spread};

fn pct(r: &Rate) -> String {
    if r.n == 0 {
        return "-".into();
    }
    format!(
        "{:>5.1} % [{:>5.1}, {:>5.1}]",
        100.0 * r.rate,
        100.0 * r.ci95[0],
        100.0 * r.ci95[1]
    )
}

fn secs(s: &Spread) -> String {
    if s.n == 0 {
        return "-".into();
    }
    format!("{:.2}/{:.2}/{:.2}", s.p50, s.p95, s.max)
}

fn alpha_text(a: Option<f64>) -> String {
    a.map_or_else(|| "none".into(), |a| format!("{a:.2}"))
}

/// The readable tables `fdi eval --protocol v2` prints.
pub fn render_v2(r: &EvalV2Report) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "fdi eval --protocol v2: profile {}, seed {}, {} split; model {} (trained on seed {}, {})",
        r.profile,
        r.seed,
        r.split,
        r.model,
        r.model_seed,
        // The paper protocol's text predates this line: name its plant as before.
        if r.model_protocol.starts_with("protocol v2") {
            r.model_protocol.clone()
        } else {
            "paper protocol, ideal plant".to_string()
        }
    );
    let fams: Vec<String> = r
        .cases_by_family
        .iter()
        .map(|(k, v)| format!("{v} {k}"))
        .collect();
    let _ = writeln!(s, "controller gains {}", r.gains);
    let _ = writeln!(
        s,
        "healthy: {} runs of {} s = {:.2} h; fault cases: {}; alpha bins {:?}",
        r.healthy_runs,
        r.run_s,
        r.healthy_hours,
        fams.join(", "),
        r.alpha_bins
    );
    let _ = writeln!(
        s,
        "\n{:<13} {:>17} {:>9} {:>26} {:>17} {:>17}",
        "method",
        "FAR /h (95% up)",
        "min a",
        "isolation abrupt a>=0.2",
        "det. delay s",
        "iso. delay s"
    );
    let _ = writeln!(
        s,
        "{:<13} {:>17} {:>9} {:>26} {:>17} {:>17}",
        "", "", "(abrupt)", "", "p50/p95/max", "p50/p95/max"
    );
    for name in &r.method_order {
        let m = &r.methods[name];
        let iso = m
            .families
            .get(Family::Abrupt.name())
            .map_or("-".into(), |f| pct(&f.isolation_alpha_ge_0_2));
        let _ = writeln!(
            s,
            "{:<13} {:>7.2} ({:>7.2}) {:>9} {:>26} {:>17} {:>17}",
            m.method,
            m.far_per_hour,
            m.far_per_hour_upper95,
            alpha_text(m.min_detectable_alpha),
            iso,
            secs(&m.detection_delay_s),
            secs(&m.isolation_delay_s)
        );
    }
    for name in &r.method_order {
        let m = &r.methods[name];
        let _ = writeln!(
            s,
            "\n{}: {} false alarms in {:.2} h ({} of {} healthy runs; first at {} s p50/p95/max), invalid outputs {}",
            m.method,
            m.false_alarms,
            m.healthy_hours,
            m.healthy_runs_with_alarm,
            r.healthy_runs,
            secs(&m.first_false_alarm_t_s),
            m.invalid_ticks
        );
        let _ = writeln!(
            s,
            "  {:<13} {:>7} {:>26} {:>26} {:>6} {:>6} {:>6} {:>17} {:>17}",
            "family",
            "cases",
            "detection [95% CI]",
            "isolation [95% CI]",
            "wrong",
            "no iso",
            "early",
            "det. delay s",
            "iso. delay s"
        );
        for (fname, f) in &m.families {
            let _ = writeln!(
                s,
                "  {:<13} {:>7} {:>26} {:>26} {:>6} {:>6} {:>6} {:>17} {:>17}",
                fname,
                f.cases,
                pct(&f.detection),
                pct(&f.isolation),
                f.wrong_joint,
                f.not_isolated,
                f.early_alarm_cases,
                secs(&f.detection_delay_s),
                secs(&f.isolation_delay_s)
            );
            if let Some(first) = &f.first_fault_isolation {
                let _ = writeln!(s, "  {:<13} first fault alone isolated: {}", "", pct(first));
            }
            if let Some(early) = &f.detected_before_alpha_0_2 {
                let _ = writeln!(
                    s,
                    "  {:<13} detected before alpha reached {EARLY_ALPHA}: {}",
                    "",
                    pct(early)
                );
            }
        }
        let _ = writeln!(s, "  per alpha bin: detection / isolation");
        for p in &m.detection_curve {
            let _ = writeln!(
                s,
                "    {:<13} [{:.2}, {:.2}) {:>4} cases: {:>26} {:>26}",
                p.family.name(),
                p.alpha_lo,
                p.alpha_hi,
                p.cases,
                pct(&Rate::new(p.detected, p.cases)),
                pct(&Rate::new(p.isolated, p.cases))
            );
        }
        let _ = writeln!(
            s,
            "  tracking after the fault, abrupt family (true error RMS, rad; healthy runs {:.2e}):",
            r.healthy_tracking_rms_rad
        );
        for (rule, t) in &m.tracking_rms_after_fault_rad {
            let _ = writeln!(
                s,
                "    {:<9} {:>4} cases: mean {:.3e}, p50 {:.3e}, p95 {:.3e}, max {:.3e}, lost (> {} rad) {}, beats none {}; vs none: RMS x{:.2}, peak x{:.2} (held by none, {} cases: RMS x{:.2}, peak x{:.2}, lost {}); at the torque limit {:.1} % of the ticks after the fault ({:.1} % on the cases none held)",
                rule, t.cases, t.rms_mean, t.rms.p50, t.rms.p95, t.rms.max, LOST_TRACKING_RAD, t.lost_tracking, t.beats_none,
                t.rms_ratio_mean, t.peak_ratio_mean, t.held_cases, t.rms_ratio_mean_held, t.peak_ratio_mean_held,
                t.lost_of_held, 100.0 * t.saturated_mean, 100.0 * t.saturated_mean_held
            );
        }
    }
    let _ = writeln!(
        s,
        "\nwall time {:.1} s on {} threads",
        r.wall_time_s, r.threads
    );
    s
}
