//! The plant for any serial arm loaded from a URDF (the `robot` crate): its rigid-body dynamics
//! with the URDF's `<dynamics damping friction>`, eq. (8)'s time-varying uncertainty generalized
//! to n joints, eq. (4)'s partial torque loss on any joint, and the drive's effort limit, under a
//! zero-order-hold torque integrated by RK4 at a fixed sub-step.
//!
//! Eq. (8) on n joints: the inertia, the velocity terms and gravity are each scaled by
//! 1 + bound·s(t) (the same seeded [`Uncertainty`] the two-link plant uses),
//! (k_M·M(q))q̈ = τ_applied − k_V·(h(q, q̇) − g(q)) − k_G·g(q) − τ_friction.
//! Coulomb friction is smoothed over ±[`COULOMB_SMOOTHING`] rad/s (a tanh): a sign function
//! would make RK4 chatter at every velocity reversal.
//!
//! Pure (no I/O, no clock) and allocation-free after [`RobotPlant::new`], so an in-process loop
//! and a process loop run the same arithmetic.

// The loops index several per-joint arrays by joint number.
#![allow(clippy::needless_range_loop)]

use crate::robot_nuisance::{FrictionDrift, Nuisances, TipContact};
use crate::uncertainty::Uncertainty;
use robot::{JointKind, Robot, Workspace, MAX_JOINTS};

pub use robot::COULOMB_SMOOTHING;

/// The tick rates the stack runs at (Hz): the paper's 100 Hz up to a 1 kHz torque interface.
pub const RATE_RANGE_HZ: (f64, f64) = (50.0, 1000.0);

/// Eq. (4) on one joint: from `start_s` on, the drive delivers (1 − α) of the command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointFault {
    /// 0-based joint index along the chain.
    pub joint: usize,
    pub alpha: f64,
    pub start_s: f64,
}

/// A point mass picked up at `start_s` and carried at `com` (m, in the tip frame) from then on:
/// the arm's own dynamics change, with no fault anywhere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipPayload {
    pub mass_kg: f64,
    pub com: [f64; 3],
    pub start_s: f64,
}

impl JointFault {
    /// `JOINT:ALPHA@T` with the joint 1-based, as a user names it (e.g. `4:0.5@3`).
    pub fn parse(s: &str) -> Result<Self, String> {
        let bad = || format!("fault '{s}' is not JOINT:ALPHA@T (e.g. 4:0.5@3)");
        let (ja, t) = s.split_once('@').ok_or_else(bad)?;
        let (j, a) = ja.split_once(':').ok_or_else(bad)?;
        let joint: usize = j.parse().ok().filter(|j| *j >= 1).ok_or_else(bad)?;
        Ok(Self {
            joint: joint - 1,
            alpha: a.parse().ok().ok_or_else(bad)?,
            start_s: t.parse().ok().ok_or_else(bad)?,
        })
    }

    /// The inverse of [`Self::parse`], bit for bit.
    pub fn to_arg(&self) -> String {
        format!("{}:{:?}@{:?}", self.joint + 1, self.alpha, self.start_s)
    }
}

impl TipPayload {
    /// `KG@T`: a point mass at the tip frame's origin from time T (s).
    pub fn parse(s: &str) -> Result<Self, String> {
        let bad = || format!("payload '{s}' is not KG@T (e.g. 0.6@5)");
        let (m, t) = s.split_once('@').ok_or_else(bad)?;
        Ok(Self {
            mass_kg: m.parse().ok().ok_or_else(bad)?,
            com: [0.0; 3],
            start_s: t.parse().ok().ok_or_else(bad)?,
        })
    }

    /// The inverse of [`Self::parse`] for a payload at the tip frame's origin.
    pub fn to_arg(&self) -> String {
        format!("{:?}@{:?}", self.mass_kg, self.start_s)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct RobotPlantConfig {
    /// Tick rate (Hz): the torque is held for one period.
    pub rate_hz: f64,
    /// RK4 sub-steps per tick.
    pub substeps: u32,
    /// Initial joint positions (rad or m), one per joint.
    pub q0: Vec<f64>,
    /// Initial joint velocities, one per joint (empty: at rest).
    pub qd0: Vec<f64>,
    pub uncertainty_seed: u64,
    /// Eq. (8)'s bound (0.05 for the paper's ±5 %; 0: the nominal model exactly).
    pub uncertainty_bound: f64,
    /// Apply the URDF's damping and Coulomb friction.
    pub friction: bool,
    pub faults: Vec<JointFault>,
    pub payload: Option<TipPayload>,
    /// Encoder outliers, tip contacts, friction drift (`crate::robot_nuisance`); none by
    /// default.
    pub nuisance: Nuisances,
}

impl RobotPlantConfig {
    /// The arm at rest at `q0`, ±5 % uncertainty, friction on, no fault, 1 ms sub-steps (one
    /// per tick at 1 kHz, ten at 100 Hz).
    pub fn at(rate_hz: f64, q0: &[f64]) -> Self {
        Self {
            rate_hz,
            substeps: ((1000.0 / rate_hz).round() as u32).max(1),
            q0: q0.to_vec(),
            qd0: Vec::new(),
            uncertainty_seed: 1,
            uncertainty_bound: 0.05,
            friction: true,
            faults: Vec::new(),
            payload: None,
            nuisance: Nuisances::default(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RobotPlantError {
    #[error("rate {0} Hz is outside 50–1000 Hz")]
    Rate(f64),
    #[error("substeps must be at least 1")]
    Substeps,
    #[error("q0 has {got} entries for the {n}-joint robot '{robot}'")]
    Q0Len { got: usize, n: usize, robot: String },
    #[error("qd0 has {got} entries for the {n}-joint robot '{robot}'")]
    Qd0Len { got: usize, n: usize, robot: String },
    #[error("q0 of joint {joint} ('{name}') is {q}, outside its limits [{lower}, {upper}]")]
    Q0Limit {
        joint: usize,
        name: String,
        q: f64,
        lower: f64,
        upper: f64,
    },
    #[error("fault on joint {joint}: the robot '{robot}' has joints 1..={n}")]
    FaultJoint {
        joint: usize,
        n: usize,
        robot: String,
    },
    #[error("fault on joint {joint}: alpha {alpha} is outside [0, 1]")]
    FaultAlpha { joint: usize, alpha: f64 },
    #[error("fault on joint {joint}: start {start} s is not a finite time ≥ 0")]
    FaultStart { joint: usize, start: f64 },
    #[error("uncertainty bound {0} is outside [0, 0.5)")]
    Uncertainty(f64),
    #[error("payload: {0}")]
    Payload(String),
    #[error("{0}")]
    Nuisance(String),
}

/// The true arm, stepped one tick at a time.
#[derive(Debug, Clone)]
pub struct RobotPlant {
    robot: Robot,
    /// The robot carrying the payload, and when it is picked up.
    loaded: Option<(Robot, f64)>,
    /// The current sub-step carries the payload: decided at the sub-step's start, as a fault
    /// is, so that no RK4 stage mixes the two arms.
    carrying: bool,
    ws: Workspace,
    n: usize,
    dt: f64,
    substeps: u32,
    unc: Uncertainty,
    friction: bool,
    effort: [f64; MAX_JOINTS],
    /// Per joint (start, α); α = 0 for a healthy joint.
    faults: [(f64, f64); MAX_JOINTS],
    q: [f64; MAX_JOINTS],
    qd: [f64; MAX_JOINTS],
    /// The encoders' reading at the tick: q, but for an outlier's sample.
    q_meas: [f64; MAX_JOINTS],
    /// (tick, joint, rad) in tick order, and the first not yet read.
    spikes: Vec<(u64, usize, f64)>,
    next_spike: usize,
    contacts: Vec<TipContact>,
    /// The contact force on the current sub-step (N, root frame), decided at its start.
    force: Option<[f64; 3]>,
    drift: Option<FrictionDrift>,
    tau_applied: [f64; MAX_JOINTS],
    tick: u64,
}

impl RobotPlant {
    pub fn new(robot: Robot, cfg: &RobotPlantConfig) -> Result<Self, RobotPlantError> {
        let n = robot.dof();
        let (lo, hi) = RATE_RANGE_HZ;
        if !(cfg.rate_hz >= lo && cfg.rate_hz <= hi) {
            return Err(RobotPlantError::Rate(cfg.rate_hz));
        }
        if cfg.substeps == 0 {
            return Err(RobotPlantError::Substeps);
        }
        if !(0.0..0.5).contains(&cfg.uncertainty_bound) {
            return Err(RobotPlantError::Uncertainty(cfg.uncertainty_bound));
        }
        if cfg.q0.len() != n {
            return Err(RobotPlantError::Q0Len {
                got: cfg.q0.len(),
                n,
                robot: robot.name().to_string(),
            });
        }
        if !(cfg.qd0.is_empty() || cfg.qd0.len() == n) || cfg.qd0.iter().any(|v| !v.is_finite()) {
            return Err(RobotPlantError::Qd0Len {
                got: cfg.qd0.len(),
                n,
                robot: robot.name().to_string(),
            });
        }
        let mut qd = [0.0; MAX_JOINTS];
        qd[..cfg.qd0.len()].copy_from_slice(&cfg.qd0);
        let mut q = [0.0; MAX_JOINTS];
        let mut effort = [f64::INFINITY; MAX_JOINTS];
        for (i, j) in robot.joints().iter().enumerate() {
            let q0 = cfg.q0[i];
            let inside = j.kind == JointKind::Continuous || (q0 >= j.lower && q0 <= j.upper);
            if !q0.is_finite() || !inside {
                return Err(RobotPlantError::Q0Limit {
                    joint: i + 1,
                    name: j.name.clone(),
                    q: q0,
                    lower: j.lower,
                    upper: j.upper,
                });
            }
            q[i] = q0;
            effort[i] = j.effort_limit.unwrap_or(f64::INFINITY);
        }
        let mut faults = [(f64::INFINITY, 0.0); MAX_JOINTS];
        for f in &cfg.faults {
            if f.joint >= n {
                return Err(RobotPlantError::FaultJoint {
                    joint: f.joint + 1,
                    n,
                    robot: robot.name().to_string(),
                });
            }
            if !(0.0..=1.0).contains(&f.alpha) {
                return Err(RobotPlantError::FaultAlpha {
                    joint: f.joint + 1,
                    alpha: f.alpha,
                });
            }
            if !(f.start_s.is_finite() && f.start_s >= 0.0) {
                return Err(RobotPlantError::FaultStart {
                    joint: f.joint + 1,
                    start: f.start_s,
                });
            }
            faults[f.joint] = (f.start_s, f.alpha);
        }
        let loaded = match cfg.payload {
            Some(p) if !(p.start_s.is_finite() && p.start_s >= 0.0) => {
                return Err(RobotPlantError::Payload(format!(
                    "start {} s is not a finite time ≥ 0",
                    p.start_s
                )))
            }
            Some(p) => Some((
                robot
                    .with_tip_payload(p.mass_kg, p.com)
                    .map_err(|e| RobotPlantError::Payload(e.to_string()))?,
                p.start_s,
            )),
            None => None,
        };
        cfg.nuisance
            .check(n, robot.name())
            .map_err(RobotPlantError::Nuisance)?;
        let mut spikes: Vec<(u64, usize, f64)> = cfg
            .nuisance
            .spikes
            .iter()
            .map(|s| ((s.at_s * cfg.rate_hz).round() as u64, s.joint, s.rad))
            .collect();
        spikes.sort_by_key(|s| s.0);
        let unc = if cfg.uncertainty_bound > 0.0 {
            Uncertainty::seeded(cfg.uncertainty_seed, cfg.uncertainty_bound)
        } else {
            Uncertainty::none()
        };
        let mut p = Self {
            robot,
            loaded,
            carrying: false,
            ws: Workspace::default(),
            n,
            dt: 1.0 / cfg.rate_hz,
            substeps: cfg.substeps,
            unc,
            friction: cfg.friction,
            effort,
            faults,
            q,
            qd,
            q_meas: q,
            spikes,
            next_spike: 0,
            contacts: cfg.nuisance.contacts.clone(),
            force: None,
            drift: cfg.nuisance.friction_drift,
            tau_applied: [0.0; MAX_JOINTS],
            tick: 0,
        };
        p.read_encoders();
        Ok(p)
    }

    /// The encoders' reading at the current tick, outliers due at it added.
    fn read_encoders(&mut self) {
        self.q_meas = self.q;
        while let Some(&(k, j, rad)) = self.spikes.get(self.next_spike) {
            if k > self.tick {
                break;
            }
            if k == self.tick {
                self.q_meas[j] += rad;
            }
            self.next_spike += 1;
        }
    }

    pub fn robot(&self) -> &Robot {
        &self.robot
    }
    pub fn dof(&self) -> usize {
        self.n
    }
    pub fn q(&self) -> &[f64] {
        &self.q[..self.n]
    }
    pub fn qd(&self) -> &[f64] {
        &self.qd[..self.n]
    }
    /// The joint positions the encoders report at the tick: [`Self::q`] but for an encoder
    /// outlier's sample. What a controller and a diagnosis read.
    pub fn q_measured(&self) -> &[f64] {
        &self.q_meas[..self.n]
    }
    /// The torque the drives delivered over the last tick (after the limit and the faults).
    pub fn tau_applied(&self) -> &[f64] {
        &self.tau_applied[..self.n]
    }
    pub fn tick(&self) -> u64 {
        self.tick
    }
    /// The fault factor α in force per joint at [`Self::time`] (0: healthy), as ground truth.
    pub fn fault_alpha(&self, out: &mut [f64]) {
        let t = self.time();
        for (o, &(start, alpha)) in out.iter_mut().zip(&self.faults[..self.n]) {
            *o = if t >= start { alpha } else { 0.0 };
        }
    }
    /// The time at the start of the next tick (s).
    pub fn time(&self) -> f64 {
        self.tick as f64 * self.dt
    }

    /// Holds `tau` (one entry per joint) for one tick. The drive clamps it to the URDF's effort
    /// limit; a faulty joint then delivers (1 − α) of it.
    pub fn advance(&mut self, tau: &[f64]) {
        assert_eq!(tau.len(), self.n, "one torque per joint");
        let t0 = self.time();
        let h = self.dt / self.substeps as f64;
        for i in 0..self.substeps {
            let t = t0 + i as f64 * h;
            self.carrying = self.loaded.as_ref().is_some_and(|(_, start)| t >= *start);
            self.force = None;
            for c in &self.contacts {
                if t >= c.start_s && t < c.start_s + c.duration_s {
                    let f = self.force.get_or_insert([0.0; 3]);
                    for (a, b) in f.iter_mut().zip(c.force) {
                        *a += b;
                    }
                }
            }
            for j in 0..self.n {
                let (start, alpha) = self.faults[j];
                let scale = if t >= start { 1.0 - alpha } else { 1.0 };
                let e = self.effort[j];
                self.tau_applied[j] = tau[j].clamp(-e, e) * scale;
            }
            self.rk4(t, h);
        }
        self.tick += 1;
        self.read_encoders();
    }

    /// q̈ at (t, q, q̇) under the applied torque.
    fn accel(&mut self, t: f64, q: &[f64], qd: &[f64], out: &mut [f64]) {
        let n = self.n;
        let mut tau = [0.0; MAX_JOINTS];
        let warm = self.drift.map(|d| d.scale(t));
        for j in 0..n {
            let mut f = if self.friction {
                self.robot.joints()[j].friction_torque(qd[j])
            } else {
                0.0
            };
            if let Some(s) = warm {
                f *= s;
            }
            tau[j] = self.tau_applied[j] - f;
        }
        if let Some(force) = self.force {
            // τ_ext = J_vᵀF at this stage's q: the contact acts on the arm where it is.
            let mut jv = [0.0; 3 * MAX_JOINTS];
            self.robot
                .tip_jacobian_linear(&mut self.ws, q, &mut jv[..3 * n]);
            for j in 0..n {
                tau[j] += (0..3).map(|r| jv[r * n + j] * force[r]).sum::<f64>();
            }
        }
        let k = self.unc.factors(t);
        let robot = match &self.loaded {
            Some((r, _)) if self.carrying => r,
            _ => &self.robot,
        };
        if k != [1.0; 3] {
            // M⁻¹(τ' − h) with τ' = τ + (1 − k_V)(h − g) + (1 − k_G)g is M⁻¹(τ − k_V(h − g) −
            // k_G·g); dividing by k_M scales the inertia.
            let (mut hb, mut g) = ([0.0; MAX_JOINTS], [0.0; MAX_JOINTS]);
            robot.bias(&mut self.ws, q, qd, &mut hb[..n]);
            robot.gravity_torque(&mut self.ws, q, &mut g[..n]);
            for j in 0..n {
                tau[j] += (1.0 - k[1]) * (hb[j] - g[j]) + (1.0 - k[2]) * g[j];
            }
        }
        robot.forward_dynamics(&mut self.ws, q, qd, &tau[..n], out);
        if k[0] != 1.0 {
            out.iter_mut().for_each(|a| *a /= k[0]);
        }
    }

    fn rk4(&mut self, t: f64, h: f64) {
        let n = self.n;
        let (q, qd) = (self.q, self.qd);
        let mut k1a = [0.0; MAX_JOINTS];
        self.accel(t, &q[..n], &qd[..n], &mut k1a[..n]);
        let stage = |c: f64, dq: &[f64; MAX_JOINTS], dqd: &[f64; MAX_JOINTS]| {
            let (mut qs, mut qds) = ([0.0; MAX_JOINTS], [0.0; MAX_JOINTS]);
            for j in 0..n {
                qs[j] = q[j] + dq[j] * c;
                qds[j] = qd[j] + dqd[j] * c;
            }
            (qs, qds)
        };
        let (q2, qd2) = stage(h / 2.0, &qd, &k1a);
        let mut k2a = [0.0; MAX_JOINTS];
        self.accel(t + h / 2.0, &q2[..n], &qd2[..n], &mut k2a[..n]);
        let (q3, qd3) = stage(h / 2.0, &qd2, &k2a);
        let mut k3a = [0.0; MAX_JOINTS];
        self.accel(t + h / 2.0, &q3[..n], &qd3[..n], &mut k3a[..n]);
        let (q4, qd4) = stage(h, &qd3, &k3a);
        let mut k4a = [0.0; MAX_JOINTS];
        self.accel(t + h, &q4[..n], &qd4[..n], &mut k4a[..n]);
        for j in 0..n {
            self.q[j] = q[j] + (qd[j] + 2.0 * qd2[j] + 2.0 * qd3[j] + qd4[j]) * (h / 6.0);
            self.qd[j] = qd[j] + (k1a[j] + 2.0 * k2a[j] + 2.0 * k3a[j] + k4a[j]) * (h / 6.0);
        }
    }
}

#[cfg(test)]
#[path = "robot_plant_tests.rs"]
mod tests;
