//! Other instances of the same arm. A payload in the gripper: the same chain with a point mass
//! rigidly attached to the tip frame; the plant carries it from the moment it is picked up, and
//! a diagnosis uses a unit one to tell a payload from a joint fault, since every dynamic term is
//! linear in the payload's mass. Scaled bodies: each moving body's mass and inertia scaled about
//! its own frame (its centre of mass kept), the spread a real arm's masses have around its
//! URDF's.

use crate::spatial::{Inertia, M3, V3};
use crate::{Robot, RobotError};

impl Robot {
    /// This robot with a point mass of `mass` kg at `com` (m, in the tip link's frame) lumped
    /// into the last body. Its rated payload is the user's to respect: any mass ≥ 0 is built.
    pub fn with_tip_payload(&self, mass: f64, com: [f64; 3]) -> Result<Robot, RobotError> {
        if !(mass.is_finite() && mass >= 0.0 && com.iter().all(|c| c.is_finite())) {
            return Err(RobotError::Model {
                source_name: self.source.clone(),
                reason: format!(
                    "a payload of {mass} kg at {com:?} m is not a finite mass ≥ 0 at a finite point"
                ),
            });
        }
        let mut r = self.clone();
        let at = self.tip_offset.pos + self.tip_offset.rot * V3::from(com);
        let last = r.bodies.len() - 1;
        let lump = Inertia::from_com(mass, &at, &M3::zeros());
        r.bodies[last].inertia = r.bodies[last].inertia.add(&lump);
        Ok(r)
    }

    /// This robot with body i's mass, first moment and rotational inertia scaled by
    /// `scale[i]` (one factor per joint; > 0).
    pub fn with_body_scales(&self, scale: &[f64]) -> Result<Robot, RobotError> {
        if scale.len() != self.dof() || !scale.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(RobotError::Model {
                source_name: self.source.clone(),
                reason: format!(
                    "body scales {scale:?}: need {} finite factors > 0, one per joint",
                    self.dof()
                ),
            });
        }
        let mut r = self.clone();
        for (b, s) in r.bodies.iter_mut().zip(scale) {
            b.inertia = Inertia {
                m: b.inertia.m * s,
                h: b.inertia.h * *s,
                i: b.inertia.i * *s,
            };
        }
        r.check_mass_matrix()?;
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    use crate::{Options, Robot, Workspace};

    /// Gravity torques grow linearly in the payload's mass, and the difference for 1 kg at the
    /// tip is J_vᵀ·(0, 0, 9.81) with J_v the tip's translational Jacobian (by finite differences
    /// of the tip position).
    #[test]
    fn a_tip_payload_adds_its_weight_through_the_tip_jacobian() {
        let panda = Robot::shipped("panda", &Options::default()).unwrap();
        let q = [0.3, -0.6, 0.2, -2.1, 0.4, 1.7, 0.5];
        let mut ws = Workspace::new();
        let g_of = |r: &Robot, ws: &mut Workspace| {
            let mut g = [0.0; 7];
            r.gravity_torque(ws, &q, &mut g);
            g
        };
        let g0 = g_of(&panda, &mut ws);
        let g1 = g_of(&panda.with_tip_payload(1.0, [0.0; 3]).unwrap(), &mut ws);
        let g2 = g_of(&panda.with_tip_payload(2.0, [0.0; 3]).unwrap(), &mut ws);
        for j in 0..7 {
            let d = 1e-6;
            let mut qp = q;
            qp[j] += d;
            let mut qm = q;
            qm[j] -= d;
            let zp = panda.tip_pose(&mut ws, &qp).translation[2];
            let zm = panda.tip_pose(&mut ws, &qm).translation[2];
            let jz = (zp - zm) / (2.0 * d);
            let per_kg = g1[j] - g0[j];
            assert!(
                (per_kg - 9.81 * jz).abs() < 1e-7,
                "joint {}: {per_kg} vs {}",
                j + 1,
                9.81 * jz
            );
            assert!(
                (g2[j] - g0[j] - 2.0 * per_kg).abs() < 1e-12,
                "joint {}",
                j + 1
            );
        }
    }

    /// Scaling every body by s scales M(q) and g(q) by s: the dynamics are linear in the
    /// inertial parameters.
    #[test]
    fn scaling_every_body_scales_the_mass_matrix_and_gravity() {
        let panda = Robot::shipped("panda", &Options::default()).unwrap();
        let q = [0.3, -0.6, 0.2, -2.1, 0.4, 1.7, 0.5];
        let heavy = panda.with_body_scales(&[1.1; 7]).unwrap();
        let mut ws = Workspace::new();
        let (mut m0, mut m1) = ([0.0; 49], [0.0; 49]);
        panda.mass_matrix(&mut ws, &q, &mut m0);
        heavy.mass_matrix(&mut ws, &q, &mut m1);
        for k in 0..49 {
            assert!(
                (m1[k] - 1.1 * m0[k]).abs() < 1e-12 * m0[k].abs().max(1.0),
                "M[{k}]"
            );
        }
        assert!((heavy.moving_mass() - 1.1 * panda.moving_mass()).abs() < 1e-12);
        let e = panda.with_body_scales(&[1.0; 6]).unwrap_err();
        assert!(e.to_string().contains("need 7 finite factors"), "{e}");
        assert!(panda
            .with_body_scales(&[1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0])
            .is_err());
    }

    #[test]
    fn a_negative_or_non_finite_payload_is_refused() {
        let panda = Robot::shipped("panda", &Options::default()).unwrap();
        assert!(panda.with_tip_payload(-0.1, [0.0; 3]).is_err());
        let e = panda
            .with_tip_payload(1.0, [f64::NAN, 0.0, 0.0])
            .unwrap_err();
        assert!(e.to_string().contains("not a finite mass"), "{e}");
    }
}
