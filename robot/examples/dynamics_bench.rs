//! ns per call of the dynamics on the shipped robots, with Pinocchio's per-call time measured
//! in the same run through its Python binding (the binding's call overhead measured and
//! subtracted; scripts/dynamics_oracle.py --bench).
//!
//!     cargo run --release -p robot --example dynamics_bench [-- --no-pinocchio]
//!
//! Each figure is the best of 200 rounds of 4 096 calls cycling over 64 random states within
//! the joint limits: short rounds, so that some run undisturbed on a machine shared with other
//! work, and the best is the code's speed. `$FTC_PYTHON` (default python3) runs Pinocchio: RNEA
//! and ABA in its own C++ batch loops, CRBA through the binding minus the binding's overhead.

use rand::{Rng, SeedableRng};
use robot::shipped::SHIPPED;
use robot::{Options, Robot, Workspace, MAX_JOINTS};
use std::hint::black_box;
use std::process::Command;
use std::time::Instant;

const ROUNDS: usize = 200;
const CALLS: usize = 4_096;

type State = [f64; 4 * MAX_JOINTS];

fn states(r: &Robot) -> Vec<State> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let n = r.dof();
    (0..64)
        .map(|_| {
            let mut s = [0.0; 4 * MAX_JOINTS];
            for (i, j) in r.joints().iter().enumerate() {
                let (lo, hi) = if j.lower.is_finite() {
                    (j.lower, j.upper)
                } else {
                    (-3.0, 3.0)
                };
                s[i] = rng.random_range(lo..=hi);
                s[n + i] = rng.random_range(-1.0..1.0);
                s[2 * n + i] = rng.random_range(-5.0..5.0);
                s[3 * n + i] = rng.random_range(-10.0..10.0);
            }
            s
        })
        .collect()
}

fn time(xs: &[State], mut f: impl FnMut(&State)) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..ROUNDS {
        let t0 = Instant::now();
        for k in 0..CALLS {
            f(black_box(&xs[k % xs.len()]));
        }
        best = best.min(t0.elapsed().as_nanos() as f64 / CALLS as f64);
    }
    best
}

struct Row {
    rnea: f64,
    crba: f64,
    aba: f64,
    chol: f64,
}

fn ours(r: &Robot, xs: &[State]) -> Row {
    let n = r.dof();
    let mut ws = Workspace::new();
    let mut out = [0.0; MAX_JOINTS];
    let mut m = [0.0; MAX_JOINTS * MAX_JOINTS];
    let rnea = time(xs, |s| {
        r.inverse_dynamics(
            &mut ws,
            &s[..n],
            &s[n..2 * n],
            &s[2 * n..3 * n],
            &mut out[..n],
        );
        black_box(&out);
    });
    let crba = time(xs, |s| {
        r.mass_matrix(&mut ws, &s[..n], &mut m[..n * n]);
        black_box(&m);
    });
    let aba = time(xs, |s| {
        r.forward_dynamics(
            &mut ws,
            &s[..n],
            &s[n..2 * n],
            &s[3 * n..4 * n],
            &mut out[..n],
        );
        black_box(&out);
    });
    let chol = time(xs, |s| {
        r.forward_dynamics_cholesky(
            &mut ws,
            &s[..n],
            &s[n..2 * n],
            &s[3 * n..4 * n],
            &mut out[..n],
        );
        black_box(&out);
    });
    Row {
        rnea,
        crba,
        aba,
        chol,
    }
}

/// Pinocchio's ns per call (rnea, crba, aba) and the binding's overhead, or why not.
fn pinocchio(r: &Robot, file: &str, xs: &[State]) -> Result<(Row, f64, String), String> {
    let n = r.dof();
    let dir = std::env::temp_dir().join(format!("robot-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let path = dir.join(format!("{}.csv", r.name()));
    let mut text = (0..4 * n)
        .map(|i| format!("c{i}"))
        .collect::<Vec<_>>()
        .join(",")
        + "\n";
    for s in xs {
        text += &s[..4 * n]
            .iter()
            .map(|x| format!("{x:.17e}"))
            .collect::<Vec<_>>()
            .join(",");
        text.push('\n');
    }
    std::fs::write(&path, text).map_err(|e| e.to_string())?;
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap();
    let py = std::env::var("FTC_PYTHON").unwrap_or_else(|_| "python3".into());
    let joints: Vec<&str> = r.joints().iter().map(|j| j.name.as_str()).collect();
    let o = Command::new(&py)
        .arg(repo.join("scripts/dynamics_oracle.py"))
        .args(["--bench", "--urdf"])
        .arg(repo.join(file))
        .arg("--joints")
        .arg(joints.join(","))
        .arg("--states")
        .arg(&path)
        .output()
        .map_err(|e| format!("cannot run {py}: {e}"))?;
    let _ = std::fs::remove_dir_all(&dir);
    if !o.status.success() {
        let e = String::from_utf8_lossy(&o.stderr);
        return Err(e.lines().last().unwrap_or("failed").to_string());
    }
    // "pinocchio 3.x overhead=… rnea=… crba=… aba=…"
    let line = String::from_utf8_lossy(&o.stdout).trim().to_string();
    let get = |k: &str| -> Result<f64, String> {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(&format!("{k}=")))
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| format!("no {k}= in '{line}'"))
    };
    let version = line.split_whitespace().nth(1).unwrap_or("?").to_string();
    Ok((
        Row {
            rnea: get("rnea")?,
            crba: get("crba")?,
            aba: get("aba")?,
            chol: f64::NAN,
        },
        get("overhead")?,
        version,
    ))
}

fn main() {
    let with_pin = !std::env::args().any(|a| a == "--no-pinocchio");
    println!(
        "ns per call, best of {ROUNDS} rounds of {CALLS} calls over 64 random states \
         (robot crate, release build)"
    );
    println!(
        "{:<12} {:>3} {:>8} {:>8} {:>8} {:>9} | {:>8} {:>8} {:>8} {:>9} | {:>6} {:>6} {:>6}",
        "robot",
        "n",
        "RNEA",
        "CRBA",
        "FD ABA",
        "FD Chol",
        "pin RNEA",
        "pin CRBA",
        "pin ABA",
        "pin ovh",
        "RNEA×",
        "CRBA×",
        "ABA×"
    );
    let mut pin_version = None;
    for s in SHIPPED {
        let r = Robot::shipped(s.name, &Options::default()).unwrap();
        let xs = states(&r);
        let o = ours(&r, &xs);
        let p = if with_pin {
            pinocchio(&r, s.file, &xs)
        } else {
            Err("--no-pinocchio".into())
        };
        match p {
            Ok((p, ovh, v)) => {
                pin_version = Some(v);
                println!(
                    "{:<12} {:>3} {:>8.0} {:>8.0} {:>8.0} {:>9.0} | {:>8.0} {:>8.0} {:>8.0} {:>9.0} | \
                     {:>6.2} {:>6.2} {:>6.2}",
                    s.name,
                    r.dof(),
                    o.rnea,
                    o.crba,
                    o.aba,
                    o.chol,
                    p.rnea,
                    p.crba,
                    p.aba,
                    ovh,
                    o.rnea / p.rnea,
                    o.crba / p.crba,
                    o.aba / p.aba
                );
            }
            Err(why) => {
                println!(
                    "{:<12} {:>3} {:>8.0} {:>8.0} {:>8.0} {:>9.0} | Pinocchio: {why}",
                    s.name,
                    r.dof(),
                    o.rnea,
                    o.crba,
                    o.aba,
                    o.chol
                );
            }
        }
    }
    if let Some(v) = pin_version {
        println!(
            "pin: Pinocchio {v}: RNEA and ABA in its C++ batch loops (rneaInParallel, abaInParallel, \
             1 thread); CRBA per call through the binding minus its overhead (pin ovh: a no-op \
             call, pin.neutral). ×: ours / Pinocchio's"
        );
    }
}
