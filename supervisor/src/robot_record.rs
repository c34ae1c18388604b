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

/// recording.csv written while the run goes: one row per tick (time, then per joint the measured
/// q and q̇, the reference, the torque commanded for the tick, what the drives delivered over the
/// tick before, and the fault's α), flushed every [`FLUSH_ROWS`] rows, so that a supervisor that
/// is killed leaves every row but the last few. A row waits for its tick's torque until a later
/// torque or two later states have arrived; a torque later than that is recorded as missing.
pub struct CsvStream {
    out: std::io::BufWriter<std::fs::File>,
    path: std::path::PathBuf,
    n: usize,
    /// Next state to write, and the torque index at or before its tick.
    next: usize,
    ti: usize,
    unflushed: usize,
}

/// 0.1 s of a 1 kHz run, 1 s of a 100 Hz one.
pub const FLUSH_ROWS: usize = 100;

impl CsvStream {
    pub fn create(path: &Path, setup: &Setup) -> anyhow::Result<Self> {
        use std::io::Write as _;
        let file = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        let n = setup.robot.dof();
        let mut s = String::from("tick,t,safety_mode");
        for col in ["q", "qd", "q_ref", "tau", "effort_prev", "alpha"] {
            for j in 1..=n {
                let _ = write!(s, ",{col}{j}");
            }
        }
        s.push('\n');
        let mut out = std::io::BufWriter::with_capacity(1 << 16, file);
        out.write_all(s.as_bytes())?;
        Ok(Self {
            out,
            path: path.to_path_buf(),
            n,
            next: 0,
            ti: 0,
            unflushed: 0,
        })
    }

    /// Writes every row that is decided; with `done`, every row left.
    pub fn follow(
        &mut self,
        setup: &Setup,
        states: &[StateSampleV3],
        torques: &[TorqueSampleV3],
        done: bool,
    ) -> anyhow::Result<()> {
        while let Some(st) = states.get(self.next) {
            let k = st.header.tick;
            while torques.get(self.ti).is_some_and(|t| t.header.tick < k) {
                self.ti += 1;
            }
            let here = torques.get(self.ti);
            let torque = here.filter(|t| t.header.tick == k);
            let decided = done || here.is_some() || states.len() > self.next + 2;
            if !decided {
                break;
            }
            self.row(setup, st, torque)
                .with_context(|| format!("cannot write {}", self.path.display()))?;
            self.next += 1;
        }
        if self.unflushed >= FLUSH_ROWS || done {
            use std::io::Write as _;
            self.out
                .flush()
                .with_context(|| format!("cannot write {}", self.path.display()))?;
            self.unflushed = 0;
        }
        Ok(())
    }

    fn row(
        &mut self,
        setup: &Setup,
        st: &StateSampleV3,
        torque: Option<&TorqueSampleV3>,
    ) -> std::io::Result<()> {
        use std::io::Write as _;
        let (n, o) = (self.n, &mut self.out);
        write!(o, "{},{:?},{}", st.header.tick, st.t, st.safety_mode)?;
        for c in [&st.q[..n], &st.qd[..n]] {
            for v in c {
                write!(o, ",{v:?}")?;
            }
        }
        for j in 0..n {
            write!(o, ",{:?}", setup.cfg.trajectory.eval(j, st.t).0)?;
        }
        for j in 0..n {
            match torque {
                Some(t) => write!(o, ",{:?}", t.tau[j])?,
                None => write!(o, ",")?,
            }
        }
        for c in [&st.tau_applied_prev[..n], &st.fault_alpha[..n]] {
            for v in c {
                write!(o, ",{v:?}")?;
            }
        }
        writeln!(o)?;
        self.unflushed += 1;
        Ok(())
    }
}
