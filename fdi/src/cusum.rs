//! `cusum`: the generalized-momentum residual, corrected by a healthy-residual model identified
//! from data, and a bank of CUSUM tests of the log-likelihood ratio of a loss of effectiveness on
//! each joint. Built for the realistic plant, where fixed bands around noise-free residuals fail.
//!
//! Why each stage:
//! - **Residual model.** On a real arm the momentum residual is not zero when healthy: friction,
//!   wrong masses and lengths, and the payload leave a torque the nominal model does not explain.
//!   Most of it is a linear function of known signals (the dynamics are linear in the inertial
//!   and friction parameters), so a least-squares fit on healthy data, [`features`] through the
//!   observer's own lag, removes it. What is left is sensor noise, ripple and the eq. (8)
//!   uncertainty.
//! - **Fault signature.** A loss of effectiveness α on joint j applies (1 − α)·τ_j, so the
//!   corrected residual moves by −α·τ_f,j, τ_f being the commanded torque through the observer's
//!   lag: the direction and size of the change are known up to α. That is what a likelihood
//!   ratio test uses and a band does not.
//! - **CUSUM.** Page's CUSUM of the log-likelihood ratio of "α = α₁" against "α = 0" is the
//!   fastest detector of a change to α₁ at a given false-alarm rate; a bank of α₁ values covers
//!   small and large faults. The threshold `h` is set offline for a target false-alarm rate from
//!   the tail of healthy runs (fdi-lab's `cusum_fit`), not by eye.
//! - **Isolation** is the joint whose test crossed: each momentum component answers to its own
//!   joint's torque, so no isolation window is needed. α̂ is the maximum-likelihood α since the
//!   change point the CUSUM implies (the last tick its statistic was zero).
//! - **Re-arm.** After an isolation, a second CUSUM tests "α = 0" against "α = α̂" and clears the
//!   joint when it crosses `h_clear`; the other joint's tests keep running, so a second fault on
//!   it is isolated too.

use crate::momentum::MomentumResidual;
use crate::Diagnoser;
use arm::ArmParams;
use ipc_types::{FdiSample, Header, StateSample, TorqueSample, DT, NO_TICK};
use serde::{Deserialize, Serialize};

pub const METHOD_ID: u32 = 3;

/// Regressors of the healthy residual model.
pub const FEATURES: usize = 16;
/// Loss-of-effectiveness values of the CUSUM bank.
pub const BANK: usize = 4;

/// Velocity scales (rad/s) of the two smooth Coulomb-friction regressors tanh(q̇ / v): real
/// joints' Stribeck transitions lie between them, and the fit mixes the two.
pub const COULOMB_SCALES: [f64; 2] = [0.1, 0.4];

/// The regressors at one tick: the mean of the state terms at ticks k − 1 and k (the observer
/// integrates over that interval) and the reference acceleration `qdd_ref` over it.
///
/// Order: 1 · q̇₁ q̇₂ · tanh(q̇/v) for both scales and joints · cos q₁, cos(q₁ + q₂) (gravity) ·
/// sin q₂·(q̇₂², q̇₁q̇₂, q̇₁²) (Coriolis) · q̈_d1, q̈_d2, cos q₂·q̈_d1, cos q₂·q̈_d2 (inertia).
///
/// Neither the commanded torque nor the measured acceleration is a regressor: the residual is
/// by definition M̂q̈ + V̂ + Ĝ − τ, so with both the fit would reproduce any residual, a fault's
/// included. The reference acceleration carries the inertia terms without seeing the fault, and
/// a tracking arm's acceleration is its reference's.
pub fn features(prev: &StateSample, s: &StateSample, qdd_ref: [f64; 2]) -> [f64; FEATURES] {
    let state = |x: &StateSample| {
        let (q, qd) = (x.q, x.qd);
        let s2 = q[1].sin();
        [
            qd[0],
            qd[1],
            (qd[0] / COULOMB_SCALES[0]).tanh(),
            (qd[1] / COULOMB_SCALES[0]).tanh(),
            (qd[0] / COULOMB_SCALES[1]).tanh(),
            (qd[1] / COULOMB_SCALES[1]).tanh(),
            q[0].cos(),
            (q[0] + q[1]).cos(),
            s2 * qd[1] * qd[1],
            s2 * qd[0] * qd[1],
            s2 * qd[0] * qd[0],
        ]
    };
    let (a, b) = (state(prev), state(s));
    let c2 = 0.5 * (prev.q[1].cos() + s.q[1].cos());
    let mut x = [0.0; FEATURES];
    x[0] = 1.0;
    for i in 0..11 {
        x[1 + i] = 0.5 * (a[i] + b[i]);
    }
    x[12] = qdd_ref[0];
    x[13] = qdd_ref[1];
    x[14] = c2 * qdd_ref[0];
    x[15] = c2 * qdd_ref[1];
    x
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CusumModel {
    /// Observer gain K_O (1/s).
    pub k_o: f64,
    /// Per joint: the healthy residual model, r ≈ β·x_f ([`features`] through the lag).
    pub beta: [[f64; FEATURES]; 2],
    /// Per joint: the corrected healthy residual's standard deviation as
    /// σ² = σ₀² + (σ₁·τ_f)² (N·m, and a fraction of the torque): sensor noise, and the eq. (8)
    /// uncertainty, which scales the dynamics and so grows with the torque.
    pub sigma: [[f64; 2]; 2],
    /// The bank's design losses α₁.
    pub bank: [f64; BANK],
    /// Per test of the bank: its alarm threshold (log-likelihood ratio). Each has its own: a
    /// test for a small α₁ also accumulates the slow uncertainty and needs a higher one.
    pub h: [f64; BANK],
    /// Threshold of the clearing test.
    pub h_clear: f64,
    /// Tests start this long after the first tick (s): the observer's own start transient.
    pub arm_after_s: f64,
}

impl CusumModel {
    /// The residual's variance at lagged torque `tf` on joint `j`.
    #[inline]
    pub fn variance(&self, j: usize, tf: f64) -> f64 {
        let [s0, s1] = self.sigma[j];
        s0 * s0 + s1 * s1 * tf * tf
    }

    /// One tick of joint `j`'s bank: each statistic advanced by its log-likelihood ratio of
    /// "α = α₁" against "α = 0" for the corrected residual `e` at lagged torque `tf`.
    #[inline]
    pub fn advance(&self, j: usize, g: &mut [f64; BANK], e: f64, tf: f64) {
        let var = self.variance(j, tf);
        for (g, a) in g.iter_mut().zip(self.bank) {
            let llr = (-e * a * tf - 0.5 * a * a * tf * tf) / var;
            *g = (*g + llr).max(0.0);
        }
    }

    /// No residual model, unit σ and an infinite threshold: never alarms. The starting point of
    /// a fit.
    pub fn uncalibrated(k_o: f64) -> Self {
        Self {
            k_o,
            beta: [[0.0; FEATURES]; 2],
            sigma: [[1.0, 0.0]; 2],
            bank: [0.05, 0.1, 0.2, 0.4],
            h: [f64::INFINITY; BANK],
            h_clear: 10.0,
            arm_after_s: 1.0,
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.k_o) || self.k_o * DT >= 1.0 {
            return Err(format!(
                "cusum observer gain {} is not in (0, 1/Δt)",
                self.k_o
            ));
        }
        if !self.beta.iter().flatten().all(|b| b.is_finite()) {
            return Err("cusum residual model has a non-finite coefficient".into());
        }
        if !self.sigma.iter().all(|s| pos(s[0]) && s[1].is_finite() && s[1] >= 0.0) {
            return Err(format!("cusum σ {:?} is not positive", self.sigma));
        }
        if !self.bank.iter().all(|&a| a > 0.0 && a < 1.0) {
            return Err(format!("cusum bank {:?} is not in (0, 1)", self.bank));
        }
        // h = ∞ is the uncalibrated model (never alarms); NaN never compares and would too,
        // silently.
        if self.h.iter().any(|h| h.is_nan() || *h <= 0.0) || !pos(self.h_clear) {
            return Err(format!(
                "cusum thresholds h = {:?}, h_clear = {} are not positive",
                self.h, self.h_clear
            ));
        }
        if !(self.arm_after_s.is_finite() && self.arm_after_s >= 0.0) {
            return Err(format!("cusum arm_after_s = {}", self.arm_after_s));
        }
        Ok(())
    }
}

/// One joint's tests.
#[derive(Debug, Clone, Copy, Default)]
struct JointTests {
    /// The bank's CUSUM statistics.
    g: [f64; BANK],
    /// Σ(−e·τ_f) and Σ τ_f² since the change point (the last tick every g was zero).
    num: f64,
    den: f64,
    /// Isolated: the α̂ acted on and the clearing statistic.
    isolated: Option<(f64, f64)>,
}

impl JointTests {
    /// One tick of the bank on the corrected residual `e` and the lagged torque `tf`; returns
    /// whether a test crossed `h`.
    fn detect(&mut self, j: usize, e: f64, tf: f64, m: &CusumModel) -> bool {
        m.advance(j, &mut self.g, e, tf);
        let all_zero = self.g.iter().all(|&g| g == 0.0);
        let crossed = self.g.iter().zip(m.h).any(|(g, h)| *g > h);
        if all_zero {
            self.num = 0.0;
            self.den = 0.0;
        } else {
            self.num += -e * tf;
            self.den += tf * tf;
        }
        crossed
    }

    fn alpha_mle(&self) -> f64 {
        if self.den > 1e-9 {
            (self.num / self.den).clamp(0.0, 0.95)
        } else {
            0.0
        }
    }
}

#[derive(Debug, Clone)]
pub struct CusumDiagnoser {
    pub model: CusumModel,
    instance: u32,
    momentum: MomentumResidual,
    prev: Option<StateSample>,
    /// The reference velocity of the torque sample before the last (for q̈_d).
    prev_qd_ref: Option<[f64; 2]>,
    /// Features and commanded torque through the observer's lag.
    x_f: [f64; FEATURES],
    tau_f: [f64; 2],
    t_start: Option<f64>,
    joints: [JointTests; 2],
    /// The joint named last, and the tick of the alarm in force.
    isolated: u32,
    alarm_tick: Option<u64>,
}

impl CusumDiagnoser {
    pub fn new(model: CusumModel, instance: u32) -> Self {
        Self {
            model,
            instance,
            momentum: MomentumResidual::new(model.k_o, ArmParams::default()),
            prev: None,
            prev_qd_ref: None,
            x_f: [0.0; FEATURES],
            tau_f: [0.0; 2],
            t_start: None,
            joints: [JointTests::default(); 2],
            isolated: 0,
            alarm_tick: None,
        }
    }

    /// The momentum residual, the lagged features and the lagged torque of the last tick: what
    /// the fit regresses (None before the second tick).
    pub fn step_signals(
        &mut self,
        s: &StateSample,
        prev_torque: &TorqueSample,
    ) -> Option<([f64; 2], [f64; FEATURES], [f64; 2])> {
        let k = s.header.tick;
        let qd_ref_before = self.prev_qd_ref.replace(prev_torque.qd_ref);
        let prev = match self.prev.replace(*s) {
            Some(p) if p.header.tick + 1 == k && prev_torque.header.tick + 1 == k => p,
            _ => {
                // First tick, or a gap: the observer and its lagged regressors start over.
                self.momentum.restart(s);
                self.x_f = [0.0; FEATURES];
                self.tau_f = [0.0; 2];
                self.t_start = Some(s.t);
                self.joints = [JointTests::default(); 2];
                return None;
            }
        };
        // The first tick after a restart has no earlier reference: no acceleration yet.
        let qdd_ref = qd_ref_before.map_or([0.0; 2], |b| {
            [
                (prev_torque.qd_ref[0] - b[0]) / DT,
                (prev_torque.qd_ref[1] - b[1]) / DT,
            ]
        });
        let r = self.momentum.update(&prev, s, prev_torque.tau);
        let x = features(&prev, s, qdd_ref);
        let a = self.model.k_o * DT;
        for (f, v) in self.x_f.iter_mut().zip(x) {
            *f += a * (v - *f);
        }
        for j in 0..2 {
            self.tau_f[j] += a * (prev_torque.tau[j] - self.tau_f[j]);
        }
        Some(([r[0], r[1]], self.x_f, self.tau_f))
    }
}

fn dot(a: &[f64; FEATURES], b: &[f64; FEATURES]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Diagnoser for CusumDiagnoser {
    fn step(&mut self, s: &StateSample, prev_torque: &TorqueSample) -> FdiSample {
        let k = s.header.tick;
        let mut out = FdiSample {
            header: Header::new(k, self.instance),
            state_stamp_ns: s.header.stamp_ns,
            detection_tick: NO_TICK,
            method: METHOD_ID,
            ..Default::default()
        };
        let Some((r, x_f, tau_f)) = self.step_signals(s, prev_torque) else {
            return out;
        };
        let m = self.model;
        let armed = self
            .t_start
            .is_some_and(|t0| s.t + 1e-9 >= t0 + m.arm_after_s);
        for j in 0..2 {
            let e = r[j] - dot(&m.beta[j], &x_f);
            out.f_hat[j] = -e;
            if !armed {
                continue;
            }
            let jt = &mut self.joints[j];
            match jt.isolated {
                None => {
                    if jt.detect(j, e, tau_f[j], &m) {
                        let alpha = jt.alpha_mle();
                        jt.isolated = Some((alpha, 0.0));
                        self.isolated = j as u32 + 1;
                        self.alarm_tick.get_or_insert(k);
                    }
                }
                Some((alpha, g_clear)) => {
                    // log p(α = 0) / p(α = α̂): positive while the residual sits nearer zero.
                    let var = m.variance(j, tau_f[j]);
                    let llr = ((e + alpha * tau_f[j]).powi(2) - e * e) / (2.0 * var);
                    let g_clear = (g_clear + llr).max(0.0);
                    if g_clear > m.h_clear {
                        *jt = JointTests::default();
                    } else {
                        jt.isolated = Some((alpha, g_clear));
                    }
                }
            }
        }
        // The named joint cleared: name the other if it is still isolated, else clear the alarm.
        let isolated = |j: usize| self.joints[j].isolated.is_some();
        if self.isolated != 0 && !isolated(self.isolated as usize - 1) {
            let other = 2 - self.isolated as usize;
            self.isolated = if isolated(other) { other as u32 + 1 } else { 0 };
        }
        if self.isolated == 0 {
            self.alarm_tick = None;
        }
        for j in 0..2 {
            if let Some((alpha, _)) = self.joints[j].isolated {
                out.alpha_hat[j] = alpha;
            }
        }
        out.isolated_joint = self.isolated;
        if let Some(t) = self.alarm_tick {
            out.alarm = 1;
            out.detection_tick = t;
        }
        out.valid = 1;
        out
    }
}
