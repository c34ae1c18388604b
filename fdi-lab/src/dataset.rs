//! Data from closed-loop runs of the protocol: one row per tick with what an fdi sees (the torque
//! commanded over the last interval, the previous and the current state) and the ground truth
//! (the fault and the torque it took away), the deterministic parallel runner every batch of
//! simulations goes through, and the CSV files `fdi dataset` writes and `fdi anfis` reads.

use crate::protocol::{Case, Protocol};
use fdi::Diagnoser;
use ftc::FtcRule;
use sim::{run, TickRecord};
use std::io::Write;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// What one tick k ≥ 1 of a run offers: τ(t) is the torque commanded over [t_{k−1}, t_k] (the
/// torque sample of tick k − 1, which the fdi receives beside state k).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Row {
    pub traj: usize,
    pub tick: u64,
    pub t: f64,
    pub tau: [f64; 2],
    pub q_prev: [f64; 2],
    pub qd_prev: [f64; 2],
    pub q: [f64; 2],
    pub qd: [f64; 2],
    /// Ground truth: faulty joint of the case (0 = none) and its α; `alpha` is 0 before T.
    pub fault_joint: u32,
    pub alpha: f64,
    /// Ground truth fault function per joint: commanded − applied torque over the interval.
    pub f: [f64; 2],
}

/// CSV column names of [`Row`], in order.
pub const COLUMNS: [&str; 17] = [
    "traj",
    "tick",
    "t",
    "tau1",
    "tau2",
    "q1_prev",
    "q2_prev",
    "qd1_prev",
    "qd2_prev",
    "q1",
    "q2",
    "qd1",
    "qd2",
    "fault_joint",
    "alpha",
    "f1",
    "f2",
];

impl Row {
    pub fn values(&self) -> [f64; 17] {
        [
            self.traj as f64,
            self.tick as f64,
            self.t,
            self.tau[0],
            self.tau[1],
            self.q_prev[0],
            self.q_prev[1],
            self.qd_prev[0],
            self.qd_prev[1],
            self.q[0],
            self.q[1],
            self.qd[0],
            self.qd[1],
            self.fault_joint as f64,
            self.alpha,
            self.f[0],
            self.f[1],
        ]
    }

    /// The row of tick k from the records of ticks k − 1 and k.
    pub fn from_records(traj: usize, case: &Case, prev: &TickRecord, cur: &TickRecord) -> Self {
        let (fault_joint, _) = case.fault.unwrap_or((0, 0.0));
        Self::from_records_of(traj, fault_joint, prev, cur)
    }

    /// The same for a run whose (first) faulty joint is `fault_joint` (0: healthy).
    pub fn from_records_of(
        traj: usize,
        fault_joint: u32,
        prev: &TickRecord,
        cur: &TickRecord,
    ) -> Self {
        let s = &cur.state;
        Self {
            traj,
            tick: s.header.tick,
            t: s.t,
            tau: prev.torque.tau,
            q_prev: prev.state.q,
            qd_prev: prev.state.qd,
            q: s.q,
            qd: s.qd,
            fault_joint,
            alpha: if fault_joint > 0 {
                s.fault_alpha[fault_joint as usize - 1]
            } else {
                0.0
            },
            f: [
                s.tau_cmd_prev[0] - s.tau_applied_prev[0],
                s.tau_cmd_prev[1] - s.tau_applied_prev[1],
            ],
        }
    }
}

/// Runs `case` with no FTC and calls `keep` with every row (k ≥ 1); the rows `keep` returns
/// `Some` for are collected. An fdi may ride along (it cannot change a run without FTC).
pub fn simulate<R>(
    protocol: &Protocol,
    case: &Case,
    fdi: Option<&mut dyn Diagnoser>,
    keep: impl FnMut(&Row, &TickRecord) -> Option<R>,
) -> Vec<R> {
    let cfg = protocol.loop_config(case, FtcRule::None);
    let fault_joint = case.fault.map_or(0, |(j, _)| j);
    simulate_loop(&cfg, case.trajectory, fault_joint, fdi, keep)
}

/// [`simulate`] for any loop configuration (a protocol v2 case, another plant profile); `traj`
/// and `fault_joint` only label the rows.
pub fn simulate_loop<R>(
    cfg: &sim::LoopConfig,
    traj: usize,
    fault_joint: u32,
    fdi: Option<&mut dyn Diagnoser>,
    mut keep: impl FnMut(&Row, &TickRecord) -> Option<R>,
) -> Vec<R> {
    let mut out = Vec::new();
    let mut prev: Option<TickRecord> = None;
    run(cfg, fdi, |r| {
        if let Some(p) = &prev {
            let row = Row::from_records_of(traj, fault_joint, p, r);
            if let Some(x) = keep(&row, r) {
                out.push(x);
            }
        }
        prev = Some(*r);
    });
    out
}

/// Maps `f` over `items` on `threads` workers. Workers take the next index from a shared counter
/// (so a slow item does not idle the other worker), and results are put back in index order: the
/// output never depends on scheduling. `tick` is called after each item (for progress bars).
pub fn par_map<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    f: impl Fn(usize, &T) -> R + Sync,
    tick: impl Fn() + Sync,
) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let slots: Mutex<Vec<Option<R>>> = Mutex::new((0..items.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads.max(1).min(items.len().max(1)) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(item) = items.get(i) else { break };
                let r = f(i, item);
                slots.lock().expect("no worker panicked")[i] = Some(r);
                tick();
            });
        }
    });
    slots
        .into_inner()
        .expect("no worker panicked")
        .into_iter()
        .map(|r| r.expect("every index was processed"))
        .collect()
}

/// The estimators' training rows: healthy runs of `range`, ticks from `skip_s` on, every
/// `stride`-th tick (the phase of the stride is fixed, so the rows are a pure function of the
/// arguments).
pub fn healthy_rows(
    protocol: &Protocol,
    range: std::ops::Range<usize>,
    skip_s: f64,
    stride: u64,
    threads: usize,
    tick: impl Fn() + Sync,
) -> Vec<Row> {
    let cases = protocol.healthy_cases(range);
    par_map(
        &cases,
        threads,
        |_, c| {
            simulate(protocol, c, None, |row, _| {
                (row.t + 1e-9 >= skip_s && row.tick % stride.max(1) == 0).then_some(*row)
            })
        },
        tick,
    )
    .into_iter()
    .flatten()
    .collect()
}

pub use report::csv::{CsvError, Table};

/// Writes rows as CSV with the [`COLUMNS`] header. Values are printed with Rust's shortest
/// round-trip formatting, so a reader gets the exact doubles back.
pub fn write_csv(out: &mut impl Write, rows: &[Row]) -> std::io::Result<()> {
    writeln!(out, "{}", COLUMNS.join(","))?;
    for r in rows {
        let v = r.values();
        let mut first = true;
        for (i, x) in v.iter().enumerate() {
            if !first {
                out.write_all(b",")?;
            }
            first = false;
            // traj, tick and fault_joint are integers.
            if matches!(i, 0 | 1 | 13) {
                write!(out, "{}", *x as u64)?;
            } else {
                write!(out, "{x:?}")?;
            }
        }
        out.write_all(b"\n")?;
    }
    Ok(())
}

impl From<&Row> for fdi::manfis::TickSignals {
    fn from(r: &Row) -> Self {
        Self {
            tau: r.tau,
            q_prev: r.q_prev,
            qd_prev: r.qd_prev,
            q: r.q,
            qd: r.qd,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn par_map_keeps_index_order_whatever_the_thread_count() {
        let items: Vec<u64> = (0..37).collect();
        // Uneven work so that workers finish out of order.
        let f = |i: usize, x: &u64| {
            let mut acc = *x;
            for k in 0..((i * 7919) % 5000) as u64 {
                acc = acc.wrapping_mul(6364136223846793005).wrapping_add(k);
            }
            (i, acc)
        };
        let one = par_map(&items, 1, f, || {});
        let two = par_map(&items, 2, f, || {});
        assert_eq!(one, two);
        assert!(one.iter().enumerate().all(|(i, (j, _))| i == *j));
    }

    #[test]
    fn rows_pair_the_previous_torque_with_the_new_state() {
        let p = Protocol::default_protocol();
        let case = Case {
            trajectory: 3,
            fault: Some((2, 0.5)),
        };
        let rows = simulate(&p, &case, None, |r, _| Some(*r));
        assert_eq!(rows.len(), 4799);
        assert_eq!(rows[0].tick, 1);
        for w in rows.windows(2) {
            assert_eq!(w[1].q_prev, w[0].q);
            assert_eq!(w[1].qd_prev, w[0].qd);
        }
        // The fault function is α·τ on joint 2 after T and 0 elsewhere.
        for r in &rows {
            if r.t > 24.0 + 1e-9 {
                assert!((r.f[1] - 0.5 * r.tau[1]).abs() < 1e-9, "{r:?}");
                assert_eq!(r.alpha, 0.5);
            } else {
                assert_eq!(r.f, [0.0; 2]);
            }
            assert_eq!(r.f[0], 0.0);
        }
    }

    #[test]
    fn csv_round_trips_exactly_and_reports_bad_input() {
        let p = Protocol::default_protocol();
        let case = Case {
            trajectory: 0,
            fault: None,
        };
        let rows: Vec<Row> = simulate(&p, &case, None, |r, _| Some(*r))
            .into_iter()
            .take(50)
            .collect();
        let dir = std::env::temp_dir().join(format!("fdi-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("rows.csv");
        let mut buf = Vec::new();
        write_csv(&mut buf, &rows).unwrap();
        std::fs::write(&path, &buf).unwrap();
        let t = Table::read(&path).unwrap();
        assert_eq!(t.columns, COLUMNS.map(String::from).to_vec());
        assert_eq!(t.rows(), 50);
        let q1 = t.select(&["q1".into()], "x").unwrap();
        assert!(q1.iter().zip(&rows).all(|(a, r)| *a == r.q[0]));
        assert!(matches!(
            t.select(&["nope".into()], "x"),
            Err(CsvError::MissingColumn { .. })
        ));
        let text = String::from_utf8(buf).unwrap();
        let mut bad_fields: Vec<String> = text.lines().take(3).map(String::from).collect();
        let mut f: Vec<&str> = bad_fields[2].split(',').collect();
        f[4] = "NaN";
        bad_fields[2] = f.join(",");
        std::fs::write(&path, bad_fields.join("\n")).unwrap();
        let e = Table::read(&path).unwrap_err();
        assert!(
            matches!(&e, CsvError::NotANumber { line: 3, column, .. } if column == "tau2"),
            "{e}"
        );
        std::fs::write(&path, "a,b\n1,2,3\n").unwrap();
        assert!(matches!(
            Table::read(&path),
            Err(CsvError::FieldCount { line: 2, .. })
        ));
        std::fs::remove_dir_all(&dir).ok();
    }
}
