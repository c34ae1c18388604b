//! recording.mcap read by an independent reader: the official `mcap` Python package, through
//! scripts/mcap_to_table.py (the example of the README). A lockstep run's MCAP must hold exactly
//! the ticks and values of its recording.csv; a SIGKILLed supervisor's MCAP must read up to its
//! last complete chunk.
//!
//! The interpreter is `$FTC_PYTHON` (`.ci/run` points it at a venv holding mcap==1.6.0), else
//! `python3`. Without the package the tests skip and say why, except under `CI=true`, where they
//! fail: CI exists to run them.

use stack_tests::*;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// The interpreter, if it has the mcap package; None (after saying why) when the test skips.
fn python_with_mcap() -> Option<String> {
    python_with(
        "import mcap, zstandard",
        "mcap==1.6.0",
        "the MCAP reader test",
    )
}

/// Runs the reader; returns its summary line (JSON) and its whole output.
fn read_with_python(py: &str, dir: &Path, args: &[&str]) -> (serde_json::Value, String) {
    let script = bin_dir().join("../../scripts/mcap_to_table.py");
    let o = Command::new(py)
        .arg(&script)
        .arg(dir.join("recording.mcap"))
        .args(args)
        .output()
        .expect("run the python reader");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "the python reader failed:\n{text}");
    let summary = text.lines().next().expect("a summary line");
    (
        serde_json::from_str(summary).unwrap_or_else(|e| panic!("{e}: {summary}")),
        text,
    )
}

#[test]
fn a_lockstep_runs_mcap_holds_exactly_the_csv_and_the_python_reader_plots_it() {
    let Some(py) = python_with_mcap() else { return };
    // The paper's scenario (f2 at 24 s), so that faults, detection and isolation are in it.
    let (o, out, _) = run_config(
        "mcap-lockstep",
        "",
        &["--clock", "lockstep", "--duration", "30"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = out.join("recording.csv");
    let svg = out.join("joints.svg");
    let (s, text) = read_with_python(
        &py,
        &out,
        &[
            "--compare",
            csv.to_str().unwrap(),
            "--svg",
            svg.to_str().unwrap(),
        ],
    );
    eprintln!("{text}");
    // The reader compared every column of every tick exactly (it exits non-zero otherwise).
    assert!(
        text.contains("identical: 55 columns x 3000 ticks"),
        "{text}"
    );
    assert_eq!(s["complete"], true);
    assert_eq!(s["consecutive"], true);
    for topic in ["/state", "/torque", "/fdi", "/gains", "/timing"] {
        assert_eq!(s["topics"][topic], 3000, "{topic}: {text}");
    }
    assert_eq!(s["topics"]["/bands"], 30, "{text}");
    assert!(s["topics"]["/faults"].as_u64() >= Some(1), "{text}");
    let events: Vec<(u64, String)> = serde_json::from_value(s["events"].clone()).unwrap();
    let kinds: Vec<&str> = events.iter().map(|(_, k)| k.as_str()).collect();
    assert_eq!(
        kinds,
        ["fault_injected", "detection", "isolation"],
        "{text}"
    );
    assert_eq!(events[0].0, 2400, "f2 starts at 24 s: {events:?}");
    assert_eq!(
        s["attachments"],
        serde_json::json!(["config.toml", "report.json"])
    );
    let figure = std::fs::read_to_string(&svg).expect("the figure is written");
    assert_eq!(figure.matches("<polyline").count(), 4, "{figure}");

    // `supervisor report` reads the same run from the MCAP alone.
    let only = out_dir("mcap-only");
    for f in ["recording.mcap", "report.json", "thresholds.json"] {
        std::fs::copy(out.join(f), only.join(f)).unwrap();
    }
    let r = supervisor(&["report", only.to_str().unwrap()]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(
        stderr(&r).contains("read 3000 ticks from"),
        "{}",
        stderr(&r)
    );
    assert!(only.join("fig4_tracking.png").is_file() || only.read_dir().unwrap().count() > 5);
}

#[test]
fn a_sigkilled_supervisors_mcap_reads_up_to_its_last_complete_chunk() {
    let Some(py) = python_with_mcap() else { return };
    let out = out_dir("mcap-kill");
    let ns = namespace("mcap-kill");
    // Lockstep runs as fast as the processes answer; 600 s of run is far more than the kill
    // leaves it.
    let mut sup = spawn_run(&ns, &out, &["--clock", "lockstep", "--duration", "600"]);
    wait_for_ticks(&out, 1050, Duration::from_secs(60));
    let children = children_of(sup.id());
    assert!(children.len() >= 3, "plant, controller, fdi: {children:?}");
    sup.kill().unwrap(); // SIGKILL: no footer, no summary, the open chunk never written
    sup.wait().unwrap();
    // The children follow their parent (PR_SET_PDEATHSIG): wait until they are gone, so that
    // no orphan of this run goes on loading the machine for the tests after it.
    wait_until(
        "the killed supervisor's children gone",
        &out,
        Duration::from_secs(30),
        || children.iter().all(|&p| !pid_exists(p)).then_some(()),
    );
    let csv = out.join("recording.csv");
    let (s, text) = read_with_python(&py, &out, &["--compare", csv.to_str().unwrap(), "--prefix"]);
    eprintln!("{text}");
    let rows = report::record::Recording::read(&csv).unwrap().len() as u64;
    let ticks = s["ticks"].as_u64().unwrap();
    assert_eq!(s["complete"], false, "{text}");
    assert_eq!(s["consecutive"], true, "{text}");
    assert_eq!(s["first_tick"], 0);
    // A chunk closes after every CHUNK_TICKS ticks: what the reader gets is a whole number of
    // chunks, and what the kill took is the open chunk, less than CHUNK_TICKS ticks (the CSV is
    // written through after each batch, so it may hold a tick or two more in flight).
    let chunk = report::mcap::CHUNK_TICKS;
    assert!(ticks >= chunk, "{ticks} ticks read: {text}");
    assert_eq!(
        ticks % chunk,
        0,
        "{ticks} ticks is not whole chunks: {text}"
    );
    let lost = rows - ticks;
    eprintln!("SIGKILL: the CSV has {rows} ticks, the MCAP {ticks}: {lost} lost");
    assert!(
        lost < chunk + 3,
        "{lost} ticks lost ({rows} in the CSV, {ticks} in the MCAP)"
    );
    // The Rust reader of `supervisor report` stops at the same place.
    let (rec, info) = report::mcap::read(&out.join("recording.mcap")).unwrap();
    assert!(!info.complete);
    assert_eq!(rec.len() as u64, ticks);
}
