//! The paper's M-ANFIS fdi (Section II, Section IV): four ANFIS state estimators, residuals and
//! the derivative of the position residual against calibrated bands (eqs. 1–2), then two
//! fault-function ANFIS that start 3.2 s after the alarm, with the 0.8 s continuity filter,
//! giving the isolated joint, f̂ and α̂.
//!
//! Signals at tick k (what [`Diagnoser::step`] receives): τ(t) is the torque commanded over
//! [t_{k−1}, t_k] (the torque sample of tick k − 1), q(t), q̇(t) the state of tick k and
//! q(t − 1), q̇(t − 1) the state of tick k − 1.
//!
//! - Estimators: each ANFIS has the paper's six inputs τ1(t), τ2(t), q1(t−1), q2(t−1),
//!   q̇1(t−1), q̇2(t−1) and predicts the residual over a physics-free base, q(t−1) + dt·q̇(t−1)
//!   (Euler) for positions and q̇(t−1) for velocities. The paper's literal target, q(t) and
//!   q̇(t) themselves ([`EstimatorTarget::Raw`]), serves the like-for-like reproduction; fitted
//!   so, the estimators are as far below Euler's error as the residual ones (docs/FDI.md).
//! - Fault-function approximators ([`Variant`]): f_j = α_j·τ_j, the torque the fault takes away
//!   from joint j (0 on a healthy joint).
//!   * `Paper` (`manfis-paper`): the paper's inputs, instantaneous τ(t), q(t), q̇(t).
//!   * `Best` (`manfis`): τ(t), q(t) and the measured acceleration (q̇(t) − q̇(t−1))/dt in
//!     place of q̇(t) (see [`approximator_inputs`]), and a domain guard: an output whose inputs
//!     lie well outside the approximator's training range (a runaway arm) is not trusted.
//! - Detection: any residual outside its band from [`ManfisModel::arm_after_s`] on latches the
//!   alarm (the paper latches; there is no clearing). Bands, on-thresholds and the domain are
//!   calibrated by [`crate::training`].
//! - Isolation: the first joint whose filtered output turns on (both at once: the one further
//!   above its threshold), latched. α̂ = Σf̂τ/Στ² of that joint, with exponential forgetting.
//! - Both variants share the estimators and the detection; the method id is 1 for both.

use crate::anfis::Anfis;
use crate::detect::{Continuity, Detector, Residuals, Thresholds};
use crate::Diagnoser;
use ipc_types::{FdiSample, StateSample, TorqueSample, DT};
use serde::{Deserialize, Serialize};

/// `FdiSample.method` of both M-ANFIS variants.
pub const METHOD_ID: u32 = 1;
/// Inputs of every ANFIS of the scheme (the paper's six).
pub const N_INPUTS: usize = 6;
/// The paper's delay from the alarm to the approximators' activation (s).
pub const ACTIVATION_DELAY_S: f64 = 3.2;
/// The paper's continuity filter: shorter "on" stretches are ignored (s).
pub const CONTINUITY_S: f64 = 0.8;

/// Which fault-function approximators a diagnoser runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Variant {
    /// The paper's approximators (inputs τ, q, q̇ at t): method name `manfis-paper`.
    Paper,
    /// Residual-input approximators: method name `manfis` (the default).
    Best,
}

impl Variant {
    pub const ALL: [Variant; 2] = [Variant::Best, Variant::Paper];

    pub fn name(self) -> &'static str {
        match self {
            Variant::Paper => "manfis-paper",
            Variant::Best => "manfis",
        }
    }

    pub fn parse(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|v| v.name() == s)
            .ok_or_else(|| format!("unknown M-ANFIS variant '{s}' (manfis, manfis-paper)"))
    }

    /// Position in [`ManfisModel::approximators`].
    pub fn index(self) -> usize {
        match self {
            Variant::Best => 0,
            Variant::Paper => 1,
        }
    }
}

/// What the state estimators and approximators see at one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickSignals {
    /// τ(t): torque commanded over the last interval.
    pub tau: [f64; 2],
    pub q_prev: [f64; 2],
    pub qd_prev: [f64; 2],
    pub q: [f64; 2],
    pub qd: [f64; 2],
}

impl TickSignals {
    /// The estimators' inputs: τ1(t), τ2(t), q1(t−1), q2(t−1), q̇1(t−1), q̇2(t−1).
    pub fn estimator_inputs(&self) -> [f64; N_INPUTS] {
        [
            self.tau[0],
            self.tau[1],
            self.q_prev[0],
            self.q_prev[1],
            self.qd_prev[0],
            self.qd_prev[1],
        ]
    }
}

/// What the four state estimators are fitted to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum EstimatorTarget {
    /// The residual over a physics-free base (ours, the shipped models): q(t) − q(t−1) −
    /// dt·q̇(t−1) and q̇(t) − q̇(t−1).
    #[default]
    Residual,
    /// q(t) and q̇(t) themselves, as the paper's text has its estimators output them.
    Raw,
}

impl EstimatorTarget {
    pub const ALL: [EstimatorTarget; 2] = [EstimatorTarget::Residual, EstimatorTarget::Raw];

    pub fn name(self) -> &'static str {
        match self {
            EstimatorTarget::Residual => "residual",
            EstimatorTarget::Raw => "raw",
        }
    }

    pub fn parse(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|t| t.name() == s)
            .ok_or_else(|| format!("unknown estimator target '{s}' (raw, residual)"))
    }

    /// The four estimators' outputs for this target, in the order of [`ManfisModel::estimators`].
    pub fn outputs(self) -> [EstimatorOutput; 4] {
        match self {
            EstimatorTarget::Residual => EstimatorOutput::ALL,
            EstimatorTarget::Raw => EstimatorOutput::ALL.map(EstimatorOutput::raw),
        }
    }
}

/// The quantity an estimator predicts. The raw variants come last so that a model of the
/// residual ones encodes as it did before they existed (the committed model files).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EstimatorOutput {
    /// q_j(t) for joint index 0 or 1, as a residual over q_j(t−1) + dt·q̇_j(t−1).
    Position(usize),
    /// q̇_j(t), as a residual over q̇_j(t−1).
    Velocity(usize),
    /// q_j(t) itself (no base).
    RawPosition(usize),
    /// q̇_j(t) itself (no base).
    RawVelocity(usize),
}

impl EstimatorOutput {
    /// The residual estimators q1, q2, q̇1, q̇2 (the shipped models').
    pub const ALL: [EstimatorOutput; 4] = [
        EstimatorOutput::Position(0),
        EstimatorOutput::Position(1),
        EstimatorOutput::Velocity(0),
        EstimatorOutput::Velocity(1),
    ];

    pub fn name(self) -> &'static str {
        match self.residual() {
            EstimatorOutput::Position(0) => "q1",
            EstimatorOutput::Position(_) => "q2",
            EstimatorOutput::Velocity(0) => "qd1",
            _ => "qd2",
        }
    }

    pub fn target_kind(self) -> EstimatorTarget {
        match self {
            EstimatorOutput::Position(_) | EstimatorOutput::Velocity(_) => {
                EstimatorTarget::Residual
            }
            EstimatorOutput::RawPosition(_) | EstimatorOutput::RawVelocity(_) => {
                EstimatorTarget::Raw
            }
        }
    }

    /// The same quantity as a residual over the base.
    pub fn residual(self) -> Self {
        match self {
            EstimatorOutput::RawPosition(j) => EstimatorOutput::Position(j),
            EstimatorOutput::RawVelocity(j) => EstimatorOutput::Velocity(j),
            o => o,
        }
    }

    /// The same quantity fitted raw.
    pub fn raw(self) -> Self {
        match self {
            EstimatorOutput::Position(j) => EstimatorOutput::RawPosition(j),
            EstimatorOutput::Velocity(j) => EstimatorOutput::RawVelocity(j),
            o => o,
        }
    }

    /// The prediction the ANFIS corrects: the physics-free base of a residual estimator, 0 for
    /// a raw one.
    pub fn base(self, s: &TickSignals) -> f64 {
        match self {
            EstimatorOutput::Position(j) => s.q_prev[j] + DT * s.qd_prev[j],
            EstimatorOutput::Velocity(j) => s.qd_prev[j],
            EstimatorOutput::RawPosition(_) | EstimatorOutput::RawVelocity(_) => 0.0,
        }
    }

    /// The measured value at t.
    pub fn truth(self, s: &TickSignals) -> f64 {
        match self {
            EstimatorOutput::Position(j) | EstimatorOutput::RawPosition(j) => s.q[j],
            EstimatorOutput::Velocity(j) | EstimatorOutput::RawVelocity(j) => s.qd[j],
        }
    }

    /// The training target: truth − base.
    pub fn target(self, s: &TickSignals) -> f64 {
        self.truth(s) - self.base(s)
    }

    /// The error of the Euler predictor (q(t−1) + dt·q̇(t−1), q̇(t−1)) on this quantity: the
    /// yardstick of every estimator, whatever its target.
    pub fn euler_error(self, s: &TickSignals) -> f64 {
        self.residual().target(s)
    }
}

/// One state estimator of the M-ANFIS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Estimator {
    pub output: EstimatorOutput,
    pub anfis: Anfis,
}

impl Estimator {
    #[inline]
    pub fn predict(&self, s: &TickSignals) -> f64 {
        self.output.base(s) + self.anfis.predict(&s.estimator_inputs())
    }
}

/// The inputs of the approximators (both joints') of a variant.
///
/// The best variant replaces q̇(t) by the measured acceleration over the last tick,
/// (q̇(t) − q̇(t−1))/dt: with τ(t) and q(t) it fixes the torque that actually acted,
/// M(q)·q̈ + V + G (V, of order q̇², is the smallest term), so that the fault function
/// τ − τ_applied becomes a smooth function of the inputs. From τ, q, q̇ alone a torque loss and
/// a demanding stretch of trajectory look alike.
#[inline]
pub fn approximator_inputs(v: Variant, s: &TickSignals) -> [f64; N_INPUTS] {
    match v {
        Variant::Paper => [s.tau[0], s.tau[1], s.q[0], s.q[1], s.qd[0], s.qd[1]],
        Variant::Best => [
            s.tau[0],
            s.tau[1],
            s.q[0],
            s.q[1],
            (s.qd[0] - s.qd_prev[0]) / DT,
            (s.qd[1] - s.qd_prev[1]) / DT,
        ],
    }
}

/// The fault-function M-ANFIS of one variant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Approximators {
    pub variant: Variant,
    /// f̂_1 and f̂_2 (N·m).
    pub anfis: [Anfis; 2],
    /// An output is "on" while |f̂_j| exceeds this (N·m).
    pub on_threshold: [f64; 2],
    /// Per approximator, the [min, max] of each input over its training rows.
    pub domain: [[(f64, f64); N_INPUTS]; 2],
    /// Outside its domain widened by this fraction of the range on each side, an output is
    /// not trusted (not "on", not used for α̂). None: always trusted (the paper's variant).
    pub guard: Option<f64>,
}

impl Approximators {
    /// Whether input `x` of approximator `j` lies within its guarded domain.
    #[inline]
    pub fn trusted(&self, j: usize, x: &[f64; N_INPUTS]) -> bool {
        let Some(g) = self.guard else { return true };
        x.iter().zip(&self.domain[j]).all(|(v, (lo, hi))| {
            let w = (hi - lo) * g;
            *v >= lo - w && *v <= hi + w
        })
    }
}

/// Everything `fdi train` produces for M-ANFIS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManfisModel {
    /// q1, q2, q̇1, q̇2 (the order of [`EstimatorTarget::outputs`]), all of one target.
    pub estimators: Vec<Estimator>,
    /// Bands of r_q, r_q̇ and (r_q)'.
    pub thresholds: Thresholds,
    /// Residuals are checked from this time on (s): the start transient from q(0) = (0.1, 0)
    /// onto the reference is outside anything the estimators learned.
    pub arm_after_s: f64,
    /// The approximators of [`Variant::Best`] and [`Variant::Paper`], in that order.
    pub approximators: Vec<Approximators>,
    /// Alarm → approximators active (s).
    pub activation_delay_s: f64,
    /// Continuity filter length (s).
    pub continuity_s: f64,
    /// Time constant of the forgetting in the least-squares α̂ (s).
    pub alpha_tau_s: f64,
}

impl ManfisModel {
    pub fn approximators(&self, v: Variant) -> &Approximators {
        &self.approximators[v.index()]
    }

    /// q̂(t), q̂̇(t).
    #[inline]
    pub fn estimate(&self, s: &TickSignals) -> ([f64; 2], [f64; 2]) {
        let e = &self.estimators;
        (
            [e[0].predict(s), e[1].predict(s)],
            [e[2].predict(s), e[3].predict(s)],
        )
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.estimators.len() != 4 {
            return Err(format!(
                "{} state estimators, expected 4",
                self.estimators.len()
            ));
        }
        let kind = self.estimators[0].output.target_kind();
        for (e, want) in self.estimators.iter().zip(kind.outputs()) {
            if e.output != want {
                return Err(format!(
                    "estimator for {} where {} was expected",
                    e.output.name(),
                    want.name()
                ));
            }
            check_anfis(&e.anfis, want.name())?;
        }
        if self.approximators.len() != 2 {
            return Err(format!(
                "{} approximator sets, expected 2",
                self.approximators.len()
            ));
        }
        for v in Variant::ALL {
            let a = self.approximators(v);
            if a.variant != v {
                return Err(format!(
                    "approximators of {} out of place",
                    a.variant.name()
                ));
            }
            for (j, m) in a.anfis.iter().enumerate() {
                check_anfis(m, &format!("{} f{}", v.name(), j + 1))?;
            }
            let ordered = a.domain.iter().flatten().all(|(lo, hi)| lo <= hi);
            if !ordered || a.guard.is_some_and(|g| !(g.is_finite() && g >= 0.0)) {
                return Err(format!("{} approximator domain is invalid", v.name()));
            }
            if !a.on_threshold.iter().all(|t| t.is_finite() && *t > 0.0) {
                return Err(format!("{} on-thresholds {:?}", v.name(), a.on_threshold));
            }
        }
        let t = &self.thresholds;
        let bands = t.r_q.iter().chain(&t.r_qd).chain(&t.r_q_dot);
        if !bands
            .clone()
            .all(|b| !b.0.is_nan() && !b.1.is_nan() && b.0 < b.1)
        {
            return Err("residual thresholds are not ordered low < high".into());
        }
        for (name, v) in [
            ("arm_after_s", self.arm_after_s),
            ("activation_delay_s", self.activation_delay_s),
            ("continuity_s", self.continuity_s),
            ("alpha_tau_s", self.alpha_tau_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} = {v}"));
            }
        }
        Ok(())
    }
}

fn check_anfis(m: &Anfis, name: &str) -> Result<(), String> {
    m.validate().map_err(|e| format!("{name}: {e}"))?;
    if m.n_inputs() != N_INPUTS {
        return Err(format!(
            "{name}: {} inputs, expected {N_INPUTS}",
            m.n_inputs()
        ));
    }
    Ok(())
}

/// Residual bands that never fire: the estimators' and approximators' signals can be recorded
/// with it before calibration.
pub fn open_thresholds() -> Thresholds {
    let inf = (f64::NEG_INFINITY, f64::INFINITY);
    Thresholds {
        r_q: [inf; 2],
        r_qd: [inf; 2],
        r_q_dot: [inf; 2],
    }
}

/// The M-ANFIS fdi as a step function. Allocation-free per step: the model is cloned once at
/// construction and every other state is a fixed-size array.
#[derive(Debug, Clone)]
pub struct ManfisDiagnoser {
    model: ManfisModel,
    variant: Variant,
    instance: u32,
    prev: Option<StateSample>,
    detector: Detector,
    alarm_t: f64,
    continuity: [Continuity; 2],
    isolated: u32,
    alpha_num: [f64; 2],
    alpha_den: [f64; 2],
    /// Raw approximator outputs of the last tick (0 while inactive), before the filter.
    pub raw_f: [f64; 2],
}

impl ManfisDiagnoser {
    pub fn new(model: &ManfisModel, variant: Variant, instance: u32) -> Self {
        Self {
            model: model.clone(),
            variant,
            instance,
            prev: None,
            detector: Detector::default(),
            alarm_t: f64::INFINITY,
            continuity: [Continuity::default(); 2],
            isolated: 0,
            alpha_num: [0.0; 2],
            alpha_den: [0.0; 2],
            raw_f: [0.0; 2],
        }
    }

    pub fn variant(&self) -> Variant {
        self.variant
    }

    pub fn model(&self) -> &ManfisModel {
        &self.model
    }
}

impl Diagnoser for ManfisDiagnoser {
    // Over 80 lines on purpose: the paper's tick in stage order (estimators, residuals, eqs. 1–2
    // detection, the 3.2 s activation delay, approximators, the 0.8 s continuity filter, α̂),
    // each stage gated by the one before.
    fn step(&mut self, s: &StateSample, prev_torque: &TorqueSample) -> FdiSample {
        let k = s.header.tick;
        let mut out = crate::diagnoser::blank_output(s, self.instance, METHOD_ID);
        let prev = match self.prev.replace(*s) {
            Some(p) if p.header.tick.wrapping_add(1) == k => p,
            _ => {
                // First tick or a state missed: no one-step prediction is possible. The alarm and the
                // isolation survive (a fault does not go away with a lost sample); the
                // derivative restarts.
                let alarm = self.detector.alarm_tick;
                self.detector = Detector::default();
                self.detector.alarm_tick = alarm;
                self.fill_status(&mut out);
                return out;
            }
        };
        let sig = TickSignals {
            tau: crate::diagnoser::interval_torque(s, prev_torque).0,
            q_prev: prev.q,
            qd_prev: prev.qd,
            q: s.q,
            qd: s.qd,
        };
        let m = &self.model;
        let (q_hat, qd_hat) = m.estimate(&sig);
        if !(q_hat.iter().chain(&qd_hat).all(|v| v.is_finite())) {
            // Far outside anything the estimators know (no rule fires): say so, decide nothing.
            self.fill_status(&mut out);
            return out;
        }
        let res: Residuals = self.detector.residuals(s.q, s.qd, q_hat, qd_hat);
        out.r_q = res.r_q;
        out.r_qd = res.r_qd;
        out.r_q_dot = res.r_q_dot;
        if self.detector.alarm_tick.is_none()
            && self
                .detector
                .check_from(k, s.t, m.arm_after_s, &res, &m.thresholds)
        {
            self.alarm_t = s.t;
        }
        self.raw_f = [0.0; 2];
        if self.detector.alarm_tick.is_some() && s.t + 1e-9 >= self.alarm_t + m.activation_delay_s {
            let a = m.approximators(self.variant);
            let lambda = (-DT / m.alpha_tau_s.max(DT)).exp();
            let x = approximator_inputs(self.variant, &sig);
            let mut passed = [false; 2];
            for (j, passed) in passed.iter_mut().enumerate() {
                let f = a.anfis[j].predict(&x);
                let trusted = f.is_finite() && a.trusted(j, &x);
                let f = if f.is_finite() { f } else { 0.0 };
                self.raw_f[j] = f;
                *passed = self.continuity[j].update(
                    s.t,
                    trusted && f.abs() > a.on_threshold[j],
                    m.continuity_s,
                );
                if *passed {
                    out.f_hat[j] = f;
                }
                // α̂ = Σ f̂τ / Σ τ² with forgetting: the fault function is α·τ.
                if trusted {
                    let tau = sig.tau[j];
                    self.alpha_num[j] = lambda * self.alpha_num[j] + f * tau;
                    self.alpha_den[j] = lambda * self.alpha_den[j] + tau * tau;
                }
            }
            if self.isolated == 0 {
                self.isolated = match passed {
                    [true, false] => 1,
                    [false, true] => 2,
                    [true, true] => {
                        let r = |j: usize| self.raw_f[j].abs() / a.on_threshold[j];
                        if r(0) >= r(1) {
                            1
                        } else {
                            2
                        }
                    }
                    [false, false] => 0,
                };
            }
        }
        self.fill_status(&mut out);
        out.valid = 1;
        out
    }
}

impl ManfisDiagnoser {
    /// Alarm, isolation and α̂ as they stand (valid stays as the caller set it).
    fn fill_status(&self, out: &mut FdiSample) {
        if let Some(t) = self.detector.alarm_tick {
            out.alarm = 1;
            out.detection_tick = t;
        }
        out.isolated_joint = self.isolated;
        if self.isolated != 0 {
            let j = self.isolated as usize - 1;
            if self.alpha_den[j] > 1e-9 {
                out.alpha_hat[j] = (self.alpha_num[j] / self.alpha_den[j]).clamp(0.0, 0.95);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anfis::{Bell, Normalizer};

    /// A 6-input, 2-MF ANFIS whose every rule outputs the constant `c`.
    pub(super) fn constant(c: f64) -> Anfis {
        let mfs = vec![vec![Bell::new(1.0, 2.0, -1.0), Bell::new(1.0, 2.0, 1.0)]; N_INPUTS];
        let rules = 1 << N_INPUTS;
        let mut theta = vec![0.0; rules * (N_INPUTS + 1)];
        for r in 0..rules {
            theta[r * (N_INPUTS + 1) + N_INPUTS] = c;
        }
        Anfis::new(Normalizer::identity(N_INPUTS), mfs, theta).unwrap()
    }

    fn signals() -> TickSignals {
        TickSignals {
            tau: [3.0, -1.0],
            q_prev: [0.5, -0.25],
            qd_prev: [2.0, 4.0],
            q: [0.52, -0.21],
            qd: [2.1, 3.9],
        }
    }

    #[test]
    fn a_raw_estimator_outputs_the_estimate_itself_a_residual_one_adds_the_euler_base() {
        let s = signals();
        for (o, base) in
            EstimatorOutput::ALL
                .into_iter()
                .zip([0.5 + DT * 2.0, -0.25 + DT * 4.0, 2.0, 4.0])
        {
            let raw = Estimator {
                output: o.raw(),
                anfis: constant(0.7),
            };
            let res = Estimator {
                output: o,
                anfis: constant(0.7),
            };
            assert!((raw.predict(&s) - 0.7).abs() < 1e-12, "{}", o.name());
            assert!(
                (res.predict(&s) - (base + 0.7)).abs() < 1e-12,
                "{}",
                o.name()
            );
            // The raw target is the measurement, the residual one the Euler predictor's error,
            // which is also every estimator's yardstick.
            assert_eq!(o.raw().target(&s), o.truth(&s));
            assert!((o.target(&s) - (o.truth(&s) - base)).abs() < 1e-15);
            assert_eq!(o.raw().euler_error(&s), o.target(&s));
            assert_eq!(o.raw().name(), o.name());
            assert_eq!(o.raw().residual(), o);
        }
        assert_eq!(EstimatorTarget::parse("raw"), Ok(EstimatorTarget::Raw));
        assert!(EstimatorTarget::parse("q").is_err());
        assert_eq!(EstimatorTarget::Residual.outputs(), EstimatorOutput::ALL);
        assert!(EstimatorTarget::Raw
            .outputs()
            .iter()
            .all(|o| o.target_kind() == EstimatorTarget::Raw));
    }

    #[test]
    fn the_raw_outputs_encode_after_the_residual_ones() {
        // The committed model files hold residual estimators as variants 0 and 1; the raw ones
        // are appended so that those files keep their bytes.
        let enc = |o: EstimatorOutput| {
            bincode::serde::encode_to_vec(o, bincode::config::standard()).unwrap()
        };
        assert_eq!(enc(EstimatorOutput::Position(1)), vec![0, 1]);
        assert_eq!(enc(EstimatorOutput::Velocity(0)), vec![1, 0]);
        assert_eq!(enc(EstimatorOutput::RawPosition(1)), vec![2, 1]);
        assert_eq!(enc(EstimatorOutput::RawVelocity(0)), vec![3, 0]);
    }

    #[test]
    fn a_model_of_raw_estimators_validates_and_a_mixed_one_does_not() {
        let file =
            crate::model_file::ModelFile::from_bytes(crate::methods::DEFAULT_MODEL, "default")
                .unwrap();
        let mut m = file.manfis;
        for e in &mut m.estimators {
            e.output = e.output.raw();
        }
        m.validate().unwrap();
        m.estimators[2].output = m.estimators[2].output.residual();
        let e = m.validate().unwrap_err();
        assert!(
            e.contains("estimator for qd1 where qd1 was expected"),
            "{e}"
        );
    }
}

#[cfg(test)]
#[path = "manfis_tests.rs"]
mod definition_tests;

#[cfg(test)]
#[path = "manfis_step_tests.rs"]
mod step_tests;
