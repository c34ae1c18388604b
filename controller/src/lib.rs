//! The controller side of the stack as pure step functions: the reference [`trajectory`], the
//! CT-PID [`law`] of eq. (3), the gain schedule and compensation rules of eqs. (5) and (9)
//! ([`ftc`]), the [`scenario`] (trajectory plus fault schedule), and the in-process
//! [`closed_loop`] that runs plant, controller, an fdi and the FTC rule in the same order as the
//! multiprocess stack. [`process`] is the controller process's loop.

pub mod closed_loop;
pub mod ftc;
pub mod law;
pub mod process;
pub mod scenario;
pub mod trajectory;

pub use law::{ControllerCore, Gains};
pub use trajectory::{JointRef, Shape, Trajectory};
