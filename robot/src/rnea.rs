//! Inverse dynamics by the recursive Newton–Euler algorithm (Featherstone, RBDA Table 5.1),
//! in body coordinates, gravity as a fictitious upward acceleration of the base.
// The loops index several per-body arrays by body number, as RBDA's tables do.
#![allow(clippy::needless_range_loop)]

use crate::spatial::{Motion, V3};
use crate::{Robot, Workspace};

impl Robot {
    /// τ = M(q)q̈ + C(q, q̇)q̇ + g(q) (rigid body only: no damping or friction).
    pub fn inverse_dynamics(
        &self,
        ws: &mut Workspace,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        tau: &mut [f64],
    ) {
        let n = self.dof();
        self.check_len("q", q, n);
        self.check_len("qd", qd, n);
        self.check_len("qdd", qdd, n);
        self.check_len("tau", tau, n);
        let mut v_prev = Motion::ZERO;
        let mut a_prev = Motion {
            w: V3::zeros(),
            v: -self.gravity,
        };
        self.placements(ws, q);
        for i in 0..n {
            let x = ws.x[i];
            let s = self.subspace(i);
            let vj = Motion {
                w: s.w * qd[i],
                v: s.v * qd[i],
            };
            let v = x.apply_motion(&v_prev) + vj;
            let a = x.apply_motion(&a_prev)
                + Motion {
                    w: s.w * qdd[i],
                    v: s.v * qdd[i],
                }
                + v.cross_motion(&vj);
            let inertia = &self.bodies[i].inertia;
            let mut f = inertia.mul_motion(&a);
            f += v.cross_force(&inertia.mul_motion(&v));
            ws.f[i] = f;
            v_prev = v;
            a_prev = a;
        }
        for i in (0..n).rev() {
            tau[i] = self.project(i, &ws.f[i]);
            if i > 0 {
                let fp = ws.x[i].apply_force_transpose(&ws.f[i]);
                ws.f[i - 1] += fp;
            }
        }
    }
}
