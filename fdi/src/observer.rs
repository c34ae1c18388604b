//! A model-based fdi on the nominal dynamics, for comparison with M-ANFIS and for swapping.
//!
//! - Residuals (eqs. 1–2) from a one-step prediction of the nominal model: state k − 1 integrated
//!   over one tick (RK4, 1 kHz) with the torque commanded at k − 1.
//! - The generalized-momentum observer (De Luca's, the robotics standard): with p = M(q)q̇,
//!   ṗ = τ + Ṁq̇ − V − G, the residual r = K_O(p − p(0) − ∫(τ_cmd + Ṁq̇ − V − G + r)dt) follows
//!   τ_applied − τ_cmd through a first-order lag 1/K_O, so f̂ = −r is the torque lost per joint.
//! - Alarm: any state residual or momentum residual outside its calibrated band.
//! - Isolation: the joint whose momentum residual is furthest outside its band over a short window
//!   after the alarm; α̂ = least-squares ratio of f̂ to the commanded torque, with forgetting.

use crate::detect::{crosses, Calibrator, Detector, Residuals, Thresholds, ARM_AFTER_S};
use crate::momentum::MomentumResidual;
use crate::Diagnoser;
use arm::ArmParams;
use ipc_types::{FdiSample, StateSample, TorqueSample, DT, NO_TICK};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

pub const METHOD_ID: u32 = 2;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObserverModel {
    /// Observer gain K_O (1/s).
    pub k_o: f64,
    /// Bands of the state residuals.
    pub residuals: Thresholds,
    /// Bands of the momentum residual per joint (N·m).
    pub momentum: [(f64, f64); 2],
    /// Window after the alarm over which isolation is decided (s).
    pub isolation_window_s: f64,
    /// Time constant of the α̂ estimate's forgetting (s).
    pub alpha_tau_s: f64,
    /// The alarm clears after the isolated joint's residual stayed inside its band this long (s).
    pub clear_after_s: f64,
}

impl ObserverModel {
    /// Uncalibrated: infinite bands (never alarms). Used to collect calibration data.
    pub fn uncalibrated() -> Self {
        let inf = (f64::NEG_INFINITY, f64::INFINITY);
        Self {
            k_o: 20.0,
            residuals: Thresholds {
                r_q: [inf; 2],
                r_qd: [inf; 2],
                r_q_dot: [inf; 2],
            },
            momentum: [inf; 2],
            isolation_window_s: 0.3,
            alpha_tau_s: 1.0,
            clear_after_s: 3.0,
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        let ok = |b: &(f64, f64)| !b.0.is_nan() && !b.1.is_nan() && b.0 < b.1;
        let bands = self
            .residuals
            .r_q
            .iter()
            .chain(&self.residuals.r_qd)
            .chain(&self.residuals.r_q_dot)
            .chain(&self.momentum);
        if !(self.k_o.is_finite() && self.k_o > 0.0) {
            return Err(format!("observer gain {} is not positive", self.k_o));
        }
        if !bands.clone().all(ok) {
            return Err("observer thresholds are not ordered low < high".into());
        }
        Ok(())
    }
}

/// Collects the extremes of the observer's signals over healthy runs.
#[derive(Debug, Clone, Copy, Default)]
pub struct ObserverCalibration {
    residuals: Calibrator,
    momentum: [(f64, f64); 2],
    seen: bool,
}

impl ObserverCalibration {
    pub fn add(&mut self, out: &FdiSample) {
        if !self.seen {
            self.momentum = [(f64::INFINITY, f64::NEG_INFINITY); 2];
            self.seen = true;
        }
        self.residuals.add(&Residuals {
            r_q: out.r_q,
            r_qd: out.r_qd,
            r_q_dot: out.r_q_dot,
        });
        for j in 0..2 {
            let r = -out.f_hat[j];
            self.momentum[j].0 = self.momentum[j].0.min(r);
            self.momentum[j].1 = self.momentum[j].1.max(r);
        }
    }

    pub fn model(&self, margin: f64) -> ObserverModel {
        let mut m = ObserverModel::uncalibrated();
        m.residuals = self.residuals.thresholds(margin);
        m.momentum = std::array::from_fn(|j| {
            let (lo, hi) = self.momentum[j];
            let w = (hi - lo).max(1e-9);
            (lo - margin * w / 2.0, hi + margin * w / 2.0)
        });
        m
    }
}

#[derive(Debug, Clone)]
pub struct Observer {
    pub model: ObserverModel,
    instance: u32,
    prev: Option<StateSample>,
    momentum: MomentumResidual,
    r: Vector2<f64>,
    detector: Detector,
    iso_score: [f64; 2],
    iso_until: Option<f64>,
    isolated: u32,
    alpha_num: [f64; 2],
    alpha_den: [f64; 2],
    quiet_since: Option<f64>,
}

impl Observer {
    pub fn new(model: ObserverModel, instance: u32) -> Self {
        Self {
            model,
            instance,
            prev: None,
            momentum: MomentumResidual::new(model.k_o, ArmParams::default()),
            r: Vector2::zeros(),
            detector: Detector::default(),
            iso_score: [0.0; 2],
            iso_until: None,
            isolated: 0,
            alpha_num: [0.0; 2],
            alpha_den: [0.0; 2],
            quiet_since: None,
        }
    }

    /// One tick of the nominal model from `s` under `tau` (RK4 at 1 kHz).
    fn predict(&self, s: &StateSample, tau: [f64; 2]) -> ([f64; 2], [f64; 2]) {
        let tau = Vector2::new(tau[0], tau[1]);
        let mut q = Vector2::new(s.q[0], s.q[1]);
        let mut qd = Vector2::new(s.qd[0], s.qd[1]);
        let n = 10;
        let h = DT / n as f64;
        let f = |_: f64, q: &Vector2<f64>, qd: &Vector2<f64>| {
            self.momentum.arm().forward(q, qd, &tau, &[1.0; 3])
        };
        for _ in 0..n {
            (q, qd) = arm::rk4::step(0.0, h, q, qd, f);
        }
        ([q[0], q[1]], [qd[0], qd[1]])
    }
}

impl Diagnoser for Observer {
    // Over 80 lines on purpose: one tick in stage order (momentum residual, state residuals,
    // detection, isolation window, α̂, clearing), each stage reading the one before; split up,
    // the order that the lockstep equivalence depends on would be spread over five functions.
    fn step(&mut self, s: &StateSample, prev_torque: &TorqueSample) -> FdiSample {
        let k = s.header.tick;
        let mut out = crate::diagnoser::blank_output(s, self.instance, METHOD_ID);
        let prev = match self.prev.replace(*s) {
            Some(prev) if prev.header.tick + 1 == k && prev_torque.header.tick + 1 == k => prev,
            _ => {
                // First tick, or a gap: restart the observer from here.
                self.momentum.restart(s);
                self.r = Vector2::zeros();
                return out;
            }
        };
        let tau = Vector2::from(prev_torque.tau);
        self.r = self.momentum.update(&prev, s, prev_torque.tau);

        let (q_hat, qd_hat) = self.predict(&prev, prev_torque.tau);
        let res = self.detector.residuals(s.q, s.qd, q_hat, qd_hat);
        out.r_q = res.r_q;
        out.r_qd = res.r_qd;
        out.r_q_dot = res.r_q_dot;
        out.f_hat = [-self.r[0], -self.r[1]];
        out.valid = 1;

        let m = &self.model;
        let outside = |j: usize| {
            let (lo, hi) = m.momentum[j];
            let r = self.r[j];
            if r > hi {
                (r - hi) / (hi - lo)
            } else if r < lo {
                (lo - r) / (hi - lo)
            } else {
                0.0
            }
        };
        let momentum_alarm = outside(0) > 0.0 || outside(1) > 0.0;
        if self.detector.alarm_tick.is_none()
            && s.t + 1e-9 >= ARM_AFTER_S
            && (momentum_alarm || crosses(&res, &m.residuals))
        {
            self.detector.alarm_tick = Some(k);
            self.iso_until = Some(s.t + m.isolation_window_s);
            self.iso_score = [0.0; 2];
        }
        let Some(alarm_tick) = self.detector.alarm_tick else {
            return out;
        };
        out.alarm = 1;
        out.detection_tick = alarm_tick;
        if self.isolated == 0 {
            for j in 0..2 {
                self.iso_score[j] += outside(j);
            }
            if self.iso_until.is_some_and(|u| s.t + 1e-9 >= u) {
                let best = if self.iso_score[0] >= self.iso_score[1] {
                    0
                } else {
                    1
                };
                if self.iso_score[best] > 0.0 {
                    self.isolated = best as u32 + 1;
                    self.alpha_num = [0.0; 2];
                    self.alpha_den = [0.0; 2];
                } else {
                    // A state-residual alarm the momentum never confirmed: keep looking.
                    self.iso_until = Some(s.t + m.isolation_window_s);
                }
            }
        }
        // α̂ by recursive least squares of f̂ = α·τ with exponential forgetting.
        let lambda = (-DT / m.alpha_tau_s).exp();
        for j in 0..2 {
            self.alpha_num[j] = lambda * self.alpha_num[j] + out.f_hat[j] * tau[j];
            self.alpha_den[j] = lambda * self.alpha_den[j] + tau[j] * tau[j];
        }
        if self.isolated != 0 {
            let j = self.isolated as usize - 1;
            let a = if self.alpha_den[j] > 1e-9 {
                self.alpha_num[j] / self.alpha_den[j]
            } else {
                0.0
            };
            out.isolated_joint = self.isolated;
            out.alpha_hat[j] = a.clamp(0.0, 0.95);
            // A cleared fault: the isolated joint's residual back inside its band for a while.
            if outside(j) == 0.0 {
                let since = *self.quiet_since.get_or_insert(s.t);
                if s.t - since >= m.clear_after_s {
                    self.detector = Detector::default();
                    self.detector.residuals(s.q, s.qd, q_hat, qd_hat);
                    self.isolated = 0;
                    self.quiet_since = None;
                    out.alarm = 0;
                    out.isolated_joint = 0;
                    out.alpha_hat = [0.0; 2];
                    out.detection_tick = NO_TICK;
                }
            } else {
                self.quiet_since = None;
            }
        }
        out
    }
}
