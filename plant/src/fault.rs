//! Eq. (4): partial joint faults, τ_applied,j = (1 − α_j(t))·τ_j, in three families:
//!
//! - abrupt (the paper's): α_j(t) = α·u(t − T);
//! - incipient: α ramps linearly from 0 at T to α at T + ramp_s, then stays;
//! - intermittent: from T on, α during the first duty·period_s of every period_s, 0 in the rest.
//!
//! Commands arrive ahead of time (from the supervisor or a scenario) and take over the joint
//! exactly at their start time T, evaluated at every integration sub-step: a fault is in force
//! from the first sub-step at or after T and never before, and the family's α(t) is evaluated
//! at each sub-step, so ramps and on/off edges resolve to the sub-step (1 ms). A command replaces
//! whatever the joint had (α = 0 clears it); the joints are independent, so both can be faulted
//! at once. A fixed-capacity queue keeps this allocation-free inside a tick.

use ipc_types::FaultCommand;
use serde::{Deserialize, Serialize};

/// Most fault commands waiting for their start time at once. The supervisor sends each command
/// at most `FAULT_LEAD_S` (0.1 s) ahead, so this is far more than two joints need; an
/// intermittent fault is one command, not one per edge.
pub const MAX_PENDING: usize = 16;

/// Tick boundaries are multiples of 10 ms that floating point cannot hit exactly; a 1 ns
/// tolerance makes "at T" mean at T, not one sub-step later.
const AT: f64 = 1e-9;

/// How α enters over time (recorded with each case; kebab-case in configs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultFamily {
    #[default]
    Abrupt,
    Incipient,
    Intermittent,
}

impl FaultFamily {
    /// The code in [`FaultCommand::family`].
    pub fn code(self) -> u32 {
        match self {
            Self::Abrupt => 0,
            Self::Incipient => 1,
            Self::Intermittent => 2,
        }
    }

    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(Self::Abrupt),
            1 => Some(Self::Incipient),
            2 => Some(Self::Intermittent),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Abrupt => "abrupt",
            Self::Incipient => "incipient",
            Self::Intermittent => "intermittent",
        }
    }
}

/// A family with its parameters.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub enum FaultShape {
    #[default]
    Abrupt,
    Incipient {
        ramp_s: f64,
    },
    Intermittent {
        period_s: f64,
        duty: f64,
    },
}

impl FaultShape {
    /// The shape of `family` from the wire's parameters (those of other families are ignored).
    pub fn new(
        family: FaultFamily,
        ramp_s: f64,
        period_s: f64,
        duty: f64,
    ) -> Result<Self, FaultError> {
        match family {
            FaultFamily::Abrupt => Ok(Self::Abrupt),
            FaultFamily::Incipient => {
                if ramp_s.is_finite() && ramp_s > 0.0 {
                    Ok(Self::Incipient { ramp_s })
                } else {
                    Err(FaultError::Ramp(ramp_s))
                }
            }
            FaultFamily::Intermittent => {
                if !(period_s.is_finite() && period_s > 0.0) {
                    Err(FaultError::Period(period_s))
                } else if !(duty > 0.0 && duty < 1.0) {
                    Err(FaultError::Duty(duty))
                } else {
                    Ok(Self::Intermittent { period_s, duty })
                }
            }
        }
    }

    /// The shape a wire command asks for.
    pub fn from_command(c: &FaultCommand) -> Result<Self, FaultError> {
        let family = FaultFamily::from_code(c.family).ok_or(FaultError::Family(c.family))?;
        Self::new(family, c.ramp_s, c.period_s, c.duty)
    }

    pub fn family(&self) -> FaultFamily {
        match self {
            Self::Abrupt => FaultFamily::Abrupt,
            Self::Incipient { .. } => FaultFamily::Incipient,
            Self::Intermittent { .. } => FaultFamily::Intermittent,
        }
    }

    /// α(t) of a fault of size `alpha` started at `start` (t ≥ start − 1 ns).
    #[inline]
    pub fn alpha_at(&self, alpha: f64, start: f64, t: f64) -> f64 {
        match *self {
            Self::Abrupt => alpha,
            Self::Incipient { ramp_s } => {
                let dt = t - start;
                if dt + AT >= ramp_s {
                    alpha
                } else {
                    alpha * (dt.max(0.0) / ramp_s)
                }
            }
            Self::Intermittent { period_s, duty } => {
                let phase = (t - start + AT).rem_euclid(period_s);
                if phase < duty * period_s {
                    alpha
                } else {
                    0.0
                }
            }
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PendingFault {
    /// Joint index 0 or 1 (joint 1 or 2 of the paper).
    pub joint: usize,
    pub alpha: f64,
    pub start_time: f64,
    pub shape: FaultShape,
}

#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FaultError {
    #[error("joint {0} does not exist (joints are 1 and 2)")]
    Joint(u32),
    #[error("fault factor alpha = {0} is outside [0, 1)")]
    Alpha(f64),
    #[error("start time {0} is not finite")]
    Start(f64),
    #[error("more than {MAX_PENDING} fault commands pending")]
    Full,
    #[error("fault family code {0} is unknown (0 abrupt, 1 incipient, 2 intermittent)")]
    Family(u32),
    #[error("incipient fault ramp_s = {0} must be a positive number of seconds")]
    Ramp(f64),
    #[error("intermittent fault period_s = {0} must be a positive number of seconds")]
    Period(f64),
    #[error("intermittent fault duty = {0} must be in (0, 1)")]
    Duty(f64),
}

/// The fault a joint has: its size, start and family.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct JointFault {
    alpha: f64,
    start_time: f64,
    shape: FaultShape,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FaultState {
    /// α in force per joint at the last update.
    pub alpha: [f64; 2],
    active: [JointFault; 2],
    pending: [Option<PendingFault>; MAX_PENDING],
}

impl FaultState {
    /// Queues an abrupt fault for joint 1 or 2 (as in the paper's numbering).
    pub fn schedule(&mut self, joint: u32, alpha: f64, start_time: f64) -> Result<(), FaultError> {
        self.schedule_shaped(joint, alpha, start_time, FaultShape::Abrupt)
    }

    /// Queues a fault of any family for joint 1 or 2.
    pub fn schedule_shaped(
        &mut self,
        joint: u32,
        alpha: f64,
        start_time: f64,
        shape: FaultShape,
    ) -> Result<(), FaultError> {
        if !(1..=2).contains(&joint) {
            return Err(FaultError::Joint(joint));
        }
        if !(0.0..1.0).contains(&alpha) {
            return Err(FaultError::Alpha(alpha));
        }
        if !start_time.is_finite() {
            return Err(FaultError::Start(start_time));
        }
        let slot = self
            .pending
            .iter_mut()
            .find(|p| p.is_none())
            .ok_or(FaultError::Full)?;
        *slot = Some(PendingFault {
            joint: joint as usize - 1,
            alpha,
            start_time,
            shape,
        });
        Ok(())
    }

    /// Queues a wire command.
    pub fn schedule_command(&mut self, c: &FaultCommand) -> Result<(), FaultError> {
        let shape = FaultShape::from_command(c)?;
        self.schedule_shaped(c.joint, c.alpha, c.start_time, shape)
    }

    /// Applies every command whose start time has come (t ≥ T) and returns the factors in force
    /// at t.
    #[inline]
    pub fn update(&mut self, t: f64) -> [f64; 2] {
        for slot in self.pending.iter_mut() {
            if let Some(p) = slot {
                if t + AT >= p.start_time {
                    self.active[p.joint] = JointFault {
                        alpha: p.alpha,
                        start_time: p.start_time,
                        shape: p.shape,
                    };
                    *slot = None;
                }
            }
        }
        for (a, f) in self.alpha.iter_mut().zip(&self.active) {
            *a = f.shape.alpha_at(f.alpha, f.start_time, t);
        }
        self.alpha
    }

    /// Factor (1 − α) applied to each commanded torque.
    #[inline]
    pub fn torque_scale(&self) -> [f64; 2] {
        [1.0 - self.alpha[0], 1.0 - self.alpha[1]]
    }

    /// The family of the fault each joint has (abrupt for a healthy joint).
    pub fn family(&self) -> [FaultFamily; 2] {
        [self.active[0].shape.family(), self.active[1].shape.family()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sub-step grid of a tick at 10 sub-steps, as `PlantSim::advance` computes it.
    fn substep(i: u64) -> f64 {
        (i / 10) as f64 * 0.01 + (i % 10) as f64 * 0.001
    }

    #[test]
    fn abrupt_any_alpha_at_any_time_switches_at_the_first_substep_at_or_after_t() {
        for (alpha, start) in [(0.05, 3.4567), (0.999, 0.0123), (0.6, 2.5)] {
            let mut f = FaultState::default();
            f.schedule(2, alpha, start).unwrap();
            let mut first = None;
            for i in 0..4000 {
                let t = substep(i);
                let a = f.update(t)[1];
                if a != 0.0 && first.is_none() {
                    first = Some(t);
                }
                assert_eq!(a, if t + AT >= start { alpha } else { 0.0 });
            }
            let first = first.unwrap();
            assert!(
                first >= start - AT && first < start + 0.001,
                "{start}: {first}"
            );
        }
    }

    #[test]
    fn incipient_is_linear_and_reaches_alpha_at_onset_plus_ramp() {
        let (alpha, start, ramp) = (0.4, 1.0, 2.0);
        let mut f = FaultState::default();
        f.schedule_shaped(1, alpha, start, FaultShape::Incipient { ramp_s: ramp })
            .unwrap();
        for i in 0..5000 {
            let t = substep(i);
            let a = f.update(t)[0];
            if t < start - AT {
                assert_eq!(a, 0.0, "t {t}");
            } else if t + AT >= start + ramp {
                assert_eq!(a, alpha, "t {t}");
            } else {
                let expect = alpha * (t - start).max(0.0) / ramp;
                assert!((a - expect).abs() < 1e-12, "t {t}: {a} vs {expect}");
            }
        }
        // Half way, half the size; the other joint untouched.
        assert!((f.update(2.0)[0] - 0.2).abs() < 1e-12);
        assert_eq!(f.update(3.0), [alpha, 0.0]);
        assert_eq!(f.family(), [FaultFamily::Incipient, FaultFamily::Abrupt]);
    }

    #[test]
    fn intermittent_on_off_edges_are_exact_at_substep_resolution() {
        // On for 0.3 s of every 0.8 s from 1.25 s: on [1.25, 1.55), off [1.55, 2.05), on …
        let (alpha, start, period, duty) = (0.7, 1.25, 0.8, 0.375);
        let mut f = FaultState::default();
        f.schedule_shaped(
            2,
            alpha,
            start,
            FaultShape::Intermittent {
                period_s: period,
                duty,
            },
        )
        .unwrap();
        let mut edges = vec![];
        let mut last = 0.0;
        for i in 0..6000 {
            let t = substep(i);
            let a = f.update(t)[1];
            assert!(a == 0.0 || a == alpha);
            if a != last {
                edges.push((t * 1000.0).round() as i64);
                last = a;
            }
        }
        // Sub-step times in ms at which α switched.
        assert_eq!(
            edges,
            [1250, 1550, 2050, 2350, 2850, 3150, 3650, 3950, 4450, 4750, 5250, 5550]
        );
    }

    #[test]
    fn a_second_fault_on_the_other_joint_joins_the_first_and_a_clear_ends_one() {
        let mut f = FaultState::default();
        f.schedule(1, 0.5, 10.0).unwrap();
        f.schedule_shaped(2, 0.3, 20.0, FaultShape::Incipient { ramp_s: 1.0 })
            .unwrap();
        f.schedule(1, 0.0, 30.0).unwrap();
        assert_eq!(f.update(15.0), [0.5, 0.0]);
        assert_eq!(f.update(25.0), [0.5, 0.3]);
        assert_eq!(f.torque_scale(), [0.5, 1.0 - 0.3]);
        assert_eq!(f.update(30.0), [0.0, 0.3]);
    }

    #[test]
    fn bad_shapes_and_wire_commands_are_refused() {
        assert_eq!(
            FaultShape::new(FaultFamily::Incipient, 0.0, 0.0, 0.0),
            Err(FaultError::Ramp(0.0))
        );
        assert!(FaultShape::new(FaultFamily::Intermittent, 0.0, -1.0, 0.5).is_err());
        assert!(FaultShape::new(FaultFamily::Intermittent, 0.0, 1.0, 1.0).is_err());
        assert!(FaultShape::new(FaultFamily::Intermittent, 0.0, 1.0, f64::NAN).is_err());
        let mut f = FaultState::default();
        let c = FaultCommand {
            joint: 1,
            family: 7,
            alpha: 0.5,
            ..Default::default()
        };
        assert_eq!(f.schedule_command(&c), Err(FaultError::Family(7)));
        let c = FaultCommand {
            family: FaultFamily::Intermittent.code(),
            period_s: 0.5,
            duty: 0.5,
            ..c
        };
        f.schedule_command(&c).unwrap();
        assert_eq!(f.update(0.0), [0.5, 0.0]);
        assert_eq!(f.update(0.3), [0.0, 0.0]);
        for fam in [
            FaultFamily::Abrupt,
            FaultFamily::Incipient,
            FaultFamily::Intermittent,
        ] {
            assert_eq!(FaultFamily::from_code(fam.code()), Some(fam));
        }
    }

    #[test]
    fn the_queue_is_bounded_with_a_clear_error() {
        let mut f = FaultState::default();
        for i in 0..MAX_PENDING {
            f.schedule(1, 0.1, 100.0 + i as f64).unwrap();
        }
        assert_eq!(f.schedule(2, 0.1, 1.0), Err(FaultError::Full));
        f.update(200.0);
        assert!(f.schedule(2, 0.1, 1.0).is_ok());
    }

    #[test]
    fn an_incipient_fault_is_exactly_alpha_from_onset_plus_ramp_despite_rounding() {
        // 0.3 − 0.1 rounds to just below the 0.2 s ramp: the ramp has still ended at 0.3 s,
        // so from there the fault is the abrupt one bit for bit.
        let (start, ramp_s, t) = (0.1, 0.2, 0.3);
        let shape = FaultShape::Incipient { ramp_s };
        assert!(std::hint::black_box(t) - start < ramp_s);
        assert_eq!(shape.alpha_at(0.4, start, t), 0.4);
        assert_eq!(shape.alpha_at(0.4, 0.1, 0.2), 0.2);
    }

    #[test]
    fn family_names_are_the_config_spellings() {
        assert_eq!(FaultFamily::Abrupt.name(), "abrupt");
        assert_eq!(FaultFamily::Incipient.name(), "incipient");
        assert_eq!(FaultFamily::Intermittent.name(), "intermittent");
        assert_eq!(FaultFamily::from_code(3), None);
    }
}
