//! Eqs. (1)–(2): residuals of the estimated state, the derivative of the position residual, and
//! the alarm when any of them leaves its calibrated [low, high] band.

use ipc_types::DT;
use serde::{Deserialize, Serialize};

/// Low/high bands per joint for r_q (rad), r_q̇ (rad/s) and (r_q)' (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    pub r_q: [(f64, f64); 2],
    pub r_qd: [(f64, f64); 2],
    pub r_q_dot: [(f64, f64); 2],
}

/// Residual detection starts this long after start-up: the first second holds the controller's
/// start transient from q(0) = (0.1, 0) onto the reference, which no calibration should absorb.
pub const ARM_AFTER_S: f64 = 1.0;

/// Calibration: the extremes of each residual over the healthy runs, widened by `margin` (a
/// fraction of the band's half-width on each side, e.g. 0.25).
#[derive(Debug, Clone, Copy)]
pub struct Calibrator {
    lo: [[f64; 2]; 3],
    hi: [[f64; 2]; 3],
}

impl Default for Calibrator {
    fn default() -> Self {
        Self {
            lo: [[f64::INFINITY; 2]; 3],
            hi: [[f64::NEG_INFINITY; 2]; 3],
        }
    }
}

impl Calibrator {
    pub fn add(&mut self, r: &Residuals) {
        for ((lo, hi), v) in self
            .lo
            .iter_mut()
            .zip(&mut self.hi)
            .zip([r.r_q, r.r_qd, r.r_q_dot])
        {
            for ((l, h), x) in lo.iter_mut().zip(hi.iter_mut()).zip(v) {
                *l = l.min(x);
                *h = h.max(x);
            }
        }
    }

    pub fn thresholds(&self, margin: f64) -> Thresholds {
        let band = |i: usize| {
            std::array::from_fn(|j| {
                let (lo, hi) = (self.lo[i][j], self.hi[i][j]);
                let w = (hi - lo).max(1e-12);
                (lo - margin * w / 2.0, hi + margin * w / 2.0)
            })
        };
        Thresholds {
            r_q: band(0),
            r_qd: band(1),
            r_q_dot: band(2),
        }
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Residuals {
    pub r_q: [f64; 2],
    pub r_qd: [f64; 2],
    pub r_q_dot: [f64; 2],
}

/// The residual evaluator: keeps r_q(k − 1) for the derivative and latches the alarm.
#[derive(Debug, Clone, Copy, Default)]
pub struct Detector {
    prev_r_q: Option<[f64; 2]>,
    pub alarm_tick: Option<u64>,
}

impl Detector {
    /// Residuals of tick k from the measured and estimated state.
    pub fn residuals(
        &mut self,
        q: [f64; 2],
        qd: [f64; 2],
        q_hat: [f64; 2],
        qd_hat: [f64; 2],
    ) -> Residuals {
        let r_q = [q[0] - q_hat[0], q[1] - q_hat[1]];
        let r_qd = [qd[0] - qd_hat[0], qd[1] - qd_hat[1]];
        let r_q_dot = match self.prev_r_q {
            Some(p) => [(r_q[0] - p[0]) / DT, (r_q[1] - p[1]) / DT],
            None => [0.0; 2],
        };
        self.prev_r_q = Some(r_q);
        Residuals { r_q, r_qd, r_q_dot }
    }

    /// Any residual outside its band at or after [`ARM_AFTER_S`] raises the alarm, which stays
    /// raised (a partial joint fault is persistent). Returns whether the alarm is up.
    pub fn check(&mut self, tick: u64, t: f64, r: &Residuals, thr: &Thresholds) -> bool {
        self.check_from(tick, t, ARM_AFTER_S, r, thr)
    }

    /// [`Detector::check`] armed from `arm_s` instead (M-ANFIS: its model's arming time, 0 for
    /// the paper's literal "at any time").
    pub fn check_from(
        &mut self,
        tick: u64,
        t: f64,
        arm_s: f64,
        r: &Residuals,
        thr: &Thresholds,
    ) -> bool {
        if self.alarm_tick.is_none() && t + 1e-9 >= arm_s && crosses(r, thr) {
            self.alarm_tick = Some(tick);
        }
        self.alarm_tick.is_some()
    }
}

pub fn crosses(r: &Residuals, thr: &Thresholds) -> bool {
    let out = |v: f64, (lo, hi): (f64, f64)| v < lo || v > hi;
    (0..2).any(|j| {
        out(r.r_q[j], thr.r_q[j])
            || out(r.r_qd[j], thr.r_qd[j])
            || out(r.r_q_dot[j], thr.r_q_dot[j])
    })
}

/// The paper's continuity filter: an output counts only once it has been "on" for at least
/// `min_s` without interruption; shorter bursts are ignored.
#[derive(Debug, Clone, Copy, Default)]
pub struct Continuity {
    on_since: Option<f64>,
}

impl Continuity {
    pub fn update(&mut self, t: f64, on: bool, min_s: f64) -> bool {
        if !on {
            self.on_since = None;
            return false;
        }
        let since = *self.on_since.get_or_insert(t);
        t - since + 1e-9 >= min_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivative_of_the_position_residual_is_a_backward_difference() {
        let mut d = Detector::default();
        let r0 = d.residuals([1.0, 0.0], [0.0; 2], [0.9, 0.0], [0.0; 2]);
        assert_eq!(r0.r_q_dot, [0.0; 2]);
        let r1 = d.residuals([1.0, 0.0], [0.0; 2], [0.8, 0.0], [0.0; 2]);
        assert!((r1.r_q[0] - 0.2).abs() < 1e-12);
        assert!((r1.r_q_dot[0] - 0.1 / DT).abs() < 1e-9);
    }

    #[test]
    fn alarm_on_any_crossing_after_arming_and_latched() {
        let thr = Thresholds {
            r_q: [(-1.0, 1.0); 2],
            r_qd: [(-1.0, 1.0); 2],
            r_q_dot: [(-1.0, 1.0); 2],
        };
        let mut d = Detector::default();
        let big = Residuals {
            r_qd: [0.0, 2.0],
            ..Default::default()
        };
        assert!(!d.check(10, 0.1, &big, &thr), "armed before ARM_AFTER_S");
        assert!(!d.check(200, 2.0, &Residuals::default(), &thr));
        assert!(d.check(201, 2.01, &big, &thr));
        assert!(d.check(202, 2.02, &Residuals::default(), &thr));
        assert_eq!(d.alarm_tick, Some(201));
        let low = Residuals {
            r_q_dot: [-1.5, 0.0],
            ..Default::default()
        };
        assert!(crosses(&low, &thr));
    }

    #[test]
    fn calibration_covers_every_healthy_value_with_margin() {
        let mut c = Calibrator::default();
        for i in 0..100 {
            let x = (i as f64 * 0.1).sin();
            c.add(&Residuals {
                r_q: [x, -x],
                r_qd: [2.0 * x, 0.5],
                r_q_dot: [x, x],
            });
        }
        let t = c.thresholds(0.25);
        assert!(t.r_q[0].0 < -0.99 && t.r_q[0].1 > 0.99);
        assert!(t.r_q[0].1 > 1.0 && t.r_q[0].1 < 1.3);
    }

    #[test]
    fn continuity_ignores_bursts_shorter_than_the_minimum() {
        let mut c = Continuity::default();
        let mut t = 0.0;
        for _ in 0..79 {
            assert!(!c.update(t, true, 0.8));
            t += DT;
        }
        assert!(!c.update(t, false, 0.8)); // interrupted at 0.79 s
        t += DT;
        let mut passed = None;
        for i in 0..100 {
            if c.update(t, true, 0.8) && passed.is_none() {
                passed = Some(i);
            }
            t += DT;
        }
        assert_eq!(passed, Some(80));
    }

    #[test]
    fn residuals_of_both_joints() {
        let mut d = Detector::default();
        d.residuals([1.0, 2.0], [3.0, 4.0], [0.5, 1.5], [2.0, 1.0]);
        let r = d.residuals([1.0, 2.0], [3.0, -4.0], [0.25, 1.0], [2.5, -1.0]);
        assert_eq!(r.r_q, [0.75, 1.0]);
        assert_eq!(r.r_qd, [0.5, -3.0]);
        assert!((r.r_q_dot[0] - 0.25 / DT).abs() < 1e-9);
        assert!((r.r_q_dot[1] - 0.5 / DT).abs() < 1e-9);
    }

    #[test]
    fn thresholds_widen_each_side_by_margin_times_half_the_band() {
        let mut c = Calibrator::default();
        for x in [-1.0, 3.0, 0.5] {
            c.add(&Residuals {
                r_q: [x, 2.0 * x],
                r_qd: [x, 0.0],
                r_q_dot: [-x, x],
            });
        }
        let t = c.thresholds(0.25);
        // [−1, 3]: half-width 2, widened by 0.5 on each side.
        assert_eq!(t.r_q[0], (-1.5, 3.5));
        assert_eq!(t.r_q[1], (-3.0, 7.0));
        assert_eq!(t.r_q_dot[0], (-3.5, 1.5));
        // A residual that never moved still gets a band (of 1e-12), never an inverted one.
        assert!(t.r_qd[1].0 < 0.0 && t.r_qd[1].1 > 0.0 && t.r_qd[1].1 < 1e-12);
    }

    #[test]
    fn the_band_is_closed_and_every_residual_of_either_joint_can_cross_it() {
        let thr = Thresholds {
            r_q: [(-1.0, 1.0), (-2.0, 2.0)],
            r_qd: [(-3.0, 3.0), (-4.0, 4.0)],
            r_q_dot: [(-5.0, 5.0), (-6.0, 6.0)],
        };
        // Residual k of joint j set to v, every other residual 0.
        let one = |j: usize, k: usize, v: f64| {
            let mut r = Residuals::default();
            [&mut r.r_q, &mut r.r_qd, &mut r.r_q_dot][k][j] = v;
            r
        };
        for j in 0..2 {
            for k in 0..3 {
                let band = [thr.r_q, thr.r_qd, thr.r_q_dot][k][j];
                for (edge, side) in [(band.0, -1.0), (band.1, 1.0)] {
                    // On the edge: still healthy (calibration extremes with margin 0 are).
                    assert!(
                        !crosses(&one(j, k, edge), &thr),
                        "joint {j} residual {k} at {edge}"
                    );
                    let beyond = edge + side * 1e-6;
                    assert!(
                        crosses(&one(j, k, beyond), &thr),
                        "joint {j} residual {k} at {beyond}"
                    );
                }
            }
        }
    }

    #[test]
    fn arming_at_exactly_arm_after_s_and_the_first_alarm_tick_is_kept() {
        let thr = Thresholds {
            r_q: [(-1.0, 1.0); 2],
            r_qd: [(-1.0, 1.0); 2],
            r_q_dot: [(-1.0, 1.0); 2],
        };
        let big = Residuals {
            r_q: [0.0, 5.0],
            ..Default::default()
        };
        let mut d = Detector::default();
        assert!(!d.check(99, 0.99, &big, &thr));
        // A tick time that is ARM_AFTER_S up to rounding already counts.
        assert!(d.check(100, ARM_AFTER_S - 1e-12, &big, &thr));
        assert!(d.check(150, 1.5, &big, &thr));
        assert_eq!(d.alarm_tick, Some(100));
    }

    #[test]
    fn check_from_arms_at_the_given_time_and_check_at_arm_after_s() {
        let thr = Thresholds {
            r_q: [(-1.0, 1.0); 2],
            r_qd: [(-1.0, 1.0); 2],
            r_q_dot: [(-1.0, 1.0); 2],
        };
        let big = Residuals {
            r_qd: [3.0, 0.0],
            ..Default::default()
        };
        let mut d = Detector::default();
        assert!(d.check_from(1, 0.01, 0.0, &big, &thr), "armed from 0 s");
        assert_eq!(d.alarm_tick, Some(1));
        let mut d = Detector::default();
        assert!(!d.check_from(250, 2.5, 3.0, &big, &thr));
        assert!(d.check_from(300, 3.0, 3.0, &big, &thr));
        // `check` is `check_from` at ARM_AFTER_S.
        let mut d = Detector::default();
        assert!(!d.check(99, ARM_AFTER_S - 0.01, &big, &thr));
        assert!(d.check(100, ARM_AFTER_S, &big, &thr));
    }

    #[test]
    fn continuity_passes_at_exactly_the_minimum_duration() {
        let mut c = Continuity::default();
        assert!(!c.update(2.0, true, 0.5));
        assert!(!c.update(2.25, true, 0.5));
        assert!(c.update(2.5, true, 0.5));
        assert!(c.update(2.75, true, 0.5));
        assert!(!c.update(3.0, false, 0.5));
        assert!(!c.update(3.25, true, 0.5));
    }
}
