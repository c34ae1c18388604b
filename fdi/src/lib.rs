//! Fault detection and isolation as it runs inside the tick, for the two-link arm and (on the
//! momentum residual: [`robot_momentum`], [`robot_observer`]) for any arm from its URDF: the
//! [`Diagnoser`] step interface every method implements, the ANFIS model and its allocation-free
//! inference ([`anfis`]) with its standalone model files ([`anfis_file`]), the paper's M-ANFIS
//! scheme ([`manfis`]), a generalized-momentum observer ([`observer`]), shared residual evaluation
//! ([`detect`]), model files ([`model_file`]), the methods the binary offers ([`methods`]) and the
//! fdi process ([`process`]).
//!
//! Training, the evaluation protocol and closed-loop data sets are offline work: the `fdi-lab`
//! crate, which the fdi process does not link.

pub mod anfis;
pub mod anfis_file;
pub mod cusum;
pub mod detect;
pub mod diagnoser;
pub mod lie;
pub mod manfis;
pub mod methods;
pub mod model_file;
pub mod momentum;
pub mod observer;
pub mod process;
pub mod robot_contact;
pub mod robot_friction;
pub mod robot_model_file;
pub mod robot_momentum;
pub mod robot_observer;
pub mod robot_payload;
pub mod robot_process;

pub use diagnoser::{no_torque, Diagnoser};
