//! The process set end to end: real binaries, real iceoryx2 shared memory.

use ipc_types::services::Inbox;
use report::record::Recording;
use sim::{self, TickRecord};
use stack_tests::*;
use supervisor::config::Config;

const NO_FDI: &str = "[fdi]\nactive = \"none\"\n";

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn realtime_run_of_three_seconds_ends_by_itself_with_300_ticks_and_reaps_everything() {
    let (o, out, ns) = run_config("rt3", NO_FDI, &["--duration", "3"]);
    assert!(o.status.success(), "supervisor failed: {}", stderr(&o));
    let r = report(&out);
    assert_eq!(r["ticks"], 300);
    assert_eq!(r["ended_by"], "duration");
    assert_eq!(r["clock"], "realtime");
    // Every tick is in the recording, each with its torque.
    let rec = Recording::read(&out.join("recording.csv")).unwrap();
    assert_eq!(rec.len(), 300);
    let ticks = rec.col("tick").unwrap();
    assert!(ticks.windows(2).all(|w| w[1] == w[0] + 1.0));
    // Latency and jitter were measured.
    let p = &r["latency_us"]["state_to_torque"];
    assert!(p["count"].as_u64().unwrap() >= 290, "{p}");
    assert!(p["p50"].as_f64().unwrap() > 0.0);
    assert!(r["tick_jitter_us"]["count"].as_u64().unwrap() >= 290);
    // Nothing of the run is left in shared memory.
    assert_eq!(nodes_of(&ns), Vec::<String>::new(), "stale iceoryx2 nodes");
    // Every child was reaped: none of their pids exists any more.
    for name in ["plant", "controller"] {
        for pid in r["processes"][name]["pid"].as_array().unwrap() {
            let pid = pid.as_u64().unwrap() as u32;
            assert!(!pid_exists(pid), "{name} pid {pid} still exists");
        }
    }
}

/// Columns that cannot be equal in process, and why: the in-process loop has no clock, no
/// processes and no IPC, so every wall-clock stamp (the plant's `deadline_ns` and `wake_ns`, the
/// publish stamps `state_stamp_ns`, `torque_stamp_ns` and `fdi_stamp_ns`), the measured
/// state→torque round trip `rtt_prev_ns` and the measured per-tick compute times of the three
/// processes differ from run to run even between two lockstep runs. Every other column is compared
/// by its bits.
const TIMING_COLUMNS: [&str; 9] = [
    "deadline_ns",
    "wake_ns",
    "state_stamp_ns",
    "torque_stamp_ns",
    "fdi_stamp_ns",
    "rtt_prev_ns",
    "plant_compute_ns",
    "controller_compute_ns",
    "fdi_compute_ns",
];

/// The first difference between a recording and in-process records over every column of
/// `report::record::SCHEMA` but [`TIMING_COLUMNS`], or None if there is none.
fn first_difference(rec: &Recording, records: &[TickRecord]) -> Option<String> {
    use report::record::{Cell, Row, SCHEMA};
    if rec.len() != records.len() {
        return Some(format!(
            "tick count: process {} vs in-process {}",
            rec.len(),
            records.len()
        ));
    }
    for (name, get) in SCHEMA {
        if TIMING_COLUMNS.contains(name) {
            continue;
        }
        let got = rec.col(name).unwrap();
        for (k, r) in records.iter().enumerate() {
            // The in-process loop always has the controller's torque.
            let want = match get(&Row {
                rec: r,
                torque_present: true,
            }) {
                // Integer columns are counters, ticks, ids and flags, far below 2^53: exact as f64.
                Cell::U(v) => v as f64,
                Cell::F(v) => v,
            };
            if got[k].to_bits() != want.to_bits() {
                return Some(format!(
                    "{name} differs at tick {k}: process {} vs in-process {want}",
                    got[k]
                ));
            }
        }
    }
    None
}

fn read_recording(out: &std::path::Path) -> Recording {
    let rec = Recording::read(&out.join("recording.csv")).unwrap();
    // The recording has exactly the schema's columns, so none escapes the comparison, and every
    // excluded column exists (a renamed one would otherwise silently be compared by nobody).
    let schema: Vec<&str> = report::record::columns().collect();
    assert_eq!(rec.columns, schema, "recording header");
    for c in TIMING_COLUMNS {
        assert!(
            schema.contains(&c),
            "excluded column {c} is not in the schema"
        );
    }
    rec
}

/// Every column of a lockstep run's recording equals the in-process records bit for bit.
fn assert_recording_equals(out: &std::path::Path, records: &[TickRecord]) {
    let rec = read_recording(out);
    if let Some(d) = first_difference(&rec, records) {
        panic!("{d}");
    }
}

/// One fdi process of a run as the in-process replay drives it: its method, its instance id
/// and the first state it saw.
#[derive(Debug, Clone, Copy)]
struct FdiRun {
    method: &'static str,
    instance: u32,
    first_state: u64,
}

/// What the replay needs besides the configuration: which fdi's output the supervisor used at
/// each tick, or a swap for the replay to carry out by the supervisor's own rule.
enum Selection {
    /// Index into the fdi runs per tick (None: no output at that tick), and the tick after
    /// which the supervisor told the FTC rule that the fdi changed (a restart).
    Recorded {
        used: Vec<Option<usize>>,
        changed_after: Option<u64>,
    },
    /// fdi run 0 is active; run 1 is the candidate of a swap that begins at `start_tick`
    /// (supervisor/src/run.rs: `begin_swap` sets start_tick = the tick being finalized + 1, when
    /// the scheduled time is reached, and `swap_progress` switches after the first tick k ≥
    /// start_tick at which the candidate has given `warmup` valid outputs in a row, its last one
    /// at k − 2 or later; from k + 1 on its outputs are used, and the FTC rule is told after k).
    Swap { start_tick: u64, warmup: u32 },
}

/// The in-process loop of `sim::run`, step for step, but with several diagnosers and a per-tick
/// choice among them. `replay_with_one_fdi_is_sim_run` checks that it is `sim::run` itself when
/// there is one fdi throughout.
fn replay(cfg: &Config, fdis: &[FdiRun], sel: &Selection) -> Vec<TickRecord> {
    let lc = cfg.loop_config();
    let mut plant = plant::PlantSim::new(lc.plant);
    let mut ctrl = controller::ControllerCore::new(lc.plant.arm, lc.scenario.trajectory, lc.gains);
    let mut sup = ftc::FtcSupervisor::new(lc.ftc, lc.scenario.faults.clone());
    let mut diags: Vec<_> = fdis
        .iter()
        .map(|f| {
            fdi::methods::build(
                fdi::methods::Method::parse(f.method).unwrap(),
                None,
                f.instance,
            )
            .unwrap()
        })
        .collect();
    let mut prev = fdi::no_torque();
    let mut out = vec![];
    // The swap's warm-up count, as swap_progress keeps it.
    let (mut active, mut consecutive, mut last_valid) = (0usize, 0u32, None::<u64>);
    for k in 0..lc.ticks() {
        let state = plant.state_sample();
        let torque = ctrl.step(&state);
        let outs: Vec<Option<ipc_types::FdiSample>> = diags
            .iter_mut()
            .zip(fdis)
            .map(|(d, f)| (k >= f.first_state).then(|| d.step(&state, &prev)))
            .collect();
        let fdi = match sel {
            Selection::Recorded { used, .. } => used[k as usize].and_then(|i| outs[i]),
            Selection::Swap { .. } => outs[active],
        };
        let gains = sup.on_tick(&state, Some(&torque), fdi.as_ref());
        ctrl.offer_gains(&gains);
        sup.due_faults(state.t + ipc_types::DT, |c| {
            let _ = plant.schedule_fault(c.joint, c.alpha, c.start_time);
        });
        match sel {
            Selection::Recorded { changed_after, .. } => {
                if *changed_after == Some(k) {
                    sup.fdi_swapped();
                }
            }
            Selection::Swap { start_tick, warmup } => {
                if let (0, Some(c)) = (active, outs[1]) {
                    // The candidate's outputs count from its first one (it may see the state
                    // before start_tick); only valid ones from start_tick on count up.
                    if c.valid == 1 && k >= *start_tick {
                        consecutive = if last_valid == Some(k.wrapping_sub(1)) {
                            consecutive + 1
                        } else {
                            1
                        };
                        last_valid = Some(k);
                    } else if c.valid != 1 {
                        consecutive = 0;
                        last_valid = None;
                    }
                    if k >= *start_tick
                        && consecutive >= *warmup
                        && last_valid.is_some_and(|l| l + 2 >= k)
                    {
                        active = 1;
                        sup.fdi_swapped();
                    }
                }
            }
        }
        out.push(TickRecord {
            state,
            torque,
            fdi,
            gains,
        });
        plant.advance(Some(torque.tau));
        prev = torque;
    }
    out
}

/// The method of a configured fdi variant.
fn method_of(cfg: &Config, variant: &str) -> &'static str {
    cfg.fdi.variants[variant].method.unwrap().name()
}

/// A run whose active fdi (if any) answered every tick from tick 0 (in lockstep the plant waits
/// for its subscription), as the supervisor's first fdi: instance 1.
fn in_process(cfg: &Config) -> Vec<TickRecord> {
    let ticks = cfg.loop_config().ticks() as usize;
    if !cfg.fdi_enabled() {
        return replay(
            cfg,
            &[],
            &Selection::Recorded {
                used: vec![None; ticks],
                changed_after: None,
            },
        );
    }
    let run = FdiRun {
        method: method_of(cfg, &cfg.fdi.active),
        instance: 1,
        first_state: 0,
    };
    replay(
        cfg,
        &[run],
        &Selection::Recorded {
            used: vec![Some(0); ticks],
            changed_after: None,
        },
    )
}

/// Runs `supervisor run` on a config text (lockstep is up to the text) and returns the report
/// and the parsed config.
fn lockstep(name: &str, text: &str) -> (std::path::PathBuf, serde_json::Value, Config) {
    let (o, out, _) = run_config(name, text, &[]);
    assert!(o.status.success(), "supervisor failed: {}", stderr(&o));
    let r = report(&out);
    assert_eq!(r["clock"], "lockstep");
    assert_eq!(r["deadline_misses"], 0);
    (out, r, Config::from_toml_str(text, "test").unwrap())
}

/// The replay is the in-process loop: with the fdi of a config throughout, it is `sim::run`,
/// column for column (no processes: this checks the test's own model of the supervisor).
#[test]
fn replay_with_one_fdi_is_sim_run() {
    let text = "[run]\nclock = \"lockstep\"\nduration = 12.0\nftc = \"comp\"\n[scenario]\nfaults = [{ time = 5.0, joint = 2, alpha = 0.3 }]\n";
    let cfg = Config::from_toml_str(text, "test").unwrap();
    let mut d = fdi::methods::build(fdi::methods::Method::Manfis, None, 1).unwrap();
    let mut records = vec![];
    sim::run(&cfg.loop_config(), Some(d.as_mut()), |r| records.push(*r));
    let replayed = in_process(&cfg);
    assert_eq!(records.len(), replayed.len());
    for (k, (a, b)) in records.iter().zip(&replayed).enumerate() {
        // TickRecord has no PartialEq; its Debug form prints every field, floats exactly.
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "tick {k}");
    }
    // The run is not trivial: the fault was isolated and compensated.
    assert!(records.last().unwrap().gains.comp[1] > 1.2);
}

#[test]
fn lockstep_run_equals_the_in_process_closed_loop_bit_for_bit() {
    let text = format!("{NO_FDI}[run]\nclock = \"lockstep\"\nduration = 6.0\nseed = 9\n[scenario]\nfaults = [{{ time = 3.0, joint = 2, alpha = 0.3 }}]\n");
    let (out, r, cfg) = lockstep("lock", &text);
    assert_eq!(r["ticks"], 600);
    assert_eq!(r["faults"][0]["joint"], 2);
    assert_recording_equals(&out, &in_process(&cfg));
}

#[test]
fn lockstep_with_the_observer_fdi_and_ftc_equals_the_in_process_loop() {
    let text = "[run]\nclock = \"lockstep\"\nduration = 30.0\nftc = \"comp\"\n[fdi]\nactive = \"observer\"\n";
    let (out, r, cfg) = lockstep("lockfdi", text);
    assert_eq!(r["fdi_missing_ticks"], 0);
    assert_eq!(r["detections"][0]["joint"], 1, "{}", r["detections"]);
    assert_recording_equals(&out, &in_process(&cfg));
}

/// The default fdi (manfis, the shipped model) and the default rule (comp), through isolation
/// and compensation; a fault at 5 s keeps the run short.
#[test]
fn lockstep_with_the_default_fdi_and_rule_equals_the_in_process_loop() {
    let text = "[run]\nclock = \"lockstep\"\nduration = 12.0\n[scenario]\nfaults = [{ time = 5.0, joint = 1, alpha = 0.5 }]\n";
    let (out, r, cfg) = lockstep("lockmanfis", text);
    assert_eq!(
        (cfg.fdi.active.as_str(), cfg.run.ftc),
        ("manfis", ftc::FtcRule::Comp)
    );
    assert_eq!(r["fdi_missing_ticks"], 0);
    let records = in_process(&cfg);
    assert!(
        records.last().unwrap().gains.comp[0] > 1.5,
        "never compensated"
    );
    assert_recording_equals(&out, &records);
}

/// The paper's rules with manfis: gs (eq. 9 ramp) and gs-sudden (eq. 5), the latter re-applied
/// every second (`ftc_period`), so that the periodic updates are compared too.
#[test]
fn lockstep_with_the_gs_rules_equals_the_in_process_loop() {
    for (name, rule, period) in [
        ("lockgs", "gs", ""),
        ("lockgss", "gs-sudden", "ftc_period = 1.0\n"),
    ] {
        let text = format!("[run]\nclock = \"lockstep\"\nduration = 14.0\nftc = \"{rule}\"\n{period}[scenario]\nfaults = [{{ time = 5.0, joint = 2, alpha = 0.3 }}]\n");
        let (out, _, cfg) = lockstep(name, &text);
        let records = in_process(&cfg);
        let last = records.last().unwrap();
        assert!(last.gains.kp[1] > 120.0, "{rule}: gains never raised");
        if !period.is_empty() {
            // Isolation near 9 s, then a re-application every second: several updates.
            assert!(
                last.gains.seq >= 4,
                "{rule}: {} gains updates",
                last.gains.seq
            );
        }
        assert_recording_equals(&out, &records);
    }
}

/// Tries each possible first state of a process that started mid-run (a swap's candidate or a
/// restarted fdi): with a history of one sample it sees either the state published before its
/// subscription or the next one, a race of wall time that no lockstep removes. Exactly one of
/// the two replays must equal the recording in every column.
fn assert_one_replay_equals(
    out: &std::path::Path,
    hypotheses: impl IntoIterator<Item = (u64, Vec<TickRecord>)>,
) {
    let rec = read_recording(out);
    let mut misses = vec![];
    let mut hits = vec![];
    for (first, records) in hypotheses {
        match first_difference(&rec, &records) {
            None => hits.push(first),
            Some(d) => misses.push(format!("first state {first}: {d}")),
        }
    }
    assert_eq!(
        hits.len(),
        1,
        "replays equal to the recording: {hits:?}; {misses:?}"
    );
}

/// A scheduled swap manfis → observer at 10 s, then a fault at 14 s that the observer isolates and
/// comp compensates: the switch tick follows from the supervisor's warm-up rule (replayed here,
/// not read from the run), and every column matches before, at and after it.
#[test]
fn lockstep_with_a_scheduled_swap_equals_the_in_process_loop() {
    let text = "[run]\nclock = \"lockstep\"\nduration = 18.0\n[scenario]\nfaults = [{ time = 14.0, joint = 1, alpha = 0.5 }]\nswaps = [{ time = 10.0, to = \"observer\" }]\n";
    let (out, r, cfg) = lockstep("lockswap", text);
    assert_eq!(
        r["fdi_swaps"].as_array().unwrap().len(),
        1,
        "{}",
        r["fdi_swaps"]
    );
    assert_eq!(r["fdi_swap_refusals"].as_array().map(Vec::len), Some(0));
    // The swap is decided when tick 1000 (t = 10 s) is finalized: the candidate's outputs count
    // from tick 1001.
    let start_tick = 1001;
    let warmup = cfg.fdi.warmup_ticks;
    // The candidate's first state: the tick it was spawned in or the next, or (its
    // subscription attaching late on a loaded machine: seen once, switching at 1023) up to three
    // ticks later; the replay of each hypothesis must still equal the recording exactly.
    let hypotheses = [
        start_tick - 1,
        start_tick,
        start_tick + 1,
        start_tick + 2,
        start_tick + 3,
    ]
    .map(|first| {
        let fdis = [
            FdiRun {
                method: method_of(&cfg, "manfis"),
                instance: 1,
                first_state: 0,
            },
            FdiRun {
                method: method_of(&cfg, "observer"),
                instance: 2,
                first_state: first,
            },
        ];
        (
            first,
            replay(&cfg, &fdis, &Selection::Swap { start_tick, warmup }),
        )
    });
    // The observer took over and acted on the fault.
    for (_, records) in &hypotheses {
        let last = records.last().unwrap();
        assert_eq!(last.fdi.unwrap().header.instance, 2);
        assert!(last.gains.comp[0] > 1.5, "never compensated after the swap");
    }
    let switched = r["fdi_swaps"][0]["tick"].as_u64().unwrap();
    assert!(
        (start_tick + warmup as u64..=start_tick + warmup as u64 + 4).contains(&switched),
        "switched at tick {switched}"
    );
    assert_one_replay_equals(&out, hypotheses);
}

#[test]
fn two_namespaces_at_once_do_not_see_each_other() {
    let runs: Vec<_> = [("nsa", 3u64), ("nsb", 4u64)]
        .into_iter()
        .map(|(name, seed)| {
            let out = out_dir(name);
            let ns = namespace(name);
            let text =
                format!("{NO_FDI}[run]\nclock = \"lockstep\"\nduration = 4.0\nseed = {seed}\n");
            let cfg_path = config(&out, &text);
            let child = spawn_run(&ns, &out, &["--config", cfg_path.to_str().unwrap()]);
            (out, text, child)
        })
        .collect();
    for (out, text, child) in runs {
        let o = child.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(report(&out)["ticks"], 400);
        // Each run equals its own in-process loop: no sample of the other run got in.
        let cfg = Config::from_toml_str(&text, "test").unwrap();
        assert_recording_equals(&out, &in_process(&cfg));
    }
}

fn assert_one_clear_error(o: &std::process::Output, needle: &str) {
    assert!(!o.status.success(), "expected failure");
    let e = stderr(o);
    let lines: Vec<&str> = e.lines().filter(|l| !l.trim().is_empty()).collect();
    assert!(e.contains(needle), "error does not mention '{needle}': {e}");
    assert!(!e.contains("panicked"), "panic instead of an error: {e}");
    assert!(lines.len() <= 3, "error is not short: {e}");
}

#[test]
fn bad_input_gives_one_clear_error_line() {
    let out = out_dir("bad");
    let cfg = config(&out, "[run]\ndurration = 3.0\n");
    let o = supervisor(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_one_clear_error(&o, "durration");
    let o = supervisor(&["run", "--duration", "-2", "--out", out.to_str().unwrap()]);
    assert_one_clear_error(&o, "duration");
    let o = std::process::Command::new(bin("supervisor"))
        .args([
            "run",
            "--duration",
            "1",
            "--out",
            out.to_str().unwrap(),
            "--namespace",
            &namespace("nobin"),
        ])
        .env("FTC_BIN_DIR", "/nonexistent-bin-dir")
        .output()
        .unwrap();
    assert_one_clear_error(&o, "binary is missing");
    let o = supervisor(&["run", "--namespace", "a/b", "--out", out.to_str().unwrap()]);
    assert_one_clear_error(&o, "namespace");
}

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn sigterm_shuts_the_set_down_cleanly_and_keeps_the_report() {
    let out = out_dir("term");
    let ns = namespace("term");
    let mut sup = spawn_run(&ns, &out, &["--duration", "60"]);
    let seen = wait_for_ticks(&out, 300, std::time::Duration::from_secs(30));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(sup.id() as i32, libc::SIGTERM) };
    let t0 = std::time::Instant::now();
    let status = sup.wait().unwrap();
    assert!(
        t0.elapsed() < std::time::Duration::from_secs(5),
        "shutdown took {:?}",
        t0.elapsed()
    );
    assert_eq!(status.code(), Some(130));
    let r = report(&out);
    assert_eq!(r["ended_by"], "signal 15");
    let ticks = r["ticks"].as_u64().unwrap() as usize;
    // The shutdown ends the run within half a second of the signal (50 ticks).
    assert!(
        (seen..=seen + 50).contains(&ticks),
        "{ticks} ticks, {seen} when signalled; {}",
        host_context(&out)
    );
    assert_eq!(
        Recording::read(&out.join("recording.csv")).unwrap().len(),
        ticks
    );
    assert_eq!(nodes_of(&ns), Vec::<String>::new(), "stale iceoryx2 nodes");
    for name in ["plant", "controller", "fdi"] {
        for pid in r["processes"][name]["pid"].as_array().unwrap() {
            assert!(
                !pid_exists(pid.as_u64().unwrap() as u32),
                "{name} still runs"
            );
        }
    }
}

/// The realistic plant profile (quantized, noisy encoders, estimated velocity, torque limit,
/// ripple and noise, friction, model mismatch) in the real processes equals the in-process loop
/// bit for bit: the plant process gets every element and seed from the supervisor's config.
#[test]
fn lockstep_with_the_realistic_profile_equals_the_in_process_loop() {
    let text = "[run]\nclock = \"lockstep\"\nduration = 8.0\n[plant]\nprofile = \"realistic\"\nprofile_seed = 3\n[scenario]\nfaults = [{ time = 4.0, joint = 2, alpha = 0.4 }]\n";
    let (out, r, cfg) = lockstep("lockreal", text);
    assert_eq!(r["fdi_missing_ticks"], 0);
    let records = in_process(&cfg);
    // The published q is the measurement, not the truth.
    let last = records.last().unwrap();
    assert_ne!(last.state.q, last.state.q_true);
    assert_recording_equals(&out, &records);
}

#[test]
fn a_controller_with_the_other_wake_backend_is_refused_with_a_clear_error() {
    let ns = namespace("wake-mismatch");
    let mut plant = std::process::Command::new(bin("plant"))
        .args(["--namespace", &ns, "--wake", "socket"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn plant");
    let probe = node::bus::Bus::new(&ns, "probe").unwrap();
    let t0 = std::time::Instant::now();
    while probe
        .listeners(Inbox::Plant, node::wake::WakeBackend::Socket)
        .unwrap()
        == 0
    {
        assert!(
            t0.elapsed().as_secs() < 30,
            "the plant's inbox never came up"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    drop(probe);
    let o = std::process::Command::new(bin("controller"))
        .args(["--namespace", &ns, "--wake", "futex"])
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("run controller");
    // SAFETY: kill on the pid of a child we spawned and have not reaped.
    unsafe { libc::kill(plant.id() as i32, libc::SIGTERM) };
    let _ = plant.wait();
    assert!(
        !o.status.success(),
        "the controller ran beside a socket plant"
    );
    let e = stderr(&o);
    assert!(
        e.contains("--wake socket") && e.contains("--wake futex") && e.contains("wake/plant"),
        "the error does not name the backends and the inbox: {e}"
    );
    assert!(!e.contains("panicked"), "panic instead of an error: {e}");
}
