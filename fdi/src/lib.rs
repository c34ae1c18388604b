//! Fault detection and isolation for the two-link arm: the ANFIS library ([`anfis`]), the
//! paper's M-ANFIS scheme ([`manfis`]), a generalized-momentum observer ([`observer`]), shared
//! residual evaluation ([`detect`]), the evaluation protocol ([`protocol`]), model files
//! ([`model_file`]) and the fdi process ([`process`]).

pub mod anfis;
pub mod dataset;
pub mod detect;
pub mod observer;
pub mod protocol;
