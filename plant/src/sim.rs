//! The plant's state and its tick: ZOH torque over [t_k, t_{k+1}], integrated by RK4 at a finer
//! fixed step. Pure (no I/O, no clock, no allocation), so the process, the in-process closed loop
//! and the training-data generator run exactly the same arithmetic.
//!
//! With a realistic [`PlantProfile`], each sub-step passes the command through the actuator
//! (limit, fault, ripple, noise), integrates the true arm (mismatched parameters, friction) and
//! samples the encoders; the published q, q̇ are the measurements, the true state rides along for
//! the recording. With the ideal profile every one of those paths is skipped.

use crate::actuator::Actuator;
use crate::fault::{FaultError, FaultFamily, FaultShape, FaultState};
use crate::friction::FrictionSpec;
use crate::profile::{PlantProfile, ProfileError};
use crate::safety::{Safety, SafetyPolicy};
use crate::sensing::Encoder;
use crate::uncertainty::Uncertainty;
use arm::ArmParams;
use ipc_types::{FaultCommand, Header, StateSample, DT, NO_TICK};
use nalgebra::Vector2;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantConfig {
    /// The nominal arm: what the controller and the fdi know (the paper's values by default).
    /// The plant integrates [`PlantConfig::true_arm`], which is this one off by the profile's
    /// mismatch.
    pub arm: ArmParams,
    pub q0: [f64; 2],
    pub qd0: [f64; 2],
    /// Seed of the eq. (8) uncertainty.
    pub uncertainty_seed: u64,
    /// Bound of the uncertainty (0.05 = the paper's 5 %; 0 = nominal plant).
    pub uncertainty_bound: f64,
    /// RK4 sub-steps per 10 ms tick (10 = 1 kHz).
    pub substeps: u32,
    pub safety: SafetyPolicy,
    /// Sensing, actuator, friction and parameter mismatch (default: the ideal plant).
    pub profile: PlantProfile,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            arm: ArmParams::default(),
            q0: [0.1, 0.0],
            qd0: [0.0, 0.0],
            uncertainty_seed: 1,
            uncertainty_bound: 0.05,
            substeps: 10,
            safety: SafetyPolicy::default(),
            profile: PlantProfile::ideal(),
        }
    }
}

impl PlantConfig {
    /// The model the controller and the fdi are to be given.
    pub fn nominal_arm(&self) -> ArmParams {
        self.arm
    }

    /// The arm the plant integrates.
    pub fn true_arm(&self) -> ArmParams {
        self.profile.mismatch.true_arm(&self.arm)
    }

    pub fn validate(&self) -> Result<(), ProfileError> {
        self.profile.validate()
    }
}

#[derive(Debug, Clone)]
pub struct PlantSim {
    pub cfg: PlantConfig,
    /// The true arm (the nominal one with the ideal profile).
    arm: ArmParams,
    unc: Uncertainty,
    /// The uncertainty's factors at the end of the last RK4 step, keyed by that time's bits.
    unc_end: (u64, [f64; 3]),
    q: Vector2<f64>,
    qd: Vector2<f64>,
    tick: u64,
    faults: FaultState,
    safety: Safety,
    last_tau: [f64; 2],
    tau_cmd_prev: [f64; 2],
    tau_applied_prev: [f64; 2],
    torque_tick_prev: u64,
    misses: u64,
    /// None: the true state is published.
    encoder: Option<Encoder>,
    /// None: the command times (1 − α) is applied.
    actuator: Option<Actuator>,
    /// None: no friction.
    friction: Option<FrictionSpec>,
}

impl PlantSim {
    pub fn new(cfg: PlantConfig) -> Self {
        let unc = if cfg.uncertainty_bound > 0.0 {
            Uncertainty::seeded(cfg.uncertainty_seed, cfg.uncertainty_bound)
        } else {
            Uncertainty::none()
        };
        let p = &cfg.profile;
        let h = DT / cfg.substeps.max(1) as f64;
        Self {
            arm: cfg.true_arm(),
            unc_end: (f64::NAN.to_bits(), [1.0; 3]),
            unc,
            q: Vector2::new(cfg.q0[0], cfg.q0[1]),
            qd: Vector2::new(cfg.qd0[0], cfg.qd0[1]),
            tick: 0,
            faults: FaultState::default(),
            safety: Safety::new(cfg.safety),
            last_tau: [0.0; 2],
            tau_cmd_prev: [0.0; 2],
            tau_applied_prev: [0.0; 2],
            torque_tick_prev: NO_TICK,
            misses: 0,
            encoder: (!p.encoder.is_off())
                .then(|| Encoder::new(&p.encoder, p.seed, h, cfg.q0, cfg.qd0)),
            actuator: (!p.actuator.is_off()).then(|| Actuator::new(&p.actuator, p.seed)),
            friction: (!p.friction.is_off()).then_some(p.friction),
            cfg,
        }
    }

    /// Continues a simulation from a recorded state at tick `tick` (a restarted plant process
    /// picks up where the dead one left off, instead of snapping the arm back to q(0)). The
    /// encoders and the velocity estimate restart there too.
    pub fn resume(&mut self, tick: u64, q: [f64; 2], qd: [f64; 2]) {
        self.tick = tick;
        self.q = Vector2::new(q[0], q[1]);
        self.qd = Vector2::new(qd[0], qd[1]);
        if let Some(e) = self.encoder.as_mut() {
            e.reset(q, qd);
        }
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated time of the current tick (s). Computed from the tick count, never accumulated,
    /// so it carries no rounding drift.
    pub fn time(&self) -> f64 {
        self.tick as f64 * DT
    }

    /// True joint positions.
    pub fn q(&self) -> [f64; 2] {
        [self.q[0], self.q[1]]
    }

    /// True joint velocities.
    pub fn qd(&self) -> [f64; 2] {
        [self.qd[0], self.qd[1]]
    }

    /// Measured joint positions (the true ones with the ideal profile).
    pub fn q_measured(&self) -> [f64; 2] {
        self.encoder.as_ref().map_or(self.q(), |e| e.position())
    }

    /// Measured joint velocities (the true ones with the ideal profile).
    pub fn qd_measured(&self) -> [f64; 2] {
        self.encoder.as_ref().map_or(self.qd(), |e| e.velocity())
    }

    /// The arm the plant integrates.
    pub fn true_arm(&self) -> &ArmParams {
        &self.arm
    }

    pub fn deadline_misses(&self) -> u64 {
        self.misses
    }

    pub fn fault_alpha(&self) -> [f64; 2] {
        self.faults.alpha
    }

    /// The family of each joint's fault (abrupt for a healthy joint).
    pub fn fault_family(&self) -> [FaultFamily; 2] {
        self.faults.family()
    }

    pub fn safety(&self) -> &Safety {
        &self.safety
    }

    /// Queues an abrupt fault on joint 1 or 2 from `start_time` on (alpha = 0 clears it).
    pub fn schedule_fault(
        &mut self,
        joint: u32,
        alpha: f64,
        start_time: f64,
    ) -> Result<(), FaultError> {
        self.schedule_shaped_fault(joint, alpha, start_time, FaultShape::Abrupt)
    }

    /// Queues a fault of any family on joint 1 or 2 from `start_time` on.
    pub fn schedule_shaped_fault(
        &mut self,
        joint: u32,
        alpha: f64,
        start_time: f64,
        shape: FaultShape,
    ) -> Result<(), FaultError> {
        self.faults
            .schedule_shaped(joint, alpha, start_time, shape)?;
        self.faults.update(self.time());
        Ok(())
    }

    /// Queues a fault command as it came over the bus.
    pub fn schedule_command(&mut self, c: &FaultCommand) -> Result<(), FaultError> {
        let shape = FaultShape::from_command(c)?;
        self.schedule_shaped_fault(c.joint, c.alpha, c.start_time, shape)
    }

    /// The state sample for the current tick (timestamps are the caller's).
    pub fn state_sample(&self) -> StateSample {
        StateSample {
            header: Header::new(self.tick, 0),
            t: self.time(),
            q: self.q_measured(),
            qd: self.qd_measured(),
            tau_cmd_prev: self.tau_cmd_prev,
            tau_applied_prev: self.tau_applied_prev,
            fault_alpha: self.faults.alpha,
            torque_tick_prev: self.torque_tick_prev,
            deadline_misses: self.misses,
            safety_mode: self.safety.mode as u64,
            q_true: self.q(),
            qd_true: self.qd(),
            ..Default::default()
        }
    }

    /// Advances one tick. `torque` is the controller's answer to this tick, or None when it missed
    /// the budget (the safety policy then chooses the torque, from what the sensors report).
    pub fn advance(&mut self, torque: Option<[f64; 2]>) {
        if torque.is_none() {
            self.misses += 1;
        }
        let tau = self.safety.choose(
            torque,
            self.last_tau,
            self.q_measured(),
            self.qd_measured(),
            &self.cfg.arm,
        );
        self.torque_tick_prev = if torque.is_some() { self.tick } else { NO_TICK };
        self.tau_cmd_prev = tau;
        self.last_tau = tau;
        let t0 = self.time();
        let n = self.cfg.substeps.max(1);
        let h = DT / n as f64;
        let mut applied = [0.0; 2];
        for i in 0..n {
            let t = t0 + i as f64 * h;
            let scale = {
                self.faults.update(t);
                self.faults.torque_scale()
            };
            applied = match self.actuator.as_mut() {
                Some(a) => a.apply(tau, scale, [self.q[0], self.q[1]]),
                None => [tau[0] * scale[0], tau[1] * scale[1]],
            };
            self.rk4(t, h, &Vector2::new(applied[0], applied[1]));
            if let Some(e) = self.encoder.as_mut() {
                e.sample([self.q[0], self.q[1]], [self.qd[0], self.qd[1]]);
            }
        }
        self.tau_applied_prev = applied;
        self.tick += 1;
        self.faults.update(self.time());
    }

    fn rk4(&mut self, t: f64, h: f64, tau: &Vector2<f64>) {
        let arm = &self.arm;
        let unc = &self.unc;
        let friction = self.friction;
        // RK4 evaluates the dynamics at t, twice at t + h/2 and at t + h, and the uncertainty's
        // nine sines depend on time alone: each distinct time computes them once. The values are
        // the same bits (a pure function of the same argument), a third of the sines fewer, and
        // the end of one step is often the start of the next.
        let times = [t, t + h / 2.0, t + h];
        let at_t = if self.unc_end.0 == t.to_bits() {
            self.unc_end.1
        } else {
            unc.factors(t)
        };
        let k = [at_t, unc.factors(times[1]), unc.factors(times[2])];
        self.unc_end = (times[2].to_bits(), k[2]);
        let factors = |s: f64| match times.iter().position(|x| x.to_bits() == s.to_bits()) {
            Some(i) => k[i],
            None => unc.factors(s),
        };
        // Friction acts in the true dynamics only: the nominal model never sees it.
        (self.q, self.qd) = arm::rk4::step(t, h, self.q, self.qd, |s, q, qd| match &friction {
            Some(fr) => arm.forward(q, qd, &(tau - fr.torque(qd)), &factors(s)),
            None => arm.forward(q, qd, tau, &factors(s)),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::friction::FrictionSpec;

    fn conservative() -> PlantConfig {
        PlantConfig {
            arm: ArmParams {
                g: 0.0,
                ..Default::default()
            },
            q0: [0.3, -0.5],
            qd0: [1.0, -0.7],
            uncertainty_bound: 0.0,
            ..Default::default()
        }
    }

    #[test]
    fn energy_is_conserved_without_gravity_and_torque() {
        let mut p = PlantSim::new(conservative());
        let arm = p.cfg.arm;
        let e0 = arm.kinetic_energy(&p.q, &p.qd);
        let mut worst: f64 = 0.0;
        for _ in 0..1000 {
            p.advance(Some([0.0, 0.0]));
            let e = arm.kinetic_energy(&p.q, &p.qd);
            worst = worst.max(((e - e0) / e0).abs());
        }
        assert!(worst < 1e-6, "relative energy drift {worst:e} over 10 s");
        // The motion is not trivial: the links actually moved.
        assert!((p.q()[0] - 0.3).abs() > 1.0);
    }

    #[test]
    fn total_energy_with_gravity_is_conserved_too() {
        let mut cfg = conservative();
        cfg.arm.g = 9.81;
        let mut p = PlantSim::new(cfg);
        let arm = p.cfg.arm;
        let e = |p: &PlantSim| arm.kinetic_energy(&p.q, &p.qd) + arm.potential_energy(&p.q);
        let e0 = e(&p);
        for _ in 0..1000 {
            p.advance(Some([0.0, 0.0]));
        }
        assert!(((e(&p) - e0) / e0.abs()).abs() < 1e-5);
    }

    #[test]
    fn fault_scales_applied_torque_exactly_after_t_and_not_before() {
        for joint in [1u32, 2] {
            let mut p = PlantSim::new(PlantConfig::default());
            let alpha = 0.3;
            let fault_tick = 50u64;
            p.schedule_fault(joint, alpha, fault_tick as f64 * DT)
                .unwrap();
            let tau = [4.0, -2.5];
            for k in 0..100u64 {
                p.advance(Some(tau));
                let s = p.state_sample();
                let j = joint as usize - 1;
                let o = 1 - j;
                // tau_applied_prev is the torque over [t_k, t_{k+1}].
                let expect = if k >= fault_tick {
                    tau[j] * (1.0 - alpha)
                } else {
                    tau[j]
                };
                assert_eq!(s.tau_applied_prev[j], expect, "tick {k}");
                assert_eq!(s.tau_applied_prev[o], tau[o]);
                assert_eq!(
                    s.fault_alpha[j],
                    if k + 1 >= fault_tick { alpha } else { 0.0 }
                );
            }
        }
    }

    #[test]
    fn a_fault_changes_the_trajectory_only_after_its_start() {
        let mut a = PlantSim::new(PlantConfig::default());
        let mut b = PlantSim::new(PlantConfig::default());
        b.schedule_fault(1, 0.5, 0.5).unwrap();
        for k in 0..100 {
            a.advance(Some([20.0, 5.0]));
            b.advance(Some([20.0, 5.0]));
            if k < 50 {
                assert_eq!(a.q(), b.q());
            }
        }
        assert_ne!(a.q(), b.q());
    }

    #[test]
    fn bad_fault_commands_are_refused() {
        let mut p = PlantSim::new(PlantConfig::default());
        assert!(p.schedule_fault(3, 0.5, 1.0).is_err());
        assert!(p.schedule_fault(1, 1.5, 1.0).is_err());
        assert!(p.schedule_fault(1, f64::NAN, 1.0).is_err());
        assert!(p.schedule_fault(1, 0.5, f64::INFINITY).is_err());
    }

    #[test]
    fn missed_torques_hold_then_brake_and_hold_the_arm_still() {
        let mut p = PlantSim::new(PlantConfig::default());
        for _ in 0..10 {
            p.advance(Some([25.0, 8.0]));
        }
        let last = p.state_sample().tau_cmd_prev;
        for _ in 0..5 {
            p.advance(None);
            assert_eq!(p.state_sample().tau_cmd_prev, last);
            assert_eq!(p.state_sample().safety_mode, 1);
        }
        for _ in 0..300 {
            p.advance(None);
        }
        let s = p.state_sample();
        assert_eq!(s.safety_mode, 2);
        assert_eq!(s.deadline_misses, 305);
        // Held still under gravity: velocities near zero, no fall.
        assert!(
            s.qd[0].abs() < 1e-2 && s.qd[1].abs() < 1e-2,
            "qd {:?}",
            s.qd
        );
    }

    /// FNV-1a over the bits of every published q, q̇, applied torque and α of a run with two
    /// abrupt faults (one between ticks) under a state-feedback torque.
    fn ideal_trajectory_hash(cfg: PlantConfig) -> u64 {
        let mut p = PlantSim::new(cfg);
        p.schedule_fault(1, 0.4, 1.234).unwrap();
        p.schedule_fault(2, 0.25, 2.0).unwrap();
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        for _ in 0..400 {
            let s = p.state_sample();
            for x in
                s.q.iter()
                    .chain(&s.qd)
                    .chain(&s.tau_applied_prev)
                    .chain(&s.fault_alpha)
            {
                h = (h ^ x.to_bits()).wrapping_mul(0x0100_0000_01b3);
            }
            let t = s.t;
            let qr = [0.5 * t.sin(), 0.3 * (2.0 * t).cos()];
            let tau = [
                30.0 + 200.0 * (qr[0] - s.q[0]) - 20.0 * s.qd[0],
                10.0 + 100.0 * (qr[1] - s.q[1]) - 10.0 * s.qd[1],
            ];
            p.advance(Some(tau));
        }
        h
    }

    #[test]
    fn ideal_profile_reproduces_the_recorded_trajectory_bit_for_bit() {
        // Recorded before the plant profiles existed.
        assert_eq!(
            ideal_trajectory_hash(PlantConfig::default()),
            0x6f86_6f5f_7701_00f6
        );
    }

    #[test]
    fn ideal_profile_publishes_the_true_state_and_skips_every_new_path() {
        let mut p = PlantSim::new(PlantConfig::default());
        assert!(p.encoder.is_none() && p.actuator.is_none() && p.friction.is_none());
        assert_eq!(*p.true_arm(), p.cfg.nominal_arm());
        for _ in 0..50 {
            p.advance(Some([25.0, 8.0]));
            let s = p.state_sample();
            assert_eq!((s.q, s.qd), (s.q_true, s.qd_true));
        }
    }

    fn realistic() -> PlantConfig {
        PlantConfig {
            profile: PlantProfile::realistic(),
            ..Default::default()
        }
    }

    /// A state-feedback torque that holds the arm near a slow sinusoid, on measured signals.
    fn hold_law(s: &StateSample) -> [f64; 2] {
        let qr = [0.5 * s.t.sin(), 0.3 * (2.0 * s.t).cos()];
        [
            30.0 + 200.0 * (qr[0] - s.q[0]) - 20.0 * s.qd[0],
            10.0 + 100.0 * (qr[1] - s.q[1]) - 10.0 * s.qd[1],
        ]
    }

    #[test]
    fn realistic_publishes_measurements_and_keeps_the_truth_for_the_recording() {
        let run = |seed: u64| {
            let mut cfg = realistic();
            cfg.profile.seed = seed;
            let mut p = PlantSim::new(cfg);
            let mut worst_q: f64 = 0.0;
            let mut sq_qd = 0.0;
            let mut out = vec![];
            for k in 0..500 {
                let s = p.state_sample();
                worst_q = worst_q.max((s.q[0] - s.q_true[0]).abs());
                // After the start-up transient (hundreds of rad/s² in the first second, where
                // the estimate's 3 ms lag dominates).
                if k >= 100 {
                    sq_qd += (s.qd[1] - s.qd_true[1]).powi(2);
                }
                assert_eq!((s.q_true, s.qd_true), (p.q(), p.qd()));
                out.push(s.q);
                p.advance(Some(hold_law(&s)));
            }
            (out, worst_q, (sq_qd / 400.0).sqrt())
        };
        let (a, worst_q, rms_qd) = run(5);
        // Measured ≠ true, by what the encoder makes: σ = 50 µrad, so under 6σ over 500 samples.
        assert!(worst_q > 1e-6 && worst_q < 3e-4, "worst q error {worst_q}");
        // The estimate's noise at rest is 0.0146 rad/s (sensing tests); lag adds a little.
        assert!(rms_qd > 0.01 && rms_qd < 0.04, "rms q̇ error {rms_qd}");
        assert_eq!(run(5).0, a, "same seed, same run");
        assert_ne!(run(6).0, a, "another seed, another noise draw");
    }

    #[test]
    fn the_torque_limit_holds_in_the_plant() {
        let mut cfg = PlantConfig::default();
        cfg.profile.actuator.torque_limit = [87.0, 20.0];
        let mut p = PlantSim::new(cfg);
        p.schedule_fault(2, 0.5, 0.05).unwrap();
        for k in 0..20 {
            p.advance(Some([400.0, -150.0]));
            let s = p.state_sample();
            assert_eq!(s.tau_cmd_prev, [400.0, -150.0]);
            let j2 = if k >= 5 { -10.0 } else { -20.0 };
            assert_eq!(s.tau_applied_prev, [87.0, j2], "tick {k}");
        }
    }

    #[test]
    fn friction_takes_out_the_energy_its_stated_law_dissipates() {
        let mut cfg = conservative();
        cfg.profile.friction = FrictionSpec::realistic();
        let mut p = PlantSim::new(cfg);
        let arm = *p.true_arm();
        let fr = FrictionSpec::realistic();
        let mut e = arm.kinetic_energy(&p.q, &p.qd);
        for _ in 0..200 {
            let p0 = p.qd.dot(&fr.torque(&p.qd));
            p.advance(Some([0.0, 0.0]));
            let p1 = p.qd.dot(&fr.torque(&p.qd));
            let e1 = arm.kinetic_energy(&p.q, &p.qd);
            // Without gravity the only loss is friction power q̇ᵀτ_f (trapezoid over the tick).
            let expect = -DT * (p0 + p1) / 2.0;
            assert!(e1 < e, "friction must take energy out");
            assert!(
                ((e1 - e) / expect - 1.0).abs() < 0.01,
                "ΔE {} vs {expect}",
                e1 - e
            );
            e = e1;
        }
    }

    #[test]
    fn the_plant_integrates_the_true_arm_not_the_nominal_one() {
        let hold = |mismatch: bool| {
            let mut cfg = PlantConfig {
                q0: [0.4, 0.3],
                uncertainty_bound: 0.0,
                ..Default::default()
            };
            if mismatch {
                cfg.profile.mismatch = crate::profile::MismatchSpec::realistic();
            }
            let mut p = PlantSim::new(cfg);
            // The nominal gravity torque: what a model-based controller would hold the arm with.
            let g = p.cfg.nominal_arm().gravity(&Vector2::new(0.4, 0.3));
            for _ in 0..10 {
                p.advance(Some([g[0], g[1]]));
            }
            (p.q()[0] - 0.4).abs().max((p.q()[1] - 0.3).abs())
        };
        assert!(hold(false) < 1e-12, "nominal holds: {}", hold(false));
        // The heavier true arm sags under the nominal torque: ~½·Δτ/M·t² ≈ mrad in 0.1 s.
        assert!(hold(true) > 1e-3, "mismatched drifts: {}", hold(true));
    }

    #[test]
    fn incipient_and_intermittent_commands_shape_the_applied_torque_per_substep() {
        let mut p = PlantSim::new(PlantConfig::default());
        // Joint 1: incipient 0.6 over 0.5 s from 0.2 s; joint 2: intermittent 0.4, 0.1 s on in
        // 0.25 s from 0.305 s (between ticks).
        p.schedule_command(&FaultCommand {
            joint: 1,
            family: FaultFamily::Incipient.code(),
            alpha: 0.6,
            start_time: 0.2,
            ramp_s: 0.5,
            ..Default::default()
        })
        .unwrap();
        p.schedule_command(&FaultCommand {
            joint: 2,
            family: FaultFamily::Intermittent.code(),
            alpha: 0.4,
            start_time: 0.305,
            period_s: 0.25,
            duty: 0.4,
            ..Default::default()
        })
        .unwrap();
        let tau = [10.0, 4.0];
        for k in 0..120u64 {
            p.advance(Some(tau));
            let s = p.state_sample();
            // The applied torque reported is the last sub-step's, at t_k + 9 ms.
            let t_last = k as f64 * DT + 0.009;
            let a1 = if t_last < 0.2 {
                0.0
            } else {
                (0.6 * (t_last - 0.2) / 0.5).min(0.6)
            };
            let phase = (t_last - 0.305 + 1e-9).rem_euclid(0.25);
            let a2 = if t_last + 1e-9 >= 0.305 && phase < 0.1 {
                0.4
            } else {
                0.0
            };
            assert!(
                (s.tau_applied_prev[0] - tau[0] * (1.0 - a1)).abs() < 1e-9,
                "tick {k}"
            );
            assert_eq!(s.tau_applied_prev[1], tau[1] * (1.0 - a2), "tick {k}");
        }
        // At 1.2 s the incipient fault is complete and the intermittent one is on again
        // (1.2 − 0.305 = 0.895 = 3·0.25 + 0.145 → off; 1.18 s: 0.875 → 0.125 off too).
        assert_eq!(p.fault_alpha()[0], 0.6);
        assert_eq!(
            p.fault_family(),
            [FaultFamily::Incipient, FaultFamily::Intermittent]
        );
    }

    #[test]
    fn both_joints_faulted_at_once() {
        let mut p = PlantSim::new(PlantConfig::default());
        p.schedule_fault(1, 0.5, 0.1).unwrap();
        p.schedule_fault(2, 0.3, 0.3).unwrap();
        for _ in 0..40 {
            p.advance(Some([10.0, 5.0]));
        }
        let s = p.state_sample();
        assert_eq!(s.fault_alpha, [0.5, 0.3]);
        assert_eq!(s.tau_applied_prev, [5.0, 5.0 * (1.0 - 0.3)]);
    }

    #[test]
    fn same_seed_same_trajectory_bit_for_bit() {
        let run = || {
            let mut p = PlantSim::new(PlantConfig::default());
            for k in 0..300 {
                p.advance(Some([30.0 * (k as f64 * 0.01).cos(), 9.0]));
            }
            p.q()
        };
        assert_eq!(run(), run());
    }
}
