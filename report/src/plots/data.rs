//! The recording as the plots read it: the columns, the ticks with fdi output, the run's
//! events (first fault, alarm, isolation) and the polyline segments drawn from them.

use super::axes::finite_min_max;
use super::panel::Segs;
use super::style::{Dash, LineStyle, GREEN_D, PURPLE};
use crate::metrics::Report;
use crate::record::Recording;
use anyhow::Result;
use plotters::prelude::*;

/// The columns the plots use, with the run's events.
pub(super) struct Data<'a> {
    rec: &'a Recording,
    pub(super) t: &'a [f64],
    /// fdi_present == 1, per tick.
    pub(super) fdi: Vec<bool>,
    pub(super) has_fdi: bool,
    pub(super) ev: Events,
    pub(super) x: (f64, f64),
}

impl<'a> Data<'a> {
    pub(super) fn new(rec: &'a Recording) -> Result<Self> {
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

    pub(super) fn col(&self, name: &str) -> Result<&'a [f64]> {
        Ok(self.rec.col(name)?)
    }

    /// (t, y) of every tick, one segment.
    pub(super) fn series(&self, name: &str) -> Result<Segs> {
        let y = self.col(name)?;
        Ok(segments(self.t, y, |_| true))
    }

    /// (t, y) of the ticks with fdi output, split into segments at the gaps.
    pub(super) fn fdi_series(&self, name: &str) -> Result<Segs> {
        let y = self.col(name)?;
        Ok(segments(self.t, y, |k| self.fdi[k]))
    }

    /// Zero-order-hold rendering of sampled-and-held signals, where a tick is wide enough to see
    /// it (a few hundred ticks); beyond that the hold is below a pixel and the plain polyline is
    /// drawn.
    pub(super) fn steps(&self, segs: Segs) -> Segs {
        if self.t.len() <= 250 {
            steps(segs)
        } else {
            segs
        }
    }

    /// Start of the window used for y ranges that leave a start-up transient off-scale: the
    /// first quarter of the run, at most 5 s; none for a run too short to have a transient.
    pub(super) fn settle(&self) -> Option<f64> {
        (self.t.len() >= 200).then(|| self.x.0 + (0.25 * (self.x.1 - self.x.0)).min(5.0))
    }
}

/// Splits (t, y) into segments of consecutive ticks where `keep` holds and both are finite.
pub(super) fn segments(t: &[f64], y: &[f64], keep: impl Fn(usize) -> bool) -> Segs {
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
pub(super) struct Events {
    /// (t, joint, alpha)
    pub(super) fault: Option<(f64, u32, f64)>,
    pub(super) detect: Option<f64>,
    /// (t, joint)
    pub(super) isolate: Option<(f64, u32)>,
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
    pub(super) fn lines(&self) -> Vec<(f64, String, &'static str, LineStyle)> {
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

pub(super) fn run_suffix(r: &Report) -> String {
    let mut s = format!("  [{} clock", r.clock);
    if !r.ftc.is_empty() {
        s.push_str(&format!(", ftc {}", r.ftc));
    }
    s.push_str(&format!(", seed {}]", r.seed));
    s
}
