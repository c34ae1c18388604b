//! The stack's services over Zenoh: the stack's bridge (`serve`), a remote diagnosis as an fdi
//! variant (`fdi-relay`) and its far side (`remote-fdi`), and a remote monitor (`monitor`).
//! Payloads are the samples' raw `#[repr(C)]` bytes (docs/INTERFACES.md).

pub mod keys;
pub mod latency;
pub mod mirror;
pub mod monitor;
pub mod relay;
pub mod remote;
pub mod serve;
pub mod wire;
pub mod zconfig;
