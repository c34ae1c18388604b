//! Fitting data to an axis: value ranges and their padding, min/max decimation to the pixel
//! columns, clipping a polyline to a band, and tick labels with as many digits as the span needs.

use super::panel::Segs;

/// Buckets of the min/max decimation (about one per pixel column).
pub(super) const BUCKETS: usize = 1600;
pub(super) fn finite_min_max(it: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    it.filter(|v| v.is_finite()).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// A range padded by 6 % on each side; a zero range is widened around its value.
pub(super) fn pad_range(lo: f64, hi: f64) -> (f64, f64) {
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
pub(super) fn decimate(seg: &[(f64, f64)], x: (f64, f64)) -> Vec<(f64, f64)> {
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
pub(super) fn clip_y(seg: &[(f64, f64)], lo: f64, hi: f64) -> Segs {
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
pub(super) fn fmt_tick(v: f64, span: f64) -> String {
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
pub(super) fn fmt_sig(v: f64) -> String {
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
