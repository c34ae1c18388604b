//! The joint-space inertia matrix by the composite-rigid-body algorithm (RBDA Table 6.2), and
//! the Cholesky solve of M q̈ = τ − h that is the alternative to the ABA.
// The loops index several per-body arrays by body number, as RBDA's tables do.
#![allow(clippy::needless_range_loop)]

use crate::spatial::Force;
use crate::{Robot, Workspace, MAX_JOINTS};

/// In-place Cholesky M = L·Lᵀ of a row-major n×n matrix; L is left in the lower triangle.
/// Err(i) when the i-th pivot is not positive (M is not positive definite).
pub(crate) fn cholesky_in_place(a: &mut [f64], n: usize) -> Result<(), usize> {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        // Relative to the diagonal entry: a massless chain end leaves round-off, not zero.
        if d.is_nan() || d <= 1e-12 * a[j * n + j].abs().max(f64::MIN_POSITIVE) {
            return Err(j);
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    Ok(())
}

/// Solves L·Lᵀ x = b in place (L from `cholesky_in_place`).
pub(crate) fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}

impl Robot {
    /// M(q), row-major into `m` (dof² entries), symmetric.
    pub fn mass_matrix(&self, ws: &mut Workspace, q: &[f64], m: &mut [f64]) {
        let n = self.dof();
        self.check_len("q", q, n);
        self.check_len("M", m, n * n);
        self.placements(ws, q);
        for i in 0..n {
            ws.ic[i] = self.bodies[i].inertia;
        }
        for i in (1..n).rev() {
            let up = ws.ic[i].in_parent(&ws.x[i]);
            ws.ic[i - 1] = ws.ic[i - 1].add(&up);
        }
        for i in 0..n {
            let s = self.subspace(i);
            let mut f: Force = ws.ic[i].mul_motion(&s);
            m[i * n + i] = self.project(i, &f);
            let mut j = i;
            while j > 0 {
                f = ws.x[j].apply_force_transpose(&f);
                j -= 1;
                let mij = self.project(j, &f);
                m[i * n + j] = mij;
                m[j * n + i] = mij;
            }
        }
    }

    /// q̈ = M(q)⁻¹(τ − h(q, q̇)) by the CRBA, the RNEA and a Cholesky solve.
    pub fn forward_dynamics_cholesky(
        &self,
        ws: &mut Workspace,
        q: &[f64],
        qd: &[f64],
        tau: &[f64],
        qdd: &mut [f64],
    ) {
        let n = self.dof();
        self.check_len("tau", tau, n);
        self.check_len("qdd", qdd, n);
        let mut h = [0.0; MAX_JOINTS];
        self.bias(ws, q, qd, &mut h[..n]);
        let mut m = [0.0; MAX_JOINTS * MAX_JOINTS];
        self.mass_matrix(ws, q, &mut m[..n * n]);
        // Positive definite by construction: the load-time check refused a singular chain.
        if cholesky_in_place(&mut m[..n * n], n).is_err() {
            qdd.fill(f64::NAN);
            return;
        }
        for i in 0..n {
            qdd[i] = tau[i] - h[i];
        }
        cholesky_solve(&m[..n * n], n, qdd);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_known_system() {
        let mut a = [4.0, 2.0, 0.6, 2.0, 5.0, 1.0, 0.6, 1.0, 3.0];
        let b0 = [1.0, -2.0, 0.5];
        let orig = a;
        cholesky_in_place(&mut a, 3).unwrap();
        let mut x = b0;
        cholesky_solve(&a, 3, &mut x);
        for i in 0..3 {
            let r: f64 = (0..3).map(|k| orig[i * 3 + k] * x[k]).sum();
            assert!((r - b0[i]).abs() < 1e-14);
        }
    }

    #[test]
    fn cholesky_refuses_a_singular_matrix() {
        let mut a = [1.0, 1.0, 1.0, 1.0];
        assert_eq!(cholesky_in_place(&mut a, 2), Err(1));
    }
}
