//! A panel of time traces (lines, points, threshold lines, the run's event lines, a side column
//! with the legend and statistics) and how it is drawn, with the drawing area helpers the
//! figures share.

use super::axes::{clip_y, decimate, finite_min_max, fmt_tick, pad_range};
use super::data::Data;
use super::style::{
    Dash, LineStyle, AXIS_DESC_PX, CAPTION_PX, FONT, GREY, LABEL_PX, LEGEND_W, TITLE_PX,
};
use super::{HEIGHT, WIDTH};
use anyhow::Result;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

pub(super) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Polylines: (t, value) points, one vector per unbroken stretch.
pub(super) type Segs = Vec<Vec<(f64, f64)>>;

#[derive(Clone, Copy, PartialEq)]
pub(super) enum Kind {
    Line,
    Points,
}

pub(super) struct Trace {
    label: String,
    style: LineStyle,
    kind: Kind,
    segs: Segs,
}

impl Trace {
    pub(super) fn line(label: impl Into<String>, style: LineStyle, segs: Segs) -> Self {
        Self {
            label: label.into(),
            style,
            kind: Kind::Line,
            segs,
        }
    }
    pub(super) fn points(label: impl Into<String>, color: RGBColor, segs: Segs) -> Self {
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

pub(super) struct HLine {
    pub(super) y: f64,
    pub(super) label: String,
    pub(super) style: LineStyle,
}

/// Where the side column of a panel gets its entries from.
pub(super) enum Side {
    None,
    Legend,
    /// Legend entries followed by extra text lines (statistics).
    LegendAndText(Vec<String>),
}

pub(super) struct Panel {
    caption: String,
    y_desc: String,
    pub(super) traces: Vec<Trace>,
    pub(super) hlines: Vec<HLine>,
    pub(super) y_fixed: Option<(f64, f64)>,
    /// Compute the y range from t ≥ this when the earlier part would squash the rest.
    settle: Option<f64>,
    /// Label the event lines (fault, detection, isolation) in this panel.
    pub(super) event_labels: bool,
    pub(super) side: Side,
    /// Label the time axis ("t (s)").
    x_desc: bool,
    /// Text drawn in the middle of the panel (e.g. "no data").
    pub(super) note: Option<String>,
}

impl Panel {
    pub(super) fn new(caption: impl Into<String>, y_desc: impl Into<String>) -> Self {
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
    pub(super) fn trace(mut self, t: Trace) -> Self {
        self.traces.push(t);
        self
    }
    pub(super) fn settle(mut self, t: Option<f64>) -> Self {
        self.settle = t;
        self
    }
    pub(super) fn y_fixed(mut self, lo: f64, hi: f64) -> Self {
        self.y_fixed = Some((lo, hi));
        self
    }
    pub(super) fn side(mut self, s: Side) -> Self {
        self.side = s;
        self
    }
}

pub(super) fn draw_file(path: &Path, f: impl FnOnce(&Area) -> Result<()>) -> Result<()> {
    let root = BitMapBackend::new(path, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE)?;
    f(&root)?;
    root.present()?;
    Ok(())
}

pub(super) fn title<'a>(root: &Area<'a>, text: &str) -> Result<Area<'a>> {
    Ok(root.titled(text, (FONT, TITLE_PX))?)
}

/// Splits `area` vertically into panels of the given relative heights.
pub(super) fn rows<'a>(area: &Area<'a>, weights: &[f64]) -> Vec<Area<'a>> {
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
pub(super) fn split_sharp_turns(
    pts: &[(f64, f64)],
    to_px: impl Fn(&(f64, f64)) -> (i32, i32),
) -> Segs {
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

pub(super) fn draw_panel(area: &Area, p: &Panel, d: &Data) -> Result<()> {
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
pub(super) type Entry = (String, Option<(LineStyle, Kind)>);

/// Draws a panel's side column: the main entries, then the text lines, then (if they fit) the
/// event entries.
pub(super) fn draw_side(
    side: &Area,
    main: &[Entry],
    events: &[Entry],
    text: &[String],
) -> Result<()> {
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

pub(super) fn draw_rows(body: &Area, d: &Data, panels: Vec<Panel>, weights: &[f64]) -> Result<()> {
    for (i, (a, mut p)) in rows(body, weights).iter().zip(panels).enumerate() {
        p.event_labels = i == 0;
        draw_panel(a, &p, d)?;
    }
    Ok(())
}
