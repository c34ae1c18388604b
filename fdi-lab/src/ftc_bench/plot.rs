//! The figure of protocol v3: one misdiagnosis case under `none`, the raw rule and the guarded
//! rule, on one time axis — the tracking error, the compensation each rule applied per joint,
//! and what the monitor's own residual said against the fault's true α.

use super::summary::{BenchReport, LOST_PEAK_RAD};
use super::{run_case, BenchCase, BenchConfig, Group, Variant};
use crate::protocol_v2::ProtocolV2;
use fdi::model_file::ModelFile;
use ftc::FtcRule;
use plotters::prelude::*;
use std::path::Path;

const FONT: &str = "sans-serif";

#[derive(Default)]
struct Trace {
    t: Vec<f64>,
    err: Vec<f64>,
    comp: [Vec<f64>; 2],
    own: [Vec<f64>; 2],
    alpha: [Vec<f64>; 2],
}

fn trace(
    cfg: &BenchConfig,
    p: &ProtocolV2,
    m: &ModelFile,
    c: &BenchCase,
    v: Variant,
    rule: FtcRule,
) -> Trace {
    let mut tr = Trace::default();
    run_case(cfg, p, m, c, v, rule, |r, sup| {
        tr.t.push(r.state.t);
        let e: f64 = (0..2)
            .map(|j| (r.torque.q_ref[j] - r.state.q_true[j]).powi(2))
            .sum();
        tr.err.push(e.sqrt());
        for j in 0..2 {
            tr.comp[j].push(r.gains.comp[j]);
            let own = sup.guard().and_then(|g| g.own_alpha(j)).unwrap_or(f64::NAN);
            tr.own[j].push(own);
            tr.alpha[j].push(r.state.fault_alpha[j]);
        }
    });
    tr
}

/// The misdiagnosis case (a lie over a real fault that `none` survives) where the raw rule did
/// worst against `none`.
pub fn worst_case(r: &BenchReport, rule: FtcRule) -> Option<&BenchCase> {
    let raw = rule.name();
    r.cases
        .iter()
        .filter(|c| c.case.group == Group::Misdiagnosis)
        .filter(|c| c.runs.get("none").is_some_and(|n| n.peak <= LOST_PEAK_RAD))
        .max_by(|a, b| {
            let q = |c: &super::summary::CaseRow| c.runs[raw].rms / c.runs["none"].rms;
            q(a).total_cmp(&q(b))
        })
        .map(|c| &c.case)
}

fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    ch: &mut ChartContext<'a, DB, CT>,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    ch.configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font((FONT, 16))
        .draw()?;
    Ok(())
}

pub fn render(
    cfg: &BenchConfig,
    model: &ModelFile,
    case: &BenchCase,
    rule: FtcRule,
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let p = ProtocolV2::new(cfg.seed, &cfg.profile)?;
    let none = trace(cfg, &p, model, case, Variant::None, rule);
    let raw = trace(cfg, &p, model, case, Variant::Raw, rule);
    let guarded = trace(cfg, &p, model, case, Variant::Guarded, rule);
    let root = BitMapBackend::new(path, (1600, 1200)).into_drawing_area();
    root.fill(&WHITE)?;
    let (title, body) = root.split_vertically(60);
    let f = case.case.faults[0];
    title.draw_text(
        &format!(
            "Misdiagnosis '{}' over a real fault: joint {} loses α = {:.2} of its torque at {:.1} s \
             ({} plant, protocol v3 case abrupt #{}; rule {})",
            case.lie.unwrap_or("none"),
            f.joint,
            f.alpha,
            f.time,
            cfg.profile,
            case.index,
            rule.name()
        ),
        &(FONT, 24).into_font().color(&BLACK),
        (20, 18),
    )?;
    let panels = body.split_evenly((3, 1));
    let t_end = none.t.last().copied().unwrap_or(1.0);
    let blue = RGBColor(31, 119, 180);
    let red = RGBColor(214, 39, 40);
    let green = RGBColor(44, 160, 44);
    let grey = RGBColor(110, 110, 110);

    // 1: tracking error norm, log scale (a healthy arm tracks to mrad, a lie costs tens).
    let peak = [&none, &raw, &guarded]
        .iter()
        .flat_map(|t| t.err.iter().copied())
        .filter(|e| e.is_finite())
        .fold(1e-3, f64::max);
    let mut ch = ChartBuilder::on(&panels[0])
        .caption("tracking error ‖q_ref − q‖ (true joint angles)", (FONT, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..t_end, (1e-4f64..peak * 1.5).log_scale())?;
    ch.configure_mesh()
        .x_desc("t (s)")
        .y_desc("error (rad)")
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()?;
    for (tr, c, name) in [
        (&none, grey, "none (no FTC)"),
        (&raw, red, "raw rule fed the lie"),
        (&guarded, blue, "rule under the safety monitor"),
    ] {
        ch.draw_series(LineSeries::new(
            tr.t.iter().zip(&tr.err).map(|(t, e)| (*t, e.max(1e-4))),
            c.stroke_width(2),
        ))?
        .label(name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
    }
    legend(&mut ch)?;

    // 2: the compensation factor each rule applied, per joint.
    let c_max = [&raw, &guarded]
        .iter()
        .flat_map(|t| t.comp.iter().flatten().copied())
        .fold(1.5, f64::max);
    let mut ch = ChartBuilder::on(&panels[1])
        .caption(
            "compensation factor τ ← comp·τ applied per joint",
            (FONT, 22),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..t_end, 0.9..c_max * 1.05)?;
    ch.configure_mesh()
        .x_desc("t (s)")
        .y_desc("comp (1 = none)")
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .draw()?;
    for (tr, c, who) in [(&raw, red, "raw"), (&guarded, blue, "guarded")] {
        for j in 0..2 {
            let style = if j == 0 {
                c.stroke_width(3)
            } else {
                c.mix(0.55).stroke_width(2)
            };
            ch.draw_series(LineSeries::new(
                tr.t.iter().zip(&tr.comp[j]).map(|(t, v)| (*t, *v)),
                style,
            ))?
            .label(format!("{who}, joint {}", j + 1))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        }
    }
    legend(&mut ch)?;

    // 3: the monitor's own α̂ (above the healthy level) against the truth.
    let mut ch = ChartBuilder::on(&panels[2])
        .caption(
            "the monitor's own estimate of α per joint (momentum residual, above its healthy level), dashed: the true α",
            (FONT, 22),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..t_end, -0.3..1.0)?;
    ch.configure_mesh()
        .x_desc("t (s)")
        .y_desc("α")
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .draw()?;
    let amin = cfg.guard.alpha_min;
    ch.draw_series(DashedLineSeries::new(
        vec![(0.0, amin), (t_end, amin)],
        8,
        5,
        BLACK.mix(0.6).stroke_width(1),
    ))?
    .label(format!("alpha_min = {amin}"))
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BLACK.mix(0.6)));
    for j in 0..2 {
        let c = if j == 0 {
            green
        } else {
            RGBColor(148, 103, 189)
        };
        ch.draw_series(LineSeries::new(
            guarded
                .t
                .iter()
                .zip(&guarded.own[j])
                .filter(|(_, v)| v.is_finite())
                .map(|(t, v)| (*t, v.clamp(-0.3, 1.0))),
            c.stroke_width(2),
        ))?
        .label(format!("own estimate, joint {}", j + 1))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
        ch.draw_series(DashedLineSeries::new(
            guarded
                .t
                .iter()
                .zip(&guarded.alpha[j])
                .map(|(t, v)| (*t, *v)),
            10,
            6,
            c.stroke_width(2),
        ))?
        .label(format!("true α, joint {}", j + 1))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.mix(0.6)));
    }
    legend(&mut ch)?;
    root.present()?;
    Ok(())
}
