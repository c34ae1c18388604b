//! The robot model from its URDF: errors, the paper's arm against its closed forms, properties,
//! and Pinocchio and MuJoCo as oracles, one module per subject in one test binary; `alloc`
//! keeps a binary of its own for its counting `#[global_allocator]`.

mod errors;
mod oracle;
mod paper_arm;
mod properties;
