//! The training rows: the estimators' from healthy runs, the approximators' from faulty runs
//! after the fault.

use super::plan::TrainRun;
use super::TrainConfig;
use crate::dataset::{par_map, simulate_loop, Row};
use indicatif::ProgressBar;

/// The estimators' rows of healthy runs: from `skip_s` on, every `stride`-th tick.
pub(super) fn run_rows(
    runs: &[TrainRun],
    skip_s: f64,
    stride: u64,
    threads: usize,
    pb: &ProgressBar,
) -> Vec<Row> {
    par_map(
        runs,
        threads,
        |_, r| {
            simulate_loop(&r.cfg, r.id, 0, None, |row, _| {
                (row.t + 1e-9 >= skip_s && row.tick % stride.max(1) == 0).then_some(*row)
            })
        },
        || pb.inc(1),
    )
    .into_iter()
    .flatten()
    .collect()
}

/// The approximators' rows of faulty runs: after the first fault plus `post_fault_skip_s`
/// (target f_j: α·τ on the faulty joint, 0 on the other), except within `post_fault_skip_s` of
/// a later fault's onset, and before it (target 0) four times sparser; up to where the arm is
/// lost (`plan.lost_rad`).
pub(super) fn approximator_rows(
    runs: &[TrainRun],
    cfg: &TrainConfig,
    lost_rad: Option<f64>,
    threads: usize,
    pb: &ProgressBar,
) -> Vec<Row> {
    let stride = cfg.approximator_stride.max(1);
    par_map(
        runs,
        threads,
        |_, run| {
            let first = run.faults.first().map_or(f64::INFINITY, |f| f.1);
            let post_from = first + cfg.post_fault_skip_s;
            let later = run.faults.get(1..).unwrap_or_default();
            let fault_joint = run.faults.first().map_or(0, |f| f.0);
            let mut lost = false;
            simulate_loop(&run.cfg, run.id, fault_joint, None, |r, rec| {
                if let Some(lim) = lost_rad {
                    let e = (0..2).map(|j| (rec.torque.q_ref[j] - rec.state.q[j]).abs());
                    lost |= e.fold(0.0, f64::max) > lim;
                }
                let keep = if lost {
                    false
                } else if r.t + 1e-9 >= post_from {
                    let settling = later
                        .iter()
                        .any(|&(_, t)| r.t + 1e-9 >= t && r.t + 1e-9 < t + cfg.post_fault_skip_s);
                    !settling && r.tick % stride == 0
                } else {
                    r.t + 1e-9 >= cfg.arm_after_s && r.t < first && r.tick % (4 * stride) == 0
                };
                keep.then_some(*r)
            })
        },
        || pb.inc(1),
    )
    .into_iter()
    .flatten()
    .collect()
}
