//! The joint actuators of the realistic profile: what becomes of a torque command on its way to
//! the joint, once per integration sub-step:
//!
//!   τ_applied = (1 − α)·sat(τ_cmd)·(1 + r·sin(n·q + φ)) + σ·w,
//!
//! - sat: the drive's torque (current) limit on the command, |τ| ≤ `torque_limit`. It comes
//!   before the fault, because a loss of effectiveness lowers the torque per ampere, so a faulted
//!   joint cannot reach its limit however hard the controller compensates;
//! - (1 − α): eq. (4)'s fault, as in the ideal plant;
//! - ripple: a relative torque ripple periodic in the joint angle, n cycles per revolution (a
//!   harmonic drive ripples twice per wave-generator turn, i.e. 2·N per joint turn for ratio N),
//!   with a seeded phase φ per joint;
//! - w: white Gaussian noise of σ = `noise_nm`, one draw per joint and sub-step (held over the
//!   1 ms sub-step, so its power depends on the sub-step count the profile was stated for).
//!
//! Ripple and noise ride on top of the limit: the applied torque can exceed the limit by them,
//! as a real drive's torque does.

use crate::noise::{self, stream, Gauss};
use rand::Rng;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActuatorSpec {
    /// Limit on |τ_cmd| per joint (N·m); 0 = none.
    pub torque_limit: [f64; 2],
    /// Relative ripple amplitude r (0.02 = ±2 % of the torque); 0 = none.
    pub ripple: f64,
    /// Ripple cycles per joint revolution n.
    pub ripple_cycles_per_rev: f64,
    /// σ of the additive torque noise per sub-step (N·m); 0 = none.
    pub noise_nm: f64,
}

impl Default for ActuatorSpec {
    /// Off: the command times (1 − α), exactly.
    fn default() -> Self {
        Self {
            torque_limit: [0.0; 2],
            ripple: 0.0,
            ripple_cycles_per_rev: 0.0,
            noise_nm: 0.0,
        }
    }
}

impl ActuatorSpec {
    /// 87 N·m per joint (the limit of the Franka Emika Panda's joints 1–4, an arm of this
    /// torque class); ±2 % ripple at 200 cycles per revolution (a 100:1 harmonic drive) and
    /// σ = 0.2 N·m of noise per 1 ms sub-step (both typical orders, not from a datasheet).
    pub fn realistic() -> Self {
        Self {
            torque_limit: [87.0; 2],
            ripple: 0.02,
            ripple_cycles_per_rev: 200.0,
            noise_nm: 0.2,
        }
    }

    pub fn is_off(&self) -> bool {
        self.torque_limit == [0.0; 2] && self.ripple == 0.0 && self.noise_nm == 0.0
    }
}

#[derive(Debug, Clone)]
pub struct Actuator {
    spec: ActuatorSpec,
    phase: [f64; 2],
    gauss: Gauss,
}

impl Actuator {
    pub fn new(spec: &ActuatorSpec, seed: u64) -> Self {
        let mut r = noise::rng(seed, stream::RIPPLE_PHASE);
        let phase = std::array::from_fn(|_| r.random_range(0.0..std::f64::consts::TAU));
        Self {
            spec: *spec,
            phase,
            gauss: Gauss::new(seed, stream::ACTUATOR_NOISE),
        }
    }

    /// The torque the joints receive over one sub-step for command `tau`, fault factors
    /// `scale` = 1 − α and true joint angles `q`.
    #[inline]
    pub fn apply(&mut self, tau: [f64; 2], scale: [f64; 2], q: [f64; 2]) -> [f64; 2] {
        let s = &self.spec;
        let mut out = [0.0; 2];
        for j in 0..2 {
            let mut t = tau[j];
            let limit = s.torque_limit[j];
            if limit > 0.0 {
                t = t.clamp(-limit, limit);
            }
            t *= scale[j];
            if s.ripple > 0.0 {
                t *= 1.0 + s.ripple * (s.ripple_cycles_per_rev * q[j] + self.phase[j]).sin();
            }
            if s.noise_nm > 0.0 {
                t += s.noise_nm * self.gauss.sample();
            }
            out[j] = t;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_limit_holds_before_the_fault() {
        let spec = ActuatorSpec {
            torque_limit: [87.0, 40.0],
            ..Default::default()
        };
        let mut a = Actuator::new(&spec, 1);
        for tau in [-1e4, -88.0, -87.0, -3.0, 0.0, 39.9, 41.0, 87.5, 1e6] {
            let out = a.apply([tau, tau], [1.0, 1.0], [0.0; 2]);
            assert_eq!(out, [tau.clamp(-87.0, 87.0), tau.clamp(-40.0, 40.0)]);
        }
        // A faulted joint gets (1 − α) of the limit at most, however large the command.
        let out = a.apply([1e4, -1e4], [0.5, 0.3], [0.0; 2]);
        assert_eq!(out, [87.0 * 0.5, -40.0 * 0.3]);
    }

    #[test]
    fn ripple_has_its_amplitude_and_period_in_the_angle() {
        let spec = ActuatorSpec {
            ripple: 0.02,
            ripple_cycles_per_rev: 200.0,
            ..Default::default()
        };
        let mut a = Actuator::new(&spec, 5);
        let period = std::f64::consts::TAU / 200.0;
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        for i in 0..1000 {
            let q = i as f64 * period / 1000.0;
            let out = a.apply([10.0, 10.0], [1.0; 2], [q, q])[0];
            lo = lo.min(out);
            hi = hi.max(out);
            let again = a.apply([10.0, 10.0], [1.0; 2], [q + period, q + period])[0];
            assert!((again - out).abs() < 1e-9);
        }
        assert!(
            (hi - 10.2).abs() < 1e-4 && (lo - 9.8).abs() < 1e-4,
            "{lo}..{hi}"
        );
    }

    #[test]
    fn noise_has_the_stated_sigma_and_seeds_reproduce() {
        let spec = ActuatorSpec {
            noise_nm: 0.2,
            ..Default::default()
        };
        let mut a = Actuator::new(&spec, 9);
        let n = 100_000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let out = a.apply([5.0, -5.0], [1.0; 2], [0.0; 2]);
            for (o, t) in out.iter().zip([5.0, -5.0]) {
                s1 += o - t;
                s2 += (o - t) * (o - t);
            }
        }
        let m = 2.0 * n as f64;
        let sd = (s2 / m - (s1 / m).powi(2)).sqrt();
        assert!((sd / 0.2 - 1.0).abs() < 0.02, "σ {sd}");
        let first = |seed| Actuator::new(&spec, seed).apply([1.0; 2], [1.0; 2], [0.0; 2]);
        assert_eq!(first(9), first(9));
        assert_ne!(first(9), first(10));
    }

    #[test]
    fn off_is_the_faulted_command_exactly() {
        let mut a = Actuator::new(&ActuatorSpec::default(), 1);
        let tau = [123.456, -7.25];
        let scale = [0.7, 1.0];
        assert_eq!(
            a.apply(tau, scale, [0.3, 0.4]),
            [tau[0] * scale[0], tau[1] * scale[1]]
        );
    }

    #[test]
    fn off_means_every_effect_off() {
        assert!(ActuatorSpec::default().is_off());
        assert!(!ActuatorSpec::realistic().is_off());
        let off = ActuatorSpec::default();
        for on in [
            ActuatorSpec {
                torque_limit: [0.0, 87.0],
                ..off
            },
            ActuatorSpec {
                ripple: 0.02,
                ..off
            },
            ActuatorSpec {
                noise_nm: 0.2,
                ..off
            },
        ] {
            assert!(!on.is_off(), "{on:?}");
        }
        // Cycles per revolution alone change nothing without a ripple amplitude.
        assert!(ActuatorSpec {
            ripple_cycles_per_rev: 200.0,
            ..off
        }
        .is_off());
    }
}
