//! A subscriber written elsewhere reads the live state service from its documented layout: the
//! Python example of docs/INTERFACES.md, with the official iceoryx2 binding, against a real run.
//!
//! The interpreter is `$FTC_PYTHON` (`.ci/run` points it at a venv holding iceoryx2==0.10.0),
//! else `python3`. Without the package the test skips and says why, except under `CI=true`,
//! where it fails: CI exists to run it.

use stack_tests::*;
use std::process::Command;

/// One line of `scripts/state_listener.py`'s output.
struct Line {
    tick: u64,
    t: f64,
    q: [f64; 2],
    alpha: [f64; 2],
}

/// The installed binding's version, or why it cannot be imported.
fn iceoryx2_version(py: &str) -> Result<String, String> {
    let o = Command::new(py)
        .args([
            "-c",
            "import importlib.metadata, iceoryx2; print(importlib.metadata.version('iceoryx2'))",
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

/// `tick   412  t    4.12 s  q1 +0.70001  q2 -0.39993 rad  alpha 0.00,0.00`
fn parse(line: &str) -> Option<Line> {
    let w: Vec<&str> = line.split_whitespace().collect();
    if w.len() != 12 || w[0] != "tick" || w[2] != "t" || w[5] != "q1" || w[10] != "alpha" {
        return None;
    }
    let (a1, a2) = w[11].split_once(',')?;
    Some(Line {
        tick: w[1].parse().ok()?,
        t: w[3].parse().ok()?,
        q: [w[6].parse().ok()?, w[8].parse().ok()?],
        alpha: [a1.parse().ok()?, a2.parse().ok()?],
    })
}

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn python_example_reads_live_state_samples() {
    let py = python();
    match iceoryx2_version(&py) {
        Ok(v) => {
            eprintln!("{py}: iceoryx2 {v}");
            assert_eq!(v, "0.10.0", "docs/INTERFACES.md pins iceoryx2==0.10.0");
        }
        Err(why) => {
            let msg = format!(
                "the iceoryx2 Python package is not importable by {py} ({why}); install it \
                 (pip install iceoryx2==0.10.0, .ci/run does so into a venv) and set FTC_PYTHON"
            );
            assert!(!in_ci(), "CI=true: the interop test must run, but {msg}");
            eprintln!("SKIPPED: {msg}");
            return;
        }
    }
    let out = out_dir("py");
    let ns = namespace("py");
    // A fault from tick 5 on, so that the listener's fault factors are not all zero.
    let cfg = config(
        &out,
        "[fdi]\nactive = \"none\"\n[scenario]\nfaults = [{ time = 0.05, joint = 2, alpha = 0.5 }]\n",
    );
    // The stack runs until the listener has its samples and the recording has their ticks:
    // a slow interpreter start delays the test, it does not outlast the run.
    let sup = spawn_until_stopped(&ns, &out, &["--config", cfg.to_str().unwrap()]);
    let script = bin_dir().join("../../scripts/state_listener.py");
    let listener = Command::new(&py)
        .arg(&script)
        .args(["--namespace", &ns, "--count", "10", "--timeout", "60"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&listener.stdout);
    eprintln!("samples the Python listener read:\n{text}");
    assert!(
        listener.status.success(),
        "python failed: {text}{}",
        String::from_utf8_lossy(&listener.stderr)
    );
    let lines: Vec<Line> = text
        .lines()
        .map(|l| parse(l).unwrap_or_else(|| panic!("unexpected listener line '{l}'")))
        .collect();
    assert_eq!(lines.len(), 10, "{text}");
    let newest = lines.iter().map(|l| l.tick).max().unwrap();
    wait_for_tick_recorded(&out, newest, std::time::Duration::from_secs(30));
    sup.stop(&out);
    assert!(
        lines.iter().any(|l| l.alpha == [0.0, 0.5]),
        "the fault on joint 2 at 0.05 s is not among the samples read: {text}"
    );
    let ticks: Vec<u64> = lines.iter().map(|l| l.tick).collect();
    assert!(ticks.windows(2).all(|w| w[1] == w[0] + 1), "{ticks:?}");

    // Each sample is the one the Rust side recorded for that tick: same time, angles (printed
    // to 5 decimals) and fault factors.
    let rec = report::record::Recording::read(&out.join("recording.csv")).unwrap();
    let col = |name| rec.col(name).unwrap();
    let (tick, q1, q2, a1, a2) = (
        col("tick"),
        col("q1"),
        col("q2"),
        col("alpha1_true"),
        col("alpha2_true"),
    );
    for l in &lines {
        assert!(
            l.t.is_finite() && l.q.iter().chain(&l.alpha).all(|v| v.is_finite()),
            "tick {}: non-finite value",
            l.tick
        );
        assert!(
            (l.t - l.tick as f64 * ipc_types::DT).abs() <= 0.005 + 1e-9,
            "tick {} at t = {} s",
            l.tick,
            l.t
        );
        let row = tick
            .iter()
            .position(|&k| k == l.tick as f64)
            .unwrap_or_else(|| panic!("tick {} is not in the recording", l.tick));
        for (j, (printed, recorded)) in [(l.q[0], q1[row]), (l.q[1], q2[row])]
            .into_iter()
            .enumerate()
        {
            assert!(
                (printed - recorded).abs() <= 5e-6 + 1e-12,
                "tick {} q{}: python {printed} vs recording {recorded}",
                l.tick,
                j + 1
            );
        }
        assert!(
            (l.alpha[0] - a1[row]).abs() <= 0.005 && (l.alpha[1] - a2[row]).abs() <= 0.005,
            "tick {}: alpha {:?} vs recording {} {}",
            l.tick,
            l.alpha,
            a1[row],
            a2[row]
        );
    }
}

/// The n-joint stack's state (wire contract v3) from Python, from the docs alone: a Panda run
/// at 1 kHz, read by `scripts/robot_state_listener.py` through the official binding; every
/// sample it read is the one the supervisor recorded for that tick, to the bit.
#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn python_example_reads_live_v3_state_samples_of_a_panda() {
    let py = python();
    if let Err(why) = iceoryx2_version(&py) {
        let msg = format!(
            "the iceoryx2 Python package is not importable by {py} ({why}); install it \
             (pip install iceoryx2==0.10.0, .ci/run does so into a venv) and set FTC_PYTHON"
        );
        assert!(!in_ci(), "CI=true: the interop test must run, but {msg}");
        eprintln!("SKIPPED: {msg}");
        return;
    }
    let out = out_dir("py-v3");
    let ns = namespace("py-v3");
    // Long enough for any interpreter start; stopped by SIGTERM once the listener is done.
    let run = Command::new(bin("supervisor"))
        .args(["robot", "run", "--robot", "panda", "--duration", "600"])
        .args(["--namespace", &ns, "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let script = bin_dir().join("../../scripts/robot_state_listener.py");
    let listener = Command::new(&py)
        .arg(&script)
        .args(["--namespace", &ns, "--count", "50", "--timeout", "60"])
        .output()
        .unwrap();
    unsafe { libc::kill(run.id() as i32, libc::SIGTERM) };
    let o = run.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&listener.stdout);
    assert!(
        listener.status.success(),
        "python failed: {text}{}",
        String::from_utf8_lossy(&listener.stderr)
    );
    // A run stopped by a signal ends cleanly (130, as `supervisor run`) and writes what it saw.
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert_eq!(report(&out)["ended_by"], "signal 15");
    let csv = std::fs::read_to_string(out.join("recording.csv")).unwrap();
    let mut rows = csv.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let at = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = rows.map(|l| l.split(',').collect()).collect();
    let mut seen = 0;
    for line in text.lines() {
        // tick K t T joints 7 rate 1000.0 safety 0 q Q1,…,Q7
        let w: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(
            (w.len(), w[0], w[4], w[5], w[6], w[7], w[10]),
            (12, "tick", "joints", "7", "rate", "1000.0", "q"),
            "{line}"
        );
        let k: usize = w[1].parse().unwrap();
        let row = &rows[k];
        assert_eq!(row[at("tick")], w[1]);
        assert_eq!(row[at("t")].parse::<f64>(), w[3].parse::<f64>(), "{line}");
        let q: Vec<f64> = w[11].split(',').map(|x| x.parse().unwrap()).collect();
        for (j, qj) in q.iter().enumerate() {
            let rec: f64 = row[at(&format!("q{}", j + 1))].parse().unwrap();
            assert_eq!(*qj, rec, "tick {k} q{}", j + 1);
        }
        seen += 1;
    }
    assert_eq!(seen, 50, "{text}");
}
