//! The external-wrench hypothesis of the n-joint diagnosis: a force F at the tip loads the
//! joints with J_v(q)ᵀF (J_v the tip's linear Jacobian), so the momentum residual of an arm
//! pushed at its tip is r ≈ J_vᵀF through the observer's lag, on every joint at once and along
//! the three directions the kinematics allow; a torque loss takes its torque out of one joint
//! alone. Over an alarm's window the least-squares force
//!
//!   F̂ = (Σ_k J_k J_kᵀ)⁻¹ Σ_k J_k r_k      (each tick's own Jacobian)
//!
//! explains Σ_k ‖r_k‖² − Σ_k ‖r_k − J_kᵀF̂‖² = bᵀF̂ of the residual (b = Σ J_k r_k). A contact
//! wins when that is more than the largest single joint's Σ r_j²: the same test the payload
//! hypothesis makes (`crate::robot_payload`), with three parameters instead of one. A loss on
//! joint j is e_j·x, of which J_vᵀF can explain only the part in J_vᵀ's 3-dimensional range,
//! never all of it unless e_j lies there.
//!
//! The observer fits the change of the residual since the tick before the alarm, not the
//! residual itself: the healthy residual (model error: up to ±3 N·m on the Panda's shoulder
//! against ±0.05 on its flange) is nearly constant over a 0.1 s window, and left in, it takes a
//! share of both fits that has nothing to do with the event (measured: fitted on the residual
//! itself, base-joint losses were taken for contacts at α = 0.5 on the UR5).

// The loops index several per-joint arrays by joint number.
#![allow(clippy::needless_range_loop)]

/// Sums over a window for the contact fit; allocation-free.
#[derive(Debug, Clone, Copy, Default)]
pub struct ContactFit {
    /// Σ J Jᵀ (3 × 3, row-major) and Σ J r.
    a: [f64; 9],
    b: [f64; 3],
    ticks: u64,
}

impl ContactFit {
    /// One tick: `jv` the tip's linear Jacobian (3 × n row-major) at the tick's q, `r` the
    /// residual (n).
    pub fn add(&mut self, jv: &[f64], r: &[f64]) {
        let n = r.len();
        for i in 0..3 {
            self.b[i] += (0..n).map(|j| jv[i * n + j] * r[j]).sum::<f64>();
            for k in 0..3 {
                self.a[i * 3 + k] += (0..n).map(|j| jv[i * n + j] * jv[k * n + j]).sum::<f64>();
            }
        }
        self.ticks += 1;
    }

    /// F̂ (N) and the share of Σ‖r‖² it explains (N²·m²), or None when Σ J Jᵀ is singular
    /// (the arm at a singularity: some force direction loads no joint and cannot be told).
    pub fn fit(&self) -> Option<([f64; 3], f64)> {
        let a = &self.a;
        let det = a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6])
            + a[2] * (a[3] * a[7] - a[4] * a[6]);
        let scale = (a[0] + a[4] + a[8]).powi(3);
        if !(det.is_finite() && scale > 0.0 && det > 1e-9 * scale) {
            return None;
        }
        // Cramer's rule on a symmetric positive definite 3 × 3: exact enough at this
        // conditioning and no loop.
        let inv = [
            a[4] * a[8] - a[5] * a[7],
            a[2] * a[7] - a[1] * a[8],
            a[1] * a[5] - a[2] * a[4],
            a[5] * a[6] - a[3] * a[8],
            a[0] * a[8] - a[2] * a[6],
            a[2] * a[3] - a[0] * a[5],
            a[3] * a[7] - a[4] * a[6],
            a[1] * a[6] - a[0] * a[7],
            a[0] * a[4] - a[1] * a[3],
        ];
        let mut f = [0.0; 3];
        for i in 0..3 {
            f[i] = (0..3).map(|k| inv[i * 3 + k] * self.b[k]).sum::<f64>() / det;
        }
        let explained = (0..3).map(|i| f[i] * self.b[i]).sum::<f64>();
        Some((f, explained))
    }

    pub fn ticks(&self) -> u64 {
        self.ticks
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use robot::{Options, Robot, Workspace};

    fn jacobians(n_ticks: usize) -> (Robot, Vec<Vec<f64>>) {
        let panda = Robot::shipped("panda", &Options::default()).unwrap();
        let mut ws = Workspace::new();
        let js = (0..n_ticks)
            .map(|k| {
                let t = k as f64 * 1e-3;
                let q = [0.1 * t, -0.785, 0.2, -2.356 + 0.3 * t, 0.1, 1.571, 0.785];
                let mut jv = vec![0.0; 21];
                panda.tip_jacobian_linear(&mut ws, &q, &mut jv);
                jv
            })
            .collect();
        (panda, js)
    }

    /// A residual J_kᵀF on every tick gives back F and explains all of Σ‖r‖²; one joint's
    /// residual alone is explained less by a force than by its own joint.
    #[test]
    fn a_tip_force_is_recovered_and_a_single_joint_is_not_a_force() {
        let (_, js) = jacobians(100);
        let force = [4.0, -12.0, 25.0];
        let mut fit = ContactFit::default();
        let mut total = 0.0;
        for jv in &js {
            let r: Vec<f64> = (0..7)
                .map(|j| (0..3).map(|i| jv[i * 7 + j] * force[i]).sum())
                .collect();
            total += r.iter().map(|x| x * x).sum::<f64>();
            fit.add(jv, &r);
        }
        let (f, explained) = fit.fit().unwrap();
        for i in 0..3 {
            assert!((f[i] - force[i]).abs() < 1e-9, "{f:?}");
        }
        assert!((explained / total - 1.0).abs() < 1e-12);
        assert_eq!(fit.ticks(), 100);
        for joint in 0..7 {
            let mut fit = ContactFit::default();
            let mut own = 0.0;
            for jv in &js {
                let mut r = [0.0; 7];
                r[joint] = 2.0;
                own += 4.0;
                fit.add(jv, &r);
            }
            let (_, explained) = fit.fit().unwrap();
            assert!(
                explained < own,
                "joint {}: a force explains {explained} of {own}",
                joint + 1
            );
        }
    }

    #[test]
    fn a_window_without_a_jacobian_has_no_fit() {
        assert!(ContactFit::default().fit().is_none());
        let mut fit = ContactFit::default();
        fit.add(&[0.0; 21], &[1.0; 7]);
        assert!(fit.fit().is_none());
    }
}
