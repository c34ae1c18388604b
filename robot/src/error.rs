//! What can go wrong loading a robot: each variant names the file and the element.

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum RobotError {
    #[error("cannot read {path}: {reason}")]
    Read { path: String, reason: String },
    #[error("{source_name}: not a valid URDF: {reason}")]
    Parse { source_name: String, reason: String },
    #[error("{source_name}: {element}: {reason}")]
    Element {
        source_name: String,
        element: String,
        reason: String,
    },
    #[error("{source_name}: {reason}")]
    Model { source_name: String, reason: String },
    #[error("unknown robot '{name}' (shipped: {known})")]
    UnknownShipped { name: String, known: String },
}
