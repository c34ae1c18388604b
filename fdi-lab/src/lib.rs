//! Offline work on fault diagnosis, never linked by the fdi process: Jang's hybrid learning for
//! ANFIS ([`anfis_train`]), the paper's evaluation protocol ([`protocol`]), closed-loop training
//! data ([`dataset`]), training the shipped model ([`training`]) and evaluating methods and FTC
//! rules on the protocol ([`eval`]); protocol v2 ([`protocol_v2`]: disjoint splits, hours of
//! healthy operation, four fault families in α bins), its evaluation ([`bench_v2`]) and figures
//! ([`eval_plots`]), with the statistics both report ([`stats`]); the n-joint diagnosis scored
//! over a directory of recorded ROS 2 bags against the ground truth they carry ([`recordings`]).

pub mod anfis_train;
pub mod bench_v2;
pub mod cusum_fit;
pub mod dataset;
pub mod eval;
pub mod eval_plots;
pub mod ftc_bench;
pub mod oracle;
pub mod protocol;
pub mod protocol_v2;
pub mod recordings;
pub mod stats;
pub mod training;
