//! Documented behaviour that no other test pins: restart backoff and policy exhaustion, plant
//! resume, an fdi restart under the FTC rule, the swap refusals, the retirement of an fdi that
//! ignores SIGTERM, a swap to an external command, `supervisor report` (also of a torn
//! recording), `supervisor config`, the sample validation of torques and fdi outputs, and the
//! cusum method on the realistic plant in the stack.

use ipc_types::validate::{self, SampleError};
use ipc_types::{FdiSample, Header, TorqueSample};
use report::record::Recording;
use stack_tests::*;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::time::{Duration, Instant};

/// Runs `supervisor run` on a config in its own namespace and directory.
fn run(test: &str, cfg_text: &str) -> (Output, PathBuf, String) {
    run_config(test, cfg_text, &[])
}

fn run_ok(test: &str, cfg_text: &str) -> (serde_json::Value, PathBuf) {
    let (o, out, _) = run(test, cfg_text);
    assert!(o.status.success(), "supervisor failed: {}", stderr(&o));
    (report(&out), out)
}

fn recording(out: &Path) -> Recording {
    Recording::read(&out.join("recording.csv")).unwrap()
}

fn restarts(r: &serde_json::Value) -> &Vec<serde_json::Value> {
    r["restarts"].as_array().unwrap()
}

/// The shipped fdi binary behind a shell, as an external fdi would be started: the supervisor
/// must append `--namespace NS --instance N` (and the clock) to an arbitrary command line.
fn external_fdi(extra: &str) -> String {
    format!(
        "command = [\"/bin/sh\", \"-c\", \"exec \\\"$0\\\" serve --method observer {extra} \\\"$@\\\"\", \"{}\"]",
        bin("fdi").display()
    )
}

// ---------------------------------------------------------------- restarts

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn restart_backoff_doubles_with_each_restart_of_a_process() {
    // Three controller kills with backoff_ms = 200: the restarts wait 200, 400 and 800 ms, so
    // each recovery (death noticed → first answer of the new controller) takes at least that.
    let text = "[run]\nduration = 7.0\n[fdi]\nactive = \"none\"\n\
                [restart.controller]\npolicy = \"on-failure\"\nmax = 5\nbackoff_ms = 200\n\
                [scenario]\nfaults = []\nprocess_faults = [\
                { time = 1.0, target = \"controller\", kind = \"kill\" }, \
                { time = 2.5, target = \"controller\", kind = \"kill\" }, \
                { time = 4.0, target = \"controller\", kind = \"kill\" }]\n";
    let (r, _) = run_ok("backoff", text);
    let rs = restarts(&r);
    assert_eq!(rs.len(), 3, "{rs:?}");
    for (i, x) in rs.iter().enumerate() {
        assert_eq!(x["process"], "controller");
        let ms = x["recovery_ms"]
            .as_f64()
            .unwrap_or_else(|| panic!("never recovered: {x}"));
        let backoff = 200.0 * f64::from(1u32 << i);
        // Above: the backoff itself. Below: the backoff plus a start-up of at most 1.5 s (a
        // restart takes ~30 ms on an idle machine); a backoff that did not double would leave
        // the second and third under their bound, one that grew faster would cross the upper.
        assert!(
            (backoff..backoff + 1500.0).contains(&ms),
            "restart {i}: recovery {ms:.0} ms, backoff {backoff} ms"
        );
    }
    assert_eq!(r["ended_by"], "duration");
}

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn an_exhausted_restart_policy_ends_the_run_with_an_error_and_still_writes_the_report() {
    let text = "[run]\nduration = 4.0\n[fdi]\nactive = \"none\"\n\
                [restart.controller]\npolicy = \"on-failure\"\nmax = 1\nbackoff_ms = 1\n\
                [scenario]\nfaults = []\nprocess_faults = [\
                { time = 1.0, target = \"controller\", kind = \"kill\" }, \
                { time = 2.0, target = \"controller\", kind = \"kill\" }]\n";
    let (o, out, ns) = run("exhaust", text);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("controller died at tick")
            && e.contains("killed by signal 9 (SIGKILL)")
            && e.contains("restart policy (on-failure, 1 of 1 used) does not allow another start"),
        "{e}"
    );
    assert!(e.contains("controller.log ends with"), "{e}");
    // The report of the failed run: why it ended, the one restart allowed, the ticks it ran.
    let r = report(&out);
    let why = r["ended_by"].as_str().unwrap();
    assert!(why.starts_with("error: controller died at tick"), "{why}");
    assert_eq!(restarts(&r).len(), 1);
    let ticks = r["ticks"].as_u64().unwrap();
    assert!((200..400).contains(&ticks), "{ticks} ticks");
    assert_eq!(recording(&out).len() as u64, ticks);
    assert_eq!(nodes_of(&ns), Vec::<String>::new(), "stale iceoryx2 nodes");
}

#[test]
fn an_fdi_with_policy_never_ends_the_run_at_its_first_death() {
    let text = "[run]\nclock = \"lockstep\"\nduration = 4.0\n[restart.fdi]\npolicy = \"never\"\n\
                [scenario]\nfaults = []\nprocess_faults = [{ time = 1.0, target = \"fdi\", kind = \"kill\" }]\n";
    let (o, out, _) = run("never", text);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        e.contains("manfis died at tick") && e.contains("(never, 0 of 50 used)"),
        "{e}"
    );
    let r = report(&out);
    assert!(r["ended_by"]
        .as_str()
        .unwrap()
        .starts_with("error: manfis died"));
    assert!(restarts(&r).is_empty());
    assert!(
        (100..=110).contains(&r["ticks"].as_u64().unwrap()),
        "{}",
        r["ticks"]
    );
}

#[test]
fn a_crashed_plant_resumes_the_arm_where_it_was_with_its_fault() {
    // A 30 % fault on joint 2 from 2 s; the plant is killed at 3 s.
    let text = "[run]\nclock = \"lockstep\"\nduration = 6.0\n[fdi]\nactive = \"none\"\n\
                [scenario]\nfaults = [{ time = 2.0, joint = 2, alpha = 0.3 }]\n\
                process_faults = [{ time = 3.0, target = \"plant\", kind = \"kill\" }]\n";
    let (r, out) = run_ok("resume", text);
    let rs = restarts(&r);
    assert_eq!(rs.len(), 1, "{rs:?}");
    assert_eq!(rs[0]["process"], "plant");
    assert!(rs[0]["recovery_ms"].as_f64().is_some(), "{}", rs[0]);
    assert_eq!(r["ticks"], 600);
    assert_eq!(r["lost_samples"], 0);
    let rec = recording(&out);
    assert_eq!(rec.len(), 600);
    let tick = rec.col("tick").unwrap();
    assert!(
        tick.windows(2).all(|w| w[1] == w[0] + 1.0),
        "ticks not consecutive"
    );
    // No snap back to q(0) = (0.8, 0) or to rest: per tick, position and velocity move no more
    // around the restart than they do anywhere in the run (a restart from q(0) would move q1 by
    // ~0.8 rad, a restart from rest qd by the arm's speed).
    let at = rs[0]["tick"].as_u64().unwrap() as usize;
    for (name, bound) in [("q1", 0.01), ("q2", 0.01), ("qd1", 0.05), ("qd2", 0.05)] {
        let v = rec.col(name).unwrap();
        let step = |i: usize| (v[i] - v[i - 1]).abs();
        let around = (at - 3..at + 4).map(step).fold(0.0, f64::max);
        assert!(
            around < bound,
            "{name} jumps by {around} at the restart (tick {at})"
        );
    }
    // The fault in force went on in the new plant.
    let alpha2 = rec.col("alpha2_true").unwrap();
    assert!(
        alpha2[at - 50..].iter().all(|&a| a == 0.3),
        "fault lost at the restart"
    );
    // And the arm follows its reference again at the end.
    let e = (rec.col("q1_ref").unwrap()[599] - rec.col("q1").unwrap()[599]).abs();
    assert!(e < 0.02, "tracking error {e} rad at the end");
}

#[test]
fn an_fdi_restart_keeps_the_ftc_rule_in_force_until_the_new_fdi_alarms() {
    // M-ANFIS isolates a 50 % loss on joint 1 (3 s) and comp raises joint 1's compensation.
    // The fault clears at 9 s, which the latching M-ANFIS never reports; the fdi is killed at
    // 10 s. The new fdi sees a healthy arm and says "no alarm" from its first outputs on: as
    // documented (docs/RELIABILITY.md), that silence is not taken as a cleared fault, so the
    // compensation stays. (A fault still in force is re-detected within a tick or two by either
    // method, which would not exercise the rule.) In lockstep the outage's ticks pass no faster
    // than the real clock's (the restart's back-off runs on wall time): 2 ticks without an fdi
    // measured, where lockstep's own speed made 365–476 before, once too many for a 16 s run.
    let text = "[run]\nclock = \"lockstep\"\nduration = 30.0\nftc = \"comp\"\n\
                [scenario]\nfaults = [{ time = 3.0, joint = 1, alpha = 0.5 }, \
                { time = 9.0, joint = 1, alpha = 0.0 }]\n\
                process_faults = [{ time = 10.0, target = \"fdi\", kind = \"kill\" }]\n";
    let (r, out) = run_ok("fdirestart", text);
    let rs = restarts(&r);
    assert_eq!(rs.len(), 1, "{rs:?}");
    assert_eq!(rs[0]["process"], "manfis");
    let rec = recording(&out);
    let present = rec.col("fdi_present").unwrap();
    let alarm = rec.col("alarm").unwrap();
    let inst = rec.col("fdi_instance").unwrap();
    let comp = rec.col("comp1").unwrap();
    let down = (1000..rec.len())
        .find(|&i| present[i] == 0.0)
        .expect("fdi outage");
    let back = (down..rec.len())
        .find(|&i| present[i] == 1.0)
        .expect("the new fdi answered");
    assert_eq!(inst[back], 2.0);
    // The outage at the real clock's pace: the 20 ms back-off is 2 ticks measured; 100 (1 s of
    // wall time) allow for a loaded machine's stalls, and still fail lockstep's own speed
    // (365–476 ticks before).
    assert!(back - down <= 100, "{} ticks without an fdi", back - down);
    let quiet = (back..rec.len()).filter(|&i| alarm[i] == 0.0).count();
    assert_eq!(
        quiet,
        rec.len() - back,
        "the new fdi alarmed: the rule is not exercised"
    );
    assert!(quiet >= 300, "only {quiet} ticks of the new fdi");
    let before = comp[down - 1];
    assert!(before > 1.5, "compensation before the kill {before}");
    // From the kill to the end, the compensation never falls (it ramps on to its target).
    for (i, &c) in comp.iter().enumerate().skip(down) {
        assert!(
            c >= before,
            "comp1 fell to {c} at tick {i} (was {before}; fdi back at {back})"
        );
    }
}

// ---------------------------------------------------------------- swaps

fn one_refusal(test: &str, variants: &str, active: &str, to: &str) -> serde_json::Value {
    let text = format!(
        "[run]\nclock = \"lockstep\"\nduration = 14.0\n[scenario]\nfaults = []\n\
         swaps = [{{ time = 1.0, to = \"{to}\" }}]\n[fdi]\nactive = \"{active}\"\n{variants}"
    );
    let (r, _) = run_ok(test, &text);
    let refusals = r["fdi_swap_refusals"].as_array().unwrap();
    assert_eq!(refusals.len(), 1, "{r}");
    assert!(r["fdi_swaps"].as_array().unwrap().is_empty());
    // The active fdi answered every tick throughout.
    assert_eq!(r["fdi_missing_ticks"], 0);
    assert_eq!(r["ticks"], 1400);
    refusals[0].clone()
}

#[test]
fn a_swap_to_the_active_variant_is_refused() {
    let x = one_refusal("sw-active", "", "manfis", "manfis");
    assert_eq!(x["reason"], "'manfis' is already active");
    assert_eq!(x["tick"], 100, "refused at the swap's own tick");
}

#[test]
fn a_candidate_that_never_gives_20_valid_outputs_is_refused_after_10_s() {
    let variants = format!(
        "[fdi.variants.manfis]\nmethod = \"manfis\"\n[fdi.variants.bad]\n{}\n",
        external_fdi("--misbehave invalid-after:0")
    );
    let x = one_refusal("sw-invalid", &variants, "manfis", "bad");
    assert_eq!(
        x["reason"],
        "the candidate gave no 20 valid outputs in a row within 10 s"
    );
    // Spawned after tick 100, counted from tick 102 and given up 1000 ticks later.
    let tick = x["tick"].as_u64().unwrap();
    assert!((1100..=1105).contains(&tick), "refused at tick {tick}");
}

#[test]
fn a_silent_candidate_in_lockstep_is_refused_after_3_s_not_after_the_warmup_timeout() {
    // Lockstep waits for the candidate's output of every warm-up tick: silence must end the
    // swap, or the run would stall 5 s a tick for 1000 ticks.
    let variants = format!(
        "[fdi.variants.manfis]\nmethod = \"manfis\"\n[fdi.variants.bad]\n{}\n",
        external_fdi("--misbehave hang-after:0")
    );
    let t0 = Instant::now();
    let x = one_refusal("sw-silent", &variants, "manfis", "bad");
    assert_eq!(x["reason"], "the candidate gave no output for 3 s");
    assert!(
        x["tick"].as_u64().unwrap() <= 102,
        "refused at tick {}",
        x["tick"]
    );
    assert!(
        t0.elapsed() < Duration::from_secs(60),
        "took {:?}",
        t0.elapsed()
    );
}

#[test]
fn a_candidate_that_isolates_joint_3_is_refused() {
    let variants = format!(
        "[fdi.variants.manfis]\nmethod = \"manfis\"\n[fdi.variants.bad]\n{}\n",
        external_fdi("--misbehave isolated-joint:3")
    );
    let x = one_refusal("sw-joint3", &variants, "manfis", "bad");
    assert_eq!(
        x["reason"],
        "the candidate published an invalid sample: field 'isolated_joint' = 3 is invalid"
    );
}

#[test]
fn a_swap_to_an_external_command_variant_takes_over_with_its_own_instance() {
    let text = format!(
        "[run]\nclock = \"lockstep\"\nduration = 10.0\nftc = \"comp\"\n\
         [scenario]\nfaults = [{{ time = 5.0, joint = 1, alpha = 0.5 }}]\n\
         swaps = [{{ time = 2.0, to = \"ext\" }}]\n\
         [fdi]\nactive = \"manfis\"\n[fdi.variants.manfis]\nmethod = \"manfis\"\n\
         [fdi.variants.ext]\n{}\n",
        external_fdi("")
    );
    let (r, out) = run_ok("sw-ext", &text);
    let s = r["fdi_swaps"].as_array().unwrap();
    assert_eq!(s.len(), 1, "{r}");
    assert_eq!(
        (s[0]["from"].as_str(), s[0]["to"].as_str()),
        (Some("manfis"), Some("ext"))
    );
    assert_eq!(s[0]["gap_ticks"], 0);
    assert_eq!(r["fdi_missing_ticks"], 0);
    let at = s[0]["tick"].as_u64().unwrap() as usize;
    let inst = recording(&out).col("fdi_instance").unwrap().to_vec();
    assert!(inst[..at].iter().all(|&i| i == 1.0));
    assert!(
        inst[at..].iter().all(|&i| i == 2.0),
        "outputs after the swap"
    );
    assert!(out.join("logs/fdi-ext-2.log").is_file());
    // The external fdi did the job: it detected and isolated the fault at 5 s.
    let d = &r["detections"][0];
    assert_eq!(
        (d["fdi"].as_str(), d["joint"].as_u64()),
        (Some("ext"), Some(1)),
        "{d}"
    );
    assert!(d["tick"].as_u64().unwrap() >= 500);
}

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn a_retired_fdi_that_ignores_sigterm_is_killed_2_s_later() {
    // The active fdi ignores SIGTERM (for 30 s, so that it cannot outlive a broken test by
    // long); a swap at 1 s retires it. The run goes on to 7 s, so the retirement's own SIGKILL
    // (not the shutdown's) must end it.
    let out = out_dir("stubborn");
    let ns = namespace("stubborn");
    let text = format!(
        "[run]\nduration = 7.0\n[scenario]\nfaults = []\nswaps = [{{ time = 1.0, to = \"observer\" }}]\n\
         [fdi]\nactive = \"stubborn\"\n[fdi.variants.observer]\nmethod = \"observer\"\n\
         [fdi.variants.stubborn]\n{}\n",
        external_fdi("--misbehave ignore-term:30")
    );
    let cfg = config(&out, &text);
    // --rt: the test asserts every tick has the new fdi's answer; under the default scheduler
    // a CPU-bound neighbour on the fdi's core delayed it past the supervisor's wait in bursts
    // of 3–5 ticks (13 ticks of 700 beside two busy loops), which is not what this test is
    // about. Where SCHED_FIFO is refused the run warns and goes on without it.
    let sup = spawn_run(&ns, &out, &["--config", cfg.to_str().unwrap(), "--rt"]);
    let log = out.join("logs/fdi-stubborn-1.log");
    let deadline = Instant::now() + Duration::from_secs(20);
    let (pid, term_ns) = loop {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        if let Some(line) = text.lines().find(|l| l.contains("ignoring SIGTERM")) {
            let field = |k: &str| -> u64 {
                let rest = &line[line.find(k).unwrap() + k.len()..];
                rest.split_whitespace().next().unwrap().parse().unwrap()
            };
            break (field("pid "), field("monotonic_ns "));
        }
        assert!(
            Instant::now() < deadline,
            "no SIGTERM reached the old fdi: {text}"
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    while pid_exists(pid as u32) {
        assert!(
            Instant::now() < deadline,
            "the old fdi (pid {pid}) still runs"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let lived = (node::time::monotonic_ns() - term_ns) as f64 / 1e9;
    let o = sup.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    // 2 s of grace (less the few µs the signal took to arrive) and a supervisor loop of at most
    // 20 ms, with room for a loaded machine.
    assert!(
        (1.99..2.5).contains(&lived),
        "SIGTERM ignored for {lived:.3} s before the kill"
    );
    let r = report(&out);
    assert_eq!(r["fdi_swaps"][0]["from"], "stubborn");
    assert_eq!(r["ended_by"], "duration");
    // Its outputs after the swap (it kept publishing) were never taken for the new fdi's.
    assert_eq!(r["fdi_missing_ticks"], 0, "{}", host_context(&out));
    let inst = recording(&out).col("fdi_instance").unwrap().to_vec();
    let at = r["fdi_swaps"][0]["tick"].as_u64().unwrap() as usize;
    assert!(inst[at..].iter().all(|&i| i == 2.0));
}

// ---------------------------------------------------------------- report and config

/// A lockstep run without plots, for the report tests.
fn recorded_run(test: &str) -> PathBuf {
    let text = "[run]\nclock = \"lockstep\"\nduration = 3.0\n[fdi]\nactive = \"observer\"\n\
                [scenario]\nfaults = [{ time = 1.0, joint = 1, alpha = 0.5 }]\n";
    let (r, out) = run_ok(test, text);
    assert_eq!(r["ticks"], 300);
    assert!(!out.join("fig3_trajectories.png").exists());
    out
}

const PLOTS: [&str; 7] = report::plots::FILES;

fn assert_report_renders(out: &Path, ticks: u64) {
    let o = supervisor(&["report", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("run: 300 ticks (lockstep clock, ftc comp)"),
        "no summary: {text}"
    );
    assert!(
        text.contains("fault: joint 1 alpha 0.50 at t = 1.00 s"),
        "{text}"
    );
    for p in PLOTS {
        let f = out.join(p);
        assert!(
            text.contains(&f.display().to_string()),
            "{p} not listed: {text}"
        );
        let bytes = std::fs::read(&f).unwrap_or_else(|e| panic!("{p}: {e}"));
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 1000,
            "{p}"
        );
    }
    assert_eq!(recording(out).len() as u64, ticks);
}

#[test]
fn report_renders_the_plots_and_summary_of_a_recorded_run() {
    let out = recorded_run("report");
    assert_report_renders(&out, 300);
    // A directory without a recording is one clear error.
    let empty = out_dir("report-empty");
    let o = supervisor(&["report", empty.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("cannot read") && err.contains("recording.csv"),
        "{err}"
    );
}

#[test]
fn report_reads_a_recording_whose_last_line_is_torn() {
    let out = recorded_run("torn");
    let path = out.join("recording.csv");
    let full = std::fs::read_to_string(&path).unwrap();
    let last_start = full.trim_end_matches('\n').rfind('\n').unwrap() + 1;
    let last = &full[last_start..];
    // A writer killed mid-line: in the middle of a number, and right after a separator (the
    // line then has every field, the last one empty).
    let mid = last_start + last.len() / 2;
    let after_sep = last_start + last.trim_end_matches('\n').rfind(',').unwrap() + 1;
    for cut in [mid, after_sep] {
        std::fs::write(&path, &full[..cut]).unwrap();
        assert_report_renders(&out, 299);
    }
    // A short line that is not the last is corruption, not a torn tail.
    let mut lines: Vec<&str> = full.lines().collect();
    lines[10] = &lines[10][..20];
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    let o = supervisor(&["report", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("line 11: 3 fields, the header has"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn config_prints_the_documented_default_and_a_run_accepts_it() {
    let o = supervisor(&["config"]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    let c = supervisor::config::Config::from_toml_str(&text, "printed").unwrap();
    // What the README says the default is: eq. (10), f2 (α = 0.5 on joint 1) at 24 s, 48 s,
    // the M-ANFIS fdi, comp.
    assert_eq!(c.run.duration, 48.0);
    assert_eq!(c.run.ftc, ftc::FtcRule::Comp);
    assert_eq!(c.fdi.active, "manfis");
    let f = &c.scenario.faults;
    assert_eq!(
        (f.len(), f[0].time, f[0].joint, f[0].alpha),
        (1, 24.0, 1, 0.5)
    );
    assert_eq!(c.scenario().trajectory, controller::Trajectory::eq10());
    let out = out_dir("config");
    let path = config(&out, &text);
    let o = supervisor(&[
        "run",
        "--config",
        path.to_str().unwrap(),
        "--duration",
        "1",
        "--clock",
        "lockstep",
        "--namespace",
        &namespace("config"),
        "--out",
        out.to_str().unwrap(),
        "--no-plots",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(report(&out)["ticks"], 100);
}

// ---------------------------------------------------------------- validation

/// Sets one field of a valid sample to a bad value.
type Corrupt<T> = fn(&mut T);

fn torque() -> TorqueSample {
    TorqueSample {
        header: Header::new(5, 0),
        tau: [3.0, -2.0],
        q_ref: [0.8, 0.0],
        qd_ref: [0.0, 0.4],
        ..Default::default()
    }
}

fn fdi_out() -> FdiSample {
    FdiSample {
        header: Header::new(5, 1),
        r_q: [1e-4, -1e-4],
        alpha_hat: [0.5, 0.0],
        alarm: 1,
        isolated_joint: 1,
        valid: 1,
        ..Default::default()
    }
}

#[test]
fn torque_validation_names_the_field_and_holds_its_limits() {
    assert_eq!(validate::torque(&torque()), Ok(()));
    let cases: [(Corrupt<TorqueSample>, &str); 4] = [
        (|s| s.tau[1] = f64::NAN, "tau"),
        (|s| s.tau[0] = f64::NEG_INFINITY, "tau"),
        (|s| s.q_ref[1] = f64::INFINITY, "q_ref"),
        (|s| s.qd_ref[0] = f64::NAN, "qd_ref"),
    ];
    for (set, name) in cases {
        let mut s = torque();
        set(&mut s);
        assert!(
            matches!(validate::torque(&s), Err(SampleError::NotFinite { field, .. }) if field == name),
            "{name}: {:?}",
            validate::torque(&s)
        );
    }
    // Limits are inclusive: ±1e6 N·m passes, anything beyond is absurd.
    let mut s = torque();
    s.tau = [validate::MAX_TORQUE, -validate::MAX_TORQUE];
    assert_eq!(validate::torque(&s), Ok(()));
    s.tau[1] = -validate::MAX_TORQUE * 1.000001;
    assert!(matches!(
        validate::torque(&s),
        Err(SampleError::Absurd { field: "tau", limit, .. }) if limit == validate::MAX_TORQUE
    ));
    let mut s = torque();
    s.q_ref[0] = validate::MAX_ANGLE * 2.0;
    assert!(matches!(
        validate::torque(&s),
        Err(SampleError::Absurd { field: "q_ref", .. })
    ));
    let mut s = torque();
    s.qd_ref[1] = -validate::MAX_RATE * 2.0;
    assert!(matches!(
        validate::torque(&s),
        Err(SampleError::Absurd {
            field: "qd_ref",
            ..
        })
    ));
    let mut s = torque();
    s.header.layout_version = ipc_types::LAYOUT_VERSION + 1;
    assert_eq!(
        validate::torque(&s),
        Err(SampleError::LayoutVersion {
            got: ipc_types::LAYOUT_VERSION + 1
        })
    );
    // Fields the receivers do not act on are not checked (the gains echo, compute time).
    let mut s = torque();
    s.kp = [f64::NAN; 2];
    assert_eq!(validate::torque(&s), Ok(()));
}

#[test]
fn fdi_validation_names_the_field_and_refuses_joint_3() {
    assert_eq!(validate::fdi(&fdi_out()), Ok(()));
    let cases: [(Corrupt<FdiSample>, &str); 5] = [
        (|s| s.r_q[0] = f64::NAN, "r_q"),
        (|s| s.r_qd[1] = f64::INFINITY, "r_qd"),
        (|s| s.r_q_dot[0] = f64::NEG_INFINITY, "r_q_dot"),
        (|s| s.f_hat[1] = f64::NAN, "f_hat"),
        (|s| s.alpha_hat[0] = f64::NAN, "alpha_hat"),
    ];
    for (set, name) in cases {
        let mut s = fdi_out();
        set(&mut s);
        assert!(
            matches!(validate::fdi(&s), Err(SampleError::NotFinite { field, .. }) if field == name),
            "{name}: {:?}",
            validate::fdi(&s)
        );
    }
    let mut s = fdi_out();
    s.alpha_hat[1] = 10.0;
    assert_eq!(validate::fdi(&s), Ok(()));
    s.alpha_hat[1] = 10.5;
    assert!(matches!(
        validate::fdi(&s),
        Err(SampleError::Absurd {
            field: "alpha_hat",
            ..
        })
    ));
    let mut s = fdi_out();
    s.f_hat[0] = -2e6;
    assert!(matches!(
        validate::fdi(&s),
        Err(SampleError::Absurd { field: "f_hat", .. })
    ));
    for j in 0..=2 {
        let mut s = fdi_out();
        s.isolated_joint = j;
        assert_eq!(validate::fdi(&s), Ok(()), "joint {j}");
    }
    for j in [3, u32::MAX] {
        let mut s = fdi_out();
        s.isolated_joint = j;
        assert_eq!(
            validate::fdi(&s),
            Err(SampleError::Invalid {
                field: "isolated_joint",
                value: u64::from(j)
            })
        );
    }
    let e = validate::fdi(&FdiSample {
        isolated_joint: 3,
        ..fdi_out()
    })
    .unwrap_err();
    assert_eq!(e.to_string(), "field 'isolated_joint' = 3 is invalid");
    let mut s = fdi_out();
    s.header.layout_version = 0;
    assert_eq!(
        validate::fdi(&s),
        Err(SampleError::LayoutVersion { got: 0 })
    );
}

// ---------------------------------------------------------------- the cusum method in the stack

/// docs/FDI.md, "The CUSUM method": the stack on the realistic plant with the cusum and the
/// realistic model, from the paper's off-reference start. Armed at 3 s it raises no alarm in the
/// saturating start-up (armed at 1 s it alarmed at 1.02 s) and isolates the scenario's fault
/// (joint 1, α = 0.5 at 24 s) at 24.04 s with α̂ 0.452. Lockstep, so exact up to another libm:
/// the bounds are one tick and ±0.01.
#[test]
fn the_cusum_on_the_realistic_plant_isolates_only_the_scenarios_fault() {
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fdi/models/realistic.fdim");
    let text = format!(
        "[run]\nclock = \"lockstep\"\n[plant]\nprofile = \"realistic\"\n[fdi]\nactive = \"cusum\"\n\
         [fdi.variants.cusum]\nmethod = \"cusum\"\nmodel = \"{}\"\n",
        model.display()
    );
    let (r, _) = run_ok("cusumreal", &text);
    let d = r["detections"].as_array().unwrap();
    assert_eq!(d.len(), 1, "{d:?}");
    let tick = d[0]["tick"].as_u64().unwrap();
    assert!((2404..=2405).contains(&tick), "{d:?}");
    assert_eq!(d[0]["isolation_tick"], d[0]["tick"]);
    assert_eq!(d[0]["joint"], 1);
    assert_eq!(d[0]["fdi"], "cusum");
    let a = d[0]["alpha_hat"].as_f64().unwrap();
    assert!((a - 0.452).abs() < 0.01, "α̂ {a}");
}
