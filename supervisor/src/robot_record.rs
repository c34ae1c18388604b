//! What `supervisor robot run` leaves of every tick: `recording.csv` and the trace its ROS 2
//! bag is written from, built from the state and torque samples the supervisor took off the bus.

use crate::robot_setup::Setup;
use anyhow::Context;
use ipc_types::samples_v3::MAX_JOINTS;
use ipc_types::{FdiSampleV3, StateSampleV3, TorqueSampleV3};
use sim::robot_loop::RobotTrace;
use std::fmt::Write as _;
use std::path::Path;

/// The run as the in-process loop's trace, for the ROS 2 bag: per tick the measured state, the
/// command for the tick (the last one before it where none came) and what the drives delivered
/// over the tick before.
#[allow(clippy::needless_range_loop)] // one index across the trace's per-joint columns
pub fn trace_of(n: usize, states: &[StateSampleV3], torques: &[TorqueSampleV3]) -> RobotTrace {
    let col = || vec![Vec::with_capacity(states.len()); n];
    let mut tr = RobotTrace {
        t: Vec::with_capacity(states.len()),
        q: col(),
        qd: col(),
        tau: col(),
        effort: col(),
        ..Default::default()
    };
    let mut ti = torques.iter().peekable();
    let mut tau = [0.0; MAX_JOINTS];
    for s in states {
        while let Some(t) = ti.next_if(|t| t.header.tick <= s.header.tick) {
            tau = t.tau;
        }
        tr.t.push(s.t);
        for j in 0..n {
            tr.q[j].push(s.q[j]);
            tr.qd[j].push(s.qd[j]);
            tr.tau[j].push(tau[j]);
            tr.effort[j].push(s.tau_applied_prev[j]);
        }
    }
    tr
}

/// [`trace_of`] with what a plot of the run draws besides: the tracking error per tick, and
/// with a diagnosis its residual and the compensation in force.
pub fn plot_trace(
    setup: &Setup,
    states: &[StateSampleV3],
    torques: &[TorqueSampleV3],
    fdis: &[FdiSampleV3],
    comp_in_force: &[[f64; MAX_JOINTS]],
) -> RobotTrace {
    let n = setup.robot.dof();
    let mut tr = trace_of(n, states, torques);
    tr.e = (0..n)
        .map(|j| {
            states
                .iter()
                .map(|s| setup.cfg.trajectory.eval(j, s.t).0 - s.q[j])
                .collect()
        })
        .collect();
    // A plot wants one value per tick: the diagnosis of each tick the run had.
    if fdis.len() == states.len() {
        tr.r = (0..n)
            .map(|j| fdis.iter().map(|f| f.r[j]).collect())
            .collect();
    }
    if comp_in_force.len() == states.len() {
        tr.comp = (0..n)
            .map(|j| comp_in_force.iter().map(|c| c[j]).collect())
            .collect();
    }
    tr
}

/// One row per tick: time, then per joint the measured q and q̇, the reference, the torque
/// commanded for the tick, what the drives delivered over the tick before, and the fault's α.
pub fn write_csv(
    path: &Path,
    setup: &Setup,
    states: &[StateSampleV3],
    torques: &[TorqueSampleV3],
) -> anyhow::Result<()> {
    let n = setup.robot.dof();
    let mut s = String::from("tick,t,safety_mode");
    for col in ["q", "qd", "q_ref", "tau", "effort_prev", "alpha"] {
        for j in 1..=n {
            let _ = write!(s, ",{col}{j}");
        }
    }
    s.push('\n');
    let mut ti = torques.iter().peekable();
    for st in states {
        let k = st.header.tick;
        while ti.peek().is_some_and(|t| t.header.tick < k) {
            ti.next();
        }
        let torque = ti.peek().filter(|t| t.header.tick == k);
        let _ = write!(s, "{k},{:?},{}", st.t, st.safety_mode);
        let cols: [&[f64]; 2] = [&st.q[..n], &st.qd[..n]];
        for c in cols {
            for v in c {
                let _ = write!(s, ",{v:?}");
            }
        }
        for j in 0..n {
            let _ = write!(s, ",{:?}", setup.cfg.trajectory.eval(j, st.t).0);
        }
        for j in 0..n {
            match torque {
                Some(t) => {
                    let _ = write!(s, ",{:?}", t.tau[j]);
                }
                None => s.push(','),
            }
        }
        for c in [&st.tau_applied_prev[..n], &st.fault_alpha[..n]] {
            for v in c {
                let _ = write!(s, ",{v:?}");
            }
        }
        s.push('\n');
    }
    std::fs::write(path, s).with_context(|| format!("cannot write {}", path.display()))
}
