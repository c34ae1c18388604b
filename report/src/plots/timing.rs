//! The stack's timing: histograms of wake jitter and the two latencies, and per-tick compute
//! times of each process over the run.

use super::axes::{fmt_sig, fmt_tick, pad_range};
use super::data::{segments, Data};
use super::panel::{draw_rows, draw_side, rows, title, Area, Entry, Kind, Panel, Side, Trace};
use super::stats::{stat_lines, stats};
use super::style::{
    dashed, Dash, LineStyle, AXIS_DESC_PX, CAPTION_PX, FONT, GREEN_D, GREY, J1, J2, LABEL_PX,
    LEGEND_W, ORANGE, PURPLE,
};
use super::Thresholds;
use crate::metrics::Report;
use anyhow::Result;
use plotters::element::DashedPathElement;
use plotters::prelude::IntoLogRange;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// µs values of (a − b) / 1000 where `keep` holds.
fn diff_us(a: &[f64], b: &[f64], keep: impl Fn(usize) -> bool) -> Vec<f64> {
    a.iter()
        .zip(b)
        .enumerate()
        .filter(|(k, _)| keep(*k))
        .map(|(_, (a, b))| (a - b) / 1000.0)
        .collect()
}

/// Histograms of wake jitter and the two latencies.
pub(super) fn latency_jitter(
    root: &Area,
    d: &Data,
    report: Option<&Report>,
    _: Option<&Thresholds>,
    _: &str,
) -> Result<()> {
    let clock = match report.map(|r| r.clock.as_str()) {
        Some("lockstep") => {
            " — lockstep clock: no deadline sleeps, so wake jitter is meaningless".to_string()
        }
        Some(c) => format!(" — {c} clock"),
        None => String::new(),
    };
    let body = title(root, &format!("Tick wake jitter and latencies (µs){clock}"))?;
    let wake = d.col("wake_ns")?;
    let deadline = d.col("deadline_ns")?;
    let rtt = d.col("rtt_prev_ns")?;
    let fdi_stamp = d.col("fdi_stamp_ns")?;
    let state_stamp = d.col("state_stamp_ns")?;
    let jitter = diff_us(wake, deadline, |_| true);
    let rtt_us: Vec<f64> = rtt
        .iter()
        .filter(|&&v| v != 0.0)
        .map(|v| v / 1000.0)
        .collect();
    let fdi_us = diff_us(fdi_stamp, state_stamp, |k| d.fdi[k] && fdi_stamp[k] != 0.0);
    let parts = rows(&body, &[1.0, 1.0, 1.0]);
    let hists: [(&str, &[f64]); 3] = [
        ("Tick wake jitter: wake − deadline", &jitter),
        (
            "State → torque round trip (plant's view, rtt_prev_ns ≠ 0)",
            &rtt_us,
        ),
        (
            "State → fdi output latency (fdi_stamp − state_stamp)",
            &fdi_us,
        ),
    ];
    for (area, (caption, v)) in parts.iter().zip(hists) {
        draw_hist(area, caption, v)?;
    }
    Ok(())
}

fn draw_hist(area: &Area, caption: &str, vals: &[f64]) -> Result<()> {
    let (w, _) = area.dim_in_pixel();
    let (plot, side) = area.split_horizontally(w.saturating_sub(LEGEND_W));
    let Some(st) = stats(vals) else {
        let chart = ChartBuilder::on(&plot)
            .caption(format!("{caption} (µs)"), (FONT, CAPTION_PX))
            .margin(8)
            .x_label_area_size(52)
            .y_label_area_size(118)
            .build_cartesian_2d(0f64..1f64, 0f64..1f64)?;
        chart
            .plotting_area()
            .draw(&Rectangle::new([(0.0, 0.0), (1.0, 1.0)], BLACK.mix(0.3)))?;
        let ts = (FONT, 26)
            .into_font()
            .color(&GREY)
            .pos(Pos::new(HPos::Center, VPos::Center));
        chart
            .plotting_area()
            .draw(&Text::new("no data in this recording", (0.5, 0.5), ts))?;
        return Ok(());
    };

    // Range: the bulk up to p99.9; a far tail goes into an overflow bar.
    let lo = st.min;
    let mut hi = st.max;
    if st.p999 > lo && (st.max - lo) > 4.0 * (st.p999 - lo) {
        hi = lo + 1.25 * (st.p999 - lo);
    }
    let overflow = vals.iter().filter(|&&v| v.is_finite() && v > hi).count();
    let (lo, hi, nb) = if hi - lo <= 1e-9 * lo.abs().max(1.0) {
        let p = (lo.abs() * 0.05).max(0.5);
        // One value: a narrow bar in the middle of a padded axis.
        (lo - p, lo + p, 21usize)
    } else {
        let iqr = st.p75 - st.p25;
        let nb = if iqr > 0.0 {
            let bw = 2.0 * iqr / (st.n as f64).cbrt();
            ((hi - lo) / bw).ceil().clamp(10.0, 100.0) as usize
        } else {
            40
        };
        (lo, hi, nb)
    };
    let bw = (hi - lo) / nb as f64;
    let mut counts = vec![0u64; nb];
    for &v in vals.iter().filter(|v| v.is_finite() && **v <= hi) {
        let i = (((v - lo) / bw).floor().max(0.0) as usize).min(nb - 1);
        counts[i] += 1;
    }
    let range = hi - lo;
    let x0 = lo - 0.02 * range;
    let x1 = hi
        + if overflow > 0 {
            0.09 * range
        } else {
            0.02 * range
        };
    let cmax = counts
        .iter()
        .copied()
        .max()
        .unwrap_or(1)
        .max(overflow as u64)
        .max(1) as f64;
    let (y0, y1) = (0.7, cmax * 4.0);

    let mut chart = ChartBuilder::on(&plot)
        .caption(format!("{caption} (µs)"), (FONT, CAPTION_PX))
        .margin_left(8)
        .margin_right(24)
        .margin_top(4)
        .margin_bottom(4)
        .x_label_area_size(52)
        .y_label_area_size(118)
        .build_cartesian_2d(x0..x1, (y0..y1).log_scale())?;
    let xspan = x1 - x0;
    let xfmt = |v: &f64| fmt_tick(*v, xspan);
    let yfmt = |v: &f64| format!("{v:.0}");
    chart
        .configure_mesh()
        .x_desc("µs")
        .y_desc("ticks (log scale)")
        .label_style((FONT, LABEL_PX))
        .axis_desc_style((FONT, AXIS_DESC_PX))
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .x_labels(14)
        .bold_line_style(BLACK.mix(0.15))
        .light_line_style(BLACK.mix(0.04))
        .draw()?;
    chart.draw_series(
        counts
            .iter()
            .enumerate()
            .filter(|(_, &c)| c > 0)
            .map(|(i, &c)| {
                let a = lo + i as f64 * bw;
                Rectangle::new([(a, y0), (a + bw, c as f64)], J1.mix(0.8).filled())
            }),
    )?;
    let pa = chart.plotting_area();
    if overflow > 0 {
        let a = hi + 0.03 * range;
        let b = hi + 0.08 * range;
        pa.draw(&Rectangle::new(
            [(a, y0), (b, overflow as f64)],
            ORANGE.filled(),
        ))?;
        let ts = (FONT, 17)
            .into_font()
            .color(&ORANGE)
            .pos(Pos::new(HPos::Center, VPos::Bottom));
        pa.draw(
            &(EmptyElement::at((0.5 * (a + b), overflow as f64))
                + Text::new(format!("> {}", fmt_sig(hi)), (0, -4), ts)),
        )?;
    }
    let p50 = dashed(BLACK, 2);
    let p99 = LineStyle::new(J2, 2, Dash::Dotted);
    for (v, s) in [(st.p50, p50), (st.p99, p99)] {
        if v >= x0 && v <= x1 {
            let (on, off) = s.dash_pattern();
            pa.draw(&DashedPathElement::new(
                [(v, y0), (v, y1)],
                on,
                off,
                s.shape(),
            ))?;
        }
    }
    let main: Vec<Entry> = vec![
        ("p50".into(), Some((p50, Kind::Line))),
        ("p99".into(), Some((p99, Kind::Line))),
        (String::new(), None),
    ];
    let mut text = stat_lines(&st, "µs");
    text.push(format!("min = {} µs", fmt_sig(st.min)));
    if overflow > 0 {
        text.push(format!("{overflow} beyond {} µs", fmt_sig(hi)));
    }
    draw_side(&side, &main, &[], &text)
}

/// Per-tick compute times (and wake jitter) over time.
pub(super) fn timing(
    root: &Area,
    d: &Data,
    report: Option<&Report>,
    _: Option<&Thresholds>,
    suffix: &str,
) -> Result<()> {
    let body = title(
        root,
        &format!("Per-tick compute time of each process, and wake jitter (µs){suffix}"),
    )?;
    let torque = d.col("torque_present")?;
    let wake = d.col("wake_ns")?;
    let deadline = d.col("deadline_ns")?;
    let jitter = diff_us(wake, deadline, |_| true);
    let lockstep = report.is_some_and(|r| r.clock == "lockstep");
    let us = |name: &str, keep: &dyn Fn(usize) -> bool| -> Result<Vec<f64>> {
        let v = d.col(name)?;
        Ok(v.iter()
            .enumerate()
            .map(|(k, &x)| {
                if keep(k) && x > 0.0 {
                    x / 1000.0
                } else {
                    f64::NAN
                }
            })
            .collect())
    };
    let series: [(&str, &str, RGBColor, Vec<f64>); 4] = [
        (
            "Plant: integration of one tick (plant_compute_ns)",
            "plant",
            J1,
            us("plant_compute_ns", &|_| true)?,
        ),
        (
            "Controller: torque computation (controller_compute_ns)",
            "controller",
            J2,
            us("controller_compute_ns", &|k| torque[k] == 1.0)?,
        ),
        (
            "fdi: one diagnosis step (fdi_compute_ns)",
            "fdi",
            GREEN_D,
            us("fdi_compute_ns", &|k| d.fdi[k])?,
        ),
        (
            if lockstep {
                "Tick wake jitter: wake − deadline (meaningless in lockstep)"
            } else {
                "Tick wake jitter: wake − deadline (a late wake-up, not a slow step)"
            },
            "wake jitter",
            PURPLE,
            jitter,
        ),
    ];
    let mut panels = Vec::new();
    for (caption, label, c, v) in series {
        let st = stats(&v);
        let mut p = Panel::new(caption, "µs");
        match &st {
            Some(s) => {
                p.y_fixed = Some(pad_range(s.min.min(0.0), s.max));
                p.side = Side::LegendAndText(stat_lines(s, "µs"));
            }
            None => {
                p.note = Some("no data in this recording".into());
                p.y_fixed = Some((0.0, 1.0));
            }
        }
        p.traces
            .push(Trace::points(label, c, segments(d.t, &v, |_| true)));
        panels.push(p);
    }
    draw_rows(&body, d, panels, &[1.0, 1.0, 1.0, 1.0])
}
