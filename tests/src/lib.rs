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
