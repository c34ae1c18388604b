//! The project's dynamics against Pinocchio (RNEA, CRBA, h, g, ABA: ≤ 1e-9) and MuJoCo (forward
//! dynamics: ≤ 1e-6) on 10 000 random states per shipped robot, within the joint limits.
//!
//! The states are written here, `scripts/dynamics_oracle.py` evaluates them in both engines
//! through `$FTC_PYTHON` (`.ci/run` builds a venv with `pin` and `mujoco`), and the answers are
//! compared entry by entry. The error of a quantity at a state is max_i |ours_i − theirs_i| /
//! max(max_i |theirs_i|, 1): relative to the vector's size, absolute where the whole vector is
//! below 1 N·m (or kg·m², rad/s²). Without the packages the test skips with a message, except
//! under CI=true where it fails.

use rand::{Rng, SeedableRng};
use robot::shipped::SHIPPED;
use robot::{Options, Robot, Workspace, MAX_JOINTS};
use std::path::{Path, PathBuf};
use std::process::Command;

const STATES: usize = 10_000;

fn python() -> String {
    std::env::var("FTC_PYTHON").unwrap_or_else(|_| "python3".into())
}

fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The versions of pin and mujoco, or why they cannot be imported.
fn versions(py: &str) -> Result<String, String> {
    let o = Command::new(py)
        .args([
            "-c",
            "import importlib.metadata as m, pinocchio, mujoco; \
             print('pin', m.version('pin'), 'mujoco', m.version('mujoco'))",
        ])
        .output()
        .map_err(|e| format!("cannot run {py}: {e}"))?;
    if o.status.success() {
        Ok(String::from_utf8_lossy(&o.stdout).trim().to_string())
    } else {
        let err = String::from_utf8_lossy(&o.stderr);
        Err(err.lines().last().unwrap_or("import failed").to_string())
    }
}

/// Random (q, q̇, q̈, τ) within the limits: q in [lower, upper] (±π for a continuous joint),
/// |q̇| ≤ the velocity limit (2 rad/s where none), |q̈| ≤ 10, |τ| ≤ the effort limit (20).
fn states(r: &Robot, seed: u64) -> Vec<[f64; 4 * MAX_JOINTS]> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let n = r.dof();
    (0..STATES)
        .map(|_| {
            let mut s = [0.0; 4 * MAX_JOINTS];
            for (i, j) in r.joints().iter().enumerate() {
                let (lo, hi) = if j.lower.is_finite() {
                    (j.lower, j.upper)
                } else {
                    (-std::f64::consts::PI, std::f64::consts::PI)
                };
                let v = j.velocity_limit.unwrap_or(2.0);
                let e = j.effort_limit.unwrap_or(20.0);
                s[i] = rng.random_range(lo..=hi);
                s[n + i] = rng.random_range(-v..=v);
                s[2 * n + i] = rng.random_range(-10.0..=10.0);
                s[3 * n + i] = rng.random_range(-e..=e);
            }
            s
        })
        .collect()
}

fn err(ours: &[f64], theirs: &[f64]) -> f64 {
    let scale = theirs.iter().fold(1.0f64, |m, x| m.max(x.abs()));
    ours.iter()
        .zip(theirs)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
        / scale
}

#[derive(Default, Debug)]
struct Worst {
    rnea: f64,
    crba: f64,
    bias: f64,
    gravity: f64,
    aba: f64,
    cholesky: f64,
    mujoco_aba: f64,
}

fn compare(r: &Robot, file: &str, out_dir: &Path, py: &str) -> Worst {
    let n = r.dof();
    let xs = states(r, 24 + n as u64);
    let states_csv = out_dir.join(format!("{}-states.csv", r.name()));
    let mut text = String::new();
    let names = ["q", "qd", "qdd", "tau"];
    let header: Vec<String> = names
        .iter()
        .flat_map(|p| (1..=n).map(move |i| format!("{p}{i}")))
        .collect();
    text += &header.join(",");
    text.push('\n');
    for s in &xs {
        let row: Vec<String> = s[..4 * n].iter().map(|x| format!("{x:.17e}")).collect();
        text += &row.join(",");
        text.push('\n');
    }
    std::fs::write(&states_csv, text).unwrap();
    let out_csv = out_dir.join(format!("{}-oracle.csv", r.name()));
    let joints: Vec<&str> = r.joints().iter().map(|j| j.name.as_str()).collect();
    let o = Command::new(py)
        .arg(repo().join("scripts/dynamics_oracle.py"))
        .arg("--urdf")
        .arg(repo().join(file))
        .arg("--joints")
        .arg(joints.join(","))
        .arg("--states")
        .arg(&states_csv)
        .arg("--out")
        .arg(&out_csv)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "dynamics_oracle.py failed on {file}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let table = std::fs::read_to_string(&out_csv).unwrap();
    let mut lines = table.lines();
    let head = lines.next().unwrap();
    assert_eq!(head.split(',').count(), n * n + 5 * n, "{head}");
    let mut ws = Workspace::new();
    let mut w = Worst::default();
    let mut rows = 0;
    for (s, line) in xs.iter().zip(lines) {
        rows += 1;
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let (q, qd, qdd, tau) = (&s[..n], &s[n..2 * n], &s[2 * n..3 * n], &s[3 * n..4 * n]);
        let mut at = 0;
        let mut take = |k: usize| {
            let x = &v[at..at + k];
            at += k;
            x.to_vec()
        };
        let (p_tau, p_m, p_h, p_g, p_fd, mj_fd) =
            (take(n), take(n * n), take(n), take(n), take(n), take(n));
        let mut buf = [0.0; MAX_JOINTS];
        let mut m = [0.0; MAX_JOINTS * MAX_JOINTS];
        r.inverse_dynamics(&mut ws, q, qd, qdd, &mut buf[..n]);
        w.rnea = w.rnea.max(err(&buf[..n], &p_tau));
        r.mass_matrix(&mut ws, q, &mut m[..n * n]);
        w.crba = w.crba.max(err(&m[..n * n], &p_m));
        r.bias(&mut ws, q, qd, &mut buf[..n]);
        w.bias = w.bias.max(err(&buf[..n], &p_h));
        r.gravity_torque(&mut ws, q, &mut buf[..n]);
        w.gravity = w.gravity.max(err(&buf[..n], &p_g));
        r.forward_dynamics(&mut ws, q, qd, tau, &mut buf[..n]);
        w.aba = w.aba.max(err(&buf[..n], &p_fd));
        w.mujoco_aba = w.mujoco_aba.max(err(&buf[..n], &mj_fd));
        r.forward_dynamics_cholesky(&mut ws, q, qd, tau, &mut buf[..n]);
        w.cholesky = w.cholesky.max(err(&buf[..n], &p_fd));
    }
    assert_eq!(rows, STATES, "{out_csv:?} has {rows} rows");
    w
}

#[test]
fn dynamics_match_pinocchio_and_mujoco() {
    let py = python();
    match versions(&py) {
        Ok(v) => eprintln!("{py}: {v}"),
        Err(why) => {
            let msg = format!(
                "pin and mujoco are not importable by {py} ({why}); install them (pip install \
                 pin==4.1.0 mujoco==4.1.0, .ci/run does so into a venv) and set FTC_PYTHON"
            );
            assert!(!in_ci(), "CI=true: the oracle test must run, but {msg}");
            eprintln!("SKIPPED: {msg}");
            return;
        }
    }
    let out_dir = repo().join("target/robot-oracle");
    std::fs::create_dir_all(&out_dir).unwrap();
    for s in SHIPPED {
        let r = Robot::shipped(s.name, &Options::default()).unwrap();
        let w = compare(&r, s.file, &out_dir, &py);
        eprintln!(
            "{:<12} vs Pinocchio: RNEA {:.1e}  M {:.1e}  h {:.1e}  g {:.1e}  ABA {:.1e}  \
             Cholesky {:.1e};  vs MuJoCo: FD {:.1e}",
            s.name, w.rnea, w.crba, w.bias, w.gravity, w.aba, w.cholesky, w.mujoco_aba
        );
        // Measured (docs/ROBOTS.md): at most 2.0e-14 against Pinocchio (the Panda's Cholesky
        // FD), 3.7e-14 against MuJoCo for the Panda and the UR5, and 3.8e-10 against MuJoCo
        // for the paper's arm, whose point masses MuJoCo only loads with the 1e-10 kg·m² the
        // script gives them. The bounds are 50× and 25× those, well inside the 1e-9
        // (Pinocchio) and 1e-6 (MuJoCo).
        for (what, e) in [
            ("RNEA", w.rnea),
            ("M", w.crba),
            ("h", w.bias),
            ("g", w.gravity),
            ("ABA", w.aba),
            ("Cholesky FD", w.cholesky),
        ] {
            assert!(
                e <= 1e-12,
                "{}: {what} differs from Pinocchio by {e:e}",
                s.name
            );
        }
        let mujoco_bound = if s.name == "paper-2link" { 1e-8 } else { 1e-12 };
        assert!(
            w.mujoco_aba <= mujoco_bound,
            "{}: FD differs from MuJoCo by {:e}",
            s.name,
            w.mujoco_aba
        );
    }
}
