//! What the thresholds are set from: the residual extremes of each healthy run, the largest
//! level a signal stays above for n samples, the margin a band would need to hold a run, and
//! the approximators' sustained output levels that set the on-thresholds.

use super::plan::TrainRun;
use crate::dataset::{par_map, simulate_loop};
use fdi::manfis::{approximator_inputs, ManfisDiagnoser, ManfisModel, TickSignals, Variant};
use fdi::observer::{Observer, ObserverModel};
use fdi::{no_torque, Diagnoser};
use indicatif::ProgressBar;
use ipc_types::FdiSample;
use sim::run;

/// Per-run extremes of the residual fields of fdi samples (r_q, r_q̇, (r_q)', f̂).
#[derive(Debug, Clone, Copy)]
pub(super) struct Extremes {
    lo: [f64; 8],
    hi: [f64; 8],
}

impl Default for Extremes {
    fn default() -> Self {
        Self {
            lo: [f64::INFINITY; 8],
            hi: [f64::NEG_INFINITY; 8],
        }
    }
}

impl Extremes {
    fn fields(s: &FdiSample) -> [f64; 8] {
        [
            s.r_q[0],
            s.r_q[1],
            s.r_qd[0],
            s.r_qd[1],
            s.r_q_dot[0],
            s.r_q_dot[1],
            s.f_hat[0],
            s.f_hat[1],
        ]
    }

    fn add(&mut self, s: &FdiSample) {
        for (i, v) in Self::fields(s).into_iter().enumerate() {
            self.lo[i] = self.lo[i].min(v);
            self.hi[i] = self.hi[i].max(v);
        }
    }

    /// Two samples holding the minima and the maxima (none if nothing was added).
    pub(super) fn samples(&self) -> Vec<FdiSample> {
        if self.lo[0] > self.hi[0] {
            return vec![];
        }
        [self.lo, self.hi]
            .iter()
            .map(|v| FdiSample {
                r_q: [v[0], v[1]],
                r_qd: [v[2], v[3]],
                r_q_dot: [v[4], v[5]],
                f_hat: [v[6], v[7]],
                ..Default::default()
            })
            .collect()
    }
}

/// Largest level |x| stays above for `n` consecutive samples (max over windows of the window's
/// min |x|; 0 if x is shorter than n). A continuity filter that needs n samples above θ never
/// passes iff θ ≥ this.
pub fn sustained_level(x: &[f64], n: usize) -> f64 {
    if n == 0 || x.len() < n {
        return 0.0;
    }
    // Monotonic deque of indices with increasing |x|: the front is the window minimum.
    let mut dq = std::collections::VecDeque::with_capacity(n);
    let mut best: f64 = 0.0;
    for i in 0..x.len() {
        let v = x[i].abs();
        while dq.back().is_some_and(|&b: &usize| x[b].abs() >= v) {
            dq.pop_back();
        }
        dq.push_back(i);
        if dq.front().is_some_and(|&f| f + n <= i) {
            dq.pop_front();
        }
        if i + 1 >= n {
            best = best.max(x[*dq.front().expect("non-empty")].abs());
        }
    }
    best
}

/// The M-ANFIS and observer residual extremes of each healthy run (residuals from the arming
/// times on), with `model`'s estimators and open bands.
pub(super) fn residual_extremes(
    runs: &[TrainRun],
    model: &ManfisModel,
    arm_after_s: f64,
    threads: usize,
    pb: &ProgressBar,
) -> Vec<(Extremes, Extremes)> {
    par_map(
        runs,
        threads,
        |_, r| {
            let mut manfis = ManfisDiagnoser::new(model, Variant::Best, 0);
            let mut obs = Observer::new(ObserverModel::uncalibrated(), 0);
            let mut cal = Extremes::default();
            let mut ocal = Extremes::default();
            let mut prev = no_torque();
            run(&r.cfg, None, |r| {
                let m = manfis.step(&r.state, &prev);
                let o = obs.step(&r.state, &prev);
                prev = r.torque;
                if m.valid == 1 && r.state.t + 1e-9 >= arm_after_s {
                    cal.add(&m);
                }
                if o.valid == 1 && r.state.t + 1e-9 >= fdi::detect::ARM_AFTER_S {
                    ocal.add(&o);
                }
            });
            (cal, ocal)
        },
        || pb.inc(1),
    )
}

/// The margin (as in [`Calibrator::thresholds`]) that bands of the extremes `base` would need
/// to contain the extremes `seen`, per residual field of [`Extremes`]; 0 where they already do.
pub(super) fn needed_margin(base: &Extremes, seen: &Extremes) -> [f64; 8] {
    std::array::from_fn(|i| {
        let (lo, hi) = (base.lo[i], base.hi[i]);
        let half = (hi - lo).max(1e-12) / 2.0;
        ((seen.hi[i] - hi) / half)
            .max((lo - seen.lo[i]) / half)
            .max(0.0)
    })
}

impl Extremes {
    pub(super) fn merge(&mut self, o: &Extremes) {
        for i in 0..8 {
            self.lo[i] = self.lo[i].min(o.lo[i]);
            self.hi[i] = self.hi[i].max(o.hi[i]);
        }
    }
}

/// Per variant and joint: the sustained level of the approximator output over the window in
/// which it would be active (from the first fault + the activation delay to the end of the run).
/// With `lost_rad`, the window ends where the arm is lost (as in [`approximator_rows`]), and a
/// run whose window is then shorter than the continuity filter gives None: there the
/// approximators never had a chance to be on.
pub(super) fn on_levels(
    run_: &TrainRun,
    model: &ManfisModel,
    n: usize,
    lost_rad: Option<f64>,
) -> Option<[[f64; 2]; 2]> {
    let from = run_.faults[0].1 + model.activation_delay_s;
    let mut outs: [[Vec<f64>; 2]; 2] = Default::default();
    let mut lost = false;
    simulate_loop(&run_.cfg, run_.id, run_.faults[0].0, None, |r, rec| {
        if let Some(lim) = lost_rad {
            let e = (0..2).map(|j| (rec.torque.q_ref[j] - rec.state.q[j]).abs());
            lost |= e.fold(0.0, f64::max) > lim;
        }
        if !lost && r.t + 1e-9 >= from {
            let s = TickSignals::from(r);
            for v in Variant::ALL {
                let a = model.approximators(v);
                let x = approximator_inputs(v, &s);
                for (j, out) in outs[v.index()].iter_mut().enumerate() {
                    let f = a.anfis[j].predict(&x);
                    // An untrusted output is off, as in the diagnoser.
                    let f = if f.is_finite() && a.trusted(j, &x) {
                        f
                    } else {
                        0.0
                    };
                    out.push(f);
                }
            }
        }
        None::<()>
    });
    if lost_rad.is_some() && outs[0][0].len() < n {
        return None;
    }
    Some(std::array::from_fn(|v| {
        std::array::from_fn(|j| sustained_level(&outs[v][j], n))
    }))
}
