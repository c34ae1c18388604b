//! The generalized-momentum residual for any serial arm from its URDF (the `robot` crate): the
//! n-joint form of [`crate::momentum::MomentumResidual`], at any tick rate.
//!
//! With p = M(q)q̇, Lagrange gives ṗ = τ − τ_friction + Ṁq̇ − h(q, q̇) (h = Cq̇ + g), so
//! r = K_O·(p − p(0) − ∫(τ_cmd − τ_friction + Ṁq̇ − h + r)dt) follows the torque the nominal
//! model cannot explain through the lag K_O/(s + K_O), one component per joint.
//!
//! Ṁq̇ is the derivative of M along the motion: a central difference of two CRBAs at q ± δ·q̇
//! (δ = [`MDOT_STEP_S`]). Its truncation error is O(δ²) and its round-off O(ε/δ); on the paper's
//! arm the residual agrees with the closed form's within 1e-7 of its scale (the test below), far
//! below any torque a fault takes away. The exact alternative (the Coriolis matrix by a
//! Christoffel pass over the tree) costs more code for no residual the detector sees.
//! The τ-free part is evaluated once per tick and kept for the next tick's trapezoid, so a tick
//! costs two CRBAs, one RNEA and one more CRBA for p.

// The loops index several per-joint arrays by joint number.
#![allow(clippy::needless_range_loop)]

use robot::{Robot, Workspace, MAX_JOINTS};

/// The time step of the central difference that gives Ṁq̇ (s).
pub const MDOT_STEP_S: f64 = 1e-5;

#[derive(Debug, Clone)]
pub struct RobotMomentum {
    robot: Robot,
    ws: Workspace,
    n: usize,
    k_o: f64,
    dt: f64,
    /// Subtract the URDF's `<dynamics>` friction as part of the nominal model.
    friction: bool,
    p0: [f64; MAX_JOINTS],
    integral: [f64; MAX_JOINTS],
    r: [f64; MAX_JOINTS],
    /// Ṁq̇ − h − τ_friction at the last state, for the next trapezoid.
    free_prev: [f64; MAX_JOINTS],
    m: [f64; MAX_JOINTS * MAX_JOINTS],
    m2: [f64; MAX_JOINTS * MAX_JOINTS],
}

impl RobotMomentum {
    /// `k_o` in 1/s, `rate_hz` the tick rate whose period the integral steps by.
    pub fn new(robot: Robot, k_o: f64, rate_hz: f64, friction: bool) -> Self {
        let n = robot.dof();
        Self {
            robot,
            ws: Workspace::default(),
            n,
            k_o,
            dt: 1.0 / rate_hz,
            friction,
            p0: [0.0; MAX_JOINTS],
            integral: [0.0; MAX_JOINTS],
            r: [0.0; MAX_JOINTS],
            free_prev: [0.0; MAX_JOINTS],
            m: [0.0; MAX_JOINTS * MAX_JOINTS],
            m2: [0.0; MAX_JOINTS * MAX_JOINTS],
        }
    }

    pub fn robot(&self) -> &Robot {
        &self.robot
    }
    pub fn k_o(&self) -> f64 {
        self.k_o
    }

    /// The residual of the last update (N·m or N), one entry per joint.
    pub fn r(&self) -> &[f64] {
        &self.r[..self.n]
    }

    /// p = M(q)q̇ into `p`.
    fn momentum(&mut self, q: &[f64], qd: &[f64], p: &mut [f64; MAX_JOINTS]) {
        let n = self.n;
        self.robot
            .mass_matrix(&mut self.ws, q, &mut self.m[..n * n]);
        for i in 0..n {
            p[i] = (0..n).map(|k| self.m[i * n + k] * qd[k]).sum();
        }
    }

    /// Ṁq̇ − h(q, q̇) − τ_friction(q̇): ṗ without the commanded torque.
    fn free(&mut self, q: &[f64], qd: &[f64], out: &mut [f64; MAX_JOINTS]) {
        let n = self.n;
        let (mut qp, mut qm) = ([0.0; MAX_JOINTS], [0.0; MAX_JOINTS]);
        for j in 0..n {
            qp[j] = q[j] + MDOT_STEP_S * qd[j];
            qm[j] = q[j] - MDOT_STEP_S * qd[j];
        }
        self.robot
            .mass_matrix(&mut self.ws, &qp[..n], &mut self.m[..n * n]);
        self.robot
            .mass_matrix(&mut self.ws, &qm[..n], &mut self.m2[..n * n]);
        let mut h = [0.0; MAX_JOINTS];
        self.robot.bias(&mut self.ws, q, qd, &mut h[..n]);
        for i in 0..n {
            let mdot_qd: f64 = (0..n)
                .map(|k| (self.m[i * n + k] - self.m2[i * n + k]) * qd[k])
                .sum::<f64>()
                / (2.0 * MDOT_STEP_S);
            let fr = if self.friction {
                self.robot.joints()[i].friction_torque(qd[i])
            } else {
                0.0
            };
            out[i] = mdot_qd - h[i] - fr;
        }
    }

    /// Starts the integral over from (q, q̇): the first tick, or after a gap in the ticks.
    pub fn restart(&mut self, q: &[f64], qd: &[f64]) {
        let mut p0 = [0.0; MAX_JOINTS];
        self.momentum(q, qd, &mut p0);
        self.p0 = p0;
        let mut f = [0.0; MAX_JOINTS];
        self.free(q, qd, &mut f);
        self.free_prev = f;
        self.integral = [0.0; MAX_JOINTS];
        self.r = [0.0; MAX_JOINTS];
    }

    /// One tick to (q, q̇) under the torque `tau` held over the tick that ended here; returns r.
    pub fn update(&mut self, q: &[f64], qd: &[f64], tau: &[f64]) -> &[f64] {
        let n = self.n;
        assert!(
            q.len() == n && qd.len() == n && tau.len() == n,
            "one entry per joint"
        );
        let mut f = [0.0; MAX_JOINTS];
        self.free(q, qd, &mut f);
        let mut p = [0.0; MAX_JOINTS];
        self.momentum(q, qd, &mut p);
        for j in 0..n {
            self.integral[j] += (tau[j] + 0.5 * (self.free_prev[j] + f[j]) + self.r[j]) * self.dt;
            self.r[j] = (p[j] - self.p0[j] - self.integral[j]) * self.k_o;
        }
        self.free_prev = f;
        &self.r[..n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::momentum::MomentumResidual;
    use arm::ArmParams;
    use ipc_types::{Header, StateSample, DT};
    use nalgebra::Vector2;

    fn paper_arm() -> Robot {
        Robot::shipped("paper-2link", &robot::Options::default()).unwrap()
    }

    fn state(k: u64, q: [f64; 2], qd: [f64; 2]) -> StateSample {
        StateSample {
            header: Header::new(k, 0),
            q,
            qd,
            ..Default::default()
        }
    }

    /// The paper's arm through its URDF gives the residual of the closed-form observer (the one
    /// the two-joint methods use), tick for tick, on a trajectory with motion on both joints.
    #[test]
    fn the_paper_arm_through_its_urdf_gives_the_closed_form_residual() {
        let mut closed = MomentumResidual::new(20.0, ArmParams::default());
        let mut urdf = RobotMomentum::new(paper_arm(), 20.0, 1.0 / DT, false);
        let traj = |k: u64| {
            let t = k as f64 * DT;
            (
                [0.5 * (1.3 * t).sin(), -0.4 + 0.8 * (0.9 * t).cos()],
                [0.65 * (1.3 * t).cos(), -0.72 * (0.9 * t).sin()],
            )
        };
        let (q, qd) = traj(0);
        closed.restart(&state(0, q, qd));
        urdf.restart(&q, &qd);
        let mut worst = 0.0f64;
        let mut scale = 0.0f64;
        for k in 1..500u64 {
            let (pq, pqd) = traj(k - 1);
            let (q, qd) = traj(k);
            let tau = [3.0 * (0.01 * k as f64).sin(), -1.5];
            let rc: Vector2<f64> = closed.update(&state(k - 1, pq, pqd), &state(k, q, qd), tau);
            let ru = urdf.update(&q, &qd, &tau);
            for j in 0..2 {
                worst = worst.max((rc[j] - ru[j]).abs());
                scale = scale.max(rc[j].abs());
            }
        }
        // The residual here is tens of N·m (the trajectory is not the dynamics' own); the two
        // agree to round-off plus the central difference's error.
        assert!(
            scale > 1.0,
            "the trajectory must excite the residual: {scale}"
        );
        assert!(worst < 1e-7 * scale, "|Δr| {worst:e} N·m against {scale}");
    }

    /// A Panda held still against gravity by exactly g(q): no residual; a joint delivering only
    /// 60 % of it: the residual on that joint converges to −0.4·g_j and stays near 0 elsewhere.
    #[test]
    fn a_panda_at_rest_shows_a_lost_torque_on_its_own_joint_only() {
        let panda = Robot::shipped("panda", &robot::Options::default()).unwrap();
        let q = [0.0, -0.5, 0.0, -2.0, 0.0, 1.6, 0.8];
        let qd = [0.0; 7];
        let mut g = [0.0; 7];
        panda.gravity_torque(&mut Workspace::default(), &q, &mut g);
        let mut obs = RobotMomentum::new(panda, 25.0, 1000.0, true);
        obs.restart(&q, &qd);
        for _ in 0..200 {
            let r = obs.update(&q, &qd, &g);
            assert!(r.iter().all(|r| r.abs() < 1e-9), "{r:?}");
        }
        // Joint 4 lost 40 %: the arm is held by g, so the drive's command reads g / 0.6 — the
        // command a controller would settle at — while the arm does not move.
        let mut tau = g;
        tau[3] = g[3] / 0.6;
        for _ in 0..1000 {
            obs.update(&q, &qd, &tau);
        }
        let r = obs.r();
        let lost = g[3] - tau[3];
        assert!(
            (r[3] - lost).abs() < 1e-6 * lost.abs(),
            "{} vs {lost}",
            r[3]
        );
        for j in [0, 1, 2, 4, 5, 6] {
            assert!(r[j].abs() < 1e-9, "joint {} r {}", j + 1, r[j]);
        }
    }
}
