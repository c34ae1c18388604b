//! The `comp` rule for any serial arm: joint j's command is multiplied by c_j, which follows
//! 1/(1 − α̂_j) of the joint the diagnosis isolates through a first-order ramp (time constant
//! `ramp_s`), and returns to 1 the same way when the alarm clears or the isolation moves to another
//! joint. α̂ is clipped at `alpha_max` (1/(1 − α̂) grows without bound); the drive's effort limit
//! still clamps the compensated command. A trusted diagnosis is assumed: the safety monitor of the
//! two-joint stack (`crate::guard`) is not yet generalized to n joints.
//!
//! Pure and allocation-free: one call per tick, in process or in a supervisor.

use fdi::robot_observer::RobotDiagnosis;
use robot::MAX_JOINTS;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotCompConfig {
    pub ramp_s: f64,
    pub alpha_max: f64,
}

impl Default for RobotCompConfig {
    fn default() -> Self {
        Self {
            ramp_s: crate::FtcConfig::DEFAULT_RAMP_S,
            alpha_max: 0.9,
        }
    }
}

#[derive(Debug, Clone)]
pub struct RobotComp {
    n: usize,
    /// The ramp's step per tick, 1 − exp(−Δt/ramp_s).
    a: f64,
    alpha_max: f64,
    comp: [f64; MAX_JOINTS],
}

impl RobotComp {
    pub fn new(n: usize, rate_hz: f64, cfg: RobotCompConfig) -> Result<Self, String> {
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
        Ok(Self {
            n,
            a: 1.0 - (-1.0 / (rate_hz * cfg.ramp_s)).exp(),
            alpha_max: cfg.alpha_max,
            comp: [1.0; MAX_JOINTS],
        })
    }

    /// The factors in force, one per joint (1 = none).
    pub fn comp(&self) -> &[f64] {
        &self.comp[..self.n]
    }

    /// One tick: moves every factor one ramp step towards its target and returns them.
    pub fn update(&mut self, d: &RobotDiagnosis) -> &[f64] {
        for j in 0..self.n {
            let target = match d.isolated {
                Some(i) if i == j && d.alarm => 1.0 / (1.0 - d.alpha_hat[j].min(self.alpha_max)),
                _ => 1.0,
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
        let mut c = RobotComp::new(7, 1000.0, RobotCompConfig::default()).unwrap();
        let d = isolated(3, 0.5);
        let after_one_tau = (0..1000).map(|_| c.update(&d)[3]).last().unwrap();
        // First order: 1 + (2 − 1)(1 − e⁻¹) after one time constant.
        assert!(
            (after_one_tau - (2.0 - (-1.0f64).exp())).abs() < 1e-9,
            "{after_one_tau}"
        );
        for _ in 0..30_000 {
            c.update(&d);
        }
        assert_eq!(c.comp()[3], 2.0);
        assert!(c
            .comp()
            .iter()
            .enumerate()
            .all(|(j, &x)| j == 3 || x == 1.0));
        for _ in 0..30_000 {
            c.update(&RobotDiagnosis::default());
        }
        assert_eq!(c.comp(), &[1.0; 7]);
    }

    #[test]
    fn alpha_is_clipped_and_a_new_isolation_moves_the_compensation() {
        let mut c = RobotComp::new(6, 500.0, RobotCompConfig::default()).unwrap();
        for _ in 0..20_000 {
            c.update(&isolated(1, 0.95));
        }
        assert!((c.comp()[1] - 10.0).abs() < 1e-9, "{}", c.comp()[1]);
        for _ in 0..20_000 {
            c.update(&isolated(4, 0.2));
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
        assert!(RobotComp::new(7, 1000.0, bad)
            .unwrap_err()
            .contains("ramp_s"));
        let bad = RobotCompConfig {
            alpha_max: 1.0,
            ..Default::default()
        };
        assert!(RobotComp::new(7, 1000.0, bad)
            .unwrap_err()
            .contains("alpha_max"));
    }
}
