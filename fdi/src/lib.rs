//! Fault detection and isolation for the two-link arm: the ANFIS library ([`anfis`]) and its
//! standalone model files ([`anfis_file`]), the paper's M-ANFIS scheme ([`manfis`]), a
//! generalized-momentum observer ([`observer`]), shared residual evaluation ([`detect`]), the
//! evaluation protocol ([`protocol`]), closed-loop data ([`dataset`]), training ([`training`])
//! and evaluation ([`eval`]), model files ([`model_file`]), the methods the binary offers
//! ([`methods`]) and the fdi process ([`process`]).

pub mod anfis;
pub mod anfis_file;
pub mod dataset;
pub mod detect;
pub mod eval;
pub mod manfis;
pub mod methods;
pub mod model_file;
pub mod observer;
pub mod process;
pub mod protocol;
pub mod training;
