//! The generalized-momentum residual (De Luca's observer), shared by the methods built on it.
//!
//! With p = M(q)q̇ the arm obeys ṗ = τ + Ṁq̇ − V − G. The residual
//! r = K_O·(p − p(0) − ∫(τ_cmd + Ṁq̇ − V − G + r)dt) follows the torque the nominal model cannot
//! explain, d = τ_applied − τ_cmd + (model error), through the first-order lag K_O/(s + K_O):
//! in discrete time r_k = (1 − K_O·Δt)·r_{k−1} + K_O·Δt·d_k. It needs no acceleration, and each
//! joint's component answers to that joint's torque alone, which is what makes isolation
//! structural rather than learned.

use arm::ArmParams;
use ipc_types::{StateSample, DT};
use nalgebra::{Matrix2, Vector2};

#[derive(Debug, Clone)]
pub struct MomentumResidual {
    pub k_o: f64,
    arm: ArmParams,
    p0: Vector2<f64>,
    integral: Vector2<f64>,
    r: Vector2<f64>,
}

impl MomentumResidual {
    pub fn new(k_o: f64, arm: ArmParams) -> Self {
        Self {
            k_o,
            arm,
            p0: Vector2::zeros(),
            integral: Vector2::zeros(),
            r: Vector2::zeros(),
        }
    }

    pub fn arm(&self) -> &ArmParams {
        &self.arm
    }

    /// The residual of the last update (N·m).
    pub fn r(&self) -> Vector2<f64> {
        self.r
    }

    fn m_dot(&self, q: &Vector2<f64>, qd: &Vector2<f64>) -> Matrix2<f64> {
        let h = -self.arm.m2 * self.arm.a1 * self.arm.a2 * q[1].sin() * qd[1];
        Matrix2::new(2.0 * h, h, h, 0.0)
    }

    /// (τ-free part of ṗ): Ṁq̇ − V − G.
    fn p_dot_free(&self, q: &Vector2<f64>, qd: &Vector2<f64>) -> Vector2<f64> {
        self.m_dot(q, qd) * qd - self.arm.coriolis(q, qd) - self.arm.gravity(q)
    }

    /// Starts the integral over from state `s` (first tick, or after a gap in the ticks).
    pub fn restart(&mut self, s: &StateSample) {
        let q = Vector2::new(s.q[0], s.q[1]);
        let qd = Vector2::new(s.qd[0], s.qd[1]);
        self.p0 = self.arm.mass(&q) * qd;
        self.integral = Vector2::zeros();
        self.r = Vector2::zeros();
    }

    /// One tick from `prev` to `s` under the torque `tau` commanded at `prev`; returns r_k.
    pub fn update(&mut self, prev: &StateSample, s: &StateSample, tau: [f64; 2]) -> Vector2<f64> {
        let q = Vector2::new(s.q[0], s.q[1]);
        let qd = Vector2::new(s.qd[0], s.qd[1]);
        let p = self.arm.mass(&q) * qd;
        let tau = Vector2::new(tau[0], tau[1]);
        let pq = Vector2::new(prev.q[0], prev.q[1]);
        let pqd = Vector2::new(prev.qd[0], prev.qd[1]);
        let free = (self.p_dot_free(&pq, &pqd) + self.p_dot_free(&q, &qd)) * 0.5;
        self.integral += (tau + free + self.r) * DT;
        self.r = (p - self.p0 - self.integral) * self.k_o;
        self.r
    }
}
