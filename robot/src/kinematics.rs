//! Forward kinematics of the tip frame.

use crate::spatial::Iso;
use crate::{Pose, Robot, Workspace};

impl Robot {
    /// The tip link's frame in the root frame at q.
    pub fn tip_pose(&self, _ws: &mut Workspace, q: &[f64]) -> Pose {
        let n = self.dof();
        self.check_len("q", q, n);
        let mut t = Iso::identity();
        for (i, &qi) in q.iter().enumerate() {
            let x = self.placement(i, qi);
            t = t.then(&Iso {
                rot: x.e.transpose(),
                pos: x.r,
            });
        }
        let t = t.then(&self.tip_offset);
        let r = t.rot;
        Pose {
            rotation: [
                [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
                [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
                [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
            ],
            translation: [t.pos.x, t.pos.y, t.pos.z],
        }
    }
}

impl Robot {
    /// Centre of mass of the moving bodies in the root frame at q (m), and their mass (kg).
    /// The potential energy in the configured gravity is −mass·g·c.
    pub fn center_of_mass(&self, _ws: &mut Workspace, q: &[f64]) -> ([f64; 3], f64) {
        let n = self.dof();
        self.check_len("q", q, n);
        let mut t = Iso::identity();
        let mut sum = crate::spatial::V3::zeros();
        let mut mass = 0.0;
        for (i, &qi) in q.iter().enumerate() {
            let x = self.placement(i, qi);
            t = t.then(&Iso {
                rot: x.e.transpose(),
                pos: x.r,
            });
            let b = &self.bodies[i].inertia;
            // h = m·c in the body frame: its world image is m·(p + R c) = m·p + R h.
            sum += t.pos * b.m + t.rot * b.h;
            mass += b.m;
        }
        let c = if mass > 0.0 { sum / mass } else { sum };
        ([c.x, c.y, c.z], mass)
    }
}

impl Robot {
    /// The tip frame origin's linear Jacobian at q in the root frame, 3 × n row-major into
    /// `jv` (m/rad or m/m): ṗ_tip = J_v q̇, and a force F at the tip origin loads the joints with
    /// J_vᵀ F. Column i is a_i × (p_tip − p_i) for a revolute joint (axis a_i through p_i),
    /// a_i for a prismatic one.
    pub fn tip_jacobian_linear(&self, _ws: &mut Workspace, q: &[f64], jv: &mut [f64]) {
        let n = self.dof();
        self.check_len("q", q, n);
        self.check_len("jv", jv, 3 * n);
        let mut axis = [crate::spatial::V3::zeros(); crate::MAX_JOINTS];
        let mut origin = [crate::spatial::V3::zeros(); crate::MAX_JOINTS];
        let mut t = Iso::identity();
        for (i, &qi) in q.iter().enumerate() {
            let x = self.placement(i, qi);
            t = t.then(&Iso {
                rot: x.e.transpose(),
                pos: x.r,
            });
            axis[i] = t.rot * self.bodies[i].axis;
            origin[i] = t.pos;
        }
        let tip = t.then(&self.tip_offset).pos;
        for i in 0..n {
            let col = if self.bodies[i].prismatic {
                axis[i]
            } else {
                axis[i].cross(&(tip - origin[i]))
            };
            for r in 0..3 {
                jv[r * n + i] = col[r];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::{Options, Robot, Workspace};

    /// J_v against central differences of the tip position, on every shipped robot at a few
    /// poses: a wrong axis frame or sign shows as an O(1) error, the difference's own is O(d²).
    #[test]
    fn the_tip_jacobian_is_the_derivative_of_the_tip_position() {
        for name in ["paper-2link", "panda", "ur5"] {
            let arm = Robot::shipped(name, &Options::default()).unwrap();
            let n = arm.dof();
            let mut ws = Workspace::new();
            for pose in 0..5 {
                let q: Vec<f64> = (0..n)
                    .map(|j| 0.3 * ((pose * 7 + j * 3) as f64).sin() + 0.1 * pose as f64)
                    .collect();
                let mut jv = vec![0.0; 3 * n];
                arm.tip_jacobian_linear(&mut ws, &q, &mut jv);
                let d = 1e-6;
                for i in 0..n {
                    let (mut qp, mut qm) = (q.clone(), q.clone());
                    qp[i] += d;
                    qm[i] -= d;
                    let pp = arm.tip_pose(&mut ws, &qp).translation;
                    let pm = arm.tip_pose(&mut ws, &qm).translation;
                    for r in 0..3 {
                        let fd = (pp[r] - pm[r]) / (2.0 * d);
                        let got = jv[r * n + i];
                        assert!(
                            (got - fd).abs() < 1e-8,
                            "{name} pose {pose} joint {} row {r}: {got} vs {fd}",
                            i + 1
                        );
                    }
                }
            }
        }
    }
}
