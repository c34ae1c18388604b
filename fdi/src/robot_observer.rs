//! Detection, isolation and α̂ for any serial arm, on the generalized-momentum residual alone
//! ([`crate::robot_momentum`]): the n-joint form of the `observer` method.
//!
//! - Alarm: any joint's residual outside its band, the band calibrated per robot and rate on
//!   healthy runs ([`RobotCalibration`]); not before `arm_after_s`.
//! - Isolation: the joint furthest outside its band, summed over `isolation_window_s` after the
//!   alarm. The momentum residual is structurally decoupled (joint j's component answers joint j's
//!   torque deficit only, up to model error), so the sum needs no learned isolator.
//! - α̂: f̂ = −r regressed on the commanded torque with exponential forgetting (time constant
//!   `alpha_tau_s`), f̂ = α·τ for a drive that delivers (1 − α)τ.
//! - Clear and re-arm: the isolated joint's residual back inside its band for `clear_after_s`.
//! - Friction drift (`friction_adapt`, off by default): each joint's Coulomb and viscous friction
//!   adapted online ([`crate::robot_friction`]), frozen from an alarm on.
//!
//! Pure and allocation-free after construction: the same step runs in an in-process loop and
//! would run in an n-joint fdi process.

// The loops index several per-joint arrays by joint number.
#![allow(clippy::needless_range_loop)]

use crate::robot_contact::ContactFit;
use crate::robot_friction::{FrictionAdaptConfig, FrictionAdapter};
use crate::robot_momentum::RobotMomentum;
use crate::robot_payload::PayloadChannel;
use robot::{Robot, Workspace, MAX_JOINTS};
use serde::{Deserialize, Serialize};

/// What a robot's diagnosis is calibrated to: one robot at one tick rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotObserverModel {
    /// The robot's name (the URDF's `<robot name>`) the bands were fitted on.
    pub robot: String,
    /// [`Robot::urdf_crc32`] of that robot's URDF.
    pub urdf_crc32: u32,
    pub rate_hz: f64,
    /// Observer gain K_O (1/s).
    pub k_o: f64,
    /// The nominal model subtracts the URDF's `<dynamics>` friction.
    pub friction: bool,
    /// Healthy band of the momentum residual per joint, (low, high) in N·m or N.
    pub bands: Vec<(f64, f64)>,
    /// No alarm before this time (s): the start transient is not a fault.
    pub arm_after_s: f64,
    pub isolation_window_s: f64,
    pub alpha_tau_s: f64,
    pub clear_after_s: f64,
    /// The largest payload (kg, at the tip) the arm may carry; > 0 turns on the payload
    /// hypothesis: an alarm whose residual a payload at the tip explains better than a fault on
    /// any one joint is taken as a payload change, its mass estimated over `alpha_tau_s` and
    /// added to the nominal model, and no joint is isolated. 0: off.
    #[serde(default)]
    pub payload_max_kg: f64,
    /// The largest contact force (N) the arm may meet at its tip; > 0 turns on the
    /// external-wrench hypothesis (`crate::robot_contact`): an alarm whose residual a force at
    /// the tip explains better than a fault on any one joint is a contact, and no joint is
    /// isolated while it lasts (at most [`CONTACT_MAX_S`]). 0: off.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub contact_max_n: f64,
    /// Online adaptation of each joint's Coulomb and viscous friction (`crate::robot_friction`),
    /// frozen from an alarm on; None: the URDF's friction as it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction_adapt: Option<FrictionAdaptConfig>,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// A fitted force below this (N) is no contact: a residual that creeps over its band (a weak
/// loss) changes so little over the window that a few hundredths of a newton "explain" it.
pub const CONTACT_MIN_N: f64 = 1.0;
/// A contact is over once every residual is back inside its band for this long (s).
pub const CONTACT_QUIET_S: f64 = 0.05;
/// A force that has not gone after this long (s) is not a passing contact: the alarm is raised
/// and its window isolates a joint (or finds a payload) as without the hypothesis.
pub const CONTACT_MAX_S: f64 = 1.0;

impl RobotObserverModel {
    /// Infinite bands (never alarms), to collect calibration data with.
    pub fn uncalibrated(robot: &Robot, rate_hz: f64) -> Self {
        Self {
            robot: robot.name().to_string(),
            urdf_crc32: robot.urdf_crc32(),
            rate_hz,
            k_o: 25.0,
            friction: true,
            bands: vec![(f64::NEG_INFINITY, f64::INFINITY); robot.dof()],
            arm_after_s: 1.0,
            isolation_window_s: 0.1,
            alpha_tau_s: 1.0,
            clear_after_s: 3.0,
            payload_max_kg: 0.0,
            contact_max_n: 0.0,
            friction_adapt: None,
        }
    }

    /// Refuses a model for another robot or rate, or with unordered bands.
    pub fn check(&self, robot: &Robot, rate_hz: f64) -> Result<(), String> {
        if self.robot != robot.name() {
            return Err(format!(
                "the diagnosis model was fitted on the robot '{}', this run drives '{}'",
                self.robot,
                robot.name()
            ));
        }
        if self.urdf_crc32 != robot.urdf_crc32() {
            return Err(format!(
                "the diagnosis model was fitted on '{}' from a URDF with CRC-32 {:08x}; this run's \
                 '{}' ({}) has CRC-32 {:08x}: refit the bands on this URDF",
                self.robot,
                self.urdf_crc32,
                robot.name(),
                robot.source(),
                robot.urdf_crc32()
            ));
        }
        if self.bands.len() != robot.dof() {
            return Err(format!(
                "the diagnosis model has {} joint bands, the robot '{}' {} joints",
                self.bands.len(),
                robot.name(),
                robot.dof()
            ));
        }
        if self.rate_hz != rate_hz {
            return Err(format!(
                "the diagnosis model was fitted at {} Hz, this run ticks at {} Hz",
                self.rate_hz, rate_hz
            ));
        }
        if !(self.k_o.is_finite() && self.k_o > 0.0) {
            return Err(format!("observer gain {} is not positive", self.k_o));
        }
        for (j, (lo, hi)) in self.bands.iter().enumerate() {
            if lo.is_nan() || hi.is_nan() || lo >= hi {
                return Err(format!(
                    "joint {} band [{lo}, {hi}] is not ordered low < high",
                    j + 1
                ));
            }
        }
        for (name, v) in [
            ("arm_after_s", self.arm_after_s),
            ("isolation_window_s", self.isolation_window_s),
            ("alpha_tau_s", self.alpha_tau_s),
            ("clear_after_s", self.clear_after_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} = {v} is not a positive time"));
            }
        }
        if !(self.payload_max_kg.is_finite() && self.payload_max_kg >= 0.0) {
            return Err(format!(
                "payload_max_kg = {} is not a mass ≥ 0",
                self.payload_max_kg
            ));
        }
        if !(self.contact_max_n.is_finite() && self.contact_max_n >= 0.0) {
            return Err(format!(
                "contact_max_n = {} is not a force ≥ 0",
                self.contact_max_n
            ));
        }
        if let Some(f) = &self.friction_adapt {
            f.check()?;
        }
        Ok(())
    }
}

/// The extremes of each joint's residual over healthy runs.
#[derive(Debug, Clone)]
pub struct RobotCalibration {
    lo: [f64; MAX_JOINTS],
    hi: [f64; MAX_JOINTS],
    samples: u64,
}

impl Default for RobotCalibration {
    fn default() -> Self {
        Self {
            lo: [f64::INFINITY; MAX_JOINTS],
            hi: [f64::NEG_INFINITY; MAX_JOINTS],
            samples: 0,
        }
    }
}

impl RobotCalibration {
    pub fn add(&mut self, r: &[f64]) {
        for (j, r) in r.iter().enumerate() {
            self.lo[j] = self.lo[j].min(*r);
            self.hi[j] = self.hi[j].max(*r);
        }
        self.samples += 1;
    }
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// `base` with its bands set to the extremes seen, each widened by `margin` times the
    /// band's width on each side, and by at least `floor` (N·m): a joint that barely moves has a
    /// band too thin for round-off.
    pub fn model(&self, base: &RobotObserverModel, margin: f64, floor: f64) -> RobotObserverModel {
        let mut m = base.clone();
        for (j, band) in m.bands.iter_mut().enumerate() {
            let w = (self.hi[j] - self.lo[j]).max(0.0);
            let pad = (margin * w).max(floor);
            *band = (self.lo[j] - pad, self.hi[j] + pad);
        }
        m
    }
}

/// One tick's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotDiagnosis {
    /// The momentum residual (N·m or N); f̂ = −r is the torque the drives did not deliver.
    pub r: [f64; MAX_JOINTS],
    pub alarm: bool,
    /// Time of the alarm in force (s).
    pub alarm_s: Option<f64>,
    /// 0-based index of the isolated joint.
    pub isolated: Option<usize>,
    /// α̂ of the isolated joint (0 elsewhere), in [0, 0.95].
    pub alpha_hat: [f64; MAX_JOINTS],
    /// How well f̂ = α̂·τ fits the isolated joint's missing torque: R² in [0, 1] of the same
    /// forgetting fit (0 elsewhere). A plausibility figure for whatever acts on α̂.
    pub alpha_fit: [f64; MAX_JOINTS],
    /// The payload the diagnosis believes the arm carries (kg; 0 without the payload
    /// hypothesis), already taken out of `r`.
    pub payload_kg: f64,
    /// When the latest payload change was recognized (s).
    pub payload_change_s: Option<f64>,
    /// When the contact in force was recognized (s); None without one.
    pub contact_s: Option<f64>,
    /// Its force at the tip, fitted over the alarm's window (N, root frame; 0 without one).
    pub contact_force: [f64; 3],
    /// The adapted change of each joint's (Coulomb, viscous) friction on top of the URDF's
    /// (0 without the adaptation), already taken out of `r`.
    pub friction_delta: [[f64; 2]; MAX_JOINTS],
}

impl Default for RobotDiagnosis {
    fn default() -> Self {
        Self {
            r: [0.0; MAX_JOINTS],
            alarm: false,
            alarm_s: None,
            isolated: None,
            alpha_hat: [0.0; MAX_JOINTS],
            alpha_fit: [0.0; MAX_JOINTS],
            payload_kg: 0.0,
            payload_change_s: None,
            contact_s: None,
            contact_force: [0.0; 3],
            friction_delta: [[0.0; 2]; MAX_JOINTS],
        }
    }
}

/// Sums over an alarm's isolation window, for the payload-or-joint decision.
#[derive(Debug, Clone, Copy, Default)]
struct Hypotheses {
    /// Σ r_j² per joint.
    rr: [f64; MAX_JOINTS],
    /// Σ r·r_u and Σ r_u·r_u over the joints.
    ru: f64,
    uu: f64,
}

impl Hypotheses {
    fn add(&mut self, r: &[f64], r_u: &[f64]) {
        for (j, (r, u)) in r.iter().zip(r_u).enumerate() {
            self.rr[j] += r * r;
            self.ru += r * u;
            self.uu += u * u;
        }
    }

    /// The payload change (kg) that explains the residual better than a loss on any one joint
    /// would, if there is one: r ≈ −Δm·r_u leaves less of Σ‖r‖² unexplained (by s_ru²/s_uu)
    /// than zeroing the largest joint's share.
    fn payload(&self) -> Option<f64> {
        if self.uu <= 1e-12 {
            return None;
        }
        let explained = self.ru * self.ru / self.uu;
        let best_joint = self.rr.iter().cloned().fold(0.0, f64::max);
        (explained > best_joint).then_some(-self.ru / self.uu)
    }
}

#[derive(Debug, Clone)]
pub struct RobotObserver {
    model: RobotObserverModel,
    momentum: RobotMomentum,
    n: usize,
    lambda: f64,
    started: bool,
    out: RobotDiagnosis,
    iso_score: [f64; MAX_JOINTS],
    iso_until: f64,
    alpha_num: [f64; MAX_JOINTS],
    alpha_den: [f64; MAX_JOINTS],
    /// Σλ f̂²: with num and den, how much of f̂ the fit f̂ = α·τ explains.
    alpha_ff: [f64; MAX_JOINTS],
    quiet_since: Option<f64>,
    payload: Option<PayloadChannel>,
    /// The payload in the model before the change being estimated.
    payload_base: f64,
    hyp: Hypotheses,
    /// Estimating a recognized payload change until then (s).
    adapt_until: Option<f64>,
    /// The contact hypothesis is on: the window's force fit, and the tip Jacobian's scratch.
    contact_on: bool,
    cfit: ContactFit,
    /// Σ Δr_j² over the window (Δr: the change since the tick before the alarm), the
    /// single-joint side of the contact test.
    rr_delta: [f64; MAX_JOINTS],
    /// The residual of the tick before, and of the last tick before the alarm.
    r_last: [f64; MAX_JOINTS],
    r_before: [f64; MAX_JOINTS],
    ws: Workspace,
    jv: [f64; 3 * MAX_JOINTS],
    contact_quiet_since: Option<f64>,
    /// The contact in force outlasted [`CONTACT_MAX_S`]: this alarm's window may not take it
    /// for a contact again.
    contact_timed_out: bool,
    friction: Option<FrictionAdapter>,
}

impl RobotObserver {
    /// `robot` is the nominal model; the model must have been fitted on it at `rate_hz`.
    pub fn new(robot: Robot, model: RobotObserverModel, rate_hz: f64) -> Result<Self, String> {
        model.check(&robot, rate_hz)?;
        let n = robot.dof();
        let payload = if model.payload_max_kg > 0.0 {
            Some(PayloadChannel::new(&robot, model.k_o, rate_hz)?)
        } else {
            None
        };
        let friction = model
            .friction_adapt
            .map(|c| FrictionAdapter::new(&robot, model.k_o, rate_hz, &c));
        let momentum = RobotMomentum::new(robot, model.k_o, rate_hz, model.friction);
        Ok(Self {
            friction,
            payload,
            payload_base: 0.0,
            hyp: Hypotheses::default(),
            adapt_until: None,
            contact_on: model.contact_max_n > 0.0,
            cfit: ContactFit::default(),
            rr_delta: [0.0; MAX_JOINTS],
            r_last: [0.0; MAX_JOINTS],
            r_before: [0.0; MAX_JOINTS],
            ws: Workspace::default(),
            jv: [0.0; 3 * MAX_JOINTS],
            contact_quiet_since: None,
            contact_timed_out: false,
            lambda: (-1.0 / (rate_hz * model.alpha_tau_s)).exp(),
            model,
            momentum,
            n,
            started: false,
            out: RobotDiagnosis::default(),
            iso_score: [0.0; MAX_JOINTS],
            iso_until: f64::INFINITY,
            alpha_num: [0.0; MAX_JOINTS],
            alpha_den: [0.0; MAX_JOINTS],
            alpha_ff: [0.0; MAX_JOINTS],
            quiet_since: None,
        })
    }

    pub fn model(&self) -> &RobotObserverModel {
        &self.model
    }

    /// How far joint j's residual is outside its band, in band widths (0 inside).
    fn outside(&self, j: usize) -> f64 {
        let (lo, hi) = self.model.bands[j];
        let r = self.out.r[j];
        let w = hi - lo;
        if r > hi {
            (r - hi) / w
        } else if r < lo {
            (lo - r) / w
        } else {
            0.0
        }
    }

    /// One tick at time `t` with the measured (q, q̇) and the torque commanded over the tick that
    /// ended here (`None` on the first tick, or after a gap: the observer restarts).
    pub fn step(
        &mut self,
        t: f64,
        q: &[f64],
        qd: &[f64],
        tau_prev: Option<&[f64]>,
    ) -> RobotDiagnosis {
        let n = self.n;
        let tau = match tau_prev {
            Some(tau) if self.started => tau,
            _ => {
                self.momentum.restart(q, qd);
                if let Some(p) = self.payload.as_mut() {
                    p.restart(q, qd);
                }
                if let Some(f) = self.friction.as_mut() {
                    f.restart(qd);
                }
                self.started = true;
                self.out.r = [0.0; MAX_JOINTS];
                return self.out;
            }
        };
        // r_base: the residual with the payload the model held before the change being
        // estimated; out.r: with the current estimate, what detection and α̂ read.
        let mut r_u = [0.0; MAX_JOINTS];
        if let Some(p) = self.payload.as_mut() {
            r_u[..n].copy_from_slice(p.update(q, qd));
        }
        let mut raw = [0.0; MAX_JOINTS];
        raw[..n].copy_from_slice(self.momentum.update(q, qd, tau));
        if let Some(f) = self.friction.as_mut() {
            // Learnt on the residual as detection reads it (the payload estimate out), and only
            // while nothing is up or under test: an alarm's cause stays in the residual.
            let learn = !self.out.alarm
                && self.adapt_until.is_none()
                && self.out.contact_s.is_none()
                && t + 1e-9 >= self.model.arm_after_s;
            let mut r = [0.0; MAX_JOINTS];
            for j in 0..n {
                r[j] = raw[j] + self.out.payload_kg * r_u[j];
            }
            let before = r;
            f.update(qd, &mut r[..n], learn);
            for j in 0..n {
                raw[j] += r[j] - before[j];
            }
            self.out.friction_delta[..n].copy_from_slice(f.estimate());
        }
        let mut r_base = [0.0; MAX_JOINTS];
        for j in 0..n {
            r_base[j] = raw[j] + self.payload_base * r_u[j];
        }
        if let Some(until) = self.adapt_until {
            self.hyp.add(&r_base[..n], &r_u[..n]);
            if self.hyp.uu > 1e-12 {
                self.out.payload_kg = self.payload_base - self.hyp.ru / self.hyp.uu;
            }
            if t + 1e-9 >= until {
                self.payload_base = self.out.payload_kg;
                self.adapt_until = None;
            }
        }
        for j in 0..n {
            self.out.r[j] = raw[j] + self.out.payload_kg * r_u[j];
            let f_hat = -self.out.r[j];
            self.alpha_num[j] = self.lambda * self.alpha_num[j] + f_hat * tau[j];
            self.alpha_den[j] = self.lambda * self.alpha_den[j] + tau[j] * tau[j];
            self.alpha_ff[j] = self.lambda * self.alpha_ff[j] + f_hat * f_hat;
        }
        if self.adapt_until.is_some() {
            return self.out;
        }
        if let Some(since) = self.out.contact_s {
            if (0..n).all(|j| self.outside(j) == 0.0) {
                let quiet = *self.contact_quiet_since.get_or_insert(t);
                if t - quiet + 1e-9 >= CONTACT_QUIET_S {
                    self.out.contact_s = None;
                    self.out.contact_force = [0.0; 3];
                    self.contact_quiet_since = None;
                }
                return self.out;
            }
            self.contact_quiet_since = None;
            if t - since < CONTACT_MAX_S {
                return self.out;
            }
            self.out.contact_s = None;
            self.out.contact_force = [0.0; 3];
            self.contact_timed_out = true;
        }
        let r_last = std::mem::replace(&mut self.r_last, r_base);
        if !self.out.alarm {
            self.r_before = r_last;
            if t + 1e-9 < self.model.arm_after_s || (0..n).all(|j| self.outside(j) == 0.0) {
                return self.out;
            }
            self.out.alarm = true;
            self.out.alarm_s = Some(t);
            self.iso_score = [0.0; MAX_JOINTS];
            self.hyp = Hypotheses::default();
            self.cfit = ContactFit::default();
            self.rr_delta = [0.0; MAX_JOINTS];
            self.iso_until = t + self.model.isolation_window_s;
        }
        match self.out.isolated {
            None => {
                for j in 0..n {
                    self.iso_score[j] += self.outside(j);
                }
                self.hyp.add(&r_base[..n], &r_u[..n]);
                if self.contact_on {
                    let jv = &mut self.jv[..3 * n];
                    self.momentum
                        .robot()
                        .tip_jacobian_linear(&mut self.ws, q, jv);
                    // The change since the last tick before the alarm: the healthy residual
                    // (model error, newtons on a heavy joint) is nearly constant over the
                    // window and would otherwise take a share of both fits.
                    let mut rw = [0.0; MAX_JOINTS];
                    for j in 0..n {
                        rw[j] = r_base[j] - self.r_before[j];
                        self.rr_delta[j] += rw[j] * rw[j];
                    }
                    self.cfit.add(jv, &rw[..n]);
                }
                if t + 1e-9 >= self.iso_until {
                    self.decide(t);
                }
            }
            Some(j) => self.follow(t, j),
        }
        self.out
    }

    /// The end of an alarm's window: a payload change, a joint, or a blip.
    fn decide(&mut self, t: f64) {
        let n = self.n;
        let max = self.model.payload_max_kg;
        let payload = self.hyp.payload().filter(|dm| {
            let total = self.payload_base + dm;
            self.payload.is_some() && total <= max && total >= -0.1 * max
        });
        if let Some(dm) = payload {
            // The window's estimate now; then a fit over alpha_tau_s from fresh sums. The
            // payload's residual rose from the pick-up through K_O's lag while r_u had been
            // running all along, so the window's ticks read a fraction of the mass; 0.1 s after
            // the alarm that lag has decayed to e^(−K_O·0.1).
            self.out.payload_kg = self.payload_base + dm;
            self.hyp = Hypotheses::default();
            self.out.alarm = false;
            self.out.alarm_s = None;
            self.out.payload_change_s = Some(t);
            self.adapt_until = Some(t + self.model.alpha_tau_s);
            return;
        }
        let timed_out = std::mem::take(&mut self.contact_timed_out);
        if self.contact_on && !timed_out {
            let best_joint = self.rr_delta.iter().cloned().fold(0.0, f64::max);
            let contact = self.cfit.fit().filter(|(f, explained)| {
                let norm = f.iter().map(|x| x * x).sum::<f64>().sqrt();
                *explained > best_joint
                    && (CONTACT_MIN_N..=self.model.contact_max_n).contains(&norm)
            });
            if let Some((f, _)) = contact {
                self.out.alarm = false;
                self.out.alarm_s = None;
                self.out.contact_s = Some(t);
                self.out.contact_force = f;
                self.contact_quiet_since = None;
                return;
            }
        }
        let best = (0..n)
            .max_by(|&a, &b| self.iso_score[a].total_cmp(&self.iso_score[b]))
            .unwrap_or(0);
        if self.iso_score[best] > 0.0 {
            self.out.isolated = Some(best);
            // α̂ from the isolation on: the fit before it mixes healthy ticks in.
            self.alpha_num = [0.0; MAX_JOINTS];
            self.alpha_den = [0.0; MAX_JOINTS];
            self.alpha_ff = [0.0; MAX_JOINTS];
        } else {
            // A blip that left every band again: back to watching.
            self.out.alarm = false;
            self.out.alarm_s = None;
        }
    }

    /// An isolated joint: its α̂, and the clear once its residual is back inside its band.
    fn follow(&mut self, t: f64, j: usize) {
        let a = if self.alpha_den[j] > 1e-12 {
            self.alpha_num[j] / self.alpha_den[j]
        } else {
            0.0
        };
        self.out.alpha_hat[j] = a.clamp(0.0, 0.95);
        // R² of f̂ = α·τ: a torque loss scales the joint's own command, so a residual the
        // command does not explain (another cause, another joint's) fits badly.
        let (num, den, ff) = (self.alpha_num[j], self.alpha_den[j], self.alpha_ff[j]);
        self.out.alpha_fit[j] = if den > 1e-12 && ff > 1e-24 {
            (num * num / (den * ff)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        if self.outside(j) == 0.0 {
            let since = *self.quiet_since.get_or_insert(t);
            if t - since >= self.model.clear_after_s {
                self.out.alarm = false;
                self.out.alarm_s = None;
                self.out.isolated = None;
                self.out.alpha_hat = [0.0; MAX_JOINTS];
                self.out.alpha_fit = [0.0; MAX_JOINTS];
                self.quiet_since = None;
            }
        } else {
            self.quiet_since = None;
        }
    }
}

#[cfg(test)]
#[path = "robot_observer_tests.rs"]
mod tests;
