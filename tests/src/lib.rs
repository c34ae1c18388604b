//! Helpers for the end-to-end tests: locate the built binaries, give each test its own
//! namespace and output directory, run the supervisor.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// target/<profile>/ of the running test binary (tests live in target/<profile>/deps/).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let deps = exe.parent().expect("deps dir");
    deps.parent().expect("profile dir").to_path_buf()
}

pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(
        p.is_file(),
        "{} is missing: build the binaries first (scripts/test does: cargo build --release --workspace)",
        p.display()
    );
    p
}

/// A namespace no other test (or run) uses.
pub fn namespace(test: &str) -> String {
    format!("t{}-{}", std::process::id(), test)
}

pub fn out_dir(test: &str) -> PathBuf {
    let d = bin_dir().join("test-out").join(namespace(test));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create out dir");
    d
}

pub fn supervisor(args: &[&str]) -> Output {
    Command::new(bin("supervisor"))
        .args(args)
        .output()
        .expect("spawn supervisor")
}

/// Starts `supervisor run --namespace NS --out OUT --no-plots --quiet EXTRA…` in the
/// background (stdout discarded, stderr piped for the test's failure message).
pub fn spawn_run(ns: &str, out: &Path, extra: &[&str]) -> std::process::Child {
    Command::new(bin("supervisor"))
        .args(["run", "--namespace", ns, "--out"])
        .arg(out)
        .args(["--no-plots", "--quiet"])
        .args(extra)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn supervisor run")
}

pub fn report(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("report.json")).expect("report.json written");
    serde_json::from_str(&text).expect("report.json parses")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// True while a process with this pid runs. A zombie (exited, not yet reaped by whoever
/// inherited it) does not run: it only waits for its parent's waitpid.
pub fn pid_exists(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => stat
            .rfind(')')
            .and_then(|i| stat[i + 1..].split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}

/// Writes a config file for a test.
pub fn config(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("config.toml");
    std::fs::write(&p, text).expect("write config");
    p
}

/// Names of the iceoryx2 nodes of a namespace that still exist, alive or dead, on either
/// variant (the futex variant's are marked "(futex)"): after a clean shutdown there must be none.
pub fn nodes_of(ns: &str) -> Vec<String> {
    let mut names = nodes_of_variant::<iceoryx2::prelude::ipc::Service>(
        ns,
        iceoryx2::config::Config::global_config(),
    );
    names.extend(
        nodes_of_variant::<node::wake::FutexIpc>(ns, &node::wake::futex_config())
            .into_iter()
            .map(|n| format!("{n} (futex)")),
    );
    names
}

fn nodes_of_variant<S: iceoryx2::service::Service>(
    ns: &str,
    config: &iceoryx2::config::Config,
) -> Vec<String> {
    use iceoryx2::node::NodeView;
    use iceoryx2::prelude::*;
    let prefix = format!("{ns}.");
    let mut names = vec![];
    let _ = Node::<S>::list(config, |state| {
        let name = match &state {
            NodeState::Alive(v) => v.details().as_ref().map(|d| d.name().as_str().to_string()),
            NodeState::Dead(v) => v.details().as_ref().map(|d| d.name().as_str().to_string()),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => None,
        };
        if let Some(n) = name.filter(|n| n.starts_with(&prefix)) {
            names.push(n);
        }
        CallbackProgression::Continue
    });
    names
}

/// Waits until the run writing into `out` has recorded at least `ticks` ticks (the supervisor
/// writes its recording through after every batch), polling every 20 ms up to `timeout`.
/// Returns the ticks recorded when the condition held; panics, with what the host did, if it
/// never did. Realtime tests wait on this instead of a fixed sleep, so a slow start-up on a
/// loaded machine delays them rather than failing them.
pub fn wait_for_ticks(out: &Path, ticks: usize, timeout: std::time::Duration) -> usize {
    let t0 = std::time::Instant::now();
    loop {
        let rows = std::fs::read_to_string(out.join("recording.csv"))
            .map(|t| t.lines().count().saturating_sub(1))
            .unwrap_or(0);
        if rows >= ticks {
            return rows;
        }
        assert!(
            t0.elapsed() < timeout,
            "only {rows} of {ticks} ticks recorded after {timeout:?}; {}",
            host_context(out)
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// What the host did during a run, for a realtime test's failure message: the plant's own count
/// of ticks it was off its core for over 1 ms (host stalls), its misses, and the tick jitter
/// tail from report.json. A realtime assertion that fails beside many host stalls points at the
/// machine, not at the stack.
pub fn host_context(out: &Path) -> String {
    let plant = std::fs::read_to_string(out.join("logs").join("plant.log"))
        .ok()
        .and_then(|l| {
            l.lines()
                .rev()
                .find(|l| l.contains("host stalls"))
                .map(str::to_string)
        })
        .unwrap_or_else(|| "no plant summary".into());
    let jitter = std::fs::read_to_string(out.join("report.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .map(|r| format!("tick jitter µs {}", r["tick_jitter_us"]))
        .unwrap_or_else(|| "no report.json".into());
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    format!("host: {plant}; {jitter}; loadavg {}", load.trim())
}

/// Runs `supervisor run --config CFG --namespace NS --out OUT --no-plots --quiet EXTRA…` on a
/// config text, each test in its own namespace and output directory; returns the output, the
/// directory and the namespace. Whether it succeeded is the caller's to assert.
pub fn run_config(test: &str, cfg_text: &str, extra: &[&str]) -> (Output, PathBuf, String) {
    let out = out_dir(test);
    let ns = namespace(test);
    let cfg = config(&out, cfg_text);
    let mut args = vec![
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--namespace",
        &ns,
        "--out",
        out.to_str().unwrap(),
        "--no-plots",
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let o = supervisor(&args);
    (o, out, ns)
}

/// Runs `bench ARGS --out OUT` and returns its `bench.json`; panics with the bench's stderr if it
/// failed.
pub fn run_bench(args: &[&str], out: &Path) -> serde_json::Value {
    let o = std::process::Command::new(bin("bench"))
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .expect("spawn bench");
    assert!(
        o.status.success(),
        "bench {} failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&o.stderr)
    );
    let text = std::fs::read_to_string(out.join("bench.json")).expect("bench.json");
    serde_json::from_str(&text).expect("bench.json parses")
}

/// The `--duration` of a run that a test stops itself ([`spawn_until_stopped`]): far longer than
/// any peer needs, so the run's end never races the peer; it only bounds a test that dies
/// without stopping its stack (its guard stops it even then, see [`Running`]).
pub const UNTIL_STOPPED_S: &str = "600";

/// A stack started by a test that ends it by condition: once its peer has what it needs, the
/// test calls [`Running::stop`]. Dropping it without that (a failed assertion) stops the stack
/// too, so a failing test does not leave a ten-minute run loading the machine for the next one.
pub struct Running {
    child: Option<std::process::Child>,
}

impl Running {
    pub fn id(&self) -> u32 {
        self.child.as_ref().expect("running").id()
    }

    /// The clean stop: SIGTERM, the way an operator ends a run, and the supervisor's output.
    /// Asserts what a clean stop is: the supervisor's handler ends the loop, shuts the set down
    /// (plant first), writes report.json (`ended_by` "signal 15") and the MCAP's summary, and
    /// exits 130 (128 + SIGINT's number, the shell's "interrupted" code it uses for any signal).
    pub fn stop(mut self, out: &Path) -> Output {
        let mut child = self.child.take().expect("running");
        // SAFETY: signalling our own child, not yet reaped (the guard owns it).
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        // The pipe is read to its end: a child blocked on a full stderr pipe would never exit.
        let err = child.stderr.take().map(|mut e| {
            let mut s = String::new();
            let _ = std::io::Read::read_to_string(&mut e, &mut s);
            s
        });
        let status = child.wait().expect("wait for the supervisor");
        let o = Output {
            status,
            stdout: vec![],
            stderr: err.unwrap_or_default().into_bytes(),
        };
        assert_eq!(
            o.status.code(),
            Some(130),
            "the supervisor did not end cleanly on SIGTERM: {}",
            stderr(&o)
        );
        let r = report(out);
        assert_eq!(r["ended_by"], "signal 15", "{}", stderr(&o));
        o
    }
}

/// A supervisor a test spawned its own way (e.g. inside a network namespace), with a long
/// `--duration` of [`UNTIL_STOPPED_S`], stopped by the test.
impl From<std::process::Child> for Running {
    fn from(c: std::process::Child) -> Self {
        Self { child: Some(c) }
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        let Some(mut c) = self.child.take() else {
            return;
        };
        // SAFETY: as in `stop`.
        unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        let t0 = std::time::Instant::now();
        while t0.elapsed() < std::time::Duration::from_secs(10) {
            if let Ok(Some(_)) = c.try_wait() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let _ = c.kill();
        let _ = c.wait();
    }
}

/// [`spawn_run`] with a run that lasts until the test stops it ([`Running::stop`]): `extra` must
/// not hold a `--duration`.
pub fn spawn_until_stopped(ns: &str, out: &Path, extra: &[&str]) -> Running {
    assert!(
        !extra.contains(&"--duration"),
        "a run stopped by its test has no --duration of its own"
    );
    let mut args = vec!["--duration", UNTIL_STOPPED_S];
    args.extend_from_slice(extra);
    Running {
        child: Some(spawn_run(ns, out, &args)),
    }
}

/// One column of the rows the run writing into `out` has recorded so far (none before the
/// file exists). Only complete lines count: the recording is written through in whole
/// buffers, so its last line may be half a row while the run goes on.
pub fn recorded_column(out: &Path, column: &str) -> Vec<f64> {
    let Ok(text) = std::fs::read_to_string(out.join("recording.csv")) else {
        return vec![];
    };
    let complete = &text[..text.rfind('\n').map_or(0, |i| i + 1)];
    let mut lines = complete.lines();
    let Some(i) = lines
        .next()
        .and_then(|h| h.split(',').position(|c| c == column))
    else {
        return vec![];
    };
    lines
        .filter_map(|l| l.split(',').nth(i).and_then(|v| v.parse().ok()))
        .collect()
}

/// Polls `probe` every 20 ms until it gives a value, up to `timeout`; panics naming `what` and
/// what the host did (see [`host_context`]) if it never does. The realtime tests' conditions:
/// a slow machine makes them wait longer, not fail.
pub fn wait_until<T>(
    what: &str,
    out: &Path,
    timeout: std::time::Duration,
    mut probe: impl FnMut() -> Option<T>,
) -> T {
    let t0 = std::time::Instant::now();
    loop {
        if let Some(v) = probe() {
            return v;
        }
        assert!(
            t0.elapsed() < timeout,
            "{what}: not after {timeout:?}; {}",
            host_context(out)
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// Waits until the run writing into `out` has recorded tick `tick` (realtime runs record every
/// tick in order, so every tick before it too).
pub fn wait_for_tick_recorded(out: &Path, tick: u64, timeout: std::time::Duration) {
    wait_until(&format!("tick {tick} recorded"), out, timeout, || {
        recorded_column(out, "tick")
            .last()
            .filter(|&&k| k >= tick as f64)
            .map(|_| ())
    });
}

/// The pids of the running children of `pid` (from /proc).
pub fn children_of(pid: u32) -> Vec<u32> {
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return vec![];
    };
    dir.filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter(|&p| {
            std::fs::read_to_string(format!("/proc/{p}/stat")).is_ok_and(|stat| {
                stat.rfind(')')
                    .and_then(|i| stat[i + 1..].split_whitespace().nth(1))
                    .is_some_and(|ppid| ppid == pid.to_string())
            })
        })
        .filter(|&p| pid_exists(p))
        .collect()
}

/// The Python interpreter of the interop tests: `$FTC_PYTHON` (`.ci/run` points it at a venv
/// holding the packages it installs), else `python3`.
pub fn python() -> String {
    std::env::var("FTC_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// CI's run (`CI=true`), where a test that would skip for a missing package fails instead.
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// The interpreter, if `import` (Python statements, e.g. "import mcap, zstandard") runs in it;
/// otherwise None after saying why and what to install (`pip`), and under `CI=true` a failure
/// naming `what` must run.
pub fn python_with(import: &str, pip: &str, what: &str) -> Option<String> {
    let py = python();
    let o = std::process::Command::new(&py)
        .args(["-c", import])
        .output();
    let why = match o {
        Ok(o) if o.status.success() => return Some(py),
        Ok(o) => String::from_utf8_lossy(&o.stderr)
            .lines()
            .last()
            .unwrap_or("import failed")
            .to_string(),
        Err(e) => format!("cannot run {py}: {e}"),
    };
    let msg = format!(
        "{py} cannot `{import}` ({why}); pip install {pip} (.ci/run does so into a venv) and set \
         FTC_PYTHON"
    );
    assert!(!in_ci(), "CI=true: {what} must run, but {msg}");
    eprintln!("skipped: {msg}");
    None
}

/// The command line of docs/examples/robot_fdi_pinocchio.py (a third party's n-joint fdi in
/// Python) for the Panda, or None where Python lacks Pinocchio or iceoryx2 (a failure under
/// `CI=true`, naming `what`).
pub fn pinocchio_fdi_command(what: &str) -> Option<String> {
    let py = python_with(
        "import pinocchio, iceoryx2",
        "pin==4.1.0 iceoryx2==0.10.0",
        what,
    )?;
    let example = bin_dir().join("../../docs/examples/robot_fdi_pinocchio.py");
    let urdf = bin_dir().join("../../robots/panda.urdf");
    Some(format!(
        "{py} {} --urdf {}",
        example.display(),
        urdf.display()
    ))
}

/// `supervisor robot run --robot panda ARGS` fails with `want` in its stderr, before it starts
/// a plant.
pub fn robot_run_refuses(test: &str, args: &[&str], want: &str) {
    let out = out_dir(test);
    let mut a = vec![
        "robot",
        "run",
        "--robot",
        "panda",
        "--out",
        out.to_str().unwrap(),
    ];
    a.extend(args);
    let o = supervisor(&a);
    assert!(!o.status.success(), "{args:?}");
    assert!(stderr(&o).contains(want), "{args:?}: {}", stderr(&o));
    assert!(
        !out.join("logs/plant.log").exists(),
        "{args:?} spawned a plant"
    );
}
