//! The plot of an n-joint in-process run (`supervisor robot sim --plot FILE`): per joint, the
//! tracking error, the momentum residual against its healthy band and the compensation factor,
//! on one time axis with the run's events (fault onsets, alarms, isolations, payload changes).
//!
//! Residuals of joints that carry 0.05 N·m and joints that carry 50 N·m cannot share a scale in
//! N·m, so the middle panel draws each joint's residual in units of its own band: 0 is the band's
//! centre and ±1 its edges, where the alarm is.

use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use sim::robot_loop::{DiagnosisRun, RobotTrace};
use std::path::Path;

const W: u32 = 1600;
const H: u32 = 1100;
const FONT: &str = "sans-serif";
const LEGEND_W: u32 = 340;
/// tab10: distinguishable for up to 8 joints.
const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// The swap's marker: a teal apart from the joints' and the other events' colours.
const SWAP: RGBColor = RGBColor(0, 150, 160);

/// What the plot marks on its time axis.
pub struct RobotPlotInput<'a> {
    pub title: &'a str,
    pub joint_names: Vec<String>,
    pub trace: &'a RobotTrace,
    /// The diagnosis's healthy bands (low, high) per joint, when one ran.
    pub bands: Option<&'a [(f64, f64)]>,
    pub diagnosis: Option<&'a DiagnosisRun>,
    /// Fault onsets: (time s, 0-based joint, α).
    pub faults: Vec<(f64, usize, f64)>,
    pub payload_s: Option<f64>,
    /// When a swapped-in fdi's diagnosis took over (`robot run --swap-at`).
    pub swap_s: Option<f64>,
}

pub fn render_robot_run(path: &Path, p: &RobotPlotInput) -> Result<()> {
    if p.trace.t.is_empty() {
        anyhow::bail!("the run has no ticks: nothing to plot");
    }
    let root = BitMapBackend::new(path, (W, H)).into_drawing_area();
    root.fill(&WHITE)?;
    let body = root.titled(p.title, (FONT, 28))?;
    let (plots, side) = body.split_horizontally(W - LEGEND_W);
    let has_r = p.bands.is_some() && !p.trace.r.is_empty();
    let has_c = !p.trace.comp.is_empty();
    let n_panels = 1 + has_r as usize + has_c as usize;
    let panels = plots.split_evenly((n_panels, 1));
    let t = &p.trace.t;
    let x = (t[0], *t.last().unwrap());
    let mrad: Vec<Vec<f64>> = p
        .trace
        .e
        .iter()
        .map(|e| e.iter().map(|v| v * 1e3).collect())
        .collect();
    let mut k = 0;
    panel(
        &panels[k],
        p,
        x,
        &mrad,
        "tracking error q_d − q (mrad; mm for a prismatic joint)",
        None,
    )?;
    k += 1;
    if has_r {
        let bands = p.bands.unwrap();
        let scaled: Vec<Vec<f64>> = p
            .trace
            .r
            .iter()
            .zip(bands)
            .map(|(r, (lo, hi))| {
                let (mid, half) = (0.5 * (lo + hi), 0.5 * (hi - lo));
                r.iter().map(|v| (v - mid) / half).collect()
            })
            .collect();
        panel(
            &panels[k],
            p,
            x,
            &scaled,
            "momentum residual in band units (±1: the healthy band's edges)",
            Some(1.0),
        )?;
        k += 1;
    }
    if has_c {
        panel(
            &panels[k],
            p,
            x,
            &p.trace.comp,
            "compensation factor c_j (1 = none)",
            None,
        )?;
    }
    legend(&side, p)?;
    root.present()
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

fn range(series: &[Vec<f64>], band: Option<f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in series.iter().flatten().filter(|v| v.is_finite()) {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    if let Some(b) = band {
        lo = lo.min(-1.5 * b);
        hi = hi.max(1.5 * b);
    }
    if !(lo.is_finite() && hi.is_finite()) || hi - lo < 1e-12 {
        return (lo.min(0.0) - 1.0, hi.max(0.0) + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

fn panel(
    area: &Area,
    p: &RobotPlotInput,
    x: (f64, f64),
    series: &[Vec<f64>],
    caption: &str,
    band: Option<f64>,
) -> Result<()> {
    let y = range(series, band);
    let mut c = ChartBuilder::on(area)
        .caption(caption, (FONT, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
    c.configure_mesh()
        .x_desc("t (s)")
        .label_style((FONT, 17))
        .axis_desc_style((FONT, 19))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()?;
    let t = &p.trace.t;
    for (j, s) in series.iter().enumerate() {
        let col = COLORS[j % COLORS.len()];
        c.draw_series(LineSeries::new(
            t.iter().zip(s).map(|(a, b)| (*a, *b)),
            col.stroke_width(2),
        ))?;
    }
    if let Some(b) = band {
        for edge in [-b, b] {
            c.draw_series(DashedLineSeries::new(
                [(x.0, edge), (x.1, edge)],
                8,
                6,
                BLACK.stroke_width(1),
            ))?;
        }
    }
    for (at, style) in events(p) {
        c.draw_series(LineSeries::new([(at, y.0), (at, y.1)], style))?;
    }
    Ok(())
}

/// (time, line style) of every event: fault onset black, alarm purple, isolation green,
/// payload pick-up and its recognition orange.
fn events(p: &RobotPlotInput) -> Vec<(f64, ShapeStyle)> {
    let mut v: Vec<(f64, ShapeStyle)> = p
        .faults
        .iter()
        .map(|f| (f.0, BLACK.stroke_width(2)))
        .collect();
    let orange = RGBColor(255, 127, 14);
    if let Some(s) = p.payload_s {
        v.push((s, orange.stroke_width(2)));
    }
    if let Some(s) = p.swap_s {
        v.push((s, SWAP.stroke_width(2)));
    }
    if let Some(d) = p.diagnosis {
        v.extend(
            d.alarms_s
                .iter()
                .map(|a| (*a, RGBColor(148, 103, 189).stroke_width(2))),
        );
        v.extend(
            d.isolations
                .iter()
                .map(|i| (i.0, RGBColor(0, 140, 0).stroke_width(3))),
        );
        v.extend(
            d.payload_changes
                .iter()
                .map(|c| (c.0, orange.stroke_width(3))),
        );
    }
    v
}

fn legend(side: &Area, p: &RobotPlotInput) -> Result<()> {
    let mut y = 60;
    let line = |side: &Area, y: i32, col: ShapeStyle, text: &str| -> Result<()> {
        side.draw(&PathElement::new(vec![(10, y), (45, y)], col))?;
        side.draw(&Text::new(text.to_string(), (55, y - 9), (FONT, 17)))?;
        Ok(())
    };
    side.draw(&Text::new("joints", (10, 30), (FONT, 19)))?;
    for (j, name) in p.joint_names.iter().enumerate() {
        line(
            side,
            y,
            COLORS[j % COLORS.len()].stroke_width(3),
            &format!("{} {name}", j + 1),
        )?;
        y += 26;
    }
    y += 20;
    side.draw(&Text::new("events", (10, y - 20), (FONT, 19)))?;
    y += 10;
    let mut ev: Vec<(ShapeStyle, String)> = Vec::new();
    for (t, j, a) in &p.faults {
        ev.push((
            BLACK.stroke_width(2),
            format!("fault: joint {} α {a} at {t} s", j + 1),
        ));
    }
    if let Some(s) = p.payload_s {
        ev.push((
            RGBColor(255, 127, 14).stroke_width(2),
            format!("payload picked up at {s} s"),
        ));
    }
    if let Some(s) = p.swap_s {
        ev.push((
            SWAP.stroke_width(2),
            format!("second fdi answers from {s:.3} s"),
        ));
    }
    if let Some(d) = p.diagnosis {
        for a in &d.alarms_s {
            ev.push((
                RGBColor(148, 103, 189).stroke_width(2),
                format!("alarm at {a:.3} s"),
            ));
        }
        for (t, j, a) in &d.isolations {
            ev.push((
                RGBColor(0, 140, 0).stroke_width(3),
                format!("joint {} isolated {t:.3} s, est. α {a:.3}", j + 1),
            ));
        }
        for (t, kg) in &d.payload_changes {
            ev.push((
                RGBColor(255, 127, 14).stroke_width(3),
                format!("payload {kg:.3} kg at {t:.3} s"),
            ));
        }
    }
    if p.bands.is_some() {
        ev.push((BLACK.stroke_width(1), "dashed: band edges (±1)".into()));
    }
    let notes = [
        "The residual is the torque the",
        "drives do not deliver of the",
        "command: a compensated loss",
        "stays in it.",
    ];
    for (style, text) in ev.iter().take(16) {
        line(side, y, *style, text)?;
        y += 26;
    }
    if ev.len() > 16 {
        side.draw(&Text::new(
            format!("… {} more", ev.len() - 16),
            (10, y),
            (FONT, 16),
        ))?;
        y += 26;
    }
    if p.bands.is_some() {
        y += 20;
        for n in notes {
            side.draw(&Text::new(n, (10, y), (FONT, 16)))?;
            y += 22;
        }
    }
    Ok(())
}
