//! `supervisor robot info|id|fd|mass`: a robot model from its URDF, checkable from a shell.
//!
//! `info` prints the chain; `id`, `fd` and `mass` read a CSV of states (a header row naming
//! the columns, then one state per row) and write one row of results per state with 17
//! significant digits, so that any other tool can compare them bit for bit where it can.

use anyhow::{bail, Context};
use robot::{Robot, Workspace, MAX_JOINTS};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub use node::robot_args::ModelArgs;

#[derive(Debug, Clone, clap::Args)]
pub struct TableArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Input CSV: a header row, then one state per row.
    #[arg(long, value_name = "IN")]
    pub csv: PathBuf,
    /// Output CSV (written whole only when every input row is valid).
    #[arg(long, value_name = "OUT")]
    pub out: PathBuf,
}

#[derive(Debug, clap::Subcommand)]
pub enum RobotCmd {
    /// Print the chain: joints root → tip with type, axis, limits, damping; links with mass.
    Info(ModelArgs),
    /// Inverse dynamics: rows q1..qn,qd1..qdn,qdd1..qddn → tau1..taun (RNEA).
    Id(TableArgs),
    /// Forward dynamics: rows q1..qn,qd1..qdn,tau1..taun → qdd1..qddn (ABA).
    Fd(TableArgs),
    /// Mass matrix: rows q1..qn → m11..mnn, row-major (CRBA).
    Mass(TableArgs),
    /// The arm in the in-process closed loop (n-joint plant and CT-PID) at a rate up to 1 kHz,
    /// with the n-joint diagnosis and compensation, payloads and a plot of the run.
    Sim(Box<crate::robot_sim_cli::SimArgs>),
    /// The arm as the multiprocess stack: the n-joint plant and controller processes over
    /// iceoryx2 (wire contract v3), realtime at the rate or lockstep; report.json and a CSV.
    Run(Box<crate::robot_run::RunArgs>),
    /// A ROS 2 bag of the arm (/joint_states, /effort_command) through the `fdi robot` process
    /// and the compensation rule in open loop: the diagnosis of a recorded run or a real log.
    Replay(Box<crate::robot_replay::ReplayArgs>),
}

pub fn load(m: &ModelArgs) -> anyhow::Result<Robot> {
    m.load()
}

pub fn run(cmd: &RobotCmd) -> anyhow::Result<()> {
    match cmd {
        RobotCmd::Info(m) => {
            print!("{}", info(&load(m)?));
            Ok(())
        }
        RobotCmd::Id(t) => table(t, Kind::Id),
        RobotCmd::Fd(t) => table(t, Kind::Fd),
        RobotCmd::Mass(t) => table(t, Kind::Mass),
        RobotCmd::Sim(a) => crate::robot_sim_cli::run(a),
        RobotCmd::Run(a) => crate::robot_run::run(a),
        RobotCmd::Replay(a) => crate::robot_replay::run(a),
    }
}

fn num(x: f64) -> String {
    if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{x}")
    }
}

/// The chain as a table a robotics engineer checks against the datasheet.
pub fn info(r: &Robot) -> String {
    let mut s = String::new();
    let g = r.gravity();
    let _ = writeln!(
        s,
        "robot {} ({}): {} movable joints, root link {}, tip link {}, gravity ({}, {}, {}) m/s²",
        r.name(),
        r.source(),
        r.dof(),
        r.root_link(),
        r.tip_link(),
        g[0],
        g[1],
        g[2]
    );
    let _ = writeln!(
        s,
        "joints, root to tip (limits: rad, rad/s, N·m; or m, m/s, N):"
    );
    let w = r
        .joints()
        .iter()
        .map(|j| j.name.len())
        .max()
        .unwrap_or(4)
        .max(4);
    let _ = writeln!(
        s,
        "  {:>2}  {:<w$}  {:<10}  {:<20}  {:>14}  {:>14}  {:>8}  {:>8}  {:>8}  {:>8}",
        "#", "name", "type", "axis", "lower", "upper", "velocity", "effort", "damping", "friction"
    );
    for (i, j) in r.joints().iter().enumerate() {
        let axis = format!("({}, {}, {})", j.axis[0], j.axis[1], j.axis[2]);
        let opt = |x: Option<f64>| x.map_or("-".to_string(), num);
        let _ = writeln!(
            s,
            "  {:>2}  {:<w$}  {:<10}  {:<20}  {:>14}  {:>14}  {:>8}  {:>8}  {:>8}  {:>8}",
            i + 1,
            j.name,
            j.kind.as_str(),
            axis,
            num(j.lower),
            num(j.upper),
            opt(j.velocity_limit),
            opt(j.effort_limit),
            num(j.damping),
            num(j.friction)
        );
    }
    let _ = writeln!(s, "links (mass in kg; where its inertia goes):");
    let lw = r
        .links()
        .iter()
        .map(|l| l.name.len())
        .max()
        .unwrap_or(4)
        .max(4);
    for l in r.links() {
        let into = match l.body {
            None => "fixed base".to_string(),
            Some(b) => format!("body {} (after {})", b + 1, r.joints()[b].name),
        };
        let _ = writeln!(s, "  {:<lw$}  {:>10}  {}", l.name, num(l.mass), into);
    }
    let _ = writeln!(
        s,
        "total mass {:.6} kg, of which the joints move {:.6} kg",
        r.total_mass(),
        r.moving_mass()
    );
    s
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Id,
    Fd,
    Mass,
}

fn names(prefix: &str, n: usize) -> impl Iterator<Item = String> + '_ {
    (1..=n).map(move |i| format!("{prefix}{i}"))
}

fn columns(kind: Kind, n: usize) -> (Vec<String>, Vec<String>) {
    let cat = |ps: &[&str]| ps.iter().flat_map(|p| names(p, n)).collect::<Vec<_>>();
    match kind {
        Kind::Id => (cat(&["q", "qd", "qdd"]), cat(&["tau"])),
        Kind::Fd => (cat(&["q", "qd", "tau"]), cat(&["qdd"])),
        Kind::Mass => (
            cat(&["q"]),
            (1..=n)
                .flat_map(|i| (1..=n).map(move |j| format!("m{i}{j}")))
                .collect(),
        ),
    }
}

/// Parses the input table; every error names the file, the line and the column.
fn read_rows(path: &Path, want: &[String]) -> anyhow::Result<Vec<Vec<f64>>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let p = path.display();
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((hl, header)) = lines.next() else {
        bail!("{p}: empty: want a header row {}", want.join(","));
    };
    let got: Vec<&str> = header.split(',').map(str::trim).collect();
    if got.len() != want.len() {
        bail!(
            "{p}:{}: the header has {} columns, want {} ({})",
            hl + 1,
            got.len(),
            want.len(),
            want.join(",")
        );
    }
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        if g != w {
            bail!("{p}:{}: column {} is '{g}', want '{w}'", hl + 1, k + 1);
        }
    }
    let mut rows = Vec::new();
    for (i, line) in lines {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != want.len() {
            bail!(
                "{p}:{}: {} values, want {} ({})",
                i + 1,
                cells.len(),
                want.len(),
                want.join(",")
            );
        }
        let mut row = Vec::with_capacity(cells.len());
        for (k, c) in cells.iter().enumerate() {
            let x: f64 = c.parse().map_err(|_| {
                anyhow::anyhow!("{p}:{}: column {} is '{c}', not a number", i + 1, want[k])
            })?;
            if !x.is_finite() {
                bail!("{p}:{}: column {} is {c}: must be finite", i + 1, want[k]);
            }
            row.push(x);
        }
        rows.push(row);
    }
    Ok(rows)
}

fn table(t: &TableArgs, kind: Kind) -> anyhow::Result<()> {
    let r = load(&t.model)?;
    let n = r.dof();
    let (input, output) = columns(kind, n);
    let rows = read_rows(&t.csv, &input)?;
    let mut out = output.join(",");
    out.push('\n');
    let mut ws = Workspace::new();
    let mut res = [0.0; MAX_JOINTS * MAX_JOINTS];
    for row in &rows {
        let len = match kind {
            Kind::Id => {
                r.inverse_dynamics(
                    &mut ws,
                    &row[..n],
                    &row[n..2 * n],
                    &row[2 * n..],
                    &mut res[..n],
                );
                n
            }
            Kind::Fd => {
                r.forward_dynamics(
                    &mut ws,
                    &row[..n],
                    &row[n..2 * n],
                    &row[2 * n..],
                    &mut res[..n],
                );
                n
            }
            Kind::Mass => {
                r.mass_matrix(&mut ws, &row[..n], &mut res[..n * n]);
                n * n
            }
        };
        let cells: Vec<String> = res[..len].iter().map(|x| format!("{x:.16e}")).collect();
        out += &cells.join(",");
        out.push('\n');
    }
    std::fs::write(&t.out, out).with_context(|| format!("cannot write {}", t.out.display()))?;
    eprintln!(
        "{}: {} rows of {} for {} ({} joints)",
        t.out.display(),
        rows.len(),
        match kind {
            Kind::Id => "joint torques",
            Kind::Fd => "joint accelerations",
            Kind::Mass => "mass matrices",
        },
        r.name(),
        n
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_are_named_as_the_issue_says() {
        let (i, o) = columns(Kind::Mass, 2);
        assert_eq!(i, ["q1", "q2"]);
        assert_eq!(o, ["m11", "m12", "m21", "m22"]);
        let (i, o) = columns(Kind::Fd, 2);
        assert_eq!(i, ["q1", "q2", "qd1", "qd2", "tau1", "tau2"]);
        assert_eq!(o, ["qdd1", "qdd2"]);
    }
}
