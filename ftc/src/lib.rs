//! The supervisor's fault-tolerant control, as a pure state machine: the paper's gain schedule
//! (eq. 5, reached suddenly or by the eq. 9 exponential ramp) and torque-loss compensation
//! ([`rule`]), driven by the fdi's output tick by tick; the [`scenario`] a run follows (the
//! reference trajectory and the fault schedule); and the linearized tracking-error dynamics
//! under each rule, for the analysis of why a rule helps or hurts ([`error_dynamics`]).
//!
//! [`robot_comp`] is the compensation rule for any arm from its URDF (n joints).
//!
//! The supervisor process and the in-process closed loop (`sim`) call the same code.

pub mod error_dynamics;
pub mod guard;
pub mod guard_log;
pub mod retarget;
pub mod robot_check;
pub mod robot_comp;
pub mod rule;
pub mod scenario;

pub use guard::{Guard, GuardConfig};
pub use guard_log::{GuardEvent, Reason, Verdict};
pub use rule::*;
pub use scenario::{FaultSpec, Scenario};
