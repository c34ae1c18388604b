//! The controller side of the stack as pure step functions: the reference [`trajectory`] and the
//! CT-PID [`law`] of eq. (3) on the nominal arm model; [`process`] is the controller process's loop.
//! The FTC rule that retunes its gains lives with the supervisor (the `ftc` crate).

pub mod law;
pub mod process;
pub mod robot_law;
pub mod robot_process;
pub mod trajectory;

pub use law::{ControllerCore, Gains};
pub use trajectory::{JointRef, Shape, Trajectory};
