//! The supervisor: spawns and pins the process set, owns the scenario, applies the FTC rule,
//! swaps the fdi at run time, restarts what dies, records every tick and measures jitter and
//! latency. What a run leaves behind (recording, histograms, plots) is the `report` crate.

pub mod config;
pub mod ctl;
pub mod replay;
pub mod robot_cli;
pub mod robot_config;
mod robot_live;
pub mod robot_own;
pub mod robot_record;
pub mod robot_replay;
mod robot_restart;
pub mod robot_run;
mod robot_run_report;
pub mod robot_setup;
pub mod robot_sim_cli;
mod robot_swap;
pub mod role;
pub mod run;
pub mod soak;
