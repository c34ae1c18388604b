//! fdi-lab end to end: the CLI, the closed loops of each method, the figures, and (`#[ignore]`d,
//! phase 3 of `scripts/test`) the slow checks that retrain the models and replay the protocols,
//! one module per subject in one test binary (each file its own binary linked the lab again,
//! docs/TESTING.md); `alloc` keeps a binary of its own for its counting `#[global_allocator]`.

mod benchmark_v2;
mod cli;
mod cusum_loop;
mod figures;
mod ftc_v3;
mod manfis_loop;
mod model_file;
mod observer_loop;
