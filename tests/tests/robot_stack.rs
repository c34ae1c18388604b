//! Any URDF arm as the multiprocess stack (`supervisor robot run`): the n-joint plant and
//! controller processes over iceoryx2, wire contract v3.
//!
//! Realtime and lockstep runs of real processes: `#[ignore]`d in phase 1, run alone in phase 2
//! of scripts/test.

use node::robot_args::ModelArgs;
use sim::robot_loop::run_robot;
use stack_tests::*;
use supervisor::robot_setup::LoopArgs;

fn panda(duration: f64, faults: &[&str]) -> LoopArgs {
    LoopArgs {
        model: ModelArgs {
            urdf: None,
            robot: Some("panda".into()),
            tip: None,
            gravity: None,
        },
        rate: 1000.0,
        duration,
        home: None,
        traj: None,
        faults: faults.iter().map(|s| s.to_string()).collect(),
        gains: "damped".into(),
        uncertainty: 0.05,
        seed: 1,
        payload: None,
    }
}

fn robot_run(test: &str, extra: &[&str]) -> (std::process::Output, std::path::PathBuf) {
    let out = out_dir(test);
    let ns = namespace(test);
    let mut args = vec!["robot", "run", "--robot", "panda", "--rate", "1000"];
    args.extend(["--namespace", &ns, "--out", out.to_str().unwrap()]);
    args.extend(extra);
    let o = supervisor(&args);
    assert!(
        nodes_of(&ns).is_empty(),
        "iceoryx2 nodes left behind: {:?}",
        nodes_of(&ns)
    );
    (o, out)
}

/// Column `name` of recording.csv, every row.
fn column(out: &std::path::Path, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(out.join("recording.csv")).expect("recording.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == name).expect(name);
    lines
        .map(|l| l.split(',').nth(i).unwrap().parse().unwrap())
        .collect()
}

/// Which of ticks 0..n have no row in recording.csv: where in the run a lost state fell (one
/// fresh-clone CI run saw 2999 of 3000 beside host stalls, and could not say which).
fn missing_ticks(out: &std::path::Path, n: u64) -> String {
    let have: std::collections::BTreeSet<u64> =
        column(out, "tick").into_iter().map(|t| t as u64).collect();
    let gone: Vec<u64> = (0..n).filter(|k| !have.contains(k)).collect();
    format!(
        "{} ticks without a row: {:?}",
        gone.len(),
        &gone[..gone.len().min(20)]
    )
}

/// The stale states the controller skipped, from the summary its log ends with.
fn controller_skipped(out: &std::path::Path) -> u64 {
    let log = std::fs::read_to_string(out.join("logs").join("controller.log")).unwrap();
    let line = log
        .lines()
        .rev()
        .find(|l| l.contains("skipped stale states"))
        .unwrap_or_else(|| panic!("no controller summary in {log:?}"));
    let words: Vec<&str> = line.split([' ', ',']).filter(|w| !w.is_empty()).collect();
    let at = words.iter().position(|&w| w == "skipped").unwrap();
    words[at - 1].parse().unwrap()
}

/// The first row and length of the longest run of rows whose safety mode is not normal (0).
fn longest_off_normal(mode: &[f64]) -> (usize, usize) {
    let (mut best, mut k) = ((0, 0), 0);
    while k < mode.len() {
        let len = mode[k..].iter().take_while(|&&m| m != 0.0).count();
        if len > best.1 {
            best = (k, len);
        }
        k += len.max(1);
    }
    best
}

/// The processes run the step functions of the in-process loop: in lockstep every joint's
/// every sample, the tracking figures and the peak torques are those of `run_robot`, to the bit.
#[test]
#[ignore = "multiprocess: phase 2 of scripts/test"]
fn a_lockstep_panda_run_over_iceoryx2_is_the_in_process_loop_bit_for_bit() {
    let (o, out) = robot_run(
        "robot-lockstep",
        &[
            "--clock",
            "lockstep",
            "--duration",
            "2",
            "--fault",
            "4:0.5@1",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&out);
    assert_eq!(r["ticks_seen"], 2000);
    assert_eq!(r["torques_seen"], 2000);
    assert_eq!(r["deadline_misses"], 0);

    let (robot, mut cfg) = panda(2.0, &["4:0.5@1"]).setup().unwrap();
    cfg.trace = true;
    let run = run_robot(robot.clone(), robot, &cfg).unwrap();
    let trace = run.trace.as_ref().unwrap();
    for j in 0..7 {
        let pj = &r["per_joint"][j];
        assert_eq!(
            pj["rms_before_rad"].as_f64(),
            Some(run.before.rms[j]),
            "joint {j}"
        );
        assert_eq!(
            pj["rms_after_rad"].as_f64(),
            Some(run.after.rms[j]),
            "joint {j}"
        );
        assert_eq!(pj["tau_peak"].as_f64(), Some(run.tau_peak[j]), "joint {j}");
        assert_eq!(
            column(&out, &format!("q{}", j + 1)),
            trace.q[j],
            "q{}",
            j + 1
        );
        assert_eq!(
            column(&out, &format!("qd{}", j + 1)),
            trace.qd[j],
            "qd{}",
            j + 1
        );
        assert_eq!(
            column(&out, &format!("tau{}", j + 1)),
            trace.tau[j],
            "tau{}",
            j + 1
        );
    }
    // The run's ROS 2 bag is the in-process run's, byte for byte (tests/tests/robot_bag.rs has
    // the rosbags package read that one).
    let sim_bag = out.join("sim.mcap");
    let o = supervisor(&[
        "robot",
        "sim",
        "--robot",
        "panda",
        "--duration",
        "2",
        "--fault",
        "4:0.5@1",
        "--record",
        sim_bag.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        std::fs::read(out.join("recording.mcap")).unwrap() == std::fs::read(&sim_bag).unwrap(),
        "recording.mcap differs from robot sim --record"
    );
    // The fault reached joint 4 at 1 s and no other joint: the plant's ground truth.
    let alpha4 = column(&out, "alpha4");
    assert_eq!(alpha4[999], 0.0);
    assert_eq!(alpha4[1000], 0.5);
    assert!(column(&out, "alpha3").iter().all(|a| *a == 0.0));
}

/// With the n-joint fdi process and the supervisor's comp rule: in lockstep the processes
/// diagnose and compensate as the in-process loop with the same model does, to the bit.
#[test]
#[ignore = "multiprocess: phase 2 of scripts/test"]
fn a_lockstep_panda_run_with_the_fdi_process_and_comp_is_the_in_process_loop() {
    let (o, out) = robot_run(
        "robot-fdi",
        &[
            "--clock",
            "lockstep",
            "--duration",
            "7",
            "--fault",
            "4:0.5@5",
            "--fdi",
            "observer",
            "--comp",
            "--guard",
            "--calibration-runs",
            "2",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&out);
    let d = &r["diagnosis"];
    assert_eq!(d["fdi_samples_seen"], 7000);
    let png = std::fs::read(out.join("robot.png")).expect("robot.png rendered");
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 50_000,
        "{} bytes",
        png.len()
    );

    // The model the run fitted and handed to its fdi process, in process.
    let (model, _) = fdi::robot_model_file::load(&out.join("fdi-model.json")).unwrap();
    let (robot, mut cfg) = panda(7.0, &["4:0.5@5"]).setup().unwrap();
    cfg.fdi = Some(model);
    cfg.comp = Some(ftc::robot_comp::RobotCompConfig {
        guard: Some(ftc::robot_comp::RobotGuardConfig::default()),
        ..Default::default()
    });
    cfg.trace = true;
    let run = run_robot(robot.clone(), robot, &cfg).unwrap();
    let want = run.diagnosis.as_ref().unwrap();
    let trace = run.trace.as_ref().unwrap();
    let alarms: Vec<f64> = d["alarms_s"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(alarms, want.alarms_s);
    let isolations: Vec<(f64, usize, f64)> = d["isolations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| {
            (
                i["t_s"].as_f64().unwrap(),
                i["joint"].as_u64().unwrap() as usize - 1,
                i["alpha_hat"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(isolations, want.isolations);
    // The fault is found on joint 4 within 0.2 s, and compensated.
    assert_eq!(isolations.len(), 1, "{isolations:?}");
    assert_eq!(isolations[0].1, 3);
    assert!(isolations[0].0 < 5.2, "{isolations:?}");
    let comp: Vec<f64> = d["comp_peak"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(comp, want.comp_peak);
    assert!(comp[3] > 1.5, "{comp:?}");
    assert_eq!(d["guard_held_ticks"].as_u64(), Some(want.guard_ticks.0));
    assert_eq!(
        d["guard_bounded_joint_ticks"].as_u64(),
        Some(want.guard_ticks.1)
    );
    for j in 0..7 {
        assert_eq!(
            column(&out, &format!("q{}", j + 1)),
            trace.q[j],
            "q{}",
            j + 1
        );
        assert_eq!(
            column(&out, &format!("tau{}", j + 1)),
            trace.tau[j],
            "tau{}",
            j + 1
        );
        assert_eq!(
            r["per_joint"][j]["rms_after_rad"].as_f64(),
            Some(run.after.rms[j])
        );
    }
}

/// A 7-joint arm at 1 kHz on the real clock, with the fdi process and the comp rule: every
/// tick and every diagnosis reaches the supervisor, every child is reaped and its iceoryx2 nodes
/// gone, the arm tracks as in process and the loss is isolated and compensated.
#[test]
#[ignore = "realtime: phase 2 of scripts/test"]
fn a_realtime_panda_at_1_khz_loses_no_tick_tracks_and_compensates() {
    let (o, out) = robot_run(
        "robot-realtime",
        &[
            "--duration",
            "3",
            "--fault",
            "4:0.5@2",
            "--fdi",
            "observer",
            "--comp",
            "--calibration-runs",
            "2",
        ],
    );
    assert!(o.status.success(), "{}; {}", stderr(&o), host_context(&out));
    let r = report(&out);
    assert_eq!(r["clock"], "realtime");
    assert_eq!(
        r["ticks_seen"],
        3000,
        "{}; {}; {}",
        missing_ticks(&out, 3000),
        stderr(&o),
        host_context(&out)
    );
    // The controller answers the newest state it finds: after a host stall it skips the stale
    // ones, and the plant holds through each of those ticks (a deadline miss). So every tick is
    // answered or knowingly skipped, and every skip is a miss the plant counted.
    let skipped = controller_skipped(&out);
    let misses = r["deadline_misses"].as_u64().unwrap();
    assert_eq!(
        r["torques_seen"].as_u64().unwrap() + skipped,
        3000,
        "{skipped} skipped; {}",
        host_context(&out)
    );
    assert!(skipped <= misses, "{skipped} skipped, {misses} misses");
    assert_eq!(
        r["diagnosis"]["fdi_samples_seen"],
        3000,
        "{}",
        host_context(&out)
    );
    // A miss is a torque later than half a tick (500 µs); measured: 0–9 in 20 000 ticks, round
    // trip p99 32–151 µs (scripts/contract-cost). 1 % of the ticks leaves room for a host that stalls, not for a broken
    // wake-up.
    assert!(misses <= 30, "{misses} misses; {}", host_context(&out));
    // In process the same run tracks within 4e-4 rad on every joint before the fault (the
    // lockstep tests above pin the equality); 2e-3 rad is the in-process tests' bound
    // (sim/tests/robot_loop.rs).
    for j in 0..7 {
        let rms = r["per_joint"][j]["rms_before_rad"].as_f64().unwrap();
        assert!(rms < 2e-3, "joint {}: RMS {rms} rad", j + 1);
    }
    // Measured p99 44–211 µs over 20 s runs (scripts/contract-cost): a period is 4.7× that.
    let jitter = r["tick_jitter_us"]["p99"].as_f64().unwrap();
    assert!(
        jitter < 1000.0,
        "jitter p99 {jitter} µs; {}",
        host_context(&out)
    );
    assert!(
        r["round_trip_us"]["p99"].as_f64().unwrap() < 500.0,
        "{}",
        host_context(&out)
    );
    // The diagnosis of tick k reaches the supervisor 90–330 µs (p99, measured) after state k:
    // within a period, so its compensation acts from k + 1 as in lockstep. A host stall of
    // X ms on the fdi's core delays X diagnoses, so a few stalls in 3 s move the p99 past a
    // period (seen: 1.45 ms with five 6 ms stalls injected): the median (measured ~110 µs) must
    // stay within half a period, which an fdi waking one tick late breaks, and the p99 within
    // 5 periods, which an fdi waking on its idle timeout (200 ms) breaks.
    let fdi = &r["state_to_fdi_us"];
    assert!(
        fdi["p50"].as_f64().unwrap() < 500.0 && fdi["p99"].as_f64().unwrap() < 5000.0,
        "state → fdi {fdi} µs; {}",
        host_context(&out)
    );
    let iso = &r["diagnosis"]["isolations"];
    assert_eq!(iso.as_array().unwrap().len(), 1, "{iso}");
    assert_eq!(iso[0]["joint"], 4, "{iso}");
    let comp = r["diagnosis"]["comp_peak"][3].as_f64().unwrap();
    assert!(comp > 1.5, "comp peak on joint 4: {comp}");
}

/// A peer configured for another robot, or of the two-joint contract, is refused by name.
#[test]
#[ignore = "multiprocess: phase 2 of scripts/test"]
fn a_peer_of_another_robot_or_contract_is_refused_by_name() {
    let out = out_dir("robot-peers");
    let ns = namespace("robot-peers");
    let mut run = std::process::Command::new(bin("supervisor"))
        .args(["robot", "run", "--robot", "panda", "--rate", "1000"])
        .args(["--duration", "600", "--namespace", &ns, "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    wait_until(
        "the plant's node",
        &out,
        std::time::Duration::from_secs(30),
        || {
            nodes_of(&ns)
                .iter()
                .any(|n| n.ends_with(".plant"))
                .then_some(())
        },
    );
    // The plant ticks once the controller and the supervisor subscribe: a second of ticks.
    std::thread::sleep(std::time::Duration::from_secs(1));
    let v2 = std::process::Command::new(bin("controller"))
        .args(["--namespace", &ns])
        .output()
        .unwrap();
    let ur5 = std::process::Command::new("timeout")
        .args(["-s", "TERM", "1"])
        .arg(bin("controller"))
        .args([
            "robot",
            "--namespace",
            &ns,
            "--robot",
            "ur5",
            "--rate",
            "1000",
        ])
        .args([
            "--home",
            "0,0,0,0,0,0",
            "--traj",
            "hold,hold,hold,hold,hold,hold",
        ])
        .output()
        .unwrap();
    unsafe { libc::kill(run.id() as i32, libc::SIGTERM) };
    let _ = run.wait();
    assert!(!v2.status.success());
    assert!(
        stderr(&v2).contains("exists with another sample type or size"),
        "{}",
        stderr(&v2)
    );
    assert!(
        stderr(&ur5).contains("(first refusal: sample has 7 joints, this process drives 6)"),
        "{}",
        stderr(&ur5)
    );
}

/// Bad options are one line from the supervisor, before any process starts.
#[test]
fn a_robot_run_refuses_bad_options_before_spawning() {
    for (args, want) in [
        (vec!["--rate", "2000"], "rate 2000 Hz is outside 50–1000 Hz"),
        (vec!["--fault", "9:0.5@1"], "fault on joint 9"),
        (
            vec!["--duration", "0"],
            "--duration 0 s is not a positive time",
        ),
        (vec!["--namespace", "a b"], "namespace"),
        (
            vec!["--comp"],
            "--comp acts on a diagnosis: add --fdi observer",
        ),
        (vec!["--fdi", "cusum"], "--fdi cusum: a two-joint method"),
        (
            vec!["--fdi", "observer", "--guard"],
            "--guard guards the compensation",
        ),
    ] {
        robot_run_refuses("robot-refusals", &args, want);
    }
}

/// A controller that stops answering (SIGSTOP for 0.5 s, as a stalled process would): the
/// plant holds the last torque for 50 ms, then brakes, the run loses no tick, and once the
/// controller answers again the arm is brought back onto its reference.
#[test]
#[ignore = "realtime: phase 2 of scripts/test"]
fn a_stalled_controller_gets_the_hold_then_the_brake_and_the_arm_recovers() {
    let out = out_dir("robot-stall");
    let ns = namespace("robot-stall");
    let run = std::process::Command::new(bin("supervisor"))
        .args(["robot", "run", "--robot", "panda", "--rate", "1000"])
        .args(["--duration", "4", "--namespace", &ns, "--out"])
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let ctl = wait_until(
        "the controller",
        &out,
        std::time::Duration::from_secs(30),
        || {
            children_of(run.id()).into_iter().find(|&p| {
                std::fs::read_to_string(format!("/proc/{p}/cmdline"))
                    .is_ok_and(|c| c.starts_with(bin("controller").to_str().unwrap()))
            })
        },
    );
    wait_until(
        "the plant's node",
        &out,
        std::time::Duration::from_secs(30),
        || {
            nodes_of(&ns)
                .iter()
                .any(|n| n.ends_with(".plant"))
                .then_some(())
        },
    );
    std::thread::sleep(std::time::Duration::from_millis(1000));
    unsafe { libc::kill(ctl as i32, libc::SIGSTOP) };
    std::thread::sleep(std::time::Duration::from_millis(500));
    unsafe { libc::kill(ctl as i32, libc::SIGCONT) };
    let o = run.wait_with_output().unwrap();
    assert!(o.status.success(), "{}; {}", stderr(&o), host_context(&out));
    let r = report(&out);
    assert_eq!(r["ticks_seen"], 4000);
    // The stall is the longest stretch of ticks off the normal mode: the policy holds for
    // exactly 50 of them (50 ms) and brakes through the rest. Measured on a quiet host: 51 ticks
    // held in all (one late torque after the resume), 451 braked. A host that stalls adds held
    // ticks elsewhere, each a deadline miss; 1 % of the ticks is the 1 kHz test's bound.
    let mode = column(&out, "safety_mode");
    let (start, len) = longest_off_normal(&mode);
    let held_in_stall = mode[start..start + len]
        .iter()
        .take_while(|&&m| m == 1.0)
        .count();
    assert_eq!(held_in_stall, 50, "the stall from row {start}: {len} ticks");
    assert!(
        mode[start + 50..start + len].iter().all(|&m| m == 2.0),
        "the stall from row {start} does not brake to its end"
    );
    assert!(
        (300..=3000).contains(&(len - 50)),
        "braked {} ticks",
        len - 50
    );
    let (hold, brake) = (
        r["ticks_holding"].as_u64().unwrap(),
        r["ticks_braking"].as_u64().unwrap(),
    );
    assert_eq!(brake as usize, len - 50, "brakes outside the stall");
    let misses = r["deadline_misses"].as_u64().unwrap();
    assert!(
        hold + brake <= misses,
        "{hold} held, {brake} braked, {misses} misses"
    );
    assert!(hold - 50 <= 40, "held {hold} ticks; {}", host_context(&out));
    // The last second, 1.5 s after the resume: measured |q_d − q| ≤ 7.1e-3 rad on every joint.
    let t = column(&out, "t");
    for j in 1..=7 {
        let (q, qr) = (
            column(&out, &format!("q{j}")),
            column(&out, &format!("q_ref{j}")),
        );
        let worst = (0..t.len())
            .filter(|&k| t[k] >= 3.0)
            .map(|k| (qr[k] - q[k]).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 0.05,
            "joint {j}: |e| {worst} rad in the last second"
        );
    }
}

/// `supervisor run --robot NAME` is `supervisor robot run` with the whole stack (plant,
/// controller, fdi, the comp rule) and this run's options; the two-joint stack's own options
/// are refused by name, before any process starts.
#[test]
#[ignore = "multiprocess: phase 2 of scripts/test"]
fn supervisor_run_with_a_robot_is_the_n_joint_stack() {
    let args = [
        "--clock",
        "lockstep",
        "--duration",
        "6",
        "--fault",
        "4:0.5@5",
    ];
    let out = out_dir("run-robot");
    let ns = namespace("run-robot");
    let mut a = vec!["run", "--robot", "panda", "--namespace", &ns];
    a.extend(["--out", out.to_str().unwrap()]);
    a.extend(args);
    let o = supervisor(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    let (o2, out2) = robot_run(
        "run-robot-explicit",
        &[&args[..], &["--fdi", "observer", "--comp"]].concat(),
    );
    assert!(o2.status.success(), "{}", stderr(&o2));
    let (r, r2) = (report(&out), report(&out2));
    assert_eq!(r["robot"], "panda");
    assert_eq!(r["per_joint"], r2["per_joint"]);
    assert_eq!(r["diagnosis"]["isolations"], r2["diagnosis"]["isolations"]);
    assert_eq!(r["diagnosis"]["isolations"][0]["joint"], 4);
    assert!(nodes_of(&ns).is_empty(), "{:?}", nodes_of(&ns));
}

#[test]
fn supervisor_run_refuses_two_joint_options_with_a_robot() {
    for (args, want) in [
        (
            vec!["--robot", "panda", "--profile", "realistic"],
            "--profile is an option of the paper's two-joint stack",
        ),
        (
            vec!["--robot", "panda", "--ftc", "gs"],
            "--ftc gs: gain scheduling",
        ),
        (
            vec!["--rate", "500"],
            "--rate and --fault belong to --robot",
        ),
        (
            vec!["--robot", "panda", "--ftc", "none", "--guard"],
            "--guard guards",
        ),
        (vec!["--robot", "nao"], "nao"),
    ] {
        let out = out_dir("run-robot-refusals");
        let mut a = vec!["run", "--out", out.to_str().unwrap()];
        a.extend(&args);
        let o = supervisor(&a);
        assert!(!o.status.success(), "{args:?}");
        assert!(stderr(&o).contains(want), "{args:?}: {}", stderr(&o));
        assert!(
            !out.join("logs/plant.log").exists(),
            "{args:?} spawned a plant"
        );
    }
}

/// The paper's arm through its URDF on wire contract v3 at its own 100 Hz: what
/// `scripts/contract-cost` compares with the two-joint stack on v2.
#[test]
#[ignore = "realtime: phase 2 of scripts/test"]
fn the_paper_arm_runs_on_v3_at_100_hz_as_on_v2() {
    let out = out_dir("robot-paper");
    let ns = namespace("robot-paper");
    let o = supervisor(&[
        "robot",
        "run",
        "--robot",
        "paper-2link",
        "--rate",
        "100",
        "--duration",
        "3",
        "--namespace",
        &ns,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}; {}", stderr(&o), host_context(&out));
    let r = report(&out);
    assert_eq!(r["ticks_seen"], 300, "{}", host_context(&out));
    let misses = r["deadline_misses"].as_u64().unwrap();
    assert!(misses <= 3, "{misses} misses; {}", host_context(&out));
    // Measured p99 28–93 µs (scripts/contract-cost and this run); the budget is 5 ms.
    let rtt = r["round_trip_us"]["p99"].as_f64().unwrap();
    assert!(
        rtt < 500.0,
        "round trip p99 {rtt} µs; {}",
        host_context(&out)
    );
    // Measured 2.34e-4 and 2.25e-4 rad on the default reference (0.3 rad sines); 5e-4 is twice.
    for j in 0..2 {
        let rms = r["per_joint"][j]["rms_before_rad"].as_f64().unwrap();
        assert!(rms < 5e-4, "joint {}: RMS {rms} rad", j + 1);
    }
}

/// A third party's fdi process in the n-joint stack (`robot run --fdi-command`): the Python
/// momentum observer of docs/examples/robot_fdi_pinocchio.py, on Pinocchio's dynamics, speaking
/// v3 over the iceoryx2 binding, gets every state, and the supervisor's comp rule acts on its
/// diagnosis. Measured (lockstep, 6 s, a 50 % loss on joint 4 at 3 s): alarm and isolation of
/// joint 4 at 3.015 s, α̂ 0.494, joint 4's RMS after the fault 0.1741 rad against 0.1939 rad
/// without FTC. Bounds: alarm within 0.2 s, α̂ within 0.05, compensation above 1.5.
#[test]
#[ignore = "multiprocess: phase 2 of scripts/test"]
fn a_third_party_fdi_process_drives_the_comp_rule_of_a_robot_run() {
    let Some(cmd) = pinocchio_fdi_command("the robot run with a Python fdi") else {
        return;
    };
    let (o, out) = robot_run(
        "robot-own-fdi",
        &[
            "--clock",
            "lockstep",
            "--duration",
            "6",
            "--fault",
            "4:0.5@3",
            "--comp",
            "--no-plots",
            "--fdi-command",
            &cmd,
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&out);
    let d = &r["diagnosis"];
    assert_eq!(d["fdi_samples_seen"], 6000, "{d}");
    assert_eq!(d["fitted_on"], "its own (--fdi-command)");
    let alarm = d["alarms_s"][0].as_f64().expect("an alarm");
    assert!((3.0..3.2).contains(&alarm), "alarm at {alarm} s");
    assert_eq!(d["isolations"][0]["joint"], 4, "{d}");
    let alpha = d["isolations"][0]["alpha_hat"].as_f64().unwrap();
    assert!((alpha - 0.5).abs() < 0.05, "α̂ {alpha}");
    assert!(d["comp_peak"][3].as_f64().unwrap() > 1.5, "{d}");
    assert_eq!(column(&out, "tau4").len(), 6000, "every tick recorded");
    // Better than no FTC (in-process, same seed: 0.1939 rad).
    let rms4 = r["per_joint"][3]["rms_after_rad"].as_f64().unwrap();
    assert!(rms4 < 0.19, "joint 4 RMS after the fault {rms4} rad");
    assert!(String::from_utf8_lossy(&o.stdout).contains("diagnosis: your fdi process"));
}

/// An fdi that names the wrong joint (`fdi robot --lie wrong-joint`, run as a third party's
/// process: it moves the isolation of joint 4 to joint 5 with joint 4's α̂ and fit, so nothing
/// in its samples betrays it). Unguarded, the comp rule boosts healthy joint 5 (measured: comp₅
/// 1.928, joint 5's RMS over 3–6 s 0.4252 rad against 0.3863 rad without FTC). With `--guard`
/// the supervisor's own momentum observer sees no deficit on joint 5 and vetoes it from the
/// liar's first isolation on (measured: 3.107 s, 2893 ticks): nothing is compensated and the
/// arm tracks exactly as without FTC.
#[test]
#[ignore = "multiprocess: phase 2 of scripts/test"]
fn a_lying_fdi_cannot_boost_a_healthy_joint_under_the_guard() {
    let run = |test: &str, extra: &[&str]| {
        let mut a = vec![
            "--clock",
            "lockstep",
            "--duration",
            "6",
            "--fault",
            "4:0.5@3",
        ];
        a.extend(["--no-plots", "--calibration-runs", "2"]);
        a.extend(extra);
        let (o, out) = robot_run(test, &a);
        assert!(o.status.success(), "{test}: {}", stderr(&o));
        (report(&out), out)
    };
    // The liar runs the shipped observer on bands fitted by a healthy run.
    let (_, truth) = run("robot-liar-model", &["--fdi", "observer"]);
    let liar = format!(
        "{} robot --robot panda --rate 1000 --fdi-model {} --lie wrong-joint",
        bin("fdi").display(),
        truth.join("fdi-model.json").display()
    );
    let (plain, _) = run("robot-liar-plain", &[]);
    let (raw, _) = run("robot-liar-raw", &["--fdi-command", &liar, "--comp"]);
    let (guarded, _) = run(
        "robot-liar-guarded",
        &["--fdi-command", &liar, "--comp", "--guard"],
    );
    let comp = |r: &serde_json::Value| -> Vec<f64> {
        r["diagnosis"]["comp_peak"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let rms =
        |r: &serde_json::Value, j: usize| r["per_joint"][j]["rms_after_rad"].as_f64().unwrap();
    // The lie acts when nothing checks it: joint 5 boosted, joint 4 left alone, joint 5 worse
    // than without FTC.
    assert!(
        comp(&raw)[4] > 1.5 && comp(&raw)[3] == 1.0,
        "{:?}",
        comp(&raw)
    );
    assert!(
        rms(&raw, 4) > 1.05 * rms(&plain, 4),
        "{} vs {}",
        rms(&raw, 4),
        rms(&plain, 4)
    );
    // Guarded: vetoed from the first lie on, nothing compensated, and every joint tracks
    // exactly as without FTC (the fall-back is the baseline, bumpless).
    let d = &guarded["diagnosis"];
    assert!(
        comp(&guarded).iter().all(|&c| c == 1.0),
        "{:?}",
        comp(&guarded)
    );
    assert!(d["own_check_vetoed_ticks"].as_u64().unwrap() > 2000, "{d}");
    let first = &d["own_check_first_veto"];
    assert_eq!(first[1], 5, "{d}");
    assert!((3.0..3.3).contains(&first[0].as_f64().unwrap()), "{d}");
    for j in 0..7 {
        assert_eq!(rms(&guarded, j), rms(&plain, j), "joint {}", j + 1);
    }
    // The figures of docs/ROBOTS.md's table (lockstep: deterministic; ±0.5 %, well inside
    // the 10 % between the rows they tell apart).
    let near = |got: f64, want: f64, what: &str| {
        assert!(
            (got / want - 1.0).abs() < 0.005,
            "{what}: {got}, documented {want}"
        )
    };
    near(rms(&plain, 3), 0.1939, "joint 4 without FTC");
    near(rms(&plain, 4), 0.3863, "joint 5 without FTC");
    near(rms(&raw, 4), 0.4252, "joint 5 under the lie");
    near(comp(&raw)[4], 1.928, "comp5 under the lie");
    assert_eq!(d["own_check_vetoed_ticks"], 2893, "{d}");
}

/// A supervisor killed outright (SIGKILL, no chance to write anything at the end) leaves its
/// recording.csv: every row up to the last flush (every 100 ticks), each row whole, ticks in
/// order from 0: the test kills it once 2000 rows are on disk and reads them back whole.
#[test]
#[ignore = "realtime: phase 2 of scripts/test"]
fn a_killed_supervisor_leaves_its_recording_up_to_the_last_flush() {
    let out = out_dir("robot-sigkill");
    let ns = namespace("robot-sigkill");
    let mut sup = std::process::Command::new(bin("supervisor"))
        .args([
            "robot",
            "run",
            "--robot",
            "panda",
            "--rate",
            "1000",
            "--duration",
            "30",
        ])
        .args([
            "--no-plots",
            "--namespace",
            &ns,
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let csv = out.join("recording.csv");
    // Until the recording holds 2 s of ticks (a slow start-up delays the kill, never shortens
    // what is asserted).
    let rows = || {
        std::fs::read_to_string(&csv)
            .map(|s| s.lines().count())
            .unwrap_or(0)
    };
    let t0 = std::time::Instant::now();
    while rows() < 2001 {
        assert!(t0.elapsed().as_secs() < 60, "no 2000 rows in 60 s");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    unsafe { libc::kill(sup.id() as i32, libc::SIGKILL) };
    sup.wait().unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let cols = lines.next().unwrap().split(',').count();
    assert_eq!(cols, 3 + 6 * 7, "header");
    let mut n = 0u64;
    for (k, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        assert_eq!(f.len(), cols, "row {k} cut: {l}");
        assert_eq!(f[0].parse::<u64>().unwrap(), k as u64, "ticks in order");
        n += 1;
    }
    assert!(n >= 2000, "{n} rows");
}
