//! The plant: the two-link planar manipulator of the paper as pure, allocation-free step
//! functions ([`dynamics`], [`uncertainty`], [`fault`], [`sim`], [`safety`]), and the process loop
//! that drives them at the stack's tick ([`process`]).

pub mod dynamics;
pub mod fault;
pub mod process;
pub mod safety;
pub mod sim;
pub mod uncertainty;

pub use dynamics::ArmParams;
pub use sim::{PlantConfig, PlantSim};
