//! Forward dynamics by the articulated-body algorithm (RBDA Table 7.1), O(n), in body
//! coordinates, the articulated inertias as 3×3 blocks on the stack.
// The loops index several per-body arrays by body number, as RBDA's tables do.
#![allow(clippy::needless_range_loop)]

use crate::spatial::{ArtInertia, Force, Motion, V3};
use crate::{Robot, Workspace};

impl Robot {
    /// q̈ = M(q)⁻¹(τ − h(q, q̇)) (rigid body only: no damping or friction).
    pub fn forward_dynamics(
        &self,
        ws: &mut Workspace,
        q: &[f64],
        qd: &[f64],
        tau: &[f64],
        qdd: &mut [f64],
    ) {
        let n = self.dof();
        self.check_len("q", q, n);
        self.check_len("qd", qd, n);
        self.check_len("tau", tau, n);
        self.check_len("qdd", qdd, n);
        let mut v_prev = Motion::ZERO;
        self.placements(ws, q);
        for i in 0..n {
            let x = ws.x[i];
            let s = self.subspace(i);
            let vj = Motion {
                w: s.w * qd[i],
                v: s.v * qd[i],
            };
            let v = x.apply_motion(&v_prev) + vj;
            let inertia = &self.bodies[i].inertia;
            ws.c[i] = v.cross_motion(&vj);
            ws.ia[i] = ArtInertia::from_rigid(inertia);
            ws.pa[i] = v.cross_force(&inertia.mul_motion(&v));
            v_prev = v;
        }
        for i in (0..n).rev() {
            let s = self.subspace(i);
            let u = ws.ia[i].mul_motion(&s);
            let d = self.project(i, &u);
            let uu = tau[i] - self.project(i, &ws.pa[i]);
            ws.u[i] = u;
            ws.d[i] = d;
            ws.uu[i] = uu;
            if i > 0 {
                let ia = ws.ia[i].minus_outer(&u, d);
                let mut pa = ws.pa[i];
                pa += ia.mul_motion(&ws.c[i]);
                pa += Force {
                    n: u.n * (uu / d),
                    f: u.f * (uu / d),
                };
                let up = ia.in_parent(&ws.x[i]);
                ws.ia[i - 1].add_assign(&up);
                let fp = ws.x[i].apply_force_transpose(&pa);
                ws.pa[i - 1] += fp;
            }
        }
        let mut a_prev = Motion {
            w: V3::zeros(),
            v: -self.gravity,
        };
        for i in 0..n {
            let a = ws.x[i].apply_motion(&a_prev) + ws.c[i];
            let u = &ws.u[i];
            let qddi = (ws.uu[i] - (u.n.dot(&a.w) + u.f.dot(&a.v))) / ws.d[i];
            qdd[i] = qddi;
            let s = self.subspace(i);
            a_prev = a + Motion {
                w: s.w * qddi,
                v: s.v * qddi,
            };
        }
    }
}
