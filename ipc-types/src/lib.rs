//! The wire contract of the fault-tolerant control stack, and nothing else.
//!
//! Everything that crosses a process boundary is defined here: the fixed-size `#[repr(C)]`
//! samples (zero-copy over iceoryx2 shared memory) with their pinned layouts and explicit type
//! names, the service names under a namespace prefix, the quality-of-service limits every process
//! must agree on, and the validation every receiver applies. The process runtime that moves these
//! samples (ports, wake-ups, signals, real-time set-up) is the `node` crate; a process written in
//! another language reads the same layouts from `docs/INTERFACES.md`.

pub mod samples;
pub mod samples_v3;
pub mod services;
pub mod validate;
pub mod validate_v3;

pub use samples::*;
pub use samples_v3::{FdiSampleV3, GainsSampleV3, StateSampleV3, TorqueSampleV3};

/// Bumped whenever any sample's layout or meaning changes. Every sample carries it and every
/// receiver refuses a sample of another version; the iceoryx2 type names carry it too, so a peer
/// of another version already fails when it opens a service.
pub const LAYOUT_VERSION: u32 = 2;

/// The hard tick of the stack: 100 Hz.
pub const TICK_NS: u64 = 10_000_000;
/// Tick period in seconds.
pub const DT: f64 = 0.01;

/// Joint count of the two-link arm.
pub const JOINTS: usize = 2;
