//! The supervisor: spawns and pins the process set, owns the scenario, applies the gain schedule,
//! records every tick, measures jitter and latency, and renders the report.

pub mod config;
pub mod ctl;
pub mod metrics;
pub mod plots;
pub mod procstat;
pub mod record;
pub mod run;
pub mod soak;
pub mod spawn;
