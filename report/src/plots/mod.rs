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
//!
//! The pieces: [`data`] (the columns and events the plots read), [`style`] (colours, fonts,
//! line styles), [`axes`] (ranges, decimation, clipping, tick labels), [`panel`] (a panel of
//! time traces and how it is drawn), [`stats`] (percentiles for the side text), [`figures`]
//! (Figures 3–6 and the gains) and [`timing`] (latency histograms and per-tick compute times);
//! this module renders them in order.

mod axes;
mod data;
mod figures;
mod panel;
mod stats;
mod style;
mod timing;

#[cfg(test)]
mod tests;

use crate::metrics::Report;
use crate::record::Recording;
use anyhow::{Context, Result};
use data::{run_suffix, Data};
use figures::{fig3_trajectories, fig4_torques, fig5_residuals, fig6_fault_approx, gains};
use panel::{draw_file, Area};
use std::path::{Path, PathBuf};
use timing::{latency_jitter, timing};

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
