//! Eq. (4): partial joint faults, τ_applied,j = (1 − α_j·u(t − T))·τ_j.
//!
//! Commands arrive ahead of time (from the supervisor or a scenario) and switch exactly at their
//! start time T, evaluated at every integration sub-step: a fault is in force from T on and never
//! before. A fixed-capacity queue keeps this allocation-free inside a tick.

/// Most fault commands waiting for their start time at once.
pub const MAX_PENDING: usize = 16;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PendingFault {
    /// Joint index 0 or 1 (joint 1 or 2 of the paper).
    pub joint: usize,
    pub alpha: f64,
    pub start_time: f64,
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
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FaultState {
    /// α in force per joint.
    pub alpha: [f64; 2],
    pending: [Option<PendingFault>; MAX_PENDING],
}

impl FaultState {
    /// Queues a command for joint 1 or 2 (as in the paper's numbering).
    pub fn schedule(&mut self, joint: u32, alpha: f64, start_time: f64) -> Result<(), FaultError> {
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
        });
        Ok(())
    }

    /// Applies every command whose start time has come (t ≥ T) and returns the factors in force.
    #[inline]
    pub fn update(&mut self, t: f64) -> [f64; 2] {
        for slot in self.pending.iter_mut() {
            if let Some(p) = slot {
                // Tick boundaries are multiples of 10 ms that floating point cannot hit exactly;
                // a 1 ns tolerance makes "at T" mean at T, not one sub-step later.
                if t + 1e-9 >= p.start_time {
                    self.alpha[p.joint] = p.alpha;
                    *slot = None;
                }
            }
        }
        self.alpha
    }

    /// Factor (1 − α) applied to each commanded torque.
    #[inline]
    pub fn torque_scale(&self) -> [f64; 2] {
        [1.0 - self.alpha[0], 1.0 - self.alpha[1]]
    }
}
