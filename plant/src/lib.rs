//! The plant: the two-link planar manipulator of the paper as pure, allocation-free step
//! functions (on the arm model of the `arm` crate: [`uncertainty`], [`fault`], [`sim`],
//! [`safety`]), the realistic profile's elements ([`profile`], [`sensing`], [`actuator`],
//! [`friction`], [`noise`]), and the process loop that drives them at the stack's tick
//! ([`process`]).

pub mod actuator;
pub mod fault;
pub mod friction;
pub mod limits;
pub mod noise;
pub mod process;
pub mod profile;
pub mod robot_nuisance;
pub mod robot_plant;
pub mod robot_process;
pub mod robot_safety;
pub mod safety;
pub mod sensing;
pub mod sim;
pub mod torque_wait;
pub mod uncertainty;

pub use fault::{FaultFamily, FaultShape};
pub use profile::PlantProfile;
pub use sim::{PlantConfig, PlantSim};
