//! The end-to-end tests of the process set, one module per subject, in one test binary: 16
//! binaries linked the whole stack 16 times over (docs/TESTING.md). The realtime ones are
//! `#[ignore]`d here and run by phase 2 of `scripts/test`; `fuzz` (the in-process oracle that
//! cargo-mutants builds for every mutant of its files) and `fuzz_alloc` (its own counting
//! `#[global_allocator]`) stay binaries of their own.

mod behaviour;
mod bench_scale;
mod bench_wake;
mod guard;
mod interop;
mod live;
mod recording;
mod reliability;
mod replay;
mod robot_bag;
mod robot_nuisance_run;
mod robot_recordings;
mod robot_stack;
mod stack;
mod swap;
mod zenoh;
