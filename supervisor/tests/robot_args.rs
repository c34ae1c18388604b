//! The supervisor's `robot` command line and `[robot]` config: every bad input refused by name,
//! one module per subject in one test binary.

mod robot_cli;
mod robot_config;
