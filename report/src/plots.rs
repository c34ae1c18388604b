//! PNG plots of a recorded run (the paper's Figures 3–6 plus gains, latency/jitter and timing).
//!
//! Every time plot shares the time axis `t` (s) of the recording and marks, where known, the
//! first fault (first tick with `alpha1_true` or `alpha2_true` > 0, dashed black line), the first
//! alarm of the fdi (dotted purple) and the first isolation (solid green).
//!
//! The plots are meant to be read by a control engineer: each panel names the quantity and its
//! unit, legends sit beside the panel (never on top of the data), a start-up transient that would
//! squash the rest of a trace is left off-scale (and the caption says so), long runs are decimated
//! per pixel column keeping each column's minimum and maximum, so no spike is lost.

use crate::metrics::Report;
use crate::record::Recording;
use anyhow::{Context, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};

/// Size of every figure, in pixels.
pub const WIDTH: u32 = 1600;
pub const HEIGHT: u32 = 1000;

/// The files written by [`render`], in the order they were written.
#[derive(Debug, Clone, Default)]
pub struct PlotSet {
    pub files: Vec<PathBuf>,
}

/// Residual thresholds of the fdi, per joint as (low, high): position residual (rad), velocity
/// residual (rad/s) and derivative of the position residual (rad/s).
/// Residual bands of the fdi that ran (the same type the fdi calibrates).
pub use fdi::detect::Thresholds;

/// Renders every plot of a recorded run into `out_dir`. `report` may be None (then skip anything
/// that needs it).
pub fn render(rec: &Recording, report: Option<&Report>, out_dir: &Path) -> Result<PlotSet> {
    render_with(rec, report, None, out_dir)
}

/// The files [`render`] writes, in this order (`fig5_residuals.png` only for a run with an fdi).
pub const FILES: [&str; 7] = [
    "fig3_trajectories.png",
    "fig4_torques.png",
    "fig5_residuals.png",
    "fig6_fault_approximation.png",
    "gains.png",
    "latency_jitter.png",
    "timing.png",
];

/// [`render`], with the fdi's residual thresholds drawn into the residual plot when given.
pub fn render_with(
    rec: &Recording,
    report: Option<&Report>,
    thresholds: Option<&Thresholds>,
    out_dir: &Path,
) -> Result<PlotSet> {
    if rec.is_empty() {
        anyhow::bail!("the recording has no ticks: nothing to plot");
    }
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create plot directory {}", out_dir.display()))?;
    let d = Data::new(rec)?;
    let suffix = report.map(run_suffix).unwrap_or_default();
    let mut set = PlotSet::default();

    type Fig = fn(&Area, &Data, Option<&Report>, Option<&Thresholds>, &str) -> Result<()>;
    let figs: [(Fig, bool); 7] = [
        (fig3_trajectories, true),
        (fig4_torques, true),
        (fig5_residuals, d.has_fdi),
        (fig6_fault_approx, true),
        (gains, true),
        (latency_jitter, true),
        (timing, true),
    ];
    for (name, (fig, wanted)) in FILES.into_iter().zip(figs) {
        if !wanted {
            continue;
        }
        let path = out_dir.join(name);
        draw_file(&path, |root| fig(root, &d, report, thresholds, &suffix))
            .with_context(|| format!("cannot render plot {}", path.display()))?;
        set.files.push(path);
    }
    Ok(set)
}

// ---------------------------------------------------------------------------------------------
// Data access

/// The columns the plots use, with the run's events.
struct Data<'a> {
    rec: &'a Recording,
    t: &'a [f64],
    /// fdi_present == 1, per tick.
    fdi: Vec<bool>,
    has_fdi: bool,
    ev: Events,
    x: (f64, f64),
}

impl<'a> Data<'a> {
    fn new(rec: &'a Recording) -> Result<Self> {
        let t = rec.col("t")?;
        let fdi: Vec<bool> = rec.col("fdi_present")?.iter().map(|&v| v == 1.0).collect();
        let has_fdi = fdi.iter().any(|&b| b);
        let ev = Events::find(rec, t, &fdi)?;
        let (lo, hi) = finite_min_max(t.iter().copied()).unwrap_or((0.0, 1.0));
        let x = if hi - lo > 1e-9 {
            (lo, hi)
        } else {
            (lo - 0.01, hi + 0.01)
        };
        Ok(Self {
            rec,
            t,
            fdi,
            has_fdi,
            ev,
            x,
        })
    }

    fn col(&self, name: &str) -> Result<&'a [f64]> {
        Ok(self.rec.col(name)?)
    }

    /// (t, y) of every tick, one segment.
    fn series(&self, name: &str) -> Result<Segs> {
        let y = self.col(name)?;
        Ok(segments(self.t, y, |_| true))
    }

    /// (t, y) of the ticks with fdi output, split into segments at the gaps.
    fn fdi_series(&self, name: &str) -> Result<Segs> {
        let y = self.col(name)?;
        Ok(segments(self.t, y, |k| self.fdi[k]))
    }

    /// Zero-order-hold rendering of sampled-and-held signals, where a tick is wide enough to see
    /// it (a few hundred ticks); beyond that the hold is below a pixel and the plain polyline is
    /// drawn.
    fn steps(&self, segs: Segs) -> Segs {
        if self.t.len() <= 250 {
            steps(segs)
        } else {
            segs
        }
    }

    /// Start of the window used for y ranges that leave a start-up transient off-scale: the
    /// first quarter of the run, at most 5 s; none for a run too short to have a transient.
    fn settle(&self) -> Option<f64> {
        (self.t.len() >= 200).then(|| self.x.0 + (0.25 * (self.x.1 - self.x.0)).min(5.0))
    }
}

/// Splits (t, y) into segments of consecutive ticks where `keep` holds and both are finite.
fn segments(t: &[f64], y: &[f64], keep: impl Fn(usize) -> bool) -> Segs {
    let mut out = Vec::new();
    let mut cur = Vec::new();
    for (k, (&x, &v)) in t.iter().zip(y).enumerate() {
        if keep(k) && x.is_finite() && v.is_finite() {
            cur.push((x, v));
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// Zero-order-hold rendering: each value holds until the next sample.
fn steps(segs: Segs) -> Segs {
    segs.into_iter()
        .map(|s| {
            let mut o = Vec::with_capacity(2 * s.len());
            for (i, &(x, y)) in s.iter().enumerate() {
                o.push((x, y));
                if let Some(&(xn, _)) = s.get(i + 1) {
                    o.push((xn, y));
                }
            }
            o
        })
        .collect()
}

/// The run's events: first fault, first alarm, first isolation.
#[derive(Debug, Clone, Default)]
struct Events {
    /// (t, joint, alpha)
    fault: Option<(f64, u32, f64)>,
    detect: Option<f64>,
    /// (t, joint)
    isolate: Option<(f64, u32)>,
}

impl Events {
    fn find(rec: &Recording, t: &[f64], fdi: &[bool]) -> Result<Self> {
        let a1 = rec.col("alpha1_true")?;
        let a2 = rec.col("alpha2_true")?;
        let alarm = rec.col("alarm")?;
        let iso = rec.col("isolated_joint")?;
        let fault = (0..t.len()).find_map(|k| {
            if a1[k] > 0.0 {
                Some((t[k], 1, a1[k]))
            } else if a2[k] > 0.0 {
                Some((t[k], 2, a2[k]))
            } else {
                None
            }
        });
        let detect = (0..t.len())
            .find(|&k| fdi[k] && alarm[k] == 1.0)
            .map(|k| t[k]);
        let isolate = (0..t.len())
            .find(|&k| fdi[k] && iso[k] != 0.0)
            .map(|k| (t[k], iso[k] as u32));
        Ok(Self {
            fault,
            detect,
            isolate,
        })
    }

    /// (t, on-plot label, legend label, style) of each known event.
    fn lines(&self) -> Vec<(f64, String, &'static str, LineStyle)> {
        let mut v = Vec::new();
        let rel = |t: f64| match self.fault {
            Some((tf, _, _)) => format!(" +{:.2} s", t - tf),
            None => String::new(),
        };
        if let Some((t, j, a)) = self.fault {
            v.push((
                t,
                format!("fault j{j} α={a:.2}"),
                "fault",
                LineStyle::new(BLACK, 2, Dash::Dashed),
            ));
        }
        if let Some(t) = self.detect {
            v.push((
                t,
                format!("detected{}", rel(t)),
                "detection",
                LineStyle::new(PURPLE, 2, Dash::Dotted),
            ));
        }
        if let Some((t, j)) = self.isolate {
            v.push((
                t,
                format!("isolated j{j}{}", rel(t)),
                "isolation",
                LineStyle::new(GREEN_D, 2, Dash::Solid),
            ));
        }
        v
    }
}

fn run_suffix(r: &Report) -> String {
    let mut s = format!("  [{} clock", r.clock);
    if !r.ftc.is_empty() {
        s.push_str(&format!(", ftc {}", r.ftc));
    }
    s.push_str(&format!(", seed {}]", r.seed));
    s
}

// ---------------------------------------------------------------------------------------------
// Styles

const J1: RGBColor = RGBColor(31, 119, 180);
const J2: RGBColor = RGBColor(214, 39, 40);
const ORANGE: RGBColor = RGBColor(255, 127, 14);
const PURPLE: RGBColor = RGBColor(148, 103, 189);
const GREEN_D: RGBColor = RGBColor(44, 160, 44);
const GREY: RGBColor = RGBColor(110, 110, 110);
const FONT: &str = "sans-serif";
const TITLE_PX: u32 = 30;
const CAPTION_PX: u32 = 22;
const AXIS_DESC_PX: u32 = 20;
const LABEL_PX: u32 = 18;
const LEGEND_W: u32 = 270;
/// Buckets of the min/max decimation (about one per pixel column).
const BUCKETS: usize = 1600;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Dash {
    Solid,
    Dashed,
    Dotted,
}

#[derive(Debug, Clone, Copy)]
struct LineStyle {
    color: RGBColor,
    width: u32,
    dash: Dash,
}

impl LineStyle {
    fn new(color: RGBColor, width: u32, dash: Dash) -> Self {
        Self { color, width, dash }
    }
    fn shape(&self) -> ShapeStyle {
        self.color.stroke_width(self.width)
    }
    fn dash_pattern(&self) -> (u32, u32) {
        match self.dash {
            Dash::Solid => (1, 0),
            Dash::Dashed => (12, 7),
            Dash::Dotted => (4, 5),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Panels of time plots

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Polylines: (t, value) points, one vector per unbroken stretch.
type Segs = Vec<Vec<(f64, f64)>>;

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Line,
    Points,
}

struct Trace {
    label: String,
    style: LineStyle,
    kind: Kind,
    segs: Segs,
}

impl Trace {
    fn line(label: impl Into<String>, style: LineStyle, segs: Segs) -> Self {
        Self {
            label: label.into(),
            style,
            kind: Kind::Line,
            segs,
        }
    }
    fn points(label: impl Into<String>, color: RGBColor, segs: Segs) -> Self {
        Self {
            label: label.into(),
            style: LineStyle::new(color, 1, Dash::Solid),
            kind: Kind::Points,
            segs,
        }
    }
    fn is_empty(&self) -> bool {
        self.segs.iter().all(Vec::is_empty)
    }
}

struct HLine {
    y: f64,
    label: String,
    style: LineStyle,
}

/// Where the side column of a panel gets its entries from.
enum Side {
    None,
    Legend,
    /// Legend entries followed by extra text lines (statistics).
    LegendAndText(Vec<String>),
}

struct Panel {
    caption: String,
    y_desc: String,
    traces: Vec<Trace>,
    hlines: Vec<HLine>,
    y_fixed: Option<(f64, f64)>,
    /// Compute the y range from t ≥ this when the earlier part would squash the rest.
    settle: Option<f64>,
    /// Label the event lines (fault, detection, isolation) in this panel.
    event_labels: bool,
    side: Side,
    /// Label the time axis ("t (s)").
    x_desc: bool,
    /// Text drawn in the middle of the panel (e.g. "no data").
    note: Option<String>,
}

impl Panel {
    fn new(caption: impl Into<String>, y_desc: impl Into<String>) -> Self {
        Self {
            caption: caption.into(),
            y_desc: y_desc.into(),
            traces: Vec::new(),
            hlines: Vec::new(),
            y_fixed: None,
            settle: None,
            event_labels: true,
            side: Side::Legend,
            x_desc: true,
            note: None,
        }
    }
    fn trace(mut self, t: Trace) -> Self {
        self.traces.push(t);
        self
    }
    fn settle(mut self, t: Option<f64>) -> Self {
        self.settle = t;
        self
    }
    fn y_fixed(mut self, lo: f64, hi: f64) -> Self {
        self.y_fixed = Some((lo, hi));
        self
    }
    fn side(mut self, s: Side) -> Self {
        self.side = s;
        self
    }
}

fn draw_file(path: &Path, f: impl FnOnce(&Area) -> Result<()>) -> Result<()> {
    let root = BitMapBackend::new(path, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE)?;
    f(&root)?;
    root.present()?;
    Ok(())
}

fn title<'a>(root: &Area<'a>, text: &str) -> Result<Area<'a>> {
    Ok(root.titled(text, (FONT, TITLE_PX))?)
}

/// Splits `area` vertically into panels of the given relative heights.
fn rows<'a>(area: &Area<'a>, weights: &[f64]) -> Vec<Area<'a>> {
    let h = area.dim_in_pixel().1 as f64;
    let total: f64 = weights.iter().sum();
    let mut acc = 0.0;
    let mut breaks = Vec::new();
    for w in &weights[..weights.len().saturating_sub(1)] {
        acc += w;
        breaks.push((h * acc / total).round() as i32);
    }
    area.split_by_breakpoints(Vec::<i32>::new(), breaks)
}

fn finite_min_max(it: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    it.filter(|v| v.is_finite()).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// A range padded by 6 % on each side; a zero range is widened around its value.
fn pad_range(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    let mag = lo.abs().max(hi.abs());
    if span <= (1e-12 * mag).max(f64::MIN_POSITIVE) {
        let c = 0.5 * (lo + hi);
        let p = if c.abs() > 1e-12 { c.abs() * 0.1 } else { 1.0 };
        return (c - p, c + p);
    }
    (lo - 0.06 * span, hi + 0.06 * span)
}

/// Min/max decimation per x bucket, keeping the first and last point of each bucket too.
fn decimate(seg: &[(f64, f64)], x: (f64, f64)) -> Vec<(f64, f64)> {
    if seg.len() <= 4 * BUCKETS {
        return seg.to_vec();
    }
    let w = (x.1 - x.0).max(1e-12);
    let bucket = |px: f64| (((px - x.0) / w * BUCKETS as f64) as i64).clamp(0, BUCKETS as i64);
    let mut out = Vec::with_capacity(4 * BUCKETS + 4);
    let mut i = 0;
    while i < seg.len() {
        let b = bucket(seg[i].0);
        let mut j = i;
        let (mut imin, mut imax) = (i, i);
        while j < seg.len() && bucket(seg[j].0) == b {
            if seg[j].1 < seg[imin].1 {
                imin = j;
            }
            if seg[j].1 > seg[imax].1 {
                imax = j;
            }
            j += 1;
        }
        let mut idx = [i, imin, imax, j - 1];
        idx.sort_unstable();
        let mut last = usize::MAX;
        for k in idx {
            if k != last {
                out.push(seg[k]);
                last = k;
            }
        }
        i = j;
    }
    out
}

/// Clips a polyline to lo ≤ y ≤ hi, splitting it where it leaves the band.
fn clip_y(seg: &[(f64, f64)], lo: f64, hi: f64) -> Segs {
    let inside = |p: (f64, f64)| p.1 >= lo && p.1 <= hi;
    let mut out: Segs = Vec::new();
    if seg.len() == 1 {
        if inside(seg[0]) {
            out.push(vec![seg[0]]);
        }
        return out;
    }
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for w in seg.windows(2) {
        let (a, b) = (w[0], w[1]);
        let dy = b.1 - a.1;
        let (t0, t1) = if dy == 0.0 {
            if inside(a) {
                (0.0, 1.0)
            } else {
                (1.0, 0.0)
            }
        } else {
            let ta = (lo - a.1) / dy;
            let tb = (hi - a.1) / dy;
            (ta.min(tb).max(0.0), ta.max(tb).min(1.0))
        };
        if t0 > t1 {
            if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
            continue;
        }
        let at = |t: f64| {
            if t <= 0.0 {
                a
            } else if t >= 1.0 {
                b
            } else {
                (a.0 + t * (b.0 - a.0), a.1 + t * dy)
            }
        };
        let (p, q) = (at(t0), at(t1));
        if t0 > 0.0 && !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
        if cur.is_empty() {
            cur.push(p);
        }
        cur.push(q);
        if t1 < 1.0 {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// Formats an axis tick given the axis span, with as many decimals as the span needs.
fn fmt_tick(v: f64, span: f64) -> String {
    let mag = v.abs();
    if v == 0.0 || mag < span * 1e-9 {
        return "0".to_string();
    }
    if mag >= 1e5 || (mag < 1e-3 && span < 1e-2) || span < 1e-4 {
        return trim_sci(&format!("{v:.2e}"));
    }
    let step = span / 6.0;
    let decimals = if step >= 1.0 {
        0
    } else {
        ((-step.log10()).ceil() as usize).min(6)
    };
    trim_zeros(format!("{v:.decimals$}"))
}

/// "0.50" → "0.5", "2.00" → "2".
fn trim_zeros(s: String) -> String {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// "3.00e-4" → "3e-4", "2.50e-5" → "2.5e-5".
fn trim_sci(s: &str) -> String {
    match s.split_once('e') {
        Some((m, e)) => format!("{}e{e}", trim_zeros(m.to_string())),
        None => s.to_string(),
    }
}

/// Formats a positive value with about three significant digits.
fn fmt_sig(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".to_string()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.2e}")
    } else if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

type Plot<'a> = DrawingArea<BitMapBackend<'a>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws a polyline, solid or dashed. Plotters strokes a path wider than one pixel as one polygon
/// with mitred joins, and a join that turns back on itself (a min/max-decimated trace, or noise
/// denser than the pixels) throws a spike across the whole image; so the path is drawn in pieces
/// that never turn by more than 90° on screen, and points that fall on the same pixel are
/// merged.
fn draw_dashed_path(pa: &Plot, pts: &[(f64, f64)], style: &LineStyle) -> Result<()> {
    for piece in split_sharp_turns(pts, |p| pa.map_coordinate(p)) {
        if piece.len() < 2 {
            continue;
        }
        if style.dash == Dash::Solid {
            pa.draw(&PathElement::new(piece, style.shape()))?;
        } else {
            let (on, off) = style.dash_pattern();
            pa.draw(&DashedPathElement::new(
                piece.iter().copied(),
                on,
                off,
                style.shape(),
            ))?;
        }
    }
    Ok(())
}

/// Splits a polyline (in data coordinates) where, in pixels, it turns by more than 90°; drops
/// points that land on the pixel of the point before.
fn split_sharp_turns(pts: &[(f64, f64)], to_px: impl Fn(&(f64, f64)) -> (i32, i32)) -> Segs {
    let mut out: Segs = Vec::new();
    let Some(&first) = pts.first() else {
        return out;
    };
    let mut cur = vec![first];
    let mut last = first;
    let mut last_px = to_px(&first);
    let mut last_dir: Option<(i64, i64)> = None;
    for &p in &pts[1..] {
        let px = to_px(&p);
        let dir = (
            i64::from(px.0) - i64::from(last_px.0),
            i64::from(px.1) - i64::from(last_px.1),
        );
        if dir == (0, 0) {
            continue;
        }
        if let Some(ld) = last_dir {
            if ld.0 * dir.0 + ld.1 * dir.1 < 0 {
                out.push(std::mem::replace(&mut cur, vec![last]));
            }
        }
        cur.push(p);
        last = p;
        last_px = px;
        last_dir = Some(dir);
    }
    out.push(cur);
    out
}

fn draw_panel(area: &Area, p: &Panel, d: &Data) -> Result<()> {
    let x = d.x;
    let (w, _) = area.dim_in_pixel();
    let (plot, side) = match p.side {
        Side::None => (area.clone(), None),
        _ => {
            let (a, b) = area.split_horizontally(w.saturating_sub(LEGEND_W));
            (a, Some(b))
        }
    };

    let traces: Vec<(&Trace, Segs)> = p
        .traces
        .iter()
        .map(|tr| (tr, tr.segs.iter().map(|s| decimate(s, x)).collect()))
        .collect();

    // y range: every trace and every threshold; a start-up transient that would squash the
    // rest of the traces is left off-scale.
    let mut clipped = false;
    let (ylo, yhi) = if let Some(r) = p.y_fixed {
        r
    } else {
        let pts = || traces.iter().flat_map(|(_, s)| s.iter().flatten()).copied();
        let hl = finite_min_max(p.hlines.iter().map(|h| h.y));
        let with_h = |r: Option<(f64, f64)>| match (r, hl) {
            (Some(a), Some(b)) => Some((a.0.min(b.0), a.1.max(b.1))),
            (a, b) => a.or(b),
        };
        let full = with_h(finite_min_max(pts().map(|pt| pt.1)));
        let late = p
            .settle
            .and_then(|ts| with_h(finite_min_max(pts().filter(|pt| pt.0 >= ts).map(|pt| pt.1))));
        let r = match (full, late) {
            (Some(f), Some(l)) if (f.1 - f.0) > 3.0 * (l.1 - l.0) && l.1 > l.0 => {
                clipped = true;
                l
            }
            (Some(f), _) => f,
            (None, _) => (0.0, 1.0),
        };
        pad_range(r.0, r.1)
    };
    let span = yhi - ylo;

    let mut caption = p.caption.clone();
    if clipped {
        caption.push_str("  (start-up off-scale)");
    }
    let mut chart = ChartBuilder::on(&plot)
        .caption(caption, (FONT, CAPTION_PX))
        .margin_left(8)
        .margin_right(24)
        .margin_top(4)
        .margin_bottom(4)
        .x_label_area_size(if p.x_desc { 52 } else { 30 })
        .y_label_area_size(118)
        .build_cartesian_2d(x.0..x.1, ylo..yhi)?;
    let yfmt = |v: &f64| fmt_tick(*v, span);
    let xspan = x.1 - x.0;
    let xfmt = |v: &f64| fmt_tick(*v, xspan);
    let mut mesh = chart.configure_mesh();
    mesh.y_desc(p.y_desc.as_str())
        .label_style((FONT, LABEL_PX))
        .axis_desc_style((FONT, AXIS_DESC_PX))
        .y_label_formatter(&yfmt)
        .x_label_formatter(&xfmt)
        .x_labels(14)
        .y_labels(6)
        .bold_line_style(BLACK.mix(0.15))
        .light_line_style(BLACK.mix(0.04));
    if p.x_desc {
        mesh.x_desc("t (s)");
    }
    mesh.draw()?;

    let pa = &chart.plotting_area().clone();
    // Horizontal reference lines (thresholds), labelled at the right end.
    for h in &p.hlines {
        if !(h.y.is_finite() && h.y >= ylo && h.y <= yhi) {
            continue;
        }
        draw_dashed_path(pa, &[(x.0, h.y), (x.1, h.y)], &h.style)?;
        // Upper lines are labelled below, lower ones above: the label stays inside the panel.
        let upper = h.y > 0.5 * (ylo + yhi);
        let style = (FONT, LABEL_PX)
            .into_font()
            .color(&h.style.color)
            .pos(Pos::new(
                HPos::Right,
                if upper { VPos::Top } else { VPos::Bottom },
            ));
        let dy = if upper { 4 } else { -3 };
        pa.draw(&(EmptyElement::at((x.1, h.y)) + Text::new(h.label.clone(), (-6, dy), style)))?;
    }
    // Data.
    for (tr, segs) in &traces {
        for s in segs {
            match tr.kind {
                Kind::Points => {
                    let c = tr.style.color;
                    chart.draw_series(
                        s.iter()
                            .filter(|pt| pt.1 >= ylo && pt.1 <= yhi)
                            .map(|&pt| Circle::new(pt, 2, c.filled())),
                    )?;
                }
                Kind::Line => {
                    for c in clip_y(s, ylo, yhi) {
                        if c.len() == 1 {
                            let col = tr.style.color;
                            chart.draw_series(std::iter::once(Circle::new(
                                c[0],
                                3,
                                col.filled(),
                            )))?;
                        } else {
                            draw_dashed_path(pa, &c, &tr.style)?;
                        }
                    }
                }
            }
        }
    }
    // Events: the lines everywhere, their labels (on a white ground) where asked for.
    let events: Vec<_> =
        d.ev.lines()
            .into_iter()
            .filter(|e| e.0 >= x.0 && e.0 <= x.1 && p.note.is_none())
            .collect();
    for (row, (t, label, _, style)) in events.iter().enumerate() {
        draw_dashed_path(pa, &[(*t, ylo), (*t, yhi)], style)?;
        if !p.event_labels {
            continue;
        }
        let right = (*t - x.0) > 0.75 * (x.1 - x.0);
        let ts = (FONT, 17).into_font().color(&style.color).pos(Pos::new(
            if right { HPos::Right } else { HPos::Left },
            VPos::Top,
        ));
        let (tw, th) = pa
            .estimate_text_size(label, &ts)
            .unwrap_or((8 * label.len() as u32, 17));
        let (tw, th) = (tw as i32, th as i32);
        let dx = if right { -6 } else { 6 };
        let dy = 4 + 21 * row as i32;
        let (bx0, bx1) = if right {
            (dx - tw - 3, dx + 3)
        } else {
            (dx - 3, dx + tw + 3)
        };
        pa.draw(
            &(EmptyElement::at((*t, yhi))
                + Rectangle::new(
                    [(bx0, dy - 1), (bx1, dy + th + 2)],
                    WHITE.mix(0.85).filled(),
                )
                + Text::new(label.clone(), (dx, dy), ts)),
        )?;
    }
    if let Some(n) = &p.note {
        let ts = (FONT, 26)
            .into_font()
            .color(&GREY)
            .pos(Pos::new(HPos::Center, VPos::Center));
        pa.draw(&Text::new(
            n.clone(),
            (0.5 * (x.0 + x.1), 0.5 * (ylo + yhi)),
            ts,
        ))?;
    }

    // Side column: legend (+ text).
    if let Some(side) = side {
        let mut main: Vec<Entry> = p
            .traces
            .iter()
            .filter(|t| !t.is_empty())
            .map(|t| (t.label.clone(), Some((t.style, t.kind))))
            .collect();
        for h in &p.hlines {
            if !main.iter().any(|e| e.0 == h.label) {
                main.push((h.label.clone(), Some((h.style, Kind::Line))));
            }
        }
        let ev: Vec<Entry> = events
            .iter()
            .map(|(_, _, name, style)| (name.to_string(), Some((*style, Kind::Line))))
            .collect();
        let text: &[String] = match &p.side {
            Side::LegendAndText(lines) => lines,
            _ => &[],
        };
        draw_side(&side, &main, &ev, text)?;
    }
    Ok(())
}

/// A legend entry: label and, for a line or marker, its style.
type Entry = (String, Option<(LineStyle, Kind)>);

/// Draws a panel's side column: the main entries, then the text lines, then (if they fit) the
/// event entries.
fn draw_side(side: &Area, main: &[Entry], events: &[Entry], text: &[String]) -> Result<()> {
    let top = 40;
    let (_, h) = side.dim_in_pixel();
    let avail = (h as i32 - top - 10).max(0);
    let text_entries: Vec<Entry> = text.iter().map(|l| (l.clone(), None)).collect();
    let fits = |n: usize| n as i32 * 21 <= avail;
    let mut entries: Vec<&Entry> = main.iter().collect();
    if fits(entries.len() + events.len() + text.len()) {
        entries.extend(events);
    }
    entries.extend(&text_entries);
    let step = if entries.is_empty() {
        27
    } else {
        (avail / entries.len() as i32).clamp(20, 27)
    };
    for (i, (label, style)) in entries.iter().enumerate() {
        let y = top + step * i as i32;
        let tx = match style {
            Some((s, kind)) => {
                match (kind, s.dash) {
                    (Kind::Points, _) => {
                        for x in [14, 26, 38] {
                            side.draw(&Circle::new((x, y), 3, s.color.filled()))?;
                        }
                    }
                    (_, Dash::Solid) => {
                        side.draw(&PathElement::new(vec![(6, y), (50, y)], s.shape()))?
                    }
                    _ => {
                        let (on, off) = s.dash_pattern();
                        side.draw(&DashedPathElement::new(
                            [(6, y), (50, y)],
                            on,
                            off,
                            s.shape(),
                        ))?
                    }
                }
                58
            }
            None => 8,
        };
        let ts = (FONT, LABEL_PX)
            .into_font()
            .color(&BLACK)
            .pos(Pos::new(HPos::Left, VPos::Center));
        side.draw(&Text::new(label.clone(), (tx, y), ts))?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Statistics

#[derive(Debug, Clone, Copy)]
struct Stats {
    n: usize,
    min: f64,
    p25: f64,
    p50: f64,
    p75: f64,
    p99: f64,
    p999: f64,
    max: f64,
}

/// Nearest-rank percentiles of the finite values.
fn stats(vals: &[f64]) -> Option<Stats> {
    let mut v: Vec<f64> = vals.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let q = |p: f64| v[((p * n as f64).ceil() as usize).clamp(1, n) - 1];
    Some(Stats {
        n,
        min: v[0],
        p25: q(0.25),
        p50: q(0.50),
        p75: q(0.75),
        p99: q(0.99),
        p999: q(0.999),
        max: v[n - 1],
    })
}

fn stat_lines(s: &Stats, unit: &str) -> Vec<String> {
    vec![
        format!("n = {}", s.n),
        format!("p50 = {} {unit}", fmt_sig(s.p50)),
        format!("p99 = {} {unit}", fmt_sig(s.p99)),
        format!("max = {} {unit}", fmt_sig(s.max)),
    ]
}

// ---------------------------------------------------------------------------------------------
// The figures

fn solid(c: RGBColor, w: u32) -> LineStyle {
    LineStyle::new(c, w, Dash::Solid)
}

fn dashed(c: RGBColor, w: u32) -> LineStyle {
    LineStyle::new(c, w, Dash::Dashed)
}

fn draw_rows(body: &Area, d: &Data, panels: Vec<Panel>, weights: &[f64]) -> Result<()> {
    for (i, (a, mut p)) in rows(body, weights).iter().zip(panels).enumerate() {
        p.event_labels = i == 0;
        draw_panel(a, &p, d)?;
    }
    Ok(())
}

/// Figure 3: q vs q_ref per joint, and the tracking error of both joints.
fn fig3_trajectories(
    root: &Area,
    d: &Data,
    _: Option<&Report>,
    _: Option<&Thresholds>,
    suffix: &str,
) -> Result<()> {
    let body = title(
        root,
        &format!("Figure 3 — joint trajectories q vs reference q_ref (rad){suffix}"),
    )?;
    let mut panels = Vec::new();
    let mut err = Vec::new();
    for (j, c) in [(1, J1), (2, J2)] {
        let q = d.col(&format!("q{j}"))?;
        let r = d.col(&format!("q{j}_ref"))?;
        panels.push(
            Panel::new(
                format!("Joint {j}: position q{j} and reference q{j}_ref"),
                "angle (rad)",
            )
            .trace(Trace::line(
                format!("q{j} (measured)"),
                solid(c, 3),
                d.series(&format!("q{j}"))?,
            ))
            .trace(Trace::line(
                format!("q{j}_ref (reference)"),
                dashed(ORANGE, 2),
                d.series(&format!("q{j}_ref"))?,
            )),
        );
        let e: Vec<f64> = r.iter().zip(q).map(|(r, q)| r - q).collect();
        err.push(Trace::line(
            format!("e{j} = q{j}_ref − q{j}"),
            solid(c, 2),
            segments(d.t, &e, |_| true),
        ));
    }
    let mut ep =
        Panel::new("Tracking error e = q_ref − q, both joints", "error (rad)").settle(d.settle());
    ep.traces = err;
    panels.push(ep);
    draw_rows(&body, d, panels, &[1.0, 1.0, 1.0])
}

/// Figure 4: commanded vs applied torque per joint.
fn fig4_torques(
    root: &Area,
    d: &Data,
    _: Option<&Report>,
    _: Option<&Thresholds>,
    suffix: &str,
) -> Result<()> {
    let body = title(
        root,
        &format!("Figure 4 — joint torques: commanded τ and applied (1 − α)·τ (N·m){suffix}"),
    )?;
    let mut panels = Vec::new();
    let n = d.t.len();
    for (j, c) in [(1, J1), (2, J2)] {
        let applied = d.col(&format!("tau_applied{j}_prev"))?;
        // Row k holds the torque applied over [t_{k-1}, t_k]: plot it from t_{k-1}.
        let shifted = if n > 1 {
            segments(&d.t[..n - 1], &applied[1..], |_| true)
        } else {
            Vec::new()
        };
        panels.push(
            Panel::new(
                format!(
                    "Joint {j}: torque τ{j} commanded, and applied over the interval it acted on"
                ),
                "torque (N·m)",
            )
            .settle(d.settle())
            .trace(Trace::line(
                format!("τ{j} commanded"),
                solid(c, 3),
                d.steps(d.series(&format!("tau{j}"))?),
            ))
            .trace(Trace::line(
                format!("τ{j} applied"),
                dashed(ORANGE, 2),
                d.steps(shifted),
            )),
        );
    }
    draw_rows(&body, d, panels, &[1.0, 1.0])
}

/// Figure 5: residuals (with thresholds when known) and the alarm.
fn fig5_residuals(
    root: &Area,
    d: &Data,
    _: Option<&Report>,
    th: Option<&Thresholds>,
    suffix: &str,
) -> Result<()> {
    let body = title(
        root,
        &format!("Figure 5 — fdi residuals and alarm (ticks with fdi output only){suffix}"),
    )?;
    let parts = rows(&body, &[1.0, 1.0, 1.0, 0.8]);
    type Kinds<'a> = [(&'a str, &'a str, &'a str, Option<[(f64, f64); 2]>); 3];
    let kinds: Kinds = [
        ("r_q", "position residual", "rad", th.map(|t| t.r_q)),
        ("r_qd", "velocity residual", "rad/s", th.map(|t| t.r_qd)),
        (
            "r_qdot",
            "derivative of the position residual",
            "rad/s",
            th.map(|t| t.r_q_dot),
        ),
    ];
    for (area, (name, what, unit, lims)) in parts.iter().zip(kinds) {
        let (w, _) = area.dim_in_pixel();
        let (l, r) = area.split_horizontally(w / 2);
        for (half, (j, c)) in [l, r].iter().zip([(1usize, J1), (2, J2)]) {
            let first = name == "r_q" && j == 1;
            let col = format!("{name}{j}");
            let mut p = Panel::new(format!("{col}: {what}, joint {j} ({unit})"), unit)
                .settle(d.settle())
                .side(Side::None)
                .trace(Trace::line(col.clone(), solid(c, 2), d.fdi_series(&col)?));
            p.event_labels = first;
            if let Some(l) = lims {
                let (lo, hi) = l[j - 1];
                let st = dashed(GREY, 2);
                // One label for the band: the two lines are often a few pixels apart.
                p.hlines.push(HLine {
                    y: lo,
                    label: String::new(),
                    style: st,
                });
                p.hlines.push(HLine {
                    y: hi,
                    label: format!("threshold band [{lo:.1e}, {hi:.1e}]"),
                    style: st,
                });
            }
            draw_panel(half, &p, d)?;
        }
    }
    if let Some(area) = parts.get(3) {
        let p = Panel::new("Alarm (0/1) and isolated joint (0 = none, 1, 2)", "state")
            .y_fixed(-0.2, 2.35)
            .trace(Trace::line(
                "alarm",
                solid(J1, 3),
                d.steps(d.fdi_series("alarm")?),
            ))
            .trace(Trace::line(
                "isolated joint",
                dashed(ORANGE, 3),
                d.steps(d.fdi_series("isolated_joint")?),
            ));
        draw_panel(area, &p, d)?;
    }
    Ok(())
}

/// Figure 6: the true fault function α·τ against the estimate, and α̂ against α.
fn fig6_fault_approx(
    root: &Area,
    d: &Data,
    _: Option<&Report>,
    _: Option<&Thresholds>,
    suffix: &str,
) -> Result<()> {
    let note = if d.has_fdi {
        ""
    } else {
        " — no fdi output recorded"
    };
    let body = title(
        root,
        &format!(
            "Figure 6 — fault function f = α·τ (torque lost, N·m): true vs estimate{note}{suffix}"
        ),
    )?;
    let mut panels = Vec::new();
    let mut alpha = Panel::new(
        "Fault factor α (torque-loss fraction): true vs estimate α_hat",
        "α (–)",
    );
    for (j, c) in [(1, J1), (2, J2)] {
        let a = d.col(&format!("alpha{j}_true"))?;
        let tau = d.col(&format!("tau{j}"))?;
        let f: Vec<f64> = a.iter().zip(tau).map(|(a, t)| a * t).collect();
        panels.push(
            Panel::new(
                format!("Joint {j}: fault function f{j} = α{j}·τ{j} and estimate f_hat{j}"),
                "torque lost (N·m)",
            )
            .settle(d.settle())
            .trace(Trace::line(
                format!("f{j} true"),
                solid(BLACK, 3),
                segments(d.t, &f, |_| true),
            ))
            .trace(Trace::line(
                format!("f_hat{j} (fdi)"),
                solid(c, 2),
                d.fdi_series(&format!("f_hat{j}"))?,
            )),
        );
        alpha.traces.push(Trace::line(
            format!("α{j} true"),
            dashed(c, 3),
            d.steps(d.series(&format!("alpha{j}_true"))?),
        ));
        alpha.traces.push(Trace::line(
            format!("α_hat{j} (fdi)"),
            solid(c, 2),
            d.fdi_series(&format!("alpha_hat{j}"))?,
        ));
    }
    panels.push(alpha);
    draw_rows(&body, d, panels, &[1.0, 1.0, 1.0])
}

/// The gain schedule as the controller applied it.
fn gains(
    root: &Area,
    d: &Data,
    _: Option<&Report>,
    _: Option<&Thresholds>,
    suffix: &str,
) -> Result<()> {
    let body = title(
        root,
        &format!("Controller gains in force per tick (gain schedule){suffix}"),
    )?;
    let kinds = [
        ("kp", "Proportional gain Kp", "Kp (1/s²)"),
        ("ki", "Integral gain Ki", "Ki (1/s³)"),
        ("kv", "Derivative gain Kv", "Kv (1/s)"),
        (
            "comp",
            "Torque-loss compensation factor (1 = none)",
            "factor (–)",
        ),
    ];
    let mut panels = Vec::new();
    for (name, what, unit) in kinds {
        let mut p = Panel::new(format!("{what} ({name}1, {name}2)"), unit);
        p.traces.push(Trace::line(
            format!("{name}1 joint 1"),
            solid(J1, 3),
            d.steps(d.series(&format!("{name}1"))?),
        ));
        p.traces.push(Trace::line(
            format!("{name}2 joint 2"),
            dashed(J2, 3),
            d.steps(d.series(&format!("{name}2"))?),
        ));
        panels.push(p);
    }
    draw_rows(&body, d, panels, &[1.0, 1.0, 1.0, 1.0])
}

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
fn latency_jitter(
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
fn timing(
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::columns;
    use std::collections::HashMap;

    /// A fresh, empty directory under the system temp dir.
    fn temp_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ftc_plots_{}_{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("create temp dir");
        d
    }

    /// A small deterministic pseudo-random generator (xorshift64*), in [0, 1).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn noise(&mut self) -> f64 {
            2.0 * self.next() - 1.0
        }
    }

    /// A plausible recording of `rows` ticks at 100 Hz: a 50 % torque loss on joint 1 from row
    /// `fault`, the alarm from row `fault + 10`, joint 1 isolated from row 570, an fdi gap in
    /// rows 400–409, and fdi output everywhere else when `with_fdi` (from row 5 on).
    pub(super) fn synthetic_csv(rows: usize, with_fdi: bool) -> String {
        let fault = 240usize;
        let alarm_row = 250usize;
        let iso_row = 570usize;
        let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
        let mut out = columns().collect::<Vec<_>>().join(",");
        out.push('\n');
        let mut prev_applied = [0.0f64; 2];
        for k in 0..rows {
            let t = k as f64 * 0.01;
            let tf = fault as f64 * 0.01;
            let faulty = k >= fault;
            let since = (t - tf).max(0.0);
            let bump = if faulty {
                0.02 * (1.0 - (-since * 8.0).exp()) * (-since * 1.5).exp()
            } else {
                0.0
            };
            let e1 = 0.7 * (-3.0 * t).exp() + bump + 2e-4 * rng.noise();
            let e2 = -0.1 * (-3.0 * t).exp() + 0.2 * bump + 2e-4 * rng.noise();
            let (r1, r2) = (0.8 * (t / 2.0).cos(), 0.8 * (t / 2.0).sin());
            let (q1, q2) = (r1 - e1, r2 - e2);
            let alpha1 = if faulty { 0.5 } else { 0.0 };
            let comp = if k > alarm_row + 2 { 2.0 } else { 1.0 };
            let tau1 = comp * (19.62 * q1.cos() + 9.81 * (q1 + q2).cos()) + 80.0 * e1;
            let tau2 = 9.81 * (q1 + q2).cos() + 60.0 * e2;
            let warmup = if rows >= 50 { 5 } else { 0 };
            let fdi = with_fdi && k >= warmup && !(400..410).contains(&k);
            let deadline = 1.0e12 + k as f64 * 1.0e7;
            let jitter =
                40_000.0 + 20_000.0 * rng.next() + if k % 97 == 13 { 400_000.0 } else { 0.0 };
            let wake = deadline + jitter.round();
            let state_stamp = wake + 4_000.0;
            let mut v: HashMap<&str, f64> = HashMap::new();
            let ramp = if k > alarm_row {
                1.0 - (-(t - alarm_row as f64 * 0.01)).exp()
            } else {
                0.0
            };
            let r_q1 = 1e-5 * rng.noise()
                + if faulty {
                    3e-4 * (1.0 - (-since * 10.0).exp())
                } else {
                    0.0
                };
            let r_qd1 = 1e-3 * rng.noise()
                + if faulty {
                    0.02 * (-since * 2.0).exp()
                } else {
                    0.0
                };
            let isolated = k >= iso_row;
            for (name, val) in [
                ("tick", k as f64),
                ("t", t),
                ("deadline_ns", deadline),
                ("wake_ns", wake),
                ("state_stamp_ns", state_stamp),
                ("q1", q1),
                ("q2", q2),
                ("qd1", -0.4 * (t / 2.0).sin()),
                ("qd2", 0.4 * (t / 2.0).cos()),
                ("q1_ref", r1),
                ("q2_ref", r2),
                ("qd1_ref", -0.4 * (t / 2.0).sin()),
                ("qd2_ref", 0.4 * (t / 2.0).cos()),
                ("tau1", tau1),
                ("tau2", tau2),
                ("tau_applied1_prev", prev_applied[0]),
                ("tau_applied2_prev", prev_applied[1]),
                ("alpha1_true", alpha1),
                ("alpha2_true", 0.0),
                ("torque_stamp_ns", state_stamp + 30_000.0),
                (
                    "rtt_prev_ns",
                    if k == 0 {
                        0.0
                    } else {
                        (35_000.0 + 10_000.0 * rng.next()).round()
                    },
                ),
                ("fdi_present", fdi as u8 as f64),
                ("fdi_instance", if fdi { 1.0 } else { 0.0 }),
                (
                    "fdi_stamp_ns",
                    if fdi {
                        state_stamp + (60_000.0 + 25_000.0 * rng.next()).round()
                    } else {
                        0.0
                    },
                ),
                ("r_q1", r_q1),
                ("r_q2", 1e-5 * rng.noise()),
                ("r_qd1", r_qd1),
                ("r_qd2", 1e-3 * rng.noise()),
                ("r_qdot1", r_q1 * 30.0 + 1e-4 * rng.noise()),
                ("r_qdot2", 1e-4 * rng.noise()),
                ("alarm", (k >= alarm_row) as u8 as f64),
                ("isolated_joint", if isolated { 1.0 } else { 0.0 }),
                (
                    "f_hat1",
                    if isolated {
                        alpha1 * tau1 * (0.95 + 0.05 * rng.noise())
                    } else {
                        0.0
                    },
                ),
                ("f_hat2", 0.0),
                (
                    "alpha_hat1",
                    if isolated {
                        0.48 + 0.01 * rng.noise()
                    } else {
                        0.0
                    },
                ),
                ("alpha_hat2", 0.0),
                ("kp1", 100.0 + 50.0 * ramp),
                ("kp2", 100.0),
                ("ki1", 200.0 + 100.0 * ramp),
                ("ki2", 200.0),
                ("kv1", 20.0 + 10.0 * ramp),
                ("kv2", 20.0),
                ("comp1", comp),
                ("comp2", 1.0),
                ("gains_seq", if k > alarm_row { 1.0 } else { 0.0 }),
                ("safety_mode", 0.0),
                ("deadline_misses", 0.0),
                (
                    "plant_compute_ns",
                    (18_000.0 + 4_000.0 * rng.next()).round(),
                ),
                (
                    "controller_compute_ns",
                    (5_000.0 + 1_000.0 * rng.next() + if k == 300 { 250_000.0 } else { 0.0 })
                        .round(),
                ),
                (
                    "fdi_compute_ns",
                    if fdi {
                        (70_000.0 + 15_000.0 * rng.next()).round()
                    } else {
                        0.0
                    },
                ),
                ("torque_present", 1.0),
            ] {
                v.insert(name, val);
            }
            prev_applied = [(1.0 - alpha1) * tau1, tau2];
            let row: Vec<String> = columns()
                .map(|c| format!("{}", v.get(c).copied().unwrap_or(0.0)))
                .collect();
            out.push_str(&row.join(","));
            out.push('\n');
        }
        out
    }

    fn write_recording(dir: &Path, csv: &str) -> Recording {
        let path = dir.join("recording.csv");
        std::fs::write(&path, csv).expect("write recording");
        Recording::read(&path).expect("read recording")
    }

    /// Checks the PNG signature and reads width and height from the IHDR chunk.
    fn png_size(path: &Path) -> (u32, u32) {
        let b = std::fs::read(path).expect("read png");
        assert!(b.len() > 24, "{} too short", path.display());
        assert_eq!(
            &b[..8],
            b"\x89PNG\r\n\x1a\n",
            "{} is not a PNG",
            path.display()
        );
        assert_eq!(
            &b[12..16],
            b"IHDR",
            "{}: first chunk is not IHDR",
            path.display()
        );
        let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        (be(16), be(20))
    }

    const ALL: [&str; 7] = FILES;

    fn check_pngs(dir: &Path, set: &PlotSet, names: &[&str], min_bytes: u64) {
        assert_eq!(set.files.len(), names.len(), "files: {:?}", set.files);
        for name in names {
            let p = dir.join(name);
            assert!(set.files.contains(&p), "{name} not in the plot set");
            let len = std::fs::metadata(&p).expect("png exists").len();
            assert!(len > min_bytes, "{name} is only {len} bytes");
            assert_eq!(png_size(&p), (WIDTH, HEIGHT), "{name} dimensions");
        }
    }

    #[test]
    fn plots_render_synthetic_run() {
        // PLOTS_DEMO_OUT=/some/dir keeps the recording and the plots there for a look.
        let keep = std::env::var_os("PLOTS_DEMO_OUT").map(PathBuf::from);
        let dir = match &keep {
            Some(d) => {
                std::fs::create_dir_all(d).expect("create demo dir");
                d.clone()
            }
            None => temp_dir("synthetic"),
        };
        let rec = write_recording(&dir, &synthetic_csv(600, true));
        assert_eq!(rec.len(), 600);
        let d = Data::new(&rec).expect("data");
        let (tf, j, a) = d.ev.fault.expect("fault found");
        assert!((tf - 2.40).abs() < 1e-9 && j == 1 && a == 0.5);
        assert!((d.ev.detect.expect("detection") - 2.50).abs() < 1e-9);
        assert_eq!(
            d.ev.isolate.map(|(t, j)| ((t * 100.0).round() as i64, j)),
            Some((570, 1))
        );

        let th = Thresholds {
            r_q: [(-1e-4, 1e-4), (-1e-4, 1e-4)],
            r_qd: [(-5e-3, 5e-3), (-5e-3, 5e-3)],
            r_q_dot: [(-3e-3, 3e-3), (-3e-3, 3e-3)],
        };
        let report = Report {
            clock: "realtime".into(),
            ftc: "gs".into(),
            seed: 7,
            ..Default::default()
        };
        let set = render_with(&rec, Some(&report), Some(&th), &dir).expect("render");
        check_pngs(&dir, &set, &ALL, 10_000);
        if keep.is_none() {
            let _ = std::fs::remove_dir_all(&dir);
        }
    }

    #[test]
    fn plots_render_short_and_fdi_free_recordings() {
        // Three ticks, no report.
        let dir = temp_dir("short");
        let rec = write_recording(&dir, &synthetic_csv(3, true));
        let set = render(&rec, None, &dir).expect("render 3 ticks");
        check_pngs(&dir, &set, &ALL, 1_000);

        // No fdi output at all: everything but the residual plot, lockstep title.
        let dir2 = temp_dir("nofdi");
        let rec = write_recording(&dir2, &synthetic_csv(300, false));
        let report = Report {
            clock: "lockstep".into(),
            ..Default::default()
        };
        let set = render(&rec, Some(&report), &dir2).expect("render without fdi");
        let names: Vec<&str> = ALL
            .iter()
            .copied()
            .filter(|n| *n != "fig5_residuals.png")
            .collect();
        check_pngs(&dir2, &set, &names, 1_000);
        assert!(!dir2.join("fig5_residuals.png").exists());

        // One tick of constant values.
        let dir3 = temp_dir("one");
        let rec = write_recording(&dir3, &synthetic_csv(1, false));
        render(&rec, None, &dir3).expect("render 1 tick");

        // No ticks: an error, not a panic.
        let dir4 = temp_dir("empty");
        let rec = write_recording(&dir4, &synthetic_csv(0, false));
        assert!(render(&rec, None, &dir4).is_err());
        for d in [dir, dir2, dir3, dir4] {
            let _ = std::fs::remove_dir_all(d);
        }
    }

    #[test]
    fn plots_helpers_handle_degenerate_input() {
        assert_eq!(pad_range(0.0, 0.0), (-1.0, 1.0));
        let (lo, hi) = pad_range(100.0, 100.0);
        assert!(lo < 100.0 && hi > 100.0);
        // A line leaving and re-entering the band is split in two.
        let seg = [(0.0, 0.0), (1.0, 10.0), (2.0, 0.0)];
        let c = clip_y(&seg, -1.0, 1.0);
        assert_eq!(c.len(), 2);
        assert!(c.iter().flatten().all(|p| p.1 >= -1.0 && p.1 <= 1.0));
        // Decimation keeps the extremes.
        let long: Vec<(f64, f64)> = (0..100_000)
            .map(|i| (i as f64, if i == 54_321 { 7.0 } else { (i as f64).sin() }))
            .collect();
        let dec = decimate(&long, (0.0, 99_999.0));
        assert!(dec.len() <= 4 * BUCKETS + 4);
        assert!(dec.iter().any(|p| p.1 == 7.0));
        // A zigzag is cut at every reversal; same-pixel points are merged.
        let zig = [
            (0.0, 0.0),
            (1.0, 10.0),
            (2.0, 0.0),
            (2.0, 0.01),
            (3.0, 10.0),
        ];
        let px = |p: &(f64, f64)| ((p.0 * 10.0) as i32, (p.1 * -10.0) as i32);
        let pieces = split_sharp_turns(&zig, px);
        assert_eq!(pieces.len(), 3);
        assert!(pieces.iter().all(|p| p.len() == 2));
        let s = stats(&[1.0, 2.0, 3.0, 4.0]).expect("stats");
        assert_eq!((s.p50, s.p99, s.max), (2.0, 4.0, 4.0));
        assert!(stats(&[]).is_none());
    }
}
