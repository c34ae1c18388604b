//! The n-joint closed loop in process, one module per subject in one test binary (each file its
//! own binary linked the stack again, docs/TESTING.md); `robot_alloc` keeps a binary of its own
//! for its counting `#[global_allocator]`.

mod common;

mod robot_diagnosis;
mod robot_friction;
mod robot_guard;
mod robot_loop;
mod robot_nuisance;
mod robot_payload;
mod robot_population;
