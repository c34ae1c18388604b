//! Swapping the fdi at runtime: many swaps without a lost tick, and every failure path refused
//! with the active fdi still running.

use stack_tests::*;

fn run_cfg(test: &str, cfg_text: &str) -> (serde_json::Value, std::process::Output) {
    run_cfg_with(test, cfg_text, &[])
}

fn run_cfg_with(
    test: &str,
    cfg_text: &str,
    extra: &[&str],
) -> (serde_json::Value, std::process::Output) {
    let (o, out, _) = run_config(test, cfg_text, extra);
    assert!(o.status.success(), "supervisor failed: {}", stderr(&o));
    (report(&out), o)
}

fn swaps(times: impl Iterator<Item = f64>) -> String {
    let v: Vec<String> = times
        .enumerate()
        .map(|(i, t)| {
            let to = if i % 2 == 0 { "observer" } else { "manfis" };
            format!("{{ time = {t:.2}, to = \"{to}\" }}")
        })
        .collect();
    format!("swaps = [{}]", v.join(", "))
}

fn assert_swaps_clean(r: &serde_json::Value, n: usize) {
    let s = r["fdi_swaps"].as_array().unwrap();
    assert_eq!(
        s.len(),
        n,
        "swaps {s:?} refusals {}",
        r["fdi_swap_refusals"]
    );
    for w in s {
        assert_eq!(w["gap_ticks"], 0, "{w}");
        assert!(w["duration_ms"].as_f64().unwrap() > 0.0);
    }
    assert_eq!(r["fdi_missing_ticks"], 0);
    assert_eq!(r["lost_samples"], 0);
    assert_eq!(r["ended_by"], "duration");
}

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn ten_realtime_swaps_lose_no_tick() {
    let text = format!(
        "[run]\nduration = 24.0\n[scenario]\n{}\n",
        swaps((1..=10).map(|i| i as f64 * 2.0))
    );
    // Realtime tests run alone (scripts/test, phase 2); SCHED_FIFO where granted (refused → a
    // warning and the default scheduler) keeps the rest of the machine from preempting the tick.
    let (r, _) = run_cfg_with("swap10", &text, &["--rt"]);
    assert_swaps_clean(&r, 10);
    assert_eq!(r["ticks"], 2400);
    // The swaps stay out of the tick. How the round trip and the wake-up compare inside the
    // swap windows and outside is a measurement (0.83–1.00 for state→torque and 0.94–0.97 for
    // the jitter, inside / outside p99 over 20 swaps, docs/PERFORMANCE.md), printed here and
    // not asserted: a p99 over ~1200 ticks moves with the machine. The mechanism itself is
    // pinned by a_joining_fdi_is_connected_between_ticks_not_inside_one, and the misses below.
    let w = &r["swap_windows"];
    for key in ["state_to_torque_us", "tick_jitter_us"] {
        let (i, o) = (&w[key]["inside"], &w[key]["outside"]);
        assert!(i["count"].as_u64().unwrap() >= 1000, "{key}: {w}");
        let ratio = i["p99"].as_f64().unwrap() / o["p99"].as_f64().unwrap();
        eprintln!("{key} p99 inside swap windows {ratio:.2} × outside");
    }
    // No deadline miss from a swap: none from a candidate's spawn to 1 s after its switch.
    let out = bin_dir().join("test-out").join(namespace("swap10"));
    let rec = report::record::Recording::read(&out.join("recording.csv")).unwrap();
    let misses = rec.col("deadline_misses").unwrap();
    for w in r["fdi_swaps"].as_array().unwrap() {
        let switch = w["tick"].as_u64().unwrap() as usize;
        let spawn = switch - (w["duration_ms"].as_f64().unwrap() / 10.0).ceil() as usize - 1;
        let end = (switch + 100).min(misses.len() - 1);
        assert_eq!(
            misses[end],
            misses[spawn],
            "deadline misses during the swap at tick {switch}: {w}; {}",
            host_context(&out)
        );
    }
}

#[test]
fn fifty_lockstep_swaps_lose_no_tick() {
    let text = format!(
        "[run]\nclock = \"lockstep\"\nduration = 52.0\n[scenario]\n{}\n",
        swaps((1..=50).map(|i| i as f64))
    );
    let (r, _) = run_cfg("swap50", &text);
    assert_swaps_clean(&r, 50);
    assert_eq!(r["deadline_misses"], 0);
    // The fault at 24 s was detected across the swaps and compensation kept going.
    assert!(!r["detections"].as_array().unwrap().is_empty());
}

fn refused(test: &str, variant: &str, expect: &str) {
    let text = format!(
        "[run]\nclock = \"lockstep\"\nduration = 6.0\n[scenario]\nfaults = []\nswaps = [{{ time = 1.0, to = \"bad\" }}]\n\
         [fdi.variants.manfis]\nmethod = \"manfis\"\n[fdi.variants.bad]\n{variant}\n"
    );
    let (r, _) = run_cfg(test, &text);
    let refusals = r["fdi_swap_refusals"].as_array().unwrap();
    assert_eq!(refusals.len(), 1, "{r}");
    let why = refusals[0]["reason"].as_str().unwrap();
    assert!(
        why.contains(expect),
        "reason '{why}' does not say '{expect}'"
    );
    assert!(r["fdi_swaps"].as_array().unwrap().is_empty());
    // The active fdi answered every tick throughout.
    assert_eq!(r["fdi_missing_ticks"], 0);
    assert_eq!(r["ticks"], 600);
}

fn fdi_cmd(misbehave: &str) -> String {
    format!(
        "command = [\"{}\", \"serve\", \"--method\", \"observer\", \"--misbehave\", \"{misbehave}\"]",
        bin("fdi").display()
    )
}

#[test]
fn a_candidate_that_cannot_start_is_refused() {
    refused(
        "sw-nostart",
        "command = [\"/nonexistent/fdi\"]",
        "cannot start",
    );
}

#[test]
fn a_candidate_that_crashes_during_warmup_is_refused() {
    refused("sw-crash", &fdi_cmd("crash-after:5"), "died during warm-up");
}

#[test]
fn a_candidate_that_publishes_nan_is_refused() {
    refused("sw-nan", &fdi_cmd("nan-after:3"), "not finite");
}

#[test]
fn a_candidate_that_publishes_stale_samples_is_refused() {
    refused("sw-stale", &fdi_cmd("stale-after:3"), "stale");
}

#[test]
fn a_candidate_of_another_layout_version_is_refused() {
    refused(
        "sw-layout",
        &fdi_cmd(&format!("layout-version:{}", ipc_types::LAYOUT_VERSION + 1)),
        &format!("layout version {}", ipc_types::LAYOUT_VERSION + 1),
    );
}

#[test]
fn a_swap_asked_while_one_is_under_way_is_refused() {
    let text = "[run]\nclock = \"lockstep\"\nduration = 4.0\n[scenario]\nfaults = []\n\
                swaps = [{ time = 1.0, to = \"observer\" }, { time = 1.0, to = \"observer\" }]\n";
    let (r, _) = run_cfg("sw-busy", text);
    assert_eq!(r["fdi_swaps"].as_array().unwrap().len(), 1);
    let why = r["fdi_swap_refusals"][0]["reason"].as_str().unwrap();
    assert!(why.contains("under way"), "{why}");
}

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn ctl_swaps_a_running_supervisor_and_refuses_unknown_names() {
    let out = out_dir("ctl");
    let ns = namespace("ctl");
    let mut sup = spawn_run(&ns, &out, &["--duration", "8"]);
    wait_for_ticks(&out, 100, std::time::Duration::from_secs(30));
    let o = supervisor(&["ctl", "swap-fdi", "--to", "nope", "--namespace", &ns]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("unknown fdi variant 'nope'"),
        "{}",
        stderr(&o)
    );
    let o = supervisor(&["ctl", "swap-fdi", "--to", "observer", "--namespace", &ns]);
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        said.contains("swapped from manfis to observer at tick"),
        "{said}"
    );
    assert!(sup.wait().unwrap().success());
    let r = report(&out);
    assert_eq!(r["fdi_swaps"][0]["to"], "observer");
    assert_eq!(r["fdi_swap_refusals"][0]["to"], "nope");
    assert_eq!(r["fdi_swaps"][0]["gap_ticks"], 0);
    // Without a supervisor, ctl says so.
    let o = supervisor(&[
        "ctl",
        "swap-fdi",
        "--to",
        "observer",
        "--namespace",
        &namespace("nobody"),
    ]);
    assert!(
        stderr(&o).contains("no supervisor is running"),
        "{}",
        stderr(&o)
    );
}

/// A process joining a running stack the way the fdi does (its inbox listener first, its
/// subscribers right after a tick's fan-out, then PORTS_CHANGED to the plant and the
/// controller) is connected in the slack of that tick: it receives state k and torque k from the
/// services' history before tick k + 1's deadline. Without the announcement the plant and the
/// controller build those connections when they next send, inside tick k + 1's round trip
/// (measured 0.2–0.4 ms each here), and nothing arrives before that deadline.
#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn a_joining_fdi_is_connected_between_ticks_not_inside_one() {
    use ipc_types::services::{Inbox, Topic};
    use ipc_types::{StateSample, TorqueSample};
    use node::bus::{self, Bus};
    use node::time::monotonic_ns;
    use std::time::Duration;

    let ns = namespace("join-slack");
    let out = bin_dir().join("test-out").join(&ns);
    let _ = std::fs::remove_dir_all(&out);
    let mut sup = spawn_run(&ns, &out, &["--rt", "--duration", "30"]);
    wait_for_ticks(&out, 100, Duration::from_secs(30));
    // This thread joins as the fdi would, on the fdi's core and above the default scheduler
    // (under which a busy neighbour could delay it past the slack); refused: a warning.
    for w in node::rt::apply(Some(0), true, 50).warnings {
        eprintln!("join test: warning: {w}");
    }
    let bus = Bus::new(&ns, "join-test").unwrap();
    let announcer = bus.announcer().unwrap();
    let mut report = vec![];
    let mut late = 0;
    for round in 0..10 {
        let inbox = bus.listener(Inbox::Fdi).unwrap();
        announcer.announce();
        // Two fan-outs: the first may come from a plant that connected to this listener
        // inside its tick, the second starts a slack this test can rely on.
        for _ in 0..2 {
            assert!(
                bus::wait(&inbox, Duration::from_millis(100)).unwrap() > 0,
                "no fan-out within 100 ms; {}",
                host_context(&out)
            );
        }
        let joined = monotonic_ns();
        let state = bus.subscriber::<StateSample>(Topic::State).unwrap();
        let torque = bus.subscriber::<TorqueSample>(Topic::Torque).unwrap();
        let made = monotonic_ns();
        announcer.announce();
        let (mut s_first, mut t_first) = (None, None);
        while monotonic_ns() < joined + 30_000_000 && (s_first.is_none() || t_first.is_none()) {
            let now = monotonic_ns();
            if s_first.is_none() {
                if let Ok(Some(s)) = state.receive() {
                    s_first = Some((s.header.tick, s.deadline_ns, now));
                }
            }
            if t_first.is_none() {
                if let Ok(Some(t)) = torque.receive() {
                    t_first = Some((t.header.tick, now));
                }
            }
            std::thread::sleep(Duration::from_micros(100));
        }
        let (k, deadline_k, s_at) = s_first.expect("a state within 30 ms of joining");
        let (tk, t_at) = t_first.expect("a torque within 30 ms of joining");
        let next_deadline = deadline_k + ipc_types::TICK_NS;
        let ok = deadline_k < joined && tk == k && s_at < next_deadline && t_at < next_deadline;
        late += usize::from(!ok);
        report.push(format!(
            "round {round}: joined {:.2} ms after deadline k = {k}, subscribers made in {:.2} ms; state k at +{:.2} ms, torque {tk} at +{:.2} ms",
            (joined as f64 - deadline_k as f64) / 1e6,
            (made - joined) as f64 / 1e6,
            (s_at as f64 - deadline_k as f64) / 1e6,
            (t_at as f64 - deadline_k as f64) / 1e6,
        ));
        drop((state, torque, inbox));
        announcer.announce();
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = sup.kill();
    let _ = sup.wait();
    eprintln!("{}", report.join("\n"));
    // Without the announcement every round is late (the connections are made inside tick
    // k + 1's round trip), so a majority in the slack is what tells the mechanism works. A slow
    // stretch of the host can make a few rounds in a row late: a fresh-clone CI run here
    // (2026-12-25) had rounds 0–2 at +10.0–11.6 ms and the other seven at +6.5–9.9 ms, where
    // the same test alone right after gave +3.5–5.8 ms in all ten.
    assert!(
        late <= 3,
        "{late} of 10 joins were connected only at the next tick:\n{}\n{}",
        report.join("\n"),
        host_context(&out)
    );
}

/// `supervisor robot run` on the Panda at 1 kHz with the shipped fdi and `--swap-at`.
fn robot_swap_run(test: &str, extra: &[&str]) -> (serde_json::Value, std::path::PathBuf) {
    let out = out_dir(test);
    let ns = namespace(test);
    let mut args = vec!["robot", "run", "--robot", "panda", "--rate", "1000"];
    args.extend(["--namespace", &ns, "--out", out.to_str().unwrap()]);
    args.extend([
        "--fault",
        "4:0.5@3",
        "--fdi",
        "observer",
        "--comp",
        "--guard",
        "--calibration-runs",
        "2",
        "--swap-at",
        "4",
        "--no-plots",
    ]);
    args.extend(extra);
    let o = supervisor(&args);
    assert!(o.status.success(), "{}; {}", stderr(&o), host_context(&out));
    assert!(nodes_of(&ns).is_empty(), "nodes left: {:?}", nodes_of(&ns));
    let log = std::fs::read_to_string(out.join("logs/fdi-b.log")).unwrap_or_default();
    assert!(log.contains("fdi[1]:"), "the candidate did not run: {log}");
    (report(&out), out)
}

fn swap_ticks(r: &serde_json::Value) -> (u64, u64) {
    let sw = &r["swap"];
    let (join, switch) = (sw["join_tick"].as_u64(), sw["switch_tick"].as_u64());
    (join.expect("joined"), switch.expect("switched"))
}

/// The n-joint fdi swapped at run time (`robot run --swap-at 4`): a second `fdi robot` joins
/// the running stack, diagnoses beside the first for the 0.5 s warm-up and takes over; the
/// first is stopped. In lockstep every tick's diagnosis comes from exactly one of them, and the
/// run is the in-process loop with the same swap (the ticks the report gives) to the bit. The
/// loss on joint 4 (3 s), isolated by the first, is isolated by the second before the handover:
/// one alarm, one isolation, the compensation carried on.
#[test]
#[ignore = "multiprocess: phase 2 of scripts/test"]
fn a_lockstep_swap_of_the_n_joint_fdi_answers_every_tick_once_as_in_process() {
    let (r, out) = robot_swap_run(
        "robot-swap-lockstep",
        &["--clock", "lockstep", "--duration", "6"],
    );
    let d = &r["diagnosis"];
    assert_eq!(d["fdi_samples_seen"], 6000);
    let (join, switch) = swap_ticks(&r);
    // In lockstep the stack waits for the candidate: it joins on the tick of the request (the
    // first one not yet acknowledged) and warms up for 500 ticks, every one of which reached
    // the supervisor.
    assert!((4000..=4001).contains(&join), "joined at tick {join}");
    assert_eq!(switch, join + 500);
    assert_eq!(r["swap"]["warmup_outputs"], 500);

    let (model, _) = fdi::robot_model_file::load(&out.join("fdi-model.json")).unwrap();
    let loop_args = supervisor::robot_setup::LoopArgs {
        model: node::robot_args::ModelArgs {
            urdf: None,
            robot: Some("panda".into()),
            tip: None,
            gravity: None,
        },
        rate: 1000.0,
        duration: 6.0,
        home: None,
        traj: None,
        faults: vec!["4:0.5@3".into()],
        gains: "damped".into(),
        uncertainty: 0.05,
        seed: 1,
        payload: None,
    };
    let (robot, mut cfg) = loop_args.setup().unwrap();
    cfg.fdi = Some(model.clone());
    cfg.comp = Some(ftc::robot_comp::RobotCompConfig {
        guard: Some(ftc::robot_comp::RobotGuardConfig::default()),
        ..Default::default()
    });
    cfg.swap = Some(sim::robot_loop::RobotSwapPlan {
        join_tick: join,
        switch_tick: switch,
        model,
    });
    cfg.trace = true;
    let run = sim::robot_loop::run_robot(robot.clone(), robot.clone(), &cfg).unwrap();
    let want = run.diagnosis.as_ref().unwrap();
    let got: Vec<f64> = serde_json::from_value(d["alarms_s"].clone()).unwrap();
    assert_eq!(got, want.alarms_s);
    assert_eq!(got.len(), 1, "the alarm fell at the handover: {got:?}");
    let iso = d["isolations"].as_array().unwrap();
    assert_eq!(iso.len(), 1, "{iso:?}");
    assert_eq!(iso[0]["joint"], 4);
    assert_eq!(
        (iso[0]["t_s"].as_f64(), iso[0]["alpha_hat"].as_f64()),
        (Some(want.isolations[0].0), Some(want.isolations[0].2))
    );
    let comp: Vec<f64> = serde_json::from_value(d["comp_peak"].clone()).unwrap();
    assert_eq!(comp, want.comp_peak);
    let trace = run.trace.as_ref().unwrap();
    for j in 0..7 {
        let q = recorded_column(&out, &format!("q{}", j + 1));
        assert_eq!(q, trace.q[j], "q{}", j + 1);
    }
    // The handover costs the compensation next to nothing: against the same loop without a
    // swap, joint 4's factor differs by at most 0.2 % at any tick (measured 0.091 %, joined at
    // 4001), and the tracking RMS after the fault by at most 2e-4 relative on any joint
    // (measured ≤ 6.2e-5).
    let mut plain = cfg.clone();
    plain.swap = None;
    let base = sim::robot_loop::run_robot(robot.clone(), robot, &plain).unwrap();
    let (c, c0) = (&trace.comp[3], &base.trace.as_ref().unwrap().comp[3]);
    let worst = c
        .iter()
        .zip(c0)
        .map(|(a, b)| (a / b - 1.0).abs())
        .fold(0.0, f64::max);
    let rms: Vec<f64> = (0..7)
        .map(|j| run.after.rms[j] / base.after.rms[j] - 1.0)
        .collect();
    eprintln!(
        "FIGURE robot swap: joined {join}, switched {switch}, comp4 worst {worst:.5}, rms after {rms:?}"
    );
    assert!(worst < 2e-3, "comp differs by {worst}");
    assert!(rms.iter().all(|d| d.abs() < 2e-4), "{rms:?}");
}

/// The same swap on the real clock at 1 kHz: no tick without a diagnosis, the candidate's
/// warm-up whole, both processes reaped and their iceoryx2 nodes gone, the loss isolated once.
#[test]
#[ignore = "realtime: phase 2 of scripts/test"]
fn a_realtime_swap_of_the_n_joint_fdi_at_1_khz_loses_no_tick() {
    let (r, out) = robot_swap_run("robot-swap-realtime", &["--duration", "6"]);
    assert_eq!(r["ticks_seen"], 6000, "{}", host_context(&out));
    assert_eq!(
        r["diagnosis"]["fdi_samples_seen"],
        6000,
        "{}",
        host_context(&out)
    );
    let (join, switch) = swap_ticks(&r);
    assert!((4000..5000).contains(&join), "joined at tick {join}");
    assert!(
        switch >= join + 500,
        "switched at {switch}, joined at {join}"
    );
    assert_eq!(r["swap"]["warmup_outputs"], switch - join);
    let iso = r["diagnosis"]["isolations"].as_array().unwrap();
    assert_eq!(iso.len(), 1, "{iso:?}");
    assert_eq!(iso[0]["joint"], 4);
    // As the run without a swap (robot_stack.rs): ≤ 1 % of the ticks late.
    let misses = r["deadline_misses"].as_u64().unwrap();
    eprintln!("FIGURE robot swap realtime: {}, {misses} misses", r["swap"]);
    assert!(misses <= 60, "{misses} misses; {}", host_context(&out));
}

/// A swap the run cannot make is one line from the supervisor, before any process starts.
#[test]
fn a_robot_swap_it_cannot_make_is_refused_before_spawning() {
    for (args, want) in [
        (
            vec!["--swap-at", "4"],
            "--swap-at swaps the fdi: it needs --fdi observer or --fdi-command",
        ),
        (
            vec![
                "--fdi",
                "observer",
                "--calibration-runs",
                "1",
                "--duration",
                "2",
                "--swap-at",
                "5",
            ],
            "--swap-at 5: not a time within the run (0 to 2 s)",
        ),
        (
            vec![
                "--fdi",
                "observer",
                "--swap-at",
                "1",
                "--swap-model",
                "/nonexistent/m.json",
            ],
            "/nonexistent/m.json",
        ),
    ] {
        robot_run_refuses("robot-swap-refusals", &args, want);
    }
}

/// Your own fdi swapped in at run time (`--swap-command`): the Python momentum observer on
/// Pinocchio (docs/examples/robot_fdi_pinocchio.py) joins a lockstep Panda run at 1 s beside the
/// shipped fdi (the lockstep stack waits for its start), fits its own bands over its first
/// second, takes over after the 1.5 s warm-up and finds the loss on joint 4 at 3 s; the comp
/// rule answers it. Every tick is answered by exactly one of the two.
#[test]
#[ignore = "multiprocess: phase 2 of scripts/test"]
fn your_own_fdi_swapped_in_at_run_time_diagnoses_the_rest_of_the_run() {
    let Some(cmd) = pinocchio_fdi_command("the swap to a Python fdi") else {
        return;
    };
    let out = out_dir("robot-swap-own");
    let ns = namespace("robot-swap-own");
    let o = supervisor(&[
        "robot",
        "run",
        "--robot",
        "panda",
        "--rate",
        "1000",
        "--clock",
        "lockstep",
        "--duration",
        "6",
        "--fault",
        "4:0.5@3",
        "--fdi",
        "observer",
        "--comp",
        "--calibration-runs",
        "2",
        "--no-plots",
        "--swap-at",
        "1",
        "--swap-warmup",
        "1.5",
        "--swap-command",
        &cmd,
        "--namespace",
        &ns,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(nodes_of(&ns).is_empty(), "nodes left: {:?}", nodes_of(&ns));
    let r = report(&out);
    let d = &r["diagnosis"];
    assert_eq!(d["fdi_samples_seen"], 6000, "{d}");
    let (join, switch) = swap_ticks(&r);
    assert!((1000..=1001).contains(&join), "joined at tick {join}");
    assert_eq!(switch, join + 1500);
    let alarm = d["alarms_s"][0].as_f64().expect("an alarm");
    eprintln!("FIGURE swap to the Python fdi: {} {d}", r["swap"]);
    assert!(
        alarm > switch as f64 / 1000.0 && (3.0..3.2).contains(&alarm),
        "alarm at {alarm} s"
    );
    assert_eq!(d["isolations"][0]["joint"], 4, "{d}");
    assert!(d["comp_peak"][3].as_f64().unwrap() > 1.5, "{d}");
}

/// A lying fdi swapped into a realtime Panda run at 1 kHz (`--swap-command`: the shipped fdi
/// with `--lie wrong-joint`, which moves the isolation of joint 4 to joint 5 with joint 4's α̂
/// and fit, so nothing in its samples betrays it), under `--guard`: the supervisor's own
/// momentum observer sees no deficit on joint 5 and vetoes the liar from its first isolation on,
/// so the healthy joint is never boosted and no command passes its joint's effort limit.
#[test]
#[ignore = "realtime: phase 2 of scripts/test"]
fn a_lying_fdi_swapped_in_on_the_real_clock_boosts_no_healthy_joint() {
    let out = out_dir("robot-swap-liar");
    let ns = namespace("robot-swap-liar");
    let liar = format!(
        "{} robot --robot panda --rate 1000 --fdi-model {} --lie wrong-joint",
        bin("fdi").display(),
        out.join("fdi-model.json").display()
    );
    let o = supervisor(&[
        "robot",
        "run",
        "--robot",
        "panda",
        "--rate",
        "1000",
        "--duration",
        "6",
        "--fault",
        "4:0.5@3",
        "--fdi",
        "observer",
        "--comp",
        "--guard",
        "--calibration-runs",
        "2",
        "--no-plots",
        "--swap-at",
        "1",
        "--swap-command",
        &liar,
        "--namespace",
        &ns,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}; {}", stderr(&o), host_context(&out));
    assert!(nodes_of(&ns).is_empty(), "nodes left: {:?}", nodes_of(&ns));
    let r = report(&out);
    let d = &r["diagnosis"];
    eprintln!("FIGURE swap to a liar: {} {d}", r["swap"]);
    assert_eq!(d["fdi_samples_seen"], 6000, "{}", host_context(&out));
    let (_, switch) = swap_ticks(&r);
    assert!(
        switch < 3000,
        "the liar took over at tick {switch}, after the fault"
    );
    // What the liar said: joint 5.
    assert_eq!(d["isolations"][0]["joint"], 5, "{d}");
    // What acted: nothing. The veto falls on joint 5 from the liar's first isolation on.
    let comp: Vec<f64> = serde_json::from_value(d["comp_peak"].clone()).unwrap();
    assert_eq!(comp, vec![1.0; 7], "a compensation acted on the liar");
    assert!(d["own_check_vetoed_ticks"].as_u64().unwrap() > 1000, "{d}");
    let (t, j) = (
        d["own_check_first_veto"][0].as_f64().unwrap(),
        &d["own_check_first_veto"][1],
    );
    assert!((3.0..3.3).contains(&t) && j == 5, "first veto {t} s on {j}");
    for (j, pj) in r["per_joint"].as_array().unwrap().iter().enumerate() {
        let (peak, limit) = (
            pj["tau_peak"].as_f64().unwrap(),
            pj["effort_limit"].as_f64().unwrap(),
        );
        assert!(
            peak <= limit,
            "joint {}: |τ| {peak} over its limit {limit}",
            j + 1
        );
    }
}
