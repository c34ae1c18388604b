//! The `comp` rule for any serial arm: joint j's command is multiplied by c_j, which follows
//! 1/(1 − α̂_j) of the joint the diagnosis isolates through a first-order ramp (time constant
//! `ramp_s`), and returns to 1 the same way when the alarm clears or the isolation moves to another
//! joint. α̂ is clipped at `alpha_max` (1/(1 − α̂) grows without bound); the drive's effort limit
//! still clamps the compensated command.
//!
//! Without a guard the diagnosis is trusted. With one ([`RobotGuardConfig`], a first n-joint
//! slice of the two-joint stack's safety monitor `crate::guard`): an isolation acts only
//! `settle_s` after it was made and only while the fit f̂ = α̂·τ explains the missing torque
//! (R² ≥ `min_fit`), since a torque loss scales the joint's own command and a residual of
//! another cause does not; and compensation never pushes a command beyond `effort_margin` of
//! the drive's effort limit (it does not cut what the baseline controller asks).
//!
//! Pure and allocation-free: one call per tick, in process or in a supervisor.

// The loops index several per-joint arrays by joint number.
#![allow(clippy::needless_range_loop)]

use fdi::robot_observer::RobotDiagnosis;
use robot::MAX_JOINTS;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotCompConfig {
    pub ramp_s: f64,
    pub alpha_max: f64,
    pub guard: Option<RobotGuardConfig>,
}

impl Default for RobotCompConfig {
    fn default() -> Self {
        Self {
            ramp_s: crate::FtcConfig::DEFAULT_RAMP_S,
            alpha_max: 0.9,
            guard: None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotGuardConfig {
    /// The fit's R² below which an isolation does not act.
    pub min_fit: f64,
    /// How long after an isolation it may act (s). 0 by default: a wait delays the compensation
    /// of every real loss, whose first moments matter most, while the fit's R² (near 1 for
    /// whatever its first ticks fit) drops within a second where the isolation is wrong.
    pub settle_s: f64,
    /// The fraction of the effort limit compensation may push a command to.
    pub effort_margin: f64,
}

impl Default for RobotGuardConfig {
    fn default() -> Self {
        Self {
            min_fit: 0.9,
            settle_s: 0.0,
            effort_margin: 0.9,
        }
    }
}

#[derive(Debug, Clone)]
pub struct RobotComp {
    n: usize,
    /// The ramp's step per tick, 1 − exp(−Δt/ramp_s).
    a: f64,
    alpha_max: f64,
    guard: Option<RobotGuardConfig>,
    effort: [f64; MAX_JOINTS],
    comp: [f64; MAX_JOINTS],
    /// When the isolation of each joint in force began (s).
    since: [Option<f64>; MAX_JOINTS],
    /// Ticks the guard held an isolation back, and ticks it bounded a command.
    held: u64,
    bounded: u64,
}

impl RobotComp {
    /// `effort`: each joint's effort limit (∞ where the URDF gives none).
    pub fn new(
        n: usize,
        rate_hz: f64,
        cfg: RobotCompConfig,
        effort: &[f64],
    ) -> Result<Self, String> {
        if !(cfg.ramp_s.is_finite() && cfg.ramp_s > 0.0) {
            return Err(format!(
                "comp ramp_s = {} is not a positive time",
                cfg.ramp_s
            ));
        }
        if !(0.0..1.0).contains(&cfg.alpha_max) {
            return Err(format!(
                "comp alpha_max = {} is outside [0, 1)",
                cfg.alpha_max
            ));
        }
        if let Some(g) = cfg.guard {
            if !(0.0..=1.0).contains(&g.min_fit) {
                return Err(format!("guard min_fit = {} is outside [0, 1]", g.min_fit));
            }
            if !(g.settle_s.is_finite() && g.settle_s >= 0.0) {
                return Err(format!("guard settle_s = {} is not a time ≥ 0", g.settle_s));
            }
            if !(g.effort_margin > 0.0 && g.effort_margin <= 1.0) {
                return Err(format!(
                    "guard effort_margin = {} is outside (0, 1]",
                    g.effort_margin
                ));
            }
        }
        if effort.len() != n {
            return Err(format!("{} effort limits for {n} joints", effort.len()));
        }
        let mut e = [f64::INFINITY; MAX_JOINTS];
        e[..n].copy_from_slice(effort);
        Ok(Self {
            n,
            a: 1.0 - (-1.0 / (rate_hz * cfg.ramp_s)).exp(),
            alpha_max: cfg.alpha_max,
            guard: cfg.guard,
            effort: e,
            comp: [1.0; MAX_JOINTS],
            since: [None; MAX_JOINTS],
            held: 0,
            bounded: 0,
        })
    }

    /// (ticks an isolation was held back, ticks a command was bounded) by the guard.
    pub fn guard_ticks(&self) -> (u64, u64) {
        (self.held, self.bounded)
    }

    /// Multiplies the controller's command by the factors in force; under a guard, bounds a
    /// compensated command to `effort_margin` of the limit, or to the baseline's own command
    /// where that is larger.
    pub fn apply(&mut self, tau: &mut [f64]) {
        let n = self.n;
        self.bounded += controller::robot_law::compensate(
            &mut tau[..n],
            &self.comp[..n],
            self.guard.map(|g| g.effort_margin),
            &self.effort[..n],
        );
    }

    /// The guard's bound on a compensated command, as a fraction of the effort limit (None:
    /// unguarded).
    pub fn effort_margin(&self) -> Option<f64> {
        self.guard.map(|g| g.effort_margin)
    }

    /// The factors in force, one per joint (1 = none).
    pub fn comp(&self) -> &[f64] {
        &self.comp[..self.n]
    }

    /// One tick at time `t`: moves every factor one ramp step towards its target and returns
    /// them.
    pub fn update(&mut self, t: f64, d: &RobotDiagnosis) -> &[f64] {
        for j in 0..self.n {
            let isolated = d.alarm && d.isolated == Some(j);
            let since = match (isolated, self.since[j]) {
                (false, _) => None,
                (true, None) => Some(t),
                (true, s) => s,
            };
            self.since[j] = since;
            let trusted = match (self.guard, since) {
                (Some(g), Some(s)) => {
                    let ok = t - s + 1e-9 >= g.settle_s && d.alpha_fit[j] >= g.min_fit;
                    if !ok {
                        self.held += 1;
                    }
                    ok
                }
                (None, Some(_)) => true,
                (_, None) => false,
            };
            let target = if trusted {
                1.0 / (1.0 - d.alpha_hat[j].min(self.alpha_max))
            } else {
                1.0
            };
            self.comp[j] += (target - self.comp[j]) * self.a;
            // Settle exactly once within 1e-9, so that a cleared fault leaves exactly 1.
            if (self.comp[j] - target).abs() < 1e-9 {
                self.comp[j] = target;
            }
        }
        &self.comp[..self.n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn isolated(j: usize, alpha: f64) -> RobotDiagnosis {
        let mut d = RobotDiagnosis {
            alarm: true,
            alarm_s: Some(1.0),
            isolated: Some(j),
            ..Default::default()
        };
        d.alpha_hat[j] = alpha;
        d
    }

    #[test]
    fn the_factor_ramps_to_one_over_one_minus_alpha_and_back_to_one_exactly() {
        let mut c = RobotComp::new(7, 1000.0, RobotCompConfig::default(), &[87.0; 7]).unwrap();
        let d = isolated(3, 0.5);
        let after_one_tau = (0..1000)
            .map(|k| c.update(k as f64 * 1e-3, &d)[3])
            .last()
            .unwrap();
        // First order: 1 + (2 − 1)(1 − e⁻¹) after one time constant.
        assert!(
            (after_one_tau - (2.0 - (-1.0f64).exp())).abs() < 1e-9,
            "{after_one_tau}"
        );
        for k in 0..30_000 {
            c.update(1.0 + k as f64 * 1e-3, &d);
        }
        assert_eq!(c.comp()[3], 2.0);
        assert!(c
            .comp()
            .iter()
            .enumerate()
            .all(|(j, &x)| j == 3 || x == 1.0));
        for k in 0..30_000 {
            c.update(31.0 + k as f64 * 1e-3, &RobotDiagnosis::default());
        }
        assert_eq!(c.comp(), &[1.0; 7]);
    }

    #[test]
    fn alpha_is_clipped_and_a_new_isolation_moves_the_compensation() {
        let mut c = RobotComp::new(6, 500.0, RobotCompConfig::default(), &[150.0; 6]).unwrap();
        for k in 0..20_000 {
            c.update(k as f64 * 2e-3, &isolated(1, 0.95));
        }
        assert!((c.comp()[1] - 10.0).abs() < 1e-9, "{}", c.comp()[1]);
        for k in 0..20_000 {
            c.update(40.0 + k as f64 * 2e-3, &isolated(4, 0.2));
        }
        assert_eq!(c.comp()[1], 1.0);
        assert!((c.comp()[4] - 1.25).abs() < 1e-9);
    }

    #[test]
    fn bad_settings_are_refused_by_name() {
        let bad = RobotCompConfig {
            ramp_s: 0.0,
            ..Default::default()
        };
        assert!(RobotComp::new(7, 1000.0, bad, &[1.0; 7])
            .unwrap_err()
            .contains("ramp_s"));
        let bad = RobotCompConfig {
            alpha_max: 1.0,
            ..Default::default()
        };
        assert!(RobotComp::new(7, 1000.0, bad, &[1.0; 7])
            .unwrap_err()
            .contains("alpha_max"));
        let guard = |g: RobotGuardConfig| RobotCompConfig {
            guard: Some(g),
            ..Default::default()
        };
        for (g, want) in [
            (
                RobotGuardConfig {
                    min_fit: 1.5,
                    ..Default::default()
                },
                "min_fit",
            ),
            (
                RobotGuardConfig {
                    settle_s: -1.0,
                    ..Default::default()
                },
                "settle_s",
            ),
            (
                RobotGuardConfig {
                    effort_margin: 0.0,
                    ..Default::default()
                },
                "effort_margin",
            ),
        ] {
            assert!(RobotComp::new(7, 1000.0, guard(g), &[1.0; 7])
                .unwrap_err()
                .contains(want));
        }
        assert!(
            RobotComp::new(7, 1000.0, RobotCompConfig::default(), &[1.0; 6])
                .unwrap_err()
                .contains("6 effort limits for 7 joints")
        );
    }

    /// Under the guard an isolation acts only after settle_s and only while its fit holds; a
    /// compensated command stops at the effort margin, a baseline one above it is left alone.
    #[test]
    fn the_guard_waits_for_a_fit_that_holds_and_bounds_the_command() {
        let cfg = RobotCompConfig {
            guard: Some(RobotGuardConfig {
                settle_s: 0.2,
                ..Default::default()
            }),
            ..Default::default()
        };
        let mut c = RobotComp::new(7, 1000.0, cfg, &[87.0; 7]).unwrap();
        let mut d = isolated(3, 0.5);
        d.alpha_fit[3] = 0.99;
        for k in 0..200 {
            assert_eq!(c.update(k as f64 * 1e-3, &d)[3], 1.0, "held for settle_s");
        }
        assert!(c.update(0.2, &d)[3] > 1.0, "acts from settle_s on");
        d.alpha_fit[3] = 0.5;
        for k in 0..20_000 {
            c.update(0.201 + k as f64 * 1e-3, &d);
        }
        assert_eq!(
            c.comp()[3],
            1.0,
            "a fit that fails sends the factor back to 1"
        );
        assert_eq!(c.guard_ticks().0, 200 + 20_000);
        d.alpha_fit[3] = 0.99;
        for k in 0..30_000 {
            c.update(30.0 + k as f64 * 1e-3, &d);
        }
        assert!((c.comp()[3] - 2.0).abs() < 1e-9);
        let mut tau = [0.0, 0.0, 0.0, 60.0, 0.0, 0.0, 0.0];
        c.apply(&mut tau);
        assert!(
            (tau[3] - 0.9 * 87.0).abs() < 1e-12,
            "bounded at the margin: {}",
            tau[3]
        );
        let mut tau = [0.0, 0.0, 0.0, 85.0, 0.0, 0.0, 0.0];
        c.apply(&mut tau);
        assert_eq!(tau[3], 85.0, "the baseline's own command is not cut");
        assert_eq!(c.guard_ticks().1, 2);
    }
}
