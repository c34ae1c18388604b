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
    pub fn step_signals(&mut self, s: &StateSample, prev_torque: &TorqueSample) -> Option<Signals> {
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
                    if jt.bank.step(&m, j, e, prev_torque.tau[j], tau_f[j]) {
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
                    iso.y += m.k_o * DT * (prev_torque.tau[j] - iso.y);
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
mod tests {
    use super::*;
    use ipc_types::{Header, NO_TICK};
    use nalgebra::Vector2;

    const Q: [f64; 2] = [0.4, -0.7];

    fn model() -> CusumModel {
        CusumModel {
            sigma: [[0.1, 0.0]; 2],
            h: [10.0; BANK],
            h_clear: 10.0,
            arm_after_s: 1.0,
            ..CusumModel::uncalibrated(20.0)
        }
    }

    fn state(k: u64) -> StateSample {
        StateSample {
            header: Header::new(k, 0),
            t: k as f64 * DT,
            q: Q,
            ..Default::default()
        }
    }

    /// The arm held at rest at `Q`: the applied torque is the gravity torque, and a joint that
    /// lost α of its torque is commanded G/(1 − α) to apply it: the signature the residual sees
    /// on a real arm, with no dynamics to simulate.
    fn holding(k: u64, alpha: [f64; 2]) -> TorqueSample {
        let g = ArmParams::default().gravity(&Vector2::new(Q[0], Q[1]));
        TorqueSample {
            header: Header::new(k, 0),
            tau: [g[0] / (1.0 - alpha[0]), g[1] / (1.0 - alpha[1])],
            ..Default::default()
        }
    }

    /// Runs ticks `from..to` with the losses `alpha`; returns the last output.
    fn run(d: &mut CusumDiagnoser, from: u64, to: u64, alpha: [f64; 2]) -> FdiSample {
        let mut out = FdiSample::default();
        for k in from..to {
            // The torque of tick k − 1 (the first tick has none: a gap, as in the process).
            let prev = holding(k.wrapping_sub(1), alpha);
            out = d.step(&state(k), &prev);
            assert_eq!(out.valid, u32::from(k > from || from > 0), "tick {k}");
        }
        out
    }

    #[test]
    fn features_are_the_documented_regressors() {
        let mut a = state(0);
        a.qd = [0.2, -0.1];
        let mut b = state(1);
        b.qd = [0.4, -0.3];
        let x = features(&a, &b, [1.5, -2.0]);
        assert_eq!(x[0], 1.0);
        assert!((x[1] - 0.3).abs() < 1e-15 && (x[2] + 0.2).abs() < 1e-15);
        let th = |v: f64, s: f64| 0.5 * ((v / s).tanh() + ((v + 0.2) / s).tanh());
        assert!((x[3] - th(0.2, 0.1)).abs() < 1e-15);
        assert!((x[6] - 0.5 * ((-0.1f64 / 0.4).tanh() + (-0.3f64 / 0.4).tanh())).abs() < 1e-15);
        assert!((x[7] - Q[0].cos()).abs() < 1e-15);
        assert!((x[8] - (Q[0] + Q[1]).cos()).abs() < 1e-15);
        let s2 = Q[1].sin();
        assert!((x[9] - s2 * 0.5 * (0.01 + 0.09)).abs() < 1e-15);
        assert_eq!([x[12], x[13]], [1.5, -2.0]);
        assert!((x[14] - Q[1].cos() * 1.5).abs() < 1e-15);
        assert!((x[15] + Q[1].cos() * 2.0).abs() < 1e-15);
        // Every state term by hand, each the mean over the two ticks (the friction terms of
        // both joints at both scales, the three Coriolis products).
        let mean = |f: &dyn Fn(&StateSample) -> f64| 0.5 * (f(&a) + f(&b));
        let want: [f64; 11] = [
            mean(&|s| s.qd[0]),
            mean(&|s| s.qd[1]),
            mean(&|s| (s.qd[0] / 0.1).tanh()),
            mean(&|s| (s.qd[1] / 0.1).tanh()),
            mean(&|s| (s.qd[0] / 0.4).tanh()),
            mean(&|s| (s.qd[1] / 0.4).tanh()),
            mean(&|s| s.q[0].cos()),
            mean(&|s| (s.q[0] + s.q[1]).cos()),
            mean(&|s| s.q[1].sin() * s.qd[1] * s.qd[1]),
            mean(&|s| s.q[1].sin() * s.qd[0] * s.qd[1]),
            mean(&|s| s.q[1].sin() * s.qd[0] * s.qd[0]),
        ];
        for (i, w) in want.iter().enumerate() {
            assert!(
                (x[1 + i] - w).abs() < 1e-15,
                "x[{}] = {} ≠ {w}",
                1 + i,
                x[1 + i]
            );
        }
        // The inertia terms use the mean of cos q₂ over the two ticks.
        let mut c = state(1);
        c.q[1] = Q[1] + 0.3;
        let y = features(&a, &c, [1.5, -2.0]);
        let c2 = 0.5 * (Q[1].cos() + (Q[1] + 0.3).cos());
        assert!((y[14] - c2 * 1.5).abs() < 1e-15 && (y[15] + c2 * 2.0).abs() < 1e-15);
    }

    #[test]
    fn the_llr_rises_only_for_a_loss_in_the_faults_direction() {
        let m = model();
        let mut g = [0.0; BANK];
        // No residual: every test's LLR is −α₁²τ²/2σ² < 0, so the statistics stay at zero.
        m.advance(0, &mut g, 0.0, 10.0, 10.0);
        assert_eq!(g, [0.0; BANK]);
        // The residual a loss of 0.2 leaves: e = −0.2·τ. The α₁ = 0.2 test gains
        // α₁²τ²/(2σ²) = 0.04·100/0.02 = 200 per tick.
        m.advance(0, &mut g, -2.0, 10.0, 10.0);
        assert!((g[2] - 200.0).abs() < 1e-9, "{g:?}");
        // The α₁ = 0.4 test breaks even on a loss of half its design value, the smaller ones
        // gain.
        assert!(g[..3].iter().all(|&v| v > 0.0) && g[3] == 0.0, "{g:?}");
        // The opposite sign (more torque than commanded) is no loss of effectiveness.
        let mut g = [0.0; BANK];
        m.advance(0, &mut g, 2.0, 10.0, 10.0);
        assert_eq!(g, [0.0; BANK]);
        // σ grows with the torque: σ₁ = 0.1 of τ = 10 gives σ² = 0.01 + 1.
        let m2 = CusumModel {
            sigma: [[0.1, 0.1]; 2],
            ..m
        };
        assert!((m2.variance(1, 10.0) - 1.01).abs() < 1e-12);
    }

    #[test]
    fn a_loss_is_detected_isolated_estimated_cleared_and_the_other_joint_then_isolated() {
        let mut d = CusumDiagnoser::new(model(), 7);
        // Healthy for 3 s: no alarm (the observer settles from zero in the first second).
        let out = run(&mut d, 0, 300, [0.0; 2]);
        assert_eq!((out.alarm, out.isolated_joint), (0, 0));
        assert_eq!(out.header.instance, 7);
        assert_eq!(out.method, METHOD_ID);
        // Joint 1 loses 30 % at tick 300: alarm and isolation within 0.1 s.
        let mut d2 = d.clone();
        let out = run(&mut d2, 300, 310, [0.3, 0.0]);
        assert_eq!((out.alarm, out.isolated_joint), (1, 1), "{out:?}");
        assert!(out.detection_tick >= 300 && out.detection_tick < 310);
        let out = run(&mut d, 300, 400, [0.3, 0.0]);
        assert_eq!(out.isolated_joint, 1);
        assert!(
            (out.alpha_hat[0] - 0.3).abs() < 0.1,
            "α̂ {:?}",
            out.alpha_hat
        );
        assert_eq!(out.alpha_hat[1], 0.0);
        // The fault clears: the clearing test names no joint within a second, and re-arms.
        let out = run(&mut d, 400, 500, [0.0; 2]);
        assert_eq!((out.alarm, out.isolated_joint), (0, 0), "{out:?}");
        assert_eq!(out.detection_tick, NO_TICK);
        // A fault on joint 2 now is isolated to joint 2.
        let out = run(&mut d, 500, 520, [0.0, 0.4]);
        assert_eq!((out.alarm, out.isolated_joint), (1, 2), "{out:?}");
        // And a second fault on joint 1 while joint 2 is isolated names joint 1, both α̂ kept.
        let out = run(&mut d, 520, 560, [0.3, 0.4]);
        assert_eq!(out.isolated_joint, 1, "{out:?}");
        assert!(out.alpha_hat[0] > 0.1 && out.alpha_hat[1] > 0.1, "{out:?}");
    }

    #[test]
    fn nothing_alarms_before_arming_or_on_an_uncalibrated_model() {
        let mut d = CusumDiagnoser::new(model(), 0);
        let out = run(&mut d, 0, 99, [0.5, 0.0]);
        assert_eq!(out.alarm, 0, "armed before arm_after_s");
        let mut d = CusumDiagnoser::new(CusumModel::uncalibrated(20.0), 0);
        let out = run(&mut d, 0, 400, [0.5, 0.5]);
        assert_eq!(out.alarm, 0);
        assert!(
            out.f_hat[0] > 0.0,
            "the residual still shows the lost torque"
        );
    }

    #[test]
    fn validation_names_the_bad_value() {
        let ok = model();
        ok.validate().unwrap();
        CusumModel::uncalibrated(20.0).validate().unwrap();
        let cases: [(CusumModel, &str); 6] = [
            (CusumModel { k_o: 0.0, ..ok }, "gain"),
            (CusumModel { k_o: 150.0, ..ok }, "gain"),
            (
                CusumModel {
                    sigma: [[0.0, 0.0], [0.1, 0.0]],
                    ..ok
                },
                "σ",
            ),
            (
                CusumModel {
                    h: [1.0, f64::NAN, 1.0, 1.0],
                    ..ok
                },
                "thresholds",
            ),
            (
                CusumModel {
                    bank: [0.05, 0.1, 1.0, 0.4],
                    ..ok
                },
                "bank",
            ),
            (
                CusumModel {
                    beta: [[f64::INFINITY; FEATURES], [0.0; FEATURES]],
                    ..ok
                },
                "coefficient",
            ),
        ];
        for (m, word) in cases {
            let e = m.validate().unwrap_err();
            assert!(e.contains(word), "{e}");
        }
        // Each rule's other edge: σ₁ negative or NaN (σ₁ = 0 is the torque-free noise model),
        // a bank value of 0, a threshold of 0 or below, h_clear, arm_after_s.
        let more: [(CusumModel, &str); 9] = [
            (
                CusumModel {
                    sigma: [[0.1, -0.1], [0.1, 0.0]],
                    ..ok
                },
                "σ",
            ),
            (
                CusumModel {
                    sigma: [[0.1, 0.0], [0.1, f64::NAN]],
                    ..ok
                },
                "σ",
            ),
            (
                CusumModel {
                    bank: [0.0, 0.1, 0.2, 0.4],
                    ..ok
                },
                "bank",
            ),
            (
                CusumModel {
                    h: [1.0, 0.0, 1.0, 1.0],
                    ..ok
                },
                "thresholds",
            ),
            (
                CusumModel {
                    h: [1.0, 1.0, 1.0, -2.0],
                    ..ok
                },
                "thresholds",
            ),
            (CusumModel { h_clear: 0.0, ..ok }, "h_clear"),
            (
                CusumModel {
                    h_clear: f64::INFINITY,
                    ..ok
                },
                "h_clear",
            ),
            (
                CusumModel {
                    arm_after_s: -0.1,
                    ..ok
                },
                "arm_after_s",
            ),
            (
                CusumModel {
                    arm_after_s: f64::NAN,
                    ..ok
                },
                "arm_after_s",
            ),
        ];
        for (m, word) in more {
            let e = m.validate().unwrap_err();
            assert!(e.contains(word), "{e}");
        }
        // And the edges that are valid: σ₁ = 0, arm_after_s = 0, a gain just below 1/Δt.
        for m in [
            CusumModel {
                sigma: [[0.1, 0.0]; 2],
                arm_after_s: 0.0,
                ..ok
            },
            CusumModel { k_o: 99.0, ..ok },
        ] {
            m.validate().unwrap();
        }
    }

    #[test]
    fn a_joint_bank_lags_the_torque_from_its_change_point_and_estimates_alpha() {
        let m = model();
        let a = m.k_o * DT; // 0.2
        let mut b = JointBank::default();
        // No residual: every statistic stays at zero, and the lagged torque restarts from zero
        // (no change point yet).
        assert!(!b.step(&m, 0, 0.0, 10.0, 10.0));
        assert_eq!((b.g, b.y, b.num, b.den), ([0.0; BANK], 0.0, 0.0, 0.0));
        // The exact signature of a loss of 0.3 from here on: e = −0.3·y, y the commanded 10 N·m
        // through the lag, y_k = y_(k−1) + a·(τ − y_(k−1)).
        let (mut y, mut g) = (0.0, [0.0; BANK]);
        for k in 0..3 {
            y += a * (10.0 - y);
            let e = -0.3 * y;
            for (gi, ai) in g.iter_mut().zip(m.bank) {
                *gi += (0.3 * ai * y * y - 0.5 * ai * ai * y * y) / 0.01;
            }
            let crossed = b.step(&m, 0, e, 10.0, 10.0);
            assert!((b.y - y).abs() < 1e-12, "tick {k}: y {} ≠ {y}", b.y);
            for i in 0..BANK {
                assert!(
                    (b.g[i] - g[i]).abs() < 1e-9 * g[i].max(1.0),
                    "tick {k}: {:?} ≠ {g:?}",
                    b.g
                );
            }
            // The α₁ = 0.2 test gains 16 on the first tick, over h = 10.
            assert!(crossed, "tick {k}: {:?}", b.g);
            assert!(
                (b.alpha_mle() - 0.3).abs() < 1e-12,
                "tick {k}: α̂ {}",
                b.alpha_mle()
            );
        }
        // 2, 3.6, 4.88: the lag by hand.
        assert!((b.y - 4.88).abs() < 1e-12);
    }

    #[test]
    fn the_signals_are_the_residual_with_the_regressors_and_torque_through_the_lag() {
        let m = CusumModel {
            beta: [
                std::array::from_fn(|i| 0.1 * i as f64),
                std::array::from_fn(|i| -0.05 * i as f64),
            ],
            ..model()
        };
        let a = m.k_o * DT;
        // The reference velocity ramps by (0.01, −0.02) rad/s a tick: q̈_d = (1, −2) rad/s².
        let torque = |k: u64, i: f64| TorqueSample {
            header: Header::new(k, 0),
            tau: [3.0 + i, -1.0 - i],
            qd_ref: [0.01 * i, -0.02 * i],
            ..Default::default()
        };
        let mut d = CusumDiagnoser::new(m, 0);
        let mut twin = d.clone();
        assert!(d.step_signals(&state(0), &torque(u64::MAX, 0.0)).is_none());
        twin.step(&state(0), &torque(u64::MAX, 0.0));
        let (mut x_f, mut tau_f) = ([0.0; FEATURES], [0.0; 2]);
        for k in 1..5u64 {
            let i = (k - 1) as f64;
            let prev = torque(k - 1, i);
            // No earlier reference at tick 1: no acceleration yet; then the ramp's.
            let qdd = if k == 1 { [0.0, 0.0] } else { [1.0, -2.0] };
            let x = features(&state(k - 1), &state(k), qdd);
            for (f, v) in x_f.iter_mut().zip(x) {
                *f += a * (v - *f);
            }
            for j in 0..2 {
                tau_f[j] += a * (prev.tau[j] - tau_f[j]);
            }
            let (r, xf, tf) = d.step_signals(&state(k), &prev).expect("signals");
            for (got, want) in xf.iter().zip(&x_f).chain(tf.iter().zip(&tau_f)) {
                assert!((got - want).abs() < 1e-9, "tick {k}: {xf:?} / {tf:?}");
            }
            // The corrected residual subtracts the healthy model β·x_f, and the output's f̂ is
            // minus it.
            let out = twin.step(&state(k), &prev);
            for j in 0..2 {
                let bx: f64 = m.beta[j].iter().zip(&x_f).map(|(b, x)| b * x).sum();
                let e = CusumDiagnoser::corrected(&m, j, r, &xf);
                assert!((e - (r[j] - bx)).abs() < 1e-9, "tick {k} joint {j}");
                assert!(bx.abs() > 1e-3, "the model term is not negligible");
                assert!((out.f_hat[j] + e).abs() < 1e-9, "tick {k}: {out:?}");
            }
        }
    }

    #[test]
    fn alpha_is_the_least_squares_ratio_within_what_the_rule_acts_on() {
        assert!((ls_alpha(3.0, 10.0) - 0.3).abs() < 1e-15);
        assert_eq!(ls_alpha(20.0, 10.0), 0.95);
        assert_eq!(ls_alpha(-1.0, 10.0), 0.0);
        // No excitation yet: no estimate.
        assert_eq!(ls_alpha(1e-10, 1e-9), 0.0);
        assert!((ls_alpha(1e-9, 2e-9) - 0.5).abs() < 1e-12);
    }
}
