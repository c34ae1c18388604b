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
