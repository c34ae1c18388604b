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

/// How far `r` lies outside its band `(lo, hi)`, in band widths (0 inside): the joints' bands
/// differ in width, and isolation compares them on one scale.
fn band_excess(r: f64, (lo, hi): (f64, f64)) -> f64 {
    (r - hi).max(lo - r).max(0.0) / (hi - lo)
}

impl Diagnoser for Observer {
    // Over 80 lines on purpose: one tick in stage order (momentum residual, state residuals,
    // detection, isolation window, α̂, clearing), each stage reading the one before; split up,
    // the order that the lockstep equivalence depends on would be spread over five functions.
    fn step(&mut self, s: &StateSample, prev_torque: &TorqueSample) -> FdiSample {
        let k = s.header.tick;
        let mut out = crate::diagnoser::blank_output(s, self.instance, METHOD_ID);
        let prev = match self.prev.replace(*s) {
            Some(prev) if prev.header.tick.wrapping_add(1) == k => prev,
            _ => {
                // First tick, or a state missed: restart the observer from here.
                self.momentum.restart(s);
                self.r = Vector2::zeros();
                return out;
            }
        };
        let (tau_prev, _) = crate::diagnoser::interval_torque(s, prev_torque);
        let tau = Vector2::from(tau_prev);
        self.r = self.momentum.update(&prev, s, tau_prev);

        let (q_hat, qd_hat) = self.predict(&prev, tau_prev);
        let res = self.detector.residuals(s.q, s.qd, q_hat, qd_hat);
        out.r_q = res.r_q;
        out.r_qd = res.r_qd;
        out.r_q_dot = res.r_q_dot;
        out.f_hat = [-self.r[0], -self.r[1]];
        out.valid = 1;

        let m = &self.model;
        let outside = |j: usize| band_excess(self.r[j], m.momentum[j]);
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

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Header;

    const Q: [f64; 2] = [0.4, -0.7];
    const WIDE: (f64, f64) = (-1e3, 1e3);

    /// Momentum bands of ±0.5 N·m, state-residual bands too wide to alarm: the momentum
    /// residual alone decides.
    fn model() -> ObserverModel {
        ObserverModel {
            residuals: Thresholds {
                r_q: [WIDE; 2],
                r_qd: [WIDE; 2],
                r_q_dot: [WIDE; 2],
            },
            momentum: [(-0.5, 0.5); 2],
            ..ObserverModel::uncalibrated()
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

    /// The arm held at rest at `Q`: it applies the gravity torque, so a joint that lost α of its
    /// torque is commanded G/(1 − α) (the signature a real arm shows, with no dynamics to
    /// simulate).
    fn holding(k: u64, alpha: [f64; 2]) -> TorqueSample {
        let g = ArmParams::default().gravity(&Vector2::new(Q[0], Q[1]));
        TorqueSample {
            header: Header::new(k, 0),
            tau: [g[0] / (1.0 - alpha[0]), g[1] / (1.0 - alpha[1])],
            ..Default::default()
        }
    }

    /// Runs ticks `from..to` with the losses `alpha`; returns every output.
    fn run(o: &mut Observer, from: u64, to: u64, alpha: [f64; 2]) -> Vec<FdiSample> {
        (from..to)
            .map(|k| o.step(&state(k), &holding(k.wrapping_sub(1), alpha)))
            .collect()
    }

    fn lost(alpha: f64, j: usize) -> f64 {
        let g = ArmParams::default().gravity(&Vector2::new(Q[0], Q[1]));
        g[j] / (1.0 - alpha) - g[j]
    }

    #[test]
    fn a_healthy_arm_gives_zero_residuals_and_no_alarm() {
        let mut o = Observer::new(model(), 3);
        let out = run(&mut o, 0, 400, [0.0; 2]);
        // The first tick has no predecessor: a restart, no valid output.
        assert_eq!(out[0].valid, 0);
        assert_eq!((out[0].header.instance, out[0].method), (3, METHOD_ID));
        for f in &out[1..] {
            assert_eq!((f.valid, f.alarm, f.isolated_joint), (1, 0, 0), "{f:?}");
            assert_eq!(f.detection_tick, NO_TICK);
            for v in f.r_q.iter().chain(&f.r_qd).chain(&f.f_hat) {
                assert!(v.abs() < 1e-9, "{f:?}");
            }
        }
    }

    #[test]
    fn the_momentum_residual_estimates_the_lost_torque_per_joint() {
        let mut o = Observer::new(ObserverModel::uncalibrated(), 0);
        let out = run(&mut o, 0, 100, [0.3, 0.0]);
        // After 1 s (20 time constants of 1/K_O) f̂ is the torque lost on joint 1 and none on
        // joint 2; the nominal one-step prediction under the commanded torque runs ahead of the
        // arm that did not move, so the state residuals are negative on joint 1.
        let last = out.last().unwrap();
        assert!((last.f_hat[0] - lost(0.3, 0)).abs() < 1e-6, "{last:?}");
        assert!(last.f_hat[1].abs() < 1e-6, "{last:?}");
        assert!(last.r_qd[0] * lost(0.3, 0).signum() < 0.0, "{last:?}");
        // A first-order lag: halfway to the loss after ln 2 / K_O, not at once.
        let early = &out[2];
        assert!(early.f_hat[0].abs() < lost(0.3, 0).abs() * 0.5, "{early:?}");
        // Uncalibrated bands never alarm.
        assert!(out.iter().all(|f| f.alarm == 0));
    }

    #[test]
    fn a_loss_is_detected_isolated_estimated_and_cleared_then_the_other_joint_isolated() {
        let m = model();
        let mut o = Observer::new(m, 0);
        run(&mut o, 0, 300, [0.0; 2]);
        // Joint 1 loses 30 % at tick 300: the alarm within a few ticks, the isolation after the
        // window (0.3 s), α̂ near 0.3 once the forgetting (1 s) has seen enough of it.
        let out = run(&mut o, 300, 500, [0.3, 0.0]);
        let det = out.iter().position(|f| f.alarm == 1).expect("an alarm");
        assert!(det < 5, "alarm {det} ticks after the fault");
        assert_eq!(out[det].detection_tick, 300 + det as u64);
        assert_eq!(out[det].isolated_joint, 0, "isolated before its window");
        let iso = out.iter().position(|f| f.isolated_joint != 0).unwrap();
        assert_eq!(out[iso].isolated_joint, 1);
        let window = (m.isolation_window_s / DT).round() as usize;
        assert!(
            iso.abs_diff(det + window) <= 1,
            "isolated at {iso}, alarm at {det}"
        );
        assert!(out[det..]
            .iter()
            .all(|f| f.alarm == 1 && f.detection_tick == out[det].detection_tick));
        let last = out.last().unwrap();
        assert!((last.alpha_hat[0] - 0.3).abs() < 0.05, "{last:?}");
        assert_eq!(last.alpha_hat[1], 0.0);
        // The fault clears: after clear_after_s of the residual inside its band, no alarm.
        let out = run(&mut o, 500, 900, [0.0; 2]);
        // The residual first decays into its band (a lag of 1/K_O), then stays there for
        // clear_after_s.
        let clear = out.iter().position(|f| f.alarm == 0).expect("cleared");
        let quiet = out.iter().position(|f| f.f_hat[0].abs() <= 0.5).unwrap();
        let after = (m.clear_after_s / DT).round() as usize;
        assert!(
            clear.abs_diff(quiet + after) <= 1,
            "cleared {clear} ticks after the fault ended, quiet from {quiet}"
        );
        assert_eq!(out[clear].isolated_joint, 0);
        assert_eq!(out[clear].alpha_hat, [0.0; 2]);
        assert_eq!(out[clear].detection_tick, NO_TICK);
        assert!(out[clear..].iter().all(|f| f.alarm == 0));
        // Re-armed: a loss on joint 2 now is isolated to joint 2.
        let out = run(&mut o, 900, 1100, [0.0, 0.4]);
        let last = out.last().unwrap();
        assert_eq!((last.alarm, last.isolated_joint), (1, 2), "{last:?}");
        assert!(last.detection_tick >= 900, "{last:?}");
        assert!((last.alpha_hat[1] - 0.4).abs() < 0.05, "{last:?}");
        assert_eq!(last.alpha_hat[0], 0.0);
    }

    #[test]
    fn a_fault_that_comes_back_before_the_clearing_time_keeps_the_alarm() {
        let m = model();
        let mut o = Observer::new(m, 0);
        run(&mut o, 0, 300, [0.0; 2]);
        run(&mut o, 300, 500, [0.3, 0.0]);
        // Healthy for less than clear_after_s, then the loss again, then healthy again: the
        // quiet time starts over, so the alarm holds until clear_after_s after the last loss.
        let short = (m.clear_after_s / DT) as u64 - 50;
        let out = run(&mut o, 500, 500 + short, [0.0; 2]);
        assert!(out.iter().all(|f| f.alarm == 1));
        run(&mut o, 500 + short, 520 + short, [0.3, 0.0]);
        let out = run(&mut o, 520 + short, 520 + 2 * short, [0.0; 2]);
        assert!(out.iter().all(|f| f.alarm == 1 && f.isolated_joint == 1));
    }

    #[test]
    fn nothing_alarms_before_arming_and_only_a_state_gap_restarts_the_observer() {
        let mut o = Observer::new(model(), 0);
        let arm = (ARM_AFTER_S / DT).round() as u64;
        let out = run(&mut o, 0, arm - 1, [0.5, 0.0]);
        assert!(out.iter().all(|f| f.alarm == 0), "armed before ARM_AFTER_S");
        let out = run(&mut o, arm - 1, arm + 5, [0.5, 0.0]);
        assert!(out.iter().any(|f| f.alarm == 1), "not armed at ARM_AFTER_S");
        // A gap of a tick: the output at the gap is not valid, and the observer starts over.
        let mut o = Observer::new(ObserverModel::uncalibrated(), 0);
        run(&mut o, 0, 100, [0.3, 0.0]);
        let f = o.step(&state(101), &holding(100, [0.3, 0.0]));
        assert_eq!(f.valid, 0);
        let f = o.step(&state(102), &holding(101, [0.3, 0.0]));
        assert_eq!(f.valid, 1);
        assert!(
            f.f_hat[0].abs() < lost(0.3, 0).abs() * 0.5,
            "not restarted: {f:?}"
        );
        // A torque of another tick than the previous one (lost or late) is not a gap: the
        // observer integrates the torque the plant says it applied, and goes on.
        let before = run(&mut o, 103, 400, [0.3, 0.0]).pop().unwrap();
        let mut s = state(400);
        s.tau_cmd_prev = holding(399, [0.3, 0.0]).tau;
        let f = o.step(&s, &holding(398, [0.3, 0.0]));
        assert_eq!(f.valid, 1);
        let moved = (f.f_hat[0] - before.f_hat[0]).abs();
        assert!(moved < 1e-3 * lost(0.3, 0).abs(), "moved {moved}: {f:?}");
    }

    #[test]
    fn a_state_residual_alarm_the_momentum_never_confirms_isolates_nothing() {
        let mut m = model();
        m.momentum = [(f64::NEG_INFINITY, f64::INFINITY); 2];
        m.residuals.r_qd = [(-1e-6, 1e-6); 2];
        let mut o = Observer::new(m, 0);
        run(&mut o, 0, 300, [0.0; 2]);
        let out = run(&mut o, 300, 400, [0.3, 0.0]);
        assert!(out[5..]
            .iter()
            .all(|f| f.alarm == 1 && f.isolated_joint == 0));
        assert_eq!(out.last().unwrap().alpha_hat, [0.0; 2]);
    }

    #[test]
    fn the_band_excess_is_the_distance_outside_in_band_widths() {
        let band = (-1.5, 0.5);
        assert_eq!(band_excess(1.0, band), 0.25);
        assert_eq!(band_excess(-2.5, band), 0.5);
        for inside in [-1.5, -0.3, 0.5] {
            assert_eq!(band_excess(inside, band), 0.0);
        }
        let open = (f64::NEG_INFINITY, f64::INFINITY);
        assert_eq!(band_excess(1e300, open), 0.0);
    }

    /// The one-step prediction is the nominal model over one tick under the torque of the tick
    /// before: on an arm that moves exactly as that model says, every state residual is zero to
    /// the bit (a held arm would not show a wrong step length).
    #[test]
    fn an_arm_moving_as_the_nominal_model_gives_zero_state_residuals() {
        let arm = ArmParams::default();
        let tau = Vector2::new(4.0, -1.5);
        let (mut q, mut qd) = (Vector2::new(Q[0], Q[1]), Vector2::new(0.3, -0.2));
        let mut o = Observer::new(ObserverModel::uncalibrated(), 0);
        for k in 0..50u64 {
            let s = StateSample {
                header: Header::new(k, 0),
                t: k as f64 * DT,
                q: [q[0], q[1]],
                qd: [qd[0], qd[1]],
                ..Default::default()
            };
            let prev = TorqueSample {
                header: Header::new(k.wrapping_sub(1), 0),
                tau: [tau[0], tau[1]],
                ..Default::default()
            };
            let f = o.step(&s, &prev);
            if k > 0 {
                assert_eq!(
                    (f.valid, f.r_q, f.r_qd, f.r_q_dot),
                    (1, [0.0; 2], [0.0; 2], [0.0; 2])
                );
            }
            for _ in 0..10 {
                (q, qd) = arm::rk4::step(0.0, DT / 10.0, q, qd, |_, q, qd| {
                    arm.forward(q, qd, &tau, &[1.0; 3])
                });
            }
        }
        assert!((q[0] - Q[0]).abs() > 0.1, "the arm did not move: {q:?}");
    }

    /// A loss present from the start raises the alarm at the arming tick itself
    /// (t = ARM_AFTER_S), and the isolation comes exactly one window later.
    #[test]
    fn the_alarm_comes_at_the_arming_tick_and_the_isolation_one_window_later() {
        let m = model();
        let mut o = Observer::new(m, 0);
        let arm = (ARM_AFTER_S / DT).round() as usize;
        let window = (m.isolation_window_s / DT).round() as usize;
        let out = run(&mut o, 0, (arm + window + 5) as u64, [0.5, 0.0]);
        assert_eq!(out.iter().position(|f| f.alarm == 1), Some(arm));
        let iso = out.iter().position(|f| f.isolated_joint != 0);
        assert_eq!(iso, Some(arm + window));
        assert_eq!(out[arm + window].isolated_joint, 1);
    }

    /// A state-residual alarm the momentum does not confirm looks again over a whole new
    /// window: a loss the momentum sees later is isolated at the end of the window it falls
    /// in, not at once.
    #[test]
    fn an_unconfirmed_alarm_looks_again_one_whole_window_at_a_time() {
        let mut m = model();
        m.residuals.r_qd = [(-1e-6, 1e-6); 2];
        let mut o = Observer::new(m, 0);
        // A loss of 0.2 N·m on joint 1: inside the momentum band (±0.5), outside r_qd's.
        let x = 0.2 / lost(0.5, 0).abs();
        let small = x / (1.0 + x);
        let arm = (ARM_AFTER_S / DT).round() as usize;
        let window = (m.isolation_window_s / DT).round() as usize;
        let change = arm + window + window / 2;
        let mut out = run(&mut o, 0, change as u64, [small, 0.0]);
        out.extend(run(
            &mut o,
            change as u64,
            (arm + 4 * window) as u64,
            [0.5, 0.0],
        ));
        assert_eq!(out.iter().position(|f| f.alarm == 1), Some(arm));
        assert!(out[..change].iter().all(|f| f.isolated_joint == 0));
        let iso = out.iter().position(|f| f.isolated_joint != 0);
        assert_eq!(iso, Some(arm + 2 * window));
    }

    /// α̂ forgets with the model's time constant: 1 s after the loss grows from 30 % to 50 %
    /// (ten time constants of 0.1 s), the old loss no longer shows.
    #[test]
    fn alpha_hat_forgets_an_old_loss_with_the_models_time_constant() {
        let m = ObserverModel {
            alpha_tau_s: 0.1,
            ..model()
        };
        let mut o = Observer::new(m, 0);
        let before = run(&mut o, 0, 200, [0.3, 0.0]).pop().unwrap();
        assert_eq!(before.isolated_joint, 1);
        assert!((before.alpha_hat[0] - 0.3).abs() < 1e-3, "{before:?}");
        let after = run(&mut o, 200, 300, [0.5, 0.0]).pop().unwrap();
        assert!((after.alpha_hat[0] - 0.5).abs() < 1e-3, "{after:?}");
    }

    /// Calibration starts from the first sample's values, not from zero: bands of residuals of
    /// one sign do not reach zero.
    #[test]
    fn calibration_bands_of_one_signed_residuals_do_not_reach_zero() {
        let mut c = ObserverCalibration::default();
        for f_hat in [[-0.2, 0.1], [-0.4, 0.3]] {
            c.add(&FdiSample {
                f_hat,
                ..Default::default()
            });
        }
        assert_eq!(c.model(0.0).momentum, [(0.2, 0.4), (-0.3, -0.1)]);
    }

    #[test]
    fn calibration_bands_enclose_the_healthy_extremes_with_the_margin() {
        let mut c = ObserverCalibration::default();
        for (k, fh) in [[0.2, -0.1], [-0.4, 0.3], [0.0, 0.0]]
            .into_iter()
            .enumerate()
        {
            let f = FdiSample {
                header: Header::new(k as u64, 0),
                f_hat: fh,
                r_q: [0.01 * k as f64, 0.0],
                ..Default::default()
            };
            c.add(&f);
        }
        let m = c.model(0.5);
        // The momentum residual is −f̂: joint 1 from −0.2 to 0.4 (width 0.6), joint 2 from −0.3
        // to 0.1 (width 0.4); the margin widens each side by margin·width/2.
        let close =
            |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12;
        assert!(close(m.momentum[0], (-0.35, 0.55)), "{:?}", m.momentum);
        assert!(close(m.momentum[1], (-0.4, 0.2)), "{:?}", m.momentum);
        assert!(
            close(m.residuals.r_q[0], (-0.005, 0.025)),
            "{:?}",
            m.residuals.r_q
        );
        m.validate().unwrap();
    }

    #[test]
    fn validation_names_the_bad_value() {
        model().validate().unwrap();
        ObserverModel::uncalibrated().validate().unwrap();
        for k_o in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = ObserverModel { k_o, ..model() }.validate().unwrap_err();
            assert!(e.contains("gain"), "{e}");
        }
        let mut bad = model();
        bad.momentum[1] = (0.5, 0.5);
        assert!(bad.validate().unwrap_err().contains("ordered"));
        let mut bad = model();
        bad.residuals.r_q_dot[0] = (f64::NAN, 1.0);
        assert!(bad.validate().unwrap_err().contains("ordered"));
        let mut bad = model();
        bad.residuals.r_qd[1] = (0.0, f64::NAN);
        assert!(bad.validate().is_err());
    }
}
