//! An n-joint in-process run as a ROS 2 bag (`supervisor robot sim --record FILE.mcap`), read
//! back by an independent reader: the Python `rosbags` package through
//! scripts/robot_bag_check.py (`$FTC_PYTHON`; skips without it, fails under `CI=true`).

use stack_tests::*;

fn f(v: &serde_json::Value) -> f64 {
    v.as_str().unwrap().parse().unwrap()
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(f).collect()
}

/// The Panda at 1 kHz for 2 s with a fault at 1 s: 2000 joint states and 2000 commands with the
/// URDF's seven joint names, stamped in simulated time, and what rosbags reads equals, bit for
/// bit, what this crate's own decoder reads.
#[test]
fn a_panda_run_is_a_ros2_bag_that_rosbags_reads_as_written() {
    let Some(py) = python_with(
        "import rosbags.highlevel",
        "rosbags==0.11.9",
        "the n-joint ROS 2 bag test",
    ) else {
        return;
    };
    let out = out_dir("robot_bag");
    let bag = out.join("panda.mcap");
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
        bag.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("(2000 joint states, a ROS 2 bag)"));
    let script = bin_dir().join("../../scripts/robot_bag_check.py");
    let p = std::process::Command::new(&py)
        .arg(&script)
        .arg(&bag)
        .output()
        .expect("run python");
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    let seen: serde_json::Value = serde_json::from_slice(&p.stdout).unwrap();
    for (topic, ty) in [
        ("/joint_states", "sensor_msgs/msg/JointState"),
        ("/effort_command", "std_msgs/msg/Float64MultiArray"),
    ] {
        assert_eq!(seen["topics"][topic]["type"], ty, "{seen}");
        assert_eq!(seen["topics"][topic]["count"], 2000, "{seen}");
    }
    let (stamps, states, commands) = report::robot_bag::read_robot_bag(&bag).unwrap();
    assert_eq!(
        (stamps.len(), states.len(), commands.len()),
        (2000, 2000, 2000)
    );
    let names: Vec<String> = (1..=7).map(|j| format!("panda_joint{j}")).collect();
    for (which, k) in [("first", 0usize), ("last", 1999)] {
        let js = &seen[which]["/joint_states"];
        let ours = &states[k];
        assert_eq!(ours.name, names);
        assert_eq!(js["name"], serde_json::json!(names));
        // Simulated time: tick k at k ms, in the log time and the header alike.
        assert_eq!(stamps[k], k as u64 * 1_000_000);
        assert_eq!(js["stamp_ns"], stamps[k]);
        assert_eq!(js["header_ns"], stamps[k]);
        assert_eq!(floats(&js["position"]), ours.position, "{which}");
        assert_eq!(floats(&js["velocity"]), ours.velocity, "{which}");
        assert_eq!(floats(&js["effort"]), ours.effort, "{which}");
        let ec = &seen[which]["/effort_command"];
        assert_eq!(ec["dim"], serde_json::json!([["joints", 7]]));
        assert_eq!(floats(&ec["data"]), commands[k].data, "{which}");
    }
    // The fault shows in what the drive delivered: joint 4's effort is half its command (the
    // effort of tick k is what tick k − 1's command delivered).
    let (cmd, eff) = (commands[1998].data[3], states[1999].effort[3]);
    assert!(
        (eff - 0.5 * cmd).abs() < 1e-12 * cmd.abs(),
        "effort {eff} for command {cmd}"
    );
    assert_eq!(
        states[0].effort,
        vec![0.0; 7],
        "nothing delivered before the first tick"
    );
}

/// `supervisor robot replay` over `args`; asserts it cleaned its iceoryx2 nodes up.
fn replay(
    test: &str,
    bag: &std::path::Path,
    extra: &[&str],
) -> (std::process::Output, std::path::PathBuf) {
    let out = out_dir(test);
    let ns = namespace(test);
    let mut a = vec!["robot", "replay", bag.to_str().unwrap(), "--robot", "panda"];
    a.extend(["--namespace", &ns, "--out", out.to_str().unwrap()]);
    a.extend(extra);
    let o = supervisor(&a);
    assert_eq!(
        nodes_of(&ns),
        Vec::<String>::new(),
        "iceoryx2 nodes left behind"
    );
    (o, out)
}

/// A lockstep Panda run's bag, replayed through the real `fdi robot` process with the model the
/// run used, diagnoses what the run diagnosed: every one of the 6 000 outputs is the in-process
/// diagnosis bit for bit, and the alarm, the isolation, α̂ and the compensation peak are the
/// run's. The same bag rewritten by `rosbags` as another driver would log it (other topics, the
/// joints in reverse order plus two gripper fingers, stamps jittered by ±50 µs) diagnoses the
/// same; with one joint state dropped it is refused, naming the gap.
#[test]
#[ignore = "multiprocess: phase 2 of scripts/test"]
fn a_recorded_panda_run_replayed_through_the_fdi_process_diagnoses_as_the_run_did() {
    let run = out_dir("robot-replay-run");
    let ns = namespace("robot-replay-run");
    let o = supervisor(&[
        "robot",
        "run",
        "--robot",
        "panda",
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
        "--namespace",
        &ns,
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let model = run.join("fdi-model.json");
    let model = model.to_str().unwrap();
    let bag = run.join("recording.mcap");
    let (o, out) = replay("robot-replay", &bag, &["--fdi-model", model, "--comp"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (want, got) = (report(&run), report(&out));
    let b = &got["replay"];
    assert_eq!(
        (b["ticks"].as_u64(), b["fdi_outputs_compared"].as_u64()),
        (Some(6000), Some(6000))
    );
    assert_eq!(b["fdi_outputs_identical"], 6000, "{b}");
    // Faster than the arm ran: measured 11.2–17.1× real time (docs/ROBOTS.md); a bound that
    // holds on any box, since the replay waits on each answer rather than on the clock.
    let speed = b["speed_x"].as_f64().unwrap();
    assert!(speed > 1.0, "replayed at {speed}× real time");
    assert_eq!(
        (got["rate_hz"].as_f64(), got["joints"].as_u64()),
        (Some(1000.0), Some(7))
    );
    let same = |r: &serde_json::Value| {
        let d = &r["diagnosis"];
        (
            d["alarms_s"].clone(),
            d["isolations"].clone(),
            d["comp_peak"].clone(),
        )
    };
    assert_eq!(same(&got), same(&want));
    let iso = &got["diagnosis"]["isolations"];
    assert_eq!(iso.as_array().map(|v| v.len()), Some(1), "{iso}");
    assert_eq!(iso[0]["joint"], 4);
    assert!(got["diagnosis"]["comp_peak"][3].as_f64().unwrap() > 1.5);

    // The README's table script reads the run's bag as a table equal, bit for bit, to the
    // recording.csv columns the bag carries (q, q̇, the delivered effort and the command of
    // every tick, every joint).
    let Some(py) = python_with(
        "import mcap, rosbags.typesys",
        "mcap==1.6.0 rosbags==0.11.9",
        "the n-joint bag read as a table",
    ) else {
        return;
    };
    let p = std::process::Command::new(&py)
        .arg(bin_dir().join("../../scripts/mcap_to_table.py"))
        .arg(&bag)
        .arg("--compare")
        .arg(run.join("recording.csv"))
        .output()
        .expect("run python");
    let said = String::from_utf8_lossy(&p.stdout);
    assert!(
        p.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&p.stderr)
    );
    assert!(
        said.contains("identical: 29 columns x 6000 ticks"),
        "{said}"
    );

    let Some(py) = python_with(
        "import rosbags.rosbag2",
        "rosbags==0.11.9",
        "the replay of a bag rosbags wrote",
    ) else {
        return;
    };
    let script = bin_dir().join("../../scripts/robot_bag_rewrite.py");
    let rewrite = |dir: &str, extra: &[&str]| {
        let d = out_dir(dir);
        let _ = std::fs::remove_dir_all(&d);
        let p = std::process::Command::new(&py)
            .arg(&script)
            .arg(&bag)
            .arg(&d)
            .args(extra)
            .output()
            .expect("run python");
        assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
        std::path::PathBuf::from(String::from_utf8_lossy(&p.stdout).trim())
    };
    let topics = [
        "--joint-states",
        "/arm/joint_states",
        "--effort-command",
        "/arm/effort_command",
    ];
    let foreign = rewrite("robot-replay-foreign", &[]);
    let mut args = vec!["--fdi-model", model, "--comp"];
    args.extend(topics);
    let (o, out) = replay("robot-replay-foreign-run", &foreign, &args);
    assert!(o.status.success(), "{}", stderr(&o));
    let f = report(&out);
    assert_eq!(
        f["replay"]["fdi_outputs_identical"], 6000,
        "{}",
        f["replay"]
    );
    assert_eq!(f["rate_hz"].as_f64(), Some(1000.0));
    assert_eq!(same(&f), same(&want));

    // At the bag's own pace (--speed 1) the 6 s take at least 6 s, and the outputs are the same.
    let (o, out) = replay(
        "robot-replay-paced",
        &bag,
        &["--fdi-model", model, "--comp", "--speed", "1"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let p = report(&out);
    assert_eq!(
        p["replay"]["fdi_outputs_identical"], 6000,
        "{}",
        p["replay"]
    );
    let wall = p["replay"]["wall_s"].as_f64().unwrap();
    assert!(wall >= 5.99, "6 s of bag replayed at its pace in {wall} s");
    assert_eq!(same(&p), same(&want));

    let gap = rewrite("robot-replay-gap", &["--drop", "2500"]);
    let (o, out) = replay("robot-replay-gap-run", &gap, &args);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("/arm/joint_states message 2500 (at 2.5010 s) comes 2.000 ms after"),
        "{}",
        stderr(&o)
    );
    assert!(
        !out.join("logs/fdi.log").exists(),
        "an fdi was spawned for a refused bag"
    );

    // A third party's fdi (docs/examples/robot_fdi_pinocchio.py: a momentum observer on
    // Pinocchio's dynamics of the URDF, its own bands, Python over the iceoryx2 binding) on the
    // same bag finds the same fault. Bounds: alarm within 0.2 s of the onset, joint 4, α̂
    // within 0.05 of the true 0.5 (measured figures: docs/FDI-CONTRACT.md, "n joints").
    let Some(cmd) = pinocchio_fdi_command("the replay through a Python fdi") else {
        return;
    };
    let (o, out) = replay(
        "robot-replay-python",
        &bag,
        &["--comp", "--fdi-command", &cmd],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let p = report(&out);
    assert_eq!(p["replay"]["ticks"], 6000, "{}", p["replay"]);
    assert_eq!(
        p["replay"]["fdi_outputs_compared"], 0,
        "nothing to compare a third party with"
    );
    let d = &p["diagnosis"];
    assert_eq!(d["alarms_s"].as_array().map(|a| a.len()), Some(1), "{d}");
    let alarm = d["alarms_s"][0].as_f64().unwrap();
    assert!((3.0..3.2).contains(&alarm), "alarm at {alarm} s");
    assert_eq!(d["isolations"][0]["joint"], 4, "{d}");
    let alpha = d["isolations"][0]["alpha_hat"].as_f64().unwrap();
    assert!((alpha - 0.5).abs() < 0.05, "α̂ {alpha}");
    assert!(d["comp_peak"][3].as_f64().unwrap() > 1.5, "{d}");
}
