//! Eq. (3): computed-torque PID on the nominal model,
//! τ = M(q)(q̈_d + Kv·ė + Kp·e + Ki·∫e) + V(q, q̇) + G(q),
//! with diagonal per-joint gains, and the controller's per-tick step.

use crate::trajectory::{Reference, Trajectory};
use arm::ArmParams;
use ipc_types::{GainsSample, Header, StateSample, TorqueSample, DT};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// Per-joint gains of eq. (3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gains {
    /// Proportional gain (1/s²).
    pub kp: [f64; 2],
    /// Integral gain (1/s³).
    pub ki: [f64; 2],
    /// Derivative gain (1/s).
    pub kv: [f64; 2],
}

impl Gains {
    pub fn uniform(kp: f64, ki: f64, kv: f64) -> Self {
        Self {
            kp: [kp; 2],
            ki: [ki; 2],
            kv: [kv; 2],
        }
    }

    /// The paper's labels read literally: Kv = 100, Kp = 20, Ki = 500. The error dynamics
    /// s³ + 100s² + 20s + 500 have poles at −99.8 and −0.075 ± 2.24j: damping ≈ 0.03.
    pub fn paper_literal() -> Self {
        Self::uniform(20.0, 500.0, 100.0)
    }

    /// The textbook pairing Kp = 100, Kv = 20, Ki = 500: poles −15.7 and −2.17 ± 5.22j. The
    /// default: it tracks eq. (10) about 40× better than the literal reading
    /// (docs/CONTROL.md has the measurement).
    pub fn damped() -> Self {
        Self::uniform(100.0, 500.0, 20.0)
    }

    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "damped" => Some(Self::damped()),
            "paper-literal" => Some(Self::paper_literal()),
            _ => None,
        }
    }

    pub fn is_valid(&self) -> bool {
        self.kp
            .iter()
            .chain(&self.ki)
            .chain(&self.kv)
            .all(|g| g.is_finite() && *g >= 0.0)
    }
}

/// Bound on |∫e| (rad·s). Far above what tracking produces (≈ 0.4 after the start transient);
/// it only keeps a long hold or a dead plant from winding the integrator up without limit.
const INTEGRAL_LIMIT: f64 = 5.0;

/// Controller state across ticks: integrator, gains in force and the next gains waiting for
/// their tick.
#[derive(Debug, Clone)]
pub struct ControllerCore {
    pub arm: ArmParams,
    pub trajectory: Trajectory,
    gains: Gains,
    comp: [f64; 2],
    gains_seq: u64,
    next: Option<GainsSample>,
    integral: [f64; 2],
    started: bool,
    /// (t0, e0, ė0) when this controller took over a moving arm mid-run (a restart): the
    /// reference is shifted onto the arm's actual state and the shift decays smoothly.
    resume: Option<(f64, [f64; 2], [f64; 2])>,
}

/// Time constant of the bumpless resume (s).
pub const RESUME_TAU_S: f64 = 0.5;

impl ControllerCore {
    pub fn new(arm: ArmParams, trajectory: Trajectory, gains: Gains) -> Self {
        Self {
            arm,
            trajectory,
            gains,
            comp: [1.0; 2],
            gains_seq: 0,
            next: None,
            integral: [0.0; 2],
            started: false,
            resume: None,
        }
    }

    pub fn gains(&self) -> Gains {
        self.gains
    }

    /// Offers a gains sample; it takes effect at the first tick ≥ its `effective_tick`. Only the
    /// newest sequence number is kept.
    pub fn offer_gains(&mut self, g: &GainsSample) {
        let newer = match &self.next {
            Some(n) => g.seq > n.seq,
            None => g.seq > self.gains_seq,
        };
        if newer {
            self.next = Some(*g);
        }
    }

    /// The waiting gains sample, if it is due at `tick`.
    fn due(&self, tick: u64) -> Option<GainsSample> {
        self.next.filter(|g| g.effective_tick <= tick)
    }

    fn take(&mut self, g: GainsSample) {
        self.gains = Gains {
            kp: g.kp,
            ki: g.ki,
            kv: g.kv,
        };
        self.comp = g.comp;
        self.gains_seq = g.seq;
        self.next = None;
    }

    /// One tick: the torque for state k. Allocation-free.
    pub fn step(&mut self, s: &StateSample) -> TorqueSample {
        let k = s.header.tick;
        let mut r = self.trajectory.at(s.t);
        if !self.started {
            self.started = true;
            if k > 0 {
                let e0 = [s.q[0] - r.q[0], s.q[1] - r.q[1]];
                let ed0 = [s.qd[0] - r.qd[0], s.qd[1] - r.qd[1]];
                self.resume = Some((s.t, e0, ed0));
            }
        }
        if let Some((t0, e0, ed0)) = self.resume {
            let a = 1.0 / RESUME_TAU_S;
            let dt = s.t - t0;
            let decay = (-a * dt).exp();
            for j in 0..2 {
                let (p, b) = (e0[j], ed0[j] + a * e0[j]);
                r.q[j] += (p + b * dt) * decay;
                r.qd[j] += (b - a * (p + b * dt)) * decay;
                r.qdd[j] += (a * a * (p + b * dt) - 2.0 * a * b) * decay;
            }
            if dt > 10.0 * RESUME_TAU_S {
                self.resume = None;
            }
        }
        let tau = self.law(k, &r, s.q, s.qd);
        TorqueSample {
            header: Header::new(k, 0),
            state_stamp_ns: s.header.stamp_ns,
            tau,
            q_ref: r.q,
            qd_ref: r.qd,
            kp: self.gains.kp,
            ki: self.gains.ki,
            kv: self.gains.kv,
            comp: self.comp,
            gains_seq: self.gains_seq,
            compute_ns: 0,
        }
    }

    /// Integrates this tick's error, applies due gains bumplessly, and returns the torque.
    fn law(&mut self, tick: u64, r: &Reference, q: [f64; 2], qd: [f64; 2]) -> [f64; 2] {
        for ((i, rq), q) in self.integral.iter_mut().zip(r.q).zip(q) {
            *i = (*i + (rq - q) * DT).clamp(-INTEGRAL_LIMIT, INTEGRAL_LIMIT);
        }
        if let Some(g) = self.due(tick) {
            let before = self.torque(r, q, qd);
            self.take(g);
            self.bumpless(r, q, qd, before);
        }
        self.torque(r, q, qd)
    }

    fn torque(&self, r: &Reference, q: [f64; 2], qd: [f64; 2]) -> [f64; 2] {
        let g = &self.gains;
        let acc = Vector2::from_fn(|j, _| {
            let (e, ed) = (r.q[j] - q[j], r.qd[j] - qd[j]);
            r.qdd[j] + g.kv[j] * ed + g.kp[j] * e + g.ki[j] * self.integral[j]
        });
        let tau = self
            .arm
            .inverse(&Vector2::new(q[0], q[1]), &Vector2::new(qd[0], qd[1]), &acc);
        [tau[0] * self.comp[0], tau[1] * self.comp[1]]
    }

    /// Bumpless transfer: sets the integrator so that the new gains and compensation give, at
    /// the switching tick, exactly the torque the old ones gave. Whatever the integrator had
    /// built up against a torque loss becomes the new compensation's job instead of being
    /// counted twice; from the next tick on the new law acts on its own.
    fn bumpless(&mut self, r: &Reference, q: [f64; 2], qd: [f64; 2], target: [f64; 2]) {
        let qv = Vector2::new(q[0], q[1]);
        let qdv = Vector2::new(qd[0], qd[1]);
        let n = self.arm.coriolis(&qv, &qdv) + self.arm.gravity(&qv);
        let want = Vector2::new(
            target[0] / self.comp[0] - n[0],
            target[1] / self.comp[1] - n[1],
        );
        // M(q) is positive definite: the 2×2 inverse exists.
        let Some(u) = self.arm.mass(&qv).try_inverse().map(|mi| mi * want) else {
            return;
        };
        let g = self.gains;
        for j in 0..2 {
            if g.ki[j] > 0.0 {
                let (e, ed) = (r.q[j] - q[j], r.qd[j] - qd[j]);
                let rest = r.qdd[j] + g.kv[j] * ed + g.kp[j] * e;
                self.integral[j] = ((u[j] - rest) / g.ki[j]).clamp(-INTEGRAL_LIMIT, INTEGRAL_LIMIT);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(k: u64, q: [f64; 2], qd: [f64; 2]) -> StateSample {
        StateSample {
            header: Header::new(k, 0),
            t: k as f64 * DT,
            q,
            qd,
            ..Default::default()
        }
    }

    #[test]
    fn on_the_reference_the_torque_is_the_inverse_dynamics() {
        let tr = Trajectory::eq10();
        let mut c = ControllerCore::new(ArmParams::default(), tr, Gains::damped());
        let r = tr.at(0.0);
        let out = c.step(&state(0, r.q, r.qd));
        let expect = ArmParams::default().inverse(
            &Vector2::new(r.q[0], r.q[1]),
            &Vector2::new(r.qd[0], r.qd[1]),
            &Vector2::new(r.qdd[0], r.qdd[1]),
        );
        assert!((out.tau[0] - expect[0]).abs() < 1e-12);
        assert!((out.tau[1] - expect[1]).abs() < 1e-12);
    }

    #[test]
    fn gains_take_effect_at_their_tick_and_the_switch_is_bumpless() {
        let tr = Trajectory::eq10();
        let mut c = ControllerCore::new(ArmParams::default(), tr, Gains::damped());
        // Build up some integral with a steady error.
        for k in 0..50 {
            c.step(&state(k, [0.0, 0.0], [0.0, 0.0]));
        }
        let mut g = GainsSample {
            header: Header::new(49, 0),
            seq: 1,
            effective_tick: 52,
            kp: [150.0, 100.0],
            ki: [1000.0, 500.0],
            kv: [30.0, 20.0],
            comp: [2.0, 1.0],
            fdi_stamp_ns: 0,
        };
        c.offer_gains(&g);
        let before = c.step(&state(50, [0.0, 0.0], [0.0, 0.0]));
        assert_eq!(before.gains_seq, 0, "applied before its tick");
        c.step(&state(51, [0.0, 0.0], [0.0, 0.0]));
        // What the old law would have commanded at tick 52.
        let mut old = c.clone();
        old.next = None;
        let expect = old.step(&state(52, [0.0, 0.0], [0.0, 0.0])).tau;
        let at = c.step(&state(52, [0.0, 0.0], [0.0, 0.0]));
        assert_eq!(at.gains_seq, 1);
        assert_eq!((at.kp[0], at.ki[0], at.comp[0]), (150.0, 1000.0, 2.0));
        for j in 0..2 {
            assert!(
                (at.tau[j] - expect[j]).abs() < 1e-9,
                "torque stepped: {:?} vs {expect:?}",
                at.tau
            );
        }
        // The new law acts from the next tick on: a different torque than the old one's.
        let next_new = c.step(&state(53, [0.0, 0.0], [0.0, 0.0])).tau;
        let next_old = old.step(&state(53, [0.0, 0.0], [0.0, 0.0])).tau;
        assert!((next_new[0] - next_old[0]).abs() > 1e-6);
        // An older sequence number is ignored.
        g.seq = 0;
        g.kp = [1.0; 2];
        c.offer_gains(&g);
        assert_eq!(c.step(&state(54, [0.0; 2], [0.0; 2])).kp[0], 150.0);
    }

    #[test]
    fn a_controller_started_mid_run_takes_over_without_a_torque_jump() {
        let tr = Trajectory::eq10();
        let arm = ArmParams::default();
        let mut c = ControllerCore::new(arm, tr, Gains::damped());
        // The arm was held by the brake at q = (−0.5, 0.2) while the reference moved on.
        let s = state(1500, [-0.5, 0.2], [0.0, 0.0]);
        let out = c.step(&s);
        let hold = arm.gravity(&Vector2::new(-0.5, 0.2));
        let r = tr.at(s.t);
        // Only the feed-forward of the blend acts at the first tick: far from the
        // M·Kp·e ≈ 5·100·0.5 N·m a fresh controller would apply at once.
        assert!(
            (out.tau[0] - hold[0]).abs() < 30.0,
            "tau {:?} vs hold {:?}",
            out.tau,
            hold
        );
        assert!((out.q_ref[0] + 0.5).abs() < 1e-12 && (out.q_ref[0] - r.q[0]).abs() > 0.1);
        // And the reference converges back onto the trajectory.
        let late = c.step(&state(1500 + 600, [0.0, 0.0], [0.0, 0.0]));
        let rl = tr.at(21.0);
        assert!((late.q_ref[0] - rl.q[0]).abs() < 1e-3);
    }

    #[test]
    fn presets_are_the_documented_gains() {
        assert_eq!(Gains::preset("paper-literal").unwrap().kv, [100.0; 2]);
        assert_eq!(Gains::preset("damped").unwrap().kp, [100.0; 2]);
        assert!(Gains::preset("nope").is_none());
    }

    fn v2(a: [f64; 2]) -> Vector2<f64> {
        Vector2::new(a[0], a[1])
    }

    fn close(a: [f64; 2], b: [f64; 2], tol: f64) -> bool {
        (0..2).all(|j| (a[j] - b[j]).abs() <= tol * (1.0 + b[j].abs()))
    }

    /// Eq. (3) written out: τ = comp ⊙ (M(q)(q̈_d + Kv·ė + Kp·e + Ki·∫e) + V + G).
    fn eq3(
        g: &Gains,
        comp: [f64; 2],
        r: &Reference,
        q: [f64; 2],
        qd: [f64; 2],
        int: [f64; 2],
    ) -> [f64; 2] {
        let acc = Vector2::from_fn(|j, _| {
            r.qdd[j] + g.kv[j] * (r.qd[j] - qd[j]) + g.kp[j] * (r.q[j] - q[j]) + g.ki[j] * int[j]
        });
        let tau = ArmParams::default().inverse(&v2(q), &v2(qd), &acc);
        [tau[0] * comp[0], tau[1] * comp[1]]
    }

    fn uneven() -> Gains {
        Gains {
            kp: [100.0, 60.0],
            ki: [500.0, 300.0],
            kv: [20.0, 12.0],
        }
    }

    #[test]
    fn the_law_is_eq3_with_a_rectangle_rule_integral_bounded_both_ways() {
        let tr = Trajectory::eq10();
        let g = uneven();
        let mut c = ControllerCore::new(ArmParams::default(), tr, g);
        // Held far off the reference (e ≈ −2.2 and +2.5 rad): the integral hits −5 and +5.
        let (q, qd) = ([3.0, -2.5], [0.4, -0.3]);
        let mut int = [0.0; 2];
        for k in 0..400 {
            let out = c.step(&state(k, q, qd));
            let r = tr.at(k as f64 * DT);
            // A fresh start at tick 0 follows the trajectory itself (no take-over blend).
            assert_eq!((out.q_ref, out.qd_ref), (r.q, r.qd));
            for j in 0..2 {
                int[j] = (int[j] + (r.q[j] - q[j]) * DT).clamp(-INTEGRAL_LIMIT, INTEGRAL_LIMIT);
            }
            let expect = eq3(&g, [1.0; 2], &r, q, qd, int);
            assert!(
                close(out.tau, expect, 1e-12),
                "tick {k}: {:?} vs {expect:?}",
                out.tau
            );
        }
        assert_eq!(int, [-INTEGRAL_LIMIT, INTEGRAL_LIMIT]);
    }

    #[test]
    fn the_compensation_multiplies_each_joint_torque() {
        let tr = Trajectory::eq10();
        let mut c = ControllerCore::new(ArmParams::default(), tr, Gains::damped());
        let g = Gains {
            kp: [80.0, 50.0],
            ki: [0.0; 2],
            kv: [15.0, 10.0],
        };
        c.offer_gains(&GainsSample {
            header: Header::new(0, 0),
            seq: 1,
            effective_tick: 5,
            kp: g.kp,
            ki: g.ki,
            kv: g.kv,
            comp: [2.0, 1.25],
            fdi_stamp_ns: 0,
        });
        let (q, qd) = ([0.5, 0.3], [-0.2, 0.1]);
        for k in 0..10 {
            let out = c.step(&state(k, q, qd));
            if k > 5 {
                let expect = eq3(&g, [2.0, 1.25], &tr.at(k as f64 * DT), q, qd, [0.0; 2]);
                assert!(
                    close(out.tau, expect, 1e-12),
                    "tick {k}: {:?} vs {expect:?}",
                    out.tau
                );
                assert_eq!((out.gains_seq, out.comp), (1, [2.0, 1.25]));
            }
        }
        assert_eq!(c.gains(), g);
    }

    #[test]
    fn the_switch_is_bumpless_on_both_joints_of_a_moving_arm() {
        let tr = Trajectory::eq10();
        let mut c = ControllerCore::new(ArmParams::default(), tr, Gains::damped());
        let moving = |k: u64| {
            let r = tr.at(k as f64 * DT);
            state(
                k,
                [r.q[0] + 0.05, r.q[1] - 0.03],
                [r.qd[0] - 0.1, r.qd[1] + 0.2],
            )
        };
        for k in 0..50 {
            c.step(&moving(k));
        }
        c.offer_gains(&GainsSample {
            header: Header::new(49, 0),
            seq: 1,
            effective_tick: 50,
            kp: [150.0, 80.0],
            ki: [1000.0, 250.0],
            kv: [30.0, 10.0],
            comp: [2.0, 1.25],
            fdi_stamp_ns: 0,
        });
        let mut old = c.clone();
        old.next = None;
        let expect = old.step(&moving(50)).tau;
        let at = c.step(&moving(50));
        assert_eq!(at.gains_seq, 1);
        assert!(close(at.tau, expect, 1e-9), "{:?} vs {expect:?}", at.tau);
        assert!(c.integral.iter().all(|i| i.abs() < INTEGRAL_LIMIT));
        let (a, b) = (c.step(&moving(51)).tau, old.step(&moving(51)).tau);
        assert!((a[0] - b[0]).abs() > 1e-6 && (a[1] - b[1]).abs() > 1e-6);
    }

    #[test]
    fn a_take_over_blend_is_its_own_derivative_and_ends_on_the_trajectory() {
        let tr = Trajectory::eq10();
        let arm = ArmParams::default();
        let mut c = ControllerCore::new(arm, tr, Gains::damped());
        let k0 = 1500;
        let (q0, qd0) = ([-0.5, 0.2], [0.3, -0.4]);
        let first = c.step(&state(k0, q0, qd0));
        // The blended reference starts on the arm's actual state.
        assert!(close(first.q_ref, q0, 1e-12) && close(first.qd_ref, qd0, 1e-12));
        // Keep the arm exactly on the blended reference: e = ė = 0, so τ = M·q̈_ref + V + G,
        // which gives q̈_ref back.
        let (mut qs, mut qds, mut qdds) = (vec![first.q_ref], vec![first.qd_ref], vec![]);
        for k in k0 + 1..k0 + 100 {
            let r = c.clone().step(&state(k, [0.0; 2], [0.0; 2]));
            let out = c.step(&state(k, r.q_ref, r.qd_ref));
            let qdd = arm.forward(&v2(r.q_ref), &v2(r.qd_ref), &v2(out.tau), &[1.0; 3]);
            qs.push(r.q_ref);
            qds.push(r.qd_ref);
            qdds.push([qdd[0], qdd[1]]);
        }
        // Central differences: q_ref' = qd_ref and qd_ref' = qdd_ref (O(DT²) ≈ 1e-4 here).
        for i in 1..qs.len() - 1 {
            for j in 0..2 {
                let dq = (qs[i + 1][j] - qs[i - 1][j]) / (2.0 * DT);
                let dqd = (qds[i + 1][j] - qds[i - 1][j]) / (2.0 * DT);
                assert!(
                    (dq - qds[i][j]).abs() < 2e-3,
                    "tick {i} joint {j}: {dq} vs {}",
                    qds[i][j]
                );
                assert!(
                    (dqd - qdds[i - 1][j]).abs() < 2e-2,
                    "tick {i} joint {j}: {dqd} vs {}",
                    qdds[i - 1][j]
                );
            }
        }
        // The shift is dropped at the first tick past 10 time constants: from the next tick on
        // the reference is the trajectory exactly.
        c.step(&state(k0 + 600, [0.0; 2], [0.0; 2]));
        let late = c.step(&state(k0 + 601, [0.0; 2], [0.0; 2]));
        let r = tr.at((k0 + 601) as f64 * DT);
        assert_eq!((late.q_ref, late.qd_ref), (r.q, r.qd));
    }

    #[test]
    fn only_a_newer_sequence_number_replaces_the_gains() {
        let tr = Trajectory::eq10();
        let sample = |seq, effective_tick, kp| GainsSample {
            header: Header::new(0, 0),
            seq,
            effective_tick,
            kp: [kp; 2],
            ki: [500.0; 2],
            kv: [20.0; 2],
            comp: [1.0; 2],
            fdi_stamp_ns: 0,
        };
        let mut c = ControllerCore::new(ArmParams::default(), tr, Gains::damped());
        c.offer_gains(&sample(2, 10, 200.0));
        c.offer_gains(&sample(1, 5, 150.0));
        c.offer_gains(&sample(3, 12, 300.0));
        let kp: Vec<f64> = (0..15)
            .map(|k| c.step(&state(k, [0.0; 2], [0.0; 2])).kp[0])
            .collect();
        assert_eq!(kp[11], 100.0, "an older or replaced sample took effect");
        assert_eq!(kp[12], 300.0);
    }

    #[test]
    fn the_gains_in_force_offered_again_change_nothing() {
        // In lockstep the supervisor acknowledges every tick with the gains in force.
        let tr = Trajectory::eq10();
        let mut plain = ControllerCore::new(ArmParams::default(), tr, Gains::damped());
        let mut acked = plain.clone();
        let ack = GainsSample {
            header: Header::new(0, 0),
            seq: 0,
            effective_tick: 0,
            kp: [100.0; 2],
            ki: [500.0; 2],
            kv: [20.0; 2],
            comp: [1.0; 2],
            fdi_stamp_ns: 0,
        };
        for k in 0..200 {
            let s = state(k, [0.1 + 0.001 * k as f64, -0.2], [0.05, 0.1]);
            acked.offer_gains(&GainsSample {
                effective_tick: k,
                ..ack
            });
            assert_eq!(acked.step(&s).tau, plain.step(&s).tau, "tick {k}");
        }
    }

    #[test]
    fn gains_must_be_finite_and_non_negative() {
        assert!(Gains::damped().is_valid() && Gains::uniform(0.0, 0.0, 0.0).is_valid());
        let p = Gains::paper_literal();
        assert_eq!((p.kp, p.ki, p.kv), ([20.0; 2], [500.0; 2], [100.0; 2]));
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let mut g = Gains::damped();
            g.ki[1] = bad;
            assert!(!g.is_valid(), "{bad}");
        }
    }
}
