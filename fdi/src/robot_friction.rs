//! Online adaptation of the slow parameters of the n-joint diagnosis: each joint's Coulomb and
//! viscous friction, which drift as the drives warm up (−30 % over a run, issue 25) while the
//! bands were fitted on the cold arm.
//!
//! The momentum observer's residual follows the torque the nominal model cannot explain through
//! its own first-order filter: with the friction off by Δ_j = (Δc_j, Δb_j) on joint j,
//! r_j ≈ −Δ_jᵀφ̄_j, φ(q̇) = [tanh(q̇/ε), q̇] the URDF friction's own regressors (ε the plant's
//! and the model's Coulomb smoothing) and φ̄ them through the observer's discrete filter,
//! φ̄_k = (1 − K_O·dt)φ̄_{k−1} + K_O·dt·(φ_{k−1} + φ_k)/2 (the recursion the observer's trapezoid
//! gives its residual). Per joint, least squares with exponential forgetting (time constant
//! `tau_s`) of −r_j on φ̄_j gives Δ̂_j, and r_j + Δ̂_jᵀφ̄_j is the residual against the adapted
//! friction.
//!
//! Separated from fast changes, because a torque loss must never be learnt as friction:
//! - it learns only while the caller says so (no alarm up, no hypothesis under test: the
//!   observer freezes it from the alarm on, so an isolated loss stays in the residual);
//! - Δ̂ moves at most `max_rate_per_s` of the URDF's value per second (a warm-up takes minutes;
//!   an abrupt loss is seen within ticks, long before a rate-limited estimate could follow it);
//! - |Δ̂| stays within `max_change` of the URDF's value: a joint whose URDF has no friction
//!   adapts none, and a loss can hide as friction only up to that share of the joint's friction.
//!
//! A loss scales the joint's command, which these regressors do not contain; a joint whose
//! command is mostly friction (a light wrist joint on a slow motion) is the exception, and the
//! bound above is what limits the harm there. Allocation-free after construction.

// The loops index several per-joint arrays by joint number.
#![allow(clippy::needless_range_loop)]

use robot::{Robot, COULOMB_SMOOTHING, MAX_JOINTS};
use serde::{Deserialize, Serialize};

/// The adaptation's settings, part of the diagnosis model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionAdaptConfig {
    /// Forgetting time constant of the least squares (s).
    pub tau_s: f64,
    /// Largest |Δ̂| as a share of the URDF's friction, per parameter (0.5: ±50 %).
    pub max_change: f64,
    /// Largest rate of Δ̂ as a share of the URDF's friction per second.
    pub max_rate_per_s: f64,
}

impl Default for FrictionAdaptConfig {
    /// 2 s of memory (a quarter period of the slowest test motion and 50 lags of the observer);
    /// ±50 % (the population the issue asks for) at 10 %/s, 2.7× the fastest drift measured
    /// (30 % over 12 s by a smoothstep peaks at 3.75 %/s).
    fn default() -> Self {
        Self {
            tau_s: 2.0,
            max_change: 0.5,
            max_rate_per_s: 0.1,
        }
    }
}

impl FrictionAdaptConfig {
    pub fn check(&self) -> Result<(), String> {
        for (name, v) in [
            ("tau_s", self.tau_s),
            ("max_change", self.max_change),
            ("max_rate_per_s", self.max_rate_per_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("friction adaptation: {name} = {v} is not positive"));
            }
        }
        if self.max_change >= 1.0 {
            return Err(format!(
                "friction adaptation: max_change = {} must be below 1 (friction cannot become \
                 negative)",
                self.max_change
            ));
        }
        Ok(())
    }

    /// `TAU_S,MAX_CHANGE,MAX_RATE` (e.g. `2,0.5,0.1`) or `on` for the defaults.
    pub fn parse(s: &str) -> Result<Self, String> {
        if s == "on" {
            return Ok(Self::default());
        }
        let bad = || {
            format!(
                "friction adaptation '{s}' is not 'on' or TAU_S,MAX_CHANGE,MAX_RATE_PER_S \
                 (e.g. 2,0.5,0.1)"
            )
        };
        let v: Vec<f64> = s
            .split(',')
            .map(|x| x.trim().parse::<f64>().map_err(|_| bad()))
            .collect::<Result<_, _>>()?;
        let [tau_s, max_change, max_rate_per_s] = v[..] else {
            return Err(bad());
        };
        let c = Self {
            tau_s,
            max_change,
            max_rate_per_s,
        };
        c.check().map_err(|e| format!("{}: {e}", bad()))?;
        Ok(c)
    }
}

/// Ridge weight of the fit toward the estimate in force, per unit of the fit's data weight:
/// without excitation (the arm held still) the estimate stays where it is instead of becoming
/// undetermined.
const RIDGE: f64 = 1e-2;

#[derive(Debug, Clone)]
pub struct FrictionAdapter {
    n: usize,
    /// K_O·dt of the observer's filter, and the forgetting factor per tick.
    kdt: f64,
    lambda: f64,
    phi_prev: [[f64; 2]; MAX_JOINTS],
    phi_f: [[f64; 2]; MAX_JOINTS],
    /// Σλ φ̄φ̄ᵀ (11, 12, 22), Σλ φ̄·y, Σλ 1.
    a: [[f64; 3]; MAX_JOINTS],
    b: [[f64; 2]; MAX_JOINTS],
    w: f64,
    est: [[f64; 2]; MAX_JOINTS],
    bound: [[f64; 2]; MAX_JOINTS],
    step: [[f64; 2]; MAX_JOINTS],
}

fn regressors(qd: f64) -> [f64; 2] {
    [(qd / COULOMB_SMOOTHING).tanh(), qd]
}

impl FrictionAdapter {
    pub fn new(robot: &Robot, k_o: f64, rate_hz: f64, cfg: &FrictionAdaptConfig) -> Self {
        let n = robot.dof();
        let dt = 1.0 / rate_hz;
        let (mut bound, mut step) = ([[0.0; 2]; MAX_JOINTS], [[0.0; 2]; MAX_JOINTS]);
        for (j, info) in robot.joints().iter().enumerate() {
            let nominal = [info.friction.abs(), info.damping.abs()];
            for i in 0..2 {
                bound[j][i] = cfg.max_change * nominal[i];
                step[j][i] = cfg.max_rate_per_s * nominal[i] * dt;
            }
        }
        Self {
            n,
            kdt: k_o * dt,
            lambda: (-dt / cfg.tau_s).exp(),
            phi_prev: [[0.0; 2]; MAX_JOINTS],
            phi_f: [[0.0; 2]; MAX_JOINTS],
            a: [[0.0; 3]; MAX_JOINTS],
            b: [[0.0; 2]; MAX_JOINTS],
            w: 0.0,
            est: [[0.0; 2]; MAX_JOINTS],
            bound,
            step,
        }
    }

    /// The observer restarted at q̇: its residual starts from 0, so does the filter; the
    /// estimate is kept (friction did not change because a sample was missed).
    pub fn restart(&mut self, qd: &[f64]) {
        for j in 0..self.n {
            self.phi_prev[j] = regressors(qd[j]);
            self.phi_f[j] = [0.0; 2];
        }
    }

    /// One tick: `r` the residual against the URDF's friction (N·m or N) is corrected in place
    /// by the estimate in force; with `learn`, the fit takes this tick in and the estimate moves
    /// toward it, within its rate and bound.
    pub fn update(&mut self, qd: &[f64], r: &mut [f64], learn: bool) {
        let lam = self.lambda;
        if learn {
            self.w = lam * self.w + 1.0;
        }
        for j in 0..self.n {
            let phi = regressors(qd[j]);
            let f = &mut self.phi_f[j];
            for i in 0..2 {
                f[i] = (1.0 - self.kdt) * f[i] + self.kdt * 0.5 * (self.phi_prev[j][i] + phi[i]);
            }
            self.phi_prev[j] = phi;
            let f = *f;
            if learn {
                let y = -r[j];
                let a = &mut self.a[j];
                a[0] = lam * a[0] + f[0] * f[0];
                a[1] = lam * a[1] + f[0] * f[1];
                a[2] = lam * a[2] + f[1] * f[1];
                let b = &mut self.b[j];
                b[0] = lam * b[0] + f[0] * y;
                b[1] = lam * b[1] + f[1] * y;
                // (A + μI)x = b + μ·Δ̂: the data where it says something, the estimate in force
                // where it does not.
                let mu = RIDGE * self.w;
                let e = self.est[j];
                let (a11, a12, a22) = (a[0] + mu, a[1], a[2] + mu);
                let (b1, b2) = (b[0] + mu * e[0], b[1] + mu * e[1]);
                let det = a11 * a22 - a12 * a12;
                if det > 0.0 && det.is_finite() {
                    let x = [(a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det];
                    for i in 0..2 {
                        let s = self.step[j][i];
                        let lim = self.bound[j][i];
                        self.est[j][i] = (e[i] + (x[i] - e[i]).clamp(-s, s)).clamp(-lim, lim);
                    }
                }
            }
            r[j] += self.est[j][0] * f[0] + self.est[j][1] * f[1];
        }
    }

    /// Δ̂ per joint: (Coulomb N·m or N, viscous N·m·s/rad or N·s/m) on top of the URDF's.
    pub fn estimate(&self) -> &[[f64; 2]] {
        &self.est[..self.n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot_momentum::RobotMomentum;
    use robot::{Options, Robot, Workspace};

    /// The paper's arm with 0.5 N·m Coulomb and 0.1 N·m·s/rad viscous friction on both joints.
    fn arm() -> Robot {
        let text = robot::shipped::find("paper-2link").unwrap().urdf;
        let text = text.replace(
            r#"type="continuous">"#,
            r#"type="continuous"><dynamics damping="0.1" friction="0.5"/>"#,
        );
        Robot::from_urdf_str(&text, "friction-2link.urdf", &Options::default()).unwrap()
    }

    /// The momentum residual of an arm whose friction is `scale` times the URDF's, driven by the
    /// torque that makes it follow a motion exactly: −Δᵀφ̄ alone, which the adapter learns.
    fn run(scale: f64, learn_until: usize, ticks: usize) -> (FrictionAdapter, f64) {
        let r = arm();
        assert!(r.joints().iter().all(|j| j.friction == 0.5));
        let mut ws = Workspace::default();
        let mut obs = RobotMomentum::new(r.clone(), 25.0, 1000.0, true);
        let mut fa = FrictionAdapter::new(&r, 25.0, 1000.0, &FrictionAdaptConfig::default());
        let traj = |k: usize| {
            let t = k as f64 * 1e-3;
            (
                [0.5 * (1.3 * t).sin(), -0.4 + 0.6 * (0.9 * t).cos()],
                [0.65 * (1.3 * t).cos(), -0.54 * (0.9 * t).sin()],
                [-0.845 * (1.3 * t).sin(), -0.486 * (0.9 * t).cos()],
            )
        };
        let (q, qd, _) = traj(0);
        obs.restart(&q, &qd);
        fa.restart(&qd);
        let mut last = 0.0;
        for k in 1..ticks {
            // τ over tick k − 1 → k: the inverse dynamics at its midpoint plus the true friction.
            let (q, qd, qdd) = traj(k);
            let (qm, qdm, qddm) = traj(k - 1);
            let mut tau = [0.0; 2];
            let mid = |a: [f64; 2], b: [f64; 2]| [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])];
            r.inverse_dynamics(
                &mut ws,
                &mid(q, qm),
                &mid(qd, qdm),
                &mid(qdd, qddm),
                &mut tau,
            );
            for j in 0..2 {
                let v = 0.5 * (qd[j] + qdm[j]);
                tau[j] += scale * r.joints()[j].friction_torque(v);
            }
            let mut res = [0.0; 2];
            res.copy_from_slice(obs.update(&q, &qd, &tau));
            fa.update(&qd, &mut res, k < learn_until);
            last = res[0].abs().max(res[1].abs());
        }
        (fa, last)
    }

    #[test]
    fn a_friction_change_within_the_bound_is_learnt_and_taken_out_of_the_residual() {
        let (_, raw) = run(0.7, 0, 20_000);
        let (fa, adapted) = run(0.7, usize::MAX, 20_000);
        // 30 % less friction: Δ = (−0.15 N·m, −0.03 N·m·s/rad) on both joints.
        for e in fa.estimate() {
            assert!(
                (e[0] + 0.15).abs() < 0.01 && (e[1] + 0.03).abs() < 0.01,
                "{e:?}"
            );
        }
        assert!(raw > 0.1 && adapted < 0.1 * raw, "{raw} → {adapted}");
    }

    #[test]
    fn the_estimate_stays_within_its_bound_and_frozen_when_told() {
        // Friction 3× the URDF's: the estimate stops at +50 %.
        let (fa, _) = run(3.0, usize::MAX, 30_000);
        for e in fa.estimate() {
            assert_eq!(*e, [0.25, 0.05]);
        }
        // Learning stops at 2 s, rate-limited to 0.05 N·m/s: at most 0.1 N·m by then.
        let (fa, _) = run(3.0, 2000, 10_000);
        for e in fa.estimate() {
            assert!(e[0] <= 0.1 + 1e-12 && e[1] <= 0.02 + 1e-12, "{e:?}");
        }
    }

    #[test]
    fn settings_parse_and_bad_ones_are_refused_naming_them() {
        assert_eq!(
            FrictionAdaptConfig::parse("on").unwrap(),
            FrictionAdaptConfig::default()
        );
        let c = FrictionAdaptConfig::parse("3,0.4,0.2").unwrap();
        assert_eq!((c.tau_s, c.max_change, c.max_rate_per_s), (3.0, 0.4, 0.2));
        for (bad, says) in [
            ("1,2", "TAU_S"),
            ("x", "TAU_S"),
            ("2,1.5,0.1", "below 1"),
            ("0,0.5,0.1", "tau_s"),
        ] {
            let e = FrictionAdaptConfig::parse(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }
}
