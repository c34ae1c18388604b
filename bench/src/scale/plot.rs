//! The scale plots: latency against the number of viewers, latency and CPU against the payload
//! size (log-log, with the memcpy limit), and the stacks' jitter and CPU against their number.

use super::stats::fmt_bytes;
use super::{PayloadPoint, Scale, SubPoint};
use anyhow::Result;
use plotters::coord::ranged1d::Ranged;
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

const W: u32 = 1600;
const H: u32 = 800;
const FONT: &str = "sans-serif";
const IOX: RGBColor = RGBColor(31, 119, 180);
const UDS: RGBColor = RGBColor(214, 39, 40);
const LIMIT: RGBColor = RGBColor(40, 40, 40);
const GREEN: RGBColor = RGBColor(44, 160, 44);
const PURPLE: RGBColor = RGBColor(148, 103, 189);

/// Every file [`render`] can write.
pub(crate) const FILES: [&str; 3] = [
    "scale_subscribers.png",
    "scale_payload.png",
    "scale_stacks.png",
];

type Chart<'a, 'b, X, Y = X> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<X, Y>>;

/// A polyline with markers; p99-like series dashed. Points that are not finite (or, on a log
/// axis, not positive: `log`) are left out.
fn series<X: Ranged<ValueType = f64>, Y: Ranged<ValueType = f64>>(
    chart: &mut Chart<'_, '_, X, Y>,
    pts: &[(f64, f64)],
    color: RGBColor,
    dashed: bool,
    label: &str,
    log: bool,
) -> Result<()> {
    let pts: Vec<(f64, f64)> = pts
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite() && (!log || (*x > 0.0 && *y > 0.0)))
        .collect();
    let style = color.stroke_width(3);
    let anno = if dashed {
        chart.draw_series(DashedLineSeries::new(pts.clone(), 12, 8, style))?
    } else {
        chart.draw_series(LineSeries::new(pts.clone(), style))?
    };
    if dashed {
        anno.label(label).legend(move |(x, y)| {
            DashedPathElement::new(vec![(x, y), (x + 20, y)], 8, 5, color.stroke_width(3))
        });
    } else {
        anno.label(label).legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
        });
    }
    chart.draw_series(pts.iter().map(|&p| Circle::new(p, 5, color.filled())))?;
    Ok(())
}

fn legend<'a, 'b: 'a, X: Ranged<ValueType = f64>, Y: Ranged<ValueType = f64>>(
    chart: &mut Chart<'a, 'b, X, Y>,
) -> Result<()> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK.mix(0.5))
        .label_font((FONT, 17))
        .draw()?;
    Ok(())
}

fn max_of(it: impl Iterator<Item = f64>) -> f64 {
    it.filter(|v| v.is_finite()).fold(0.0, f64::max)
}

fn linear_panel(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    caption: &str,
    x_desc: &str,
    y_desc: &str,
    x_max: f64,
    y_max: f64,
    draw: impl FnOnce(&mut Chart<'_, '_, RangedCoordf64>) -> Result<()>,
) -> Result<()> {
    let mut c = ChartBuilder::on(area)
        .caption(caption, (FONT, 22))
        .margin(18)
        .x_label_area_size(55)
        .y_label_area_size(80)
        .build_cartesian_2d(-0.5..x_max + 0.5, 0.0..(y_max * 1.25).max(1.0))?;
    let int = |v: &f64| whole(*v);
    c.configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&int)
        .y_label_formatter(&int)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .light_line_style(BLACK.mix(0.04))
        .draw()?;
    draw(&mut c)?;
    legend(&mut c)
}

fn subscribers(s: &Scale, path: &Path) -> Result<bool> {
    let Some(sub) = &s.subscribers else {
        return Ok(false);
    };
    let root = BitMapBackend::new(path, (W, H)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(
        &format!(
            "State fan-out to N passive viewers: iceoryx2 vs Unix sockets ({}, median of {} × {} s)",
            s.sched, s.repeats, s.duration_s
        ),
        (FONT, 26),
    )?;
    let panels = root.split_evenly((1, 2));
    let x_max = sub.viewers.iter().copied().max().unwrap_or(1) as f64;
    let pts = |t: &str, f: fn(&SubPoint) -> f64| -> Vec<(f64, f64)> {
        sub.points
            .iter()
            .filter(|p| p.transport == t)
            .map(|p| (p.viewers as f64, f(p)))
            .collect()
    };
    type Get = fn(&SubPoint) -> f64;
    let panel = |area, caption: &str, p50: Get, p99: Get| -> Result<()> {
        let y_max = max_of(sub.points.iter().map(p99));
        linear_panel(
            area,
            caption,
            "extra viewers on the state service",
            "µs",
            x_max,
            y_max,
            |c| {
                series(c, &pts("iceoryx2", p50), IOX, false, "iceoryx2 p50", false)?;
                series(c, &pts("iceoryx2", p99), IOX, true, "iceoryx2 p99", false)?;
                series(
                    c,
                    &pts("unix_socket", p50),
                    UDS,
                    false,
                    "Unix socket p50",
                    false,
                )?;
                series(
                    c,
                    &pts("unix_socket", p99),
                    UDS,
                    true,
                    "Unix socket p99",
                    false,
                )
            },
        )
    };
    panel(
        &panels[0],
        "(a) state→torque round trip",
        |p| p.round_trip_us.p50,
        |p| p.round_trip_us.p99,
    )?;
    panel(
        &panels[1],
        "(b) state publish → last subscriber has it",
        |p| p.delivery_last_us.p50,
        |p| p.delivery_last_us.p99,
    )?;
    root.present()?;
    Ok(true)
}

fn payload(s: &Scale, path: &Path) -> Result<bool> {
    let Some(pl) = &s.payload else {
        return Ok(false);
    };
    let root = BitMapBackend::new(path, (W, H)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(
        &format!(
            "Payload size at 100 Hz: iceoryx2 zero-copy vs Unix stream socket, every byte written and read ({}, median of {} × {} s)",
            s.sched, s.repeats, s.duration_s
        ),
        (FONT, 24),
    )?;
    let panels = root.split_evenly((1, 2));
    let x0 = pl.sizes.iter().copied().min().unwrap_or(64) as f64 / 1.5;
    let x1 = pl.sizes.iter().copied().max().unwrap_or(64) as f64 * 1.5;
    let pts = |t: &str, f: fn(&PayloadPoint) -> f64| -> Vec<(f64, f64)> {
        pl.points
            .iter()
            .filter(|p| p.transport == t)
            .map(|p| (p.bytes as f64, f(p)))
            .collect()
    };
    let memcpy = pts("iceoryx2", |p| p.memcpy_us);
    let sizes = pl
        .sizes
        .iter()
        .map(|&b| fmt_bytes(b))
        .collect::<Vec<_>>()
        .join(", ");
    // The axis ticks are decades; the points are the binary sizes measured (the table's).
    let xfmt = |v: &f64| decimal_bytes(*v);
    let yfmt = |v: &f64| {
        if *v >= 1.0 {
            format!("{v:.0}")
        } else {
            format!("{v}")
        }
    };
    type Get = fn(&PayloadPoint) -> f64;
    let panel = |area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
                 caption: &str,
                 y_desc: &str,
                 lines: &[(&str, Get, RGBColor, bool, &str)]|
     -> Result<()> {
        let all: Vec<f64> = lines
            .iter()
            .flat_map(|(t, f, ..)| pts(t, *f).into_iter().map(|p| p.1))
            .chain(memcpy.iter().map(|p| p.1))
            .filter(|v| *v > 0.0 && v.is_finite())
            .collect();
        let lo = all.iter().copied().fold(f64::INFINITY, f64::min).min(1.0) / 2.0;
        let hi = max_of(all.iter().copied()).max(10.0) * 3.0;
        let mut c = ChartBuilder::on(area)
            .caption(caption, (FONT, 22))
            .margin(18)
            .x_label_area_size(55)
            .y_label_area_size(80)
            .build_cartesian_2d((x0..x1).log_scale(), (lo..hi).log_scale())?;
        c.configure_mesh()
            .x_desc(format!(
                "payload per sample (log scale; points at {})",
                sizes
            ))
            .y_desc(y_desc)
            .x_label_formatter(&xfmt)
            .y_label_formatter(&yfmt)
            .label_style((FONT, 16))
            .axis_desc_style((FONT, 18))
            .light_line_style(BLACK.mix(0.04))
            .draw()?;
        for (t, f, color, dashed, label) in lines {
            series(&mut c, &pts(t, *f), *color, *dashed, label, true)?;
        }
        series(
            &mut c,
            &memcpy,
            LIMIT,
            true,
            "one memcpy of the size (limit)",
            true,
        )?;
        legend(&mut c)
    };
    panel(
        &panels[0],
        "(a) one-way: send → whole sample in the receiver's hands",
        "µs (log scale)",
        &[
            ("iceoryx2", |p| p.one_way_us.p50, IOX, false, "iceoryx2 p50"),
            ("iceoryx2", |p| p.one_way_us.p99, IOX, true, "iceoryx2 p99"),
            (
                "unix_socket",
                |p| p.one_way_us.p50,
                UDS,
                false,
                "Unix socket p50",
            ),
            (
                "unix_socket",
                |p| p.one_way_us.p99,
                UDS,
                true,
                "Unix socket p99",
            ),
        ],
    )?;
    panel(
        &panels[1],
        "(b) CPU per sample, sender + receiver (write + send + read)",
        "µs of CPU (log scale)",
        &[
            ("iceoryx2", |p| p.cpu_us_per_sample, IOX, false, "iceoryx2"),
            (
                "unix_socket",
                |p| p.cpu_us_per_sample,
                UDS,
                false,
                "Unix socket",
            ),
        ],
    )?;
    root.present()?;
    Ok(true)
}

fn stacks(s: &Scale, path: &Path) -> Result<bool> {
    let Some(st) = &s.stacks else {
        return Ok(false);
    };
    let root = BitMapBackend::new(path, (W, H)).into_drawing_area();
    root.fill(&WHITE)?;
    let misses: Vec<String> = st
        .points
        .iter()
        .map(|p| format!("{}: {}", p.stacks, p.deadline_misses))
        .collect();
    let root = root.titled(
        &format!(
            "N complete stacks at once at 100 Hz ({}, {} s each; deadline misses per N — {})",
            s.sched,
            s.stack_duration_s,
            misses.join(", ")
        ),
        (FONT, 24),
    )?;
    let panels = root.split_evenly((1, 2));
    let x_max = st.counts.iter().copied().max().unwrap_or(1) as f64;
    let pts = |f: fn(&super::StackPoint) -> f64| -> Vec<(f64, f64)> {
        st.points.iter().map(|p| (p.stacks as f64, f(p))).collect()
    };
    let y_max = max_of(st.points.iter().map(|p| p.tick_jitter_p999_us_worst)).max(max_of(
        st.points.iter().map(|p| p.state_to_torque_p99_us_worst),
    ));
    let bare = st.bare_pair_round_trip_us.p99;
    // Log y: the p99.9 of a shared VM is a host stall, an order above the p99s.
    let lo = st
        .points
        .iter()
        .map(|p| {
            p.tick_jitter_p99_us_worst
                .min(p.state_to_torque_p99_us_worst)
        })
        .chain([bare])
        .filter(|v| *v > 0.0)
        .fold(f64::INFINITY, f64::min);
    let lo = if lo.is_finite() { lo / 2.0 } else { 1.0 };
    let mut c = ChartBuilder::on(&panels[0])
        .caption("(a) latency, worst stack (log scale)", (FONT, 22))
        .margin(18)
        .x_label_area_size(55)
        .y_label_area_size(80)
        .build_cartesian_2d(
            0.5..x_max + 0.5,
            (lo..(y_max * 3.0).max(lo * 10.0)).log_scale(),
        )?;
    let int = |v: &f64| whole(*v);
    c.configure_mesh()
        .x_desc("stacks running")
        .y_desc("µs (log scale)")
        .x_label_formatter(&int)
        .y_label_formatter(&int)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .light_line_style(BLACK.mix(0.04))
        .draw()?;
    series(
        &mut c,
        &pts(|p| p.tick_jitter_p99_us_worst),
        IOX,
        false,
        "tick jitter p99",
        true,
    )?;
    series(
        &mut c,
        &pts(|p| p.tick_jitter_p999_us_worst),
        IOX,
        true,
        "tick jitter p99.9",
        true,
    )?;
    series(
        &mut c,
        &pts(|p| p.state_to_torque_p99_us_worst),
        UDS,
        false,
        "state→torque p99",
        true,
    )?;
    let flat: Vec<(f64, f64)> = st.counts.iter().map(|&n| (n as f64, bare)).collect();
    series(
        &mut c,
        &flat,
        LIMIT,
        true,
        "bare iceoryx2 pair p99 (same run)",
        true,
    )?;
    legend(&mut c)?;
    // The cores' busy time is in the table, not here: on a shared machine it is the other
    // tenants' as much as the stacks'.
    let y2 = max_of(
        st.points
            .iter()
            .map(|p| p.cpu_pct_per_stack * p.stacks as f64),
    )
    .max(5.0);
    linear_panel(
        &panels[1],
        "(b) CPU",
        "stacks running",
        "% of one core",
        x_max,
        y2,
        |c| {
            series(
                c,
                &pts(|p| p.cpu_pct_per_stack),
                GREEN,
                false,
                "CPU per stack (its 4 processes)",
                false,
            )?;
            series(
                c,
                &pts(|p| p.cpu_pct_per_stack * p.stacks as f64),
                PURPLE,
                false,
                "all stacks together",
                false,
            )
        },
    )?;
    root.present()?;
    Ok(true)
}

/// An axis label for whole numbers only (the counts of viewers and stacks; µs on a linear
/// axis), so that a fractional tick does not repeat its neighbour's label.
fn whole(v: f64) -> String {
    if (v - v.round()).abs() < 1e-6 {
        format!("{}", v.round() as i64)
    } else {
        String::new()
    }
}

/// 100 B, 10 kB, 1 MB: the decades of a log axis.
fn decimal_bytes(v: f64) -> String {
    let r = v.round();
    if r >= 1e6 {
        format!("{} MB", r / 1e6)
    } else if r >= 1e3 {
        format!("{} kB", r / 1e3)
    } else {
        format!("{r} B")
    }
}

/// Renders the plots of the sections that ran into `dir`; returns the files written.
pub(crate) fn render(s: &Scale, dir: &Path) -> Result<Vec<PathBuf>> {
    type Fig = fn(&Scale, &Path) -> Result<bool>;
    let figs: [Fig; 3] = [subscribers, payload, stacks];
    let mut out = vec![];
    for (name, fig) in FILES.iter().zip(figs) {
        let p = dir.join(name);
        if fig(s, &p)? {
            out.push(p);
        }
    }
    Ok(out)
}
