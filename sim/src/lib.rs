//! The whole stack's closed loop in one process, for training, evaluation and the lockstep
//! equivalence test: plant, controller, an fdi and the FTC rule called in exactly the order the
//! lockstep clock imposes on the processes, with no IPC in between.

pub mod closed_loop;
pub mod diagnosis_log;
pub mod robot_calibrate;
pub mod robot_loop;
pub mod robot_nuisance;
pub mod robot_population;

pub use closed_loop::*;
