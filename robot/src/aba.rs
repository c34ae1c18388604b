//! Forward dynamics by the articulated-body algorithm (RBDA Table 7.1), O(n), in body
//! coordinates with 6×6 articulated inertias on the stack.
// The loops index several per-body arrays by body number, as RBDA's tables do.
#![allow(clippy::needless_range_loop)]

use crate::spatial::{Force, Motion, V3};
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
        for i in 0..n {
            let x = self.placement(i, q[i]);
            let s = self.subspace(i);
            let vj = Motion {
                w: s.w * qd[i],
                v: s.v * qd[i],
            };
            let v = x.apply_motion(&v_prev) + vj;
            let inertia = &self.bodies[i].inertia;
            ws.x[i] = x;
            ws.v[i] = v;
            ws.c[i] = v.cross_motion(&vj);
            ws.ia[i] = inertia.to_mat6();
            ws.pa[i] = v.cross_force(&inertia.mul_motion(&v)).to_vec6();
            v_prev = v;
        }
        for i in (0..n).rev() {
            let s = self.subspace(i).to_vec6();
            let u = ws.ia[i] * s;
            let d = s.dot(&u);
            let uu = tau[i] - s.dot(&ws.pa[i]);
            ws.u[i] = u;
            ws.d[i] = d;
            ws.uu[i] = uu;
            if i > 0 {
                let ia = ws.ia[i] - u * (u.transpose() / d);
                let pa = ws.pa[i] + ia * ws.c[i].to_vec6() + u * (uu / d);
                let x6 = ws.x[i].to_mat6();
                let up = x6.transpose() * ia * x6;
                ws.ia[i - 1] += up;
                let fp = ws.x[i].apply_force_transpose(&Force::from_vec6(&pa));
                ws.pa[i - 1] += fp.to_vec6();
            }
        }
        let mut a_prev = Motion {
            w: V3::zeros(),
            v: -self.gravity,
        };
        for i in 0..n {
            let a = ws.x[i].apply_motion(&a_prev) + ws.c[i];
            let qddi = (ws.uu[i] - ws.u[i].dot(&a.to_vec6())) / ws.d[i];
            qdd[i] = qddi;
            let s = self.subspace(i);
            a_prev = a + Motion {
                w: s.w * qddi,
                v: s.v * qddi,
            };
        }
    }
}
