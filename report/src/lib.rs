//! What a run leaves behind and how it is read back: the per-tick recording ([`record`], one
//! table of columns and accessors), latency and jitter histograms ([`metrics`]) and the plots of
//! the paper's figures plus the stack's timing ([`plots`]).

pub mod channels;
pub mod csv;
pub mod mcap;
pub mod metrics;
pub mod plots;
pub mod record;
pub mod robot_bag;
pub mod robot_bag_read;
pub mod robot_bag_truth;
pub mod robot_plot;
pub mod ros2;
