//! Nearest-rank percentiles of a set of values, and the lines the side column prints of them.

use super::axes::fmt_sig;

#[derive(Debug, Clone, Copy)]
pub(super) struct Stats {
    pub(super) n: usize,
    pub(super) min: f64,
    pub(super) p25: f64,
    pub(super) p50: f64,
    pub(super) p75: f64,
    pub(super) p99: f64,
    pub(super) p999: f64,
    pub(super) max: f64,
}

/// Nearest-rank percentiles of the finite values.
pub(super) fn stats(vals: &[f64]) -> Option<Stats> {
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

pub(super) fn stat_lines(s: &Stats, unit: &str) -> Vec<String> {
    vec![
        format!("n = {}", s.n),
        format!("p50 = {} {unit}", fmt_sig(s.p50)),
        format!("p99 = {} {unit}", fmt_sig(s.p99)),
        format!("max = {} {unit}", fmt_sig(s.max)),
    ]
}
