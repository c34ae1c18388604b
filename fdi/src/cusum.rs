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
use ipc_types::{FdiSample, StateSample, TorqueSample, DT};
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
    /// Tests start this long after the first tick (s).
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
    /// "α = α₁" against "α = 0" for the corrected residual `e`, the fault's signature being
    /// −α·`y` and the residual's variance that at lagged torque `tf`.
    #[inline]
    pub fn advance(&self, j: usize, g: &mut [f64; BANK], e: f64, y: f64, tf: f64) {
        let var = self.variance(j, tf);
        for (g, a) in g.iter_mut().zip(self.bank) {
            let llr = (-e * a * y - 0.5 * a * a * y * y) / var;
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
            // As M-ANFIS: a run that starts off its reference (the paper's q(0) = (0.1, 0))
            // saturates the drive and tracks far from q̈_d for its first seconds, when neither
            // "command applied" nor the inertia regressors hold; armed at 1 s, the paper's
            // scenario on the realistic plant raised an alarm at 1.02 s.
            arm_after_s: 3.0,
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
        if !self
            .sigma
            .iter()
            .all(|s| pos(s[0]) && s[1].is_finite() && s[1] >= 0.0)
        {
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

/// One joint's bank of CUSUM tests, with the change point they imply.
///
/// The signature of a loss α that began at tick T is not −α·τ_f but −α·y, y being the torque
/// since T through the observer's lag (zero before T): right after an abrupt fault the residual
/// has only begun to move. Each statistic's last zero is its change-point estimate, so y is
/// restarted whenever every statistic is back at zero. That keeps the first ticks after a fault
/// from being judged against a residual they cannot show yet, and makes α̂ (the least-squares
/// α of the residual on y since then) unbiased from the first tick.
#[derive(Debug, Clone, Copy, Default)]
pub struct JointBank {
    pub g: [f64; BANK],
    y: f64,
    num: f64,
    den: f64,
}

impl JointBank {
    /// One tick on joint `j`'s corrected residual `e`, `tau` being the torque commanded at the
    /// tick before and `tf` the lagged torque; returns whether a test crossed its threshold.
    pub fn step(&mut self, m: &CusumModel, j: usize, e: f64, tau: f64, tf: f64) -> bool {
        let a = m.k_o * DT;
        self.y += a * (tau - self.y);
        m.advance(j, &mut self.g, e, self.y, tf);
        if self.g.iter().all(|&g| g == 0.0) {
            self.y = 0.0;
            self.num = 0.0;
            self.den = 0.0;
            return false;
        }
        self.num += -e * self.y;
        self.den += self.y * self.y;
        self.g.iter().zip(m.h).any(|(g, h)| *g > h)
    }

    pub fn alpha_mle(&self) -> f64 {
        ls_alpha(self.num, self.den)
    }
}

/// The least-squares α of Σ(−e·y) over Σ y², within what the FTC rule can act on.
fn ls_alpha(num: f64, den: f64) -> f64 {
    if den > 1e-9 {
        (num / den).clamp(0.0, 0.95)
    } else {
        0.0
    }
}

/// Time constant of α̂'s forgetting once a joint is isolated (s): an incipient fault keeps
/// growing after its detection, and the FTC rule may read α̂ again.
pub const ALPHA_TAU_S: f64 = 1.0;

/// One joint's state: its bank, or (isolated) the α̂ estimate and the clearing statistic.
#[derive(Debug, Clone, Copy, Default)]
struct JointTests {
    bank: JointBank,
    /// Isolated: α̂'s forgetting sums Σ(−e·y), Σ y² and the clearing statistic.
    isolated: Option<Isolated>,
    /// After a clear: what is left of the cleared fault's residual, decaying through the
    /// observer's lag. A fresh bank judges the residual without it: otherwise the tail of the
    /// fault that just ended reads as a new, smaller one.
    remnant: f64,
}

#[derive(Debug, Clone, Copy)]
struct Isolated {
    /// The bank's lagged torque since the change point, carried on.
    y: f64,
    num: f64,
    den: f64,
    g_clear: f64,
}

impl Isolated {
    fn alpha(&self) -> f64 {
        ls_alpha(self.num, self.den)
    }
}

/// Raw momentum residual, lagged regressors, lagged torque.
pub type Signals = ([f64; 2], [f64; FEATURES], [f64; 2]);

#[derive(Debug, Clone)]
pub struct CusumDiagnoser {
    pub model: CusumModel,
    instance: u32,
    momentum: MomentumResidual,
    prev: Option<StateSample>,
    /// The reference velocity of the torque sample before the last (for q̈_d).
    prev_qd_ref: Option<[f64; 2]>,
    /// The reference acceleration of the last tick: what a lost torque sample's reference is
    /// extrapolated with.
    qdd_ref: [f64; 2],
    /// The torque commanded over the last interval ([`crate::diagnoser::interval_torque`]).
    tau: [f64; 2],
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
            qdd_ref: [0.0; 2],
            tau: [0.0; 2],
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
    pub fn step_signals(&mut self, s: &StateSample, prev_torque: &TorqueSample) -> Option<Signals> {
        let k = s.header.tick;
        let (tau, arrived) = crate::diagnoser::interval_torque(s, prev_torque);
        // A lost torque sample's reference velocity is extrapolated with the last reference
        // acceleration, so that q̈_d neither drops to zero for a tick nor doubles the next.
        let qd_ref = match (arrived, self.prev_qd_ref) {
            (true, _) => Some(prev_torque.qd_ref),
            (false, Some(b)) => Some([b[0] + self.qdd_ref[0] * DT, b[1] + self.qdd_ref[1] * DT]),
            (false, None) => None,
        };
        let qd_ref_before = std::mem::replace(&mut self.prev_qd_ref, qd_ref);
        let prev = match (self.prev.replace(*s), qd_ref) {
            (Some(p), Some(qd_ref)) if p.header.tick.wrapping_add(1) == k => (p, qd_ref),
            _ => {
                // First tick, or a state missed: the observer and its lagged regressors start
                // over.
                self.momentum.restart(s);
                self.x_f = [0.0; FEATURES];
                self.tau_f = [0.0; 2];
                self.qdd_ref = [0.0; 2];
                self.t_start = Some(s.t);
                self.joints = [JointTests::default(); 2];
                return None;
            }
        };
        let (prev, qd_ref) = prev;
        // The first tick after a restart has no earlier reference: no acceleration yet.
        let qdd_ref = qd_ref_before.map_or([0.0; 2], |b| {
            [(qd_ref[0] - b[0]) / DT, (qd_ref[1] - b[1]) / DT]
        });
        self.qdd_ref = qdd_ref;
        self.tau = tau;
        let r = self.momentum.update(&prev, s, tau);
        let x = features(&prev, s, qdd_ref);
        let a = self.model.k_o * DT;
        for (f, v) in self.x_f.iter_mut().zip(x) {
            *f += a * (v - *f);
        }
        for (f, t) in self.tau_f.iter_mut().zip(tau) {
            *f += a * (t - *f);
        }
        Some(([r[0], r[1]], self.x_f, self.tau_f))
    }

    /// The corrected residual of joint `j` from its raw residual and the lagged regressors.
    pub fn corrected(m: &CusumModel, j: usize, r: [f64; 2], x_f: &[f64; FEATURES]) -> f64 {
        r[j] - dot(&m.beta[j], x_f)
    }
}

fn dot(a: &[f64; FEATURES], b: &[f64; FEATURES]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Diagnoser for CusumDiagnoser {
    fn step(&mut self, s: &StateSample, prev_torque: &TorqueSample) -> FdiSample {
        let k = s.header.tick;
        let mut out = crate::diagnoser::blank_output(s, self.instance, METHOD_ID);
        let Some((r, x_f, tau_f)) = self.step_signals(s, prev_torque) else {
            return out;
        };
        let m = self.model;
        let armed = self
            .t_start
            .is_some_and(|t0| s.t + 1e-9 >= t0 + m.arm_after_s);
        let forget = (-DT / ALPHA_TAU_S).exp();
        #[allow(clippy::needless_range_loop)] // j indexes five per-joint arrays in step
        for j in 0..2 {
            let e = Self::corrected(&m, j, r, &x_f);
            out.f_hat[j] = -e;
            if !armed {
                continue;
            }
            let jt = &mut self.joints[j];
            match jt.isolated.as_mut() {
                None => {
                    jt.remnant *= 1.0 - m.k_o * DT;
                    let e = e - jt.remnant;
                    if jt.bank.step(&m, j, e, self.tau[j], tau_f[j]) {
                        // α̂ starts from the change-point estimate, weighted as one time
                        // constant of data so that it neither ignores nor freezes it.
                        let alpha = jt.bank.alpha_mle();
                        let w = 1.0 / (1.0 - forget);
                        let y = jt.bank.y;
                        jt.isolated = Some(Isolated {
                            y,
                            num: alpha * y * y * w,
                            den: y * y * w,
                            g_clear: 0.0,
                        });
                        self.isolated = j as u32 + 1;
                        self.alarm_tick.get_or_insert(k);
                    }
                }
                Some(iso) => {
                    iso.y += m.k_o * DT * (self.tau[j] - iso.y);
                    let (alpha, y) = (iso.alpha(), iso.y);
                    // log p(α = 0) / p(α = α̂): positive while the residual sits nearer zero.
                    let var = m.variance(j, tau_f[j]);
                    let llr = ((e + alpha * y).powi(2) - e * e) / (2.0 * var);
                    iso.g_clear = (iso.g_clear + llr).max(0.0);
                    iso.num = forget * iso.num - e * y;
                    iso.den = forget * iso.den + y * y;
                    if iso.g_clear > m.h_clear {
                        *jt = JointTests {
                            remnant: e,
                            ..Default::default()
                        };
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
            if let Some(iso) = &self.joints[j].isolated {
                out.alpha_hat[j] = iso.alpha();
            }
        }
        out.isolated_joint = self.isolated;
        if let Some(t) = self.alarm_tick {
            out.alarm = 1;
            out.detection_tick = t;
        }
        // A model the file accepted can still overflow on an input far outside its data
        // (coefficients are only checked finite): such an output is marked invalid, never
        // published as a finite-looking number.
        let finite = out
            .f_hat
            .iter()
            .chain(&out.alpha_hat)
            .all(|v| v.is_finite());
        out.valid = u32::from(finite);
        out
    }
}

#[cfg(test)]
#[path = "cusum_tests.rs"]
mod tests;
