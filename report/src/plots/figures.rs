//! The paper's Figures 3–6 (trajectories, torques, residuals, fault approximation) and the gain
//! schedule, each a column of panels over the run's time axis.

use super::data::{segments, Data};
use super::panel::{draw_panel, draw_rows, rows, title, Area, HLine, Panel, Side, Trace};
use super::style::{dashed, solid, GREY, J1, J2, ORANGE};
use super::Thresholds;
use crate::metrics::Report;
use anyhow::Result;
use plotters::prelude::*;

/// Figure 3: q vs q_ref per joint, and the tracking error of both joints.
pub(super) fn fig3_trajectories(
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
pub(super) fn fig4_torques(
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
pub(super) fn fig5_residuals(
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
pub(super) fn fig6_fault_approx(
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
pub(super) fn gains(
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
