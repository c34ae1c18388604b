//! The payload channel of the n-joint diagnosis: the momentum residual a unit point mass at the
//! tip would leave on the nominal model.
//!
//! Every term of the dynamics is linear in a payload's mass m (M = M₀ + m·M_u, h = h₀ + m·h_u),
//! and the momentum residual is linear in the model, so an arm carrying m leaves
//! r = −m·r_u exactly, where r_u is the residual of the unit payload's own terms through the same
//! first-order filter: r_u = K_O(M_u q̇ − p_u(0) − ∫(Ṁ_u q̇ − h_u + r_u)dt). It is computed as the
//! difference of two torque-free momentum residuals, the nominal robot with and without 1 kg at
//! the tip. A residual that r_u explains across the joints is a payload; one that sits on one
//! joint alone is a fault there.

use crate::robot_momentum::RobotMomentum;
use robot::{Robot, MAX_JOINTS};

#[derive(Debug, Clone)]
pub struct PayloadChannel {
    loaded: RobotMomentum,
    bare: RobotMomentum,
    n: usize,
    r_u: [f64; MAX_JOINTS],
}

const ZERO: [f64; MAX_JOINTS] = [0.0; MAX_JOINTS];

impl PayloadChannel {
    /// For `robot` (the nominal model) with the observer's gain and rate. Friction is left out
    /// of both residuals: it would cancel in their difference.
    pub fn new(robot: &Robot, k_o: f64, rate_hz: f64) -> Result<Self, String> {
        let unit = robot
            .with_tip_payload(1.0, [0.0; 3])
            .map_err(|e| e.to_string())?;
        Ok(Self {
            loaded: RobotMomentum::new(unit, k_o, rate_hz, false),
            bare: RobotMomentum::new(robot.clone(), k_o, rate_hz, false),
            n: robot.dof(),
            r_u: ZERO,
        })
    }

    pub fn restart(&mut self, q: &[f64], qd: &[f64]) {
        self.loaded.restart(q, qd);
        self.bare.restart(q, qd);
        self.r_u = ZERO;
    }

    /// One tick to (q, q̇); returns r_u (N·m per kg).
    pub fn update(&mut self, q: &[f64], qd: &[f64]) -> &[f64] {
        let n = self.n;
        let a = self.loaded.update(q, qd, &ZERO[..n]);
        let mut r_u = ZERO;
        r_u[..n].copy_from_slice(a);
        let b = self.bare.update(q, qd, &ZERO[..n]);
        for j in 0..n {
            r_u[j] -= b[j];
        }
        self.r_u = r_u;
        &self.r_u[..n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use robot::{Options, Workspace};

    /// A Panda that really carries 0.6 kg (its measured motion obeys the loaded dynamics: τ from
    /// the loaded robot's RNEA) leaves on the nominal observer the residual −0.6·r_u, tick for
    /// tick, on a motion of every joint.
    #[test]
    fn a_carried_payload_leaves_minus_its_mass_times_the_unit_residual() {
        let panda = Robot::shipped("panda", &Options::default()).unwrap();
        let loaded = panda.with_tip_payload(0.6, [0.0; 3]).unwrap();
        let rate = 1000.0;
        let home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
        let motion = |t: f64| {
            let mut q = [0.0; 7];
            let mut qd = [0.0; 7];
            let mut qdd = [0.0; 7];
            for j in 0..7 {
                let w = 0.6 + 0.15 * j as f64;
                let a = 0.3;
                q[j] = home[j] + a * (w * t).sin();
                qd[j] = a * w * (w * t).cos();
                qdd[j] = -a * w * w * (w * t).sin();
            }
            (q, qd, qdd)
        };
        let mut ws = Workspace::default();
        let mut obs = RobotMomentum::new(panda.clone(), 25.0, rate, false);
        let mut ch = PayloadChannel::new(&panda, 25.0, rate).unwrap();
        let (q, qd, _) = motion(0.0);
        obs.restart(&q, &qd);
        ch.restart(&q, &qd);
        let (mut worst, mut scale) = (0.0f64, 0.0f64);
        // τ held over each tick is the loaded arm's inverse dynamics at the tick's midpoint: the
        // measured motion is then the loaded arm's to the integration's accuracy, not exactly,
        // which is why the bound is a fraction of the residual and not round-off.
        for k in 1..3000u64 {
            let tm = (k as f64 - 0.5) / rate;
            let (qm, qdm, qddm) = motion(tm);
            let mut tau = [0.0; 7];
            loaded.inverse_dynamics(&mut ws, &qm, &qdm, &qddm, &mut tau);
            let (q, qd, _) = motion(k as f64 / rate);
            let r = obs.update(&q, &qd, &tau).to_vec();
            let r_u = ch.update(&q, &qd);
            for j in 0..7 {
                worst = worst.max((r[j] + 0.6 * r_u[j]).abs());
                scale = scale.max(r[j].abs());
            }
        }
        assert!(scale > 1.0, "the payload must show: {scale} N·m");
        assert!(
            worst < 1e-3 * scale,
            "|r + 0.6·r_u| {worst:e} against {scale}"
        );
    }
}
