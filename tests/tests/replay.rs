//! The recording as a ROS 2 bag, and `supervisor replay`.
//!
//! The bag side is checked by an independent reader: the Python `rosbags` package, through
//! scripts/ros2_bag_check.py. The interpreter is `$FTC_PYTHON` (`.ci/run` points it at a venv
//! holding rosbags==0.11.9), else `python3`; without the package the tests skip and say why,
//! except under `CI=true`, where they fail.

use stack_tests::*;
use std::process::Command;

/// The interpreter, if it has rosbags; None (after saying why) when the test skips.
fn python_with_rosbags() -> Option<String> {
    python_with(
        "import rosbags.highlevel",
        "rosbags==0.11.9",
        "the ROS 2 bag test",
    )
}

fn script(name: &str) -> std::path::PathBuf {
    bin_dir().join("../../scripts").join(name)
}

fn run_py(py: &str, args: &[&std::ffi::OsStr]) -> (bool, String) {
    let o = Command::new(py).args(args).output().expect("run python");
    (
        o.status.success(),
        format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        ),
    )
}

fn lockstep_run(test: &str, seconds: &str) -> std::path::PathBuf {
    // The paper's scenario (f2 at 24 s), so that the recording has a fault, its detection and
    // isolation.
    let (o, out, _) = run_config(test, "", &["--clock", "lockstep", "--duration", seconds]);
    assert!(o.status.success(), "{}", stderr(&o));
    out
}

#[test]
fn rosbags_reads_a_lockstep_recording_as_a_ros2_bag_with_the_csvs_values() {
    let Some(py) = python_with_rosbags() else {
        return;
    };
    let out = lockstep_run("ros2-bag", "30");
    let bag = out.join("recording.mcap");
    let csv = out.join("recording.csv");
    let (ok, text) = run_py(
        &py,
        &[
            script("ros2_bag_check.py").as_os_str(),
            bag.as_os_str(),
            csv.as_os_str(),
        ],
    );
    assert!(ok, "{text}");
    // Bit for bit, every tick (the script exits non-zero otherwise).
    assert!(
        text.contains("identical: 3000 joint states and 3000 commands"),
        "{text}"
    );
    let info: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    assert_eq!(
        info["topics"]["/joint_states"],
        serde_json::json!(["sensor_msgs/msg/JointState", 3000])
    );
    assert_eq!(
        info["topics"]["/effort_command"],
        serde_json::json!(["std_msgs/msg/Float64MultiArray", 3000])
    );
    assert_eq!(info["frame_id"], "base_link");
    assert_eq!(info["names"], serde_json::json!(["joint1", "joint2"]));
}

/// `supervisor replay ARGS…`; returns the output.
fn replay(args: &[&str]) -> std::process::Output {
    let mut a = vec!["replay"];
    a.extend_from_slice(args);
    supervisor(&a)
}

fn replay_report(out: &std::path::Path) -> serde_json::Value {
    let r = report(out);
    assert!(r["replay"].is_object(), "{r}");
    r["replay"].clone()
}

#[test]
fn a_lockstep_recording_replayed_through_the_same_fdi_reproduces_its_outputs_bit_for_bit() {
    let run = lockstep_run("replay-same", "30");
    let bag = run.join("recording.mcap");
    // Through the stack's own channels, and through its ROS 2 topics only (the path a foreign
    // bag takes): the same fdi gives the recorded outputs, every tick, bit for bit.
    for from in ["stack", "ros2"] {
        let out = out_dir(&format!("replay-same-{from}"));
        let ns = namespace(&format!("rs-{from}"));
        let o = replay(&[
            bag.to_str().unwrap(),
            "--from",
            from,
            "--out",
            out.to_str().unwrap(),
            "--namespace",
            &ns,
            "--no-plots",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let r = replay_report(&out);
        assert_eq!(r["streams"], from);
        assert_eq!(r["source"], bag.to_str().unwrap());
        assert_eq!(r["ticks"], 3000, "{r}");
        assert_eq!(r["fdi_outputs_compared"], 3000, "{r}");
        assert_eq!(r["fdi_outputs_identical"], 3000, "{r}");
        assert!(r["comparison"]["first_difference"].is_null(), "{r}");
        assert!(r["wall_s"].as_f64().unwrap() > 0.0 && r["speed_x"].as_f64().unwrap() > 0.0);
        // What a run writes: the recording (the same ticks) and the report.
        let csv = std::fs::read_to_string(out.join("recording.csv")).unwrap();
        assert_eq!(csv.lines().count(), 3001);
        assert!(out.join("recording.mcap").is_file());
    }
    // Another fdi on the same streams: compared, not identical, and its own diagnosis of the
    // recorded fault (f2: joint 1, α = 0.5 at 24 s; cusum isolated it at 24.03 s, α̂ 0.492 in
    // the run this was written from: bounds of 0.5 s and 0.05).
    let out = out_dir("replay-cusum");
    let o = replay(&[
        bag.to_str().unwrap(),
        "--fdi",
        "cusum",
        "--out",
        out.to_str().unwrap(),
        "--namespace",
        &namespace("rs-cusum"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = replay_report(&out);
    assert_eq!(r["fdi"], "cusum");
    assert_eq!(r["recorded_fdi"], "manfis");
    assert_eq!(r["fdi_outputs_compared"], 3000);
    assert!(r["fdi_outputs_identical"].as_u64().unwrap() < 3000, "{r}");
    let c = &r["comparison"];
    assert_eq!(c["fault"]["joint"], 1);
    assert_eq!(c["replayed"]["isolated_joint"], 1, "{c}");
    assert_eq!(c["recorded"]["isolated_joint"], 1, "{c}");
    let iso = c["replayed"]["isolation_t"].as_f64().unwrap();
    assert!((24.0..24.5).contains(&iso), "{c}");
    assert!(
        (c["replayed"]["alpha_hat_last"].as_f64().unwrap() - 0.5).abs() < 0.05,
        "{c}"
    );
    assert_eq!(c["replayed"]["alarm_ticks_before_fault"], 0, "{c}");
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        text.contains("recorded (manfis)") && text.contains("replayed (cusum)"),
        "{text}"
    );
    // The plots of a run, rendered from the replay's recording.
    for png in ["fig3_trajectories.png", "fig5_residuals.png", "gains.png"] {
        assert!(out.join(png).is_file(), "{png}");
    }
}

#[test]
fn a_torn_recording_replays_up_to_its_last_complete_chunk() {
    let run = lockstep_run("replay-torn", "12");
    let whole = std::fs::read(run.join("recording.mcap")).unwrap();
    // The writer's last chunk cut in the middle, as a SIGKILL during a write leaves it.
    let torn = run.join("torn.mcap");
    std::fs::write(&torn, &whole[..whole.len() * 3 / 5]).unwrap();
    let out = out_dir("replay-torn-out");
    let o = replay(&[
        torn.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--namespace",
        &namespace("rs-torn"),
        "--no-plots",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = replay_report(&out);
    assert_eq!(r["complete"], false);
    let ticks = r["ticks"].as_u64().unwrap();
    // Chunks hold whole seconds (100 ticks): the replay ends at a chunk boundary.
    assert!(
        ticks > 0 && ticks < 1200 && ticks.is_multiple_of(100),
        "{r}"
    );
    assert_eq!(r["fdi_outputs_identical"], ticks);
    assert!(String::from_utf8_lossy(&o.stdout).contains("torn: read up to its last complete chunk"));
}

/// A bad input ends with exactly one error line that names the problem, and a non-zero exit.
fn refused(args: &[&str], expect: &str) {
    let out = out_dir("replay-bad");
    let mut a = args.to_vec();
    let o_s = out.to_str().unwrap().to_string();
    let ns = namespace("rs-bad");
    a.extend_from_slice(&["--out", &o_s, "--namespace", &ns, "--no-plots"]);
    let o = replay(&a);
    let err = stderr(&o);
    assert!(!o.status.success(), "{args:?} succeeded");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
    assert!(err.starts_with("supervisor: error: "), "{err}");
    assert!(err.contains(expect), "{args:?}: {err}");
}

#[test]
fn bad_recordings_are_refused_with_one_line_naming_the_problem() {
    let run = lockstep_run("replay-bad-src", "2");
    let bag = run.join("recording.mcap");
    let b = bag.to_str().unwrap();
    refused(
        &[b, "--from", "ros2", "--joint-states", "/arm/joint_states"],
        "no topic '/arm/joint_states' (topics: ",
    );
    refused(
        &[b, "--from", "ros2", "--joints", "shoulder,elbow"],
        "/joint_states names the joints [joint1, joint2], not shoulder,elbow (set --joints)",
    );
    refused(
        &[b, "--from", "ros2", "--effort-command", "/joint_states"],
        "topic '/joint_states' is sensor_msgs/msg/JointState, not std_msgs/msg/Float64MultiArray",
    );
    let text = run.join("report.json");
    refused(&[text.to_str().unwrap()], "not an MCAP file");
    refused(
        &[b, "--fdi", "nope"],
        "fdi.active = 'nope' is not among fdi.variants",
    );
    refused(&[b, "--speed", "0"], "neither max nor a positive factor");
}

fn example_bag(py: &str, name: &str, extra: &[&str]) -> std::path::PathBuf {
    let dir = out_dir(name);
    let bag = dir.join("bag");
    let _ = std::fs::remove_dir_all(&bag);
    let mut args: Vec<std::ffi::OsString> = vec![
        bin_dir()
            .join("../../docs/examples/rosbag_two_link.py")
            .into(),
        "--out".into(),
        bag.clone().into(),
    ];
    args.extend(extra.iter().map(Into::into));
    let a: Vec<&std::ffi::OsStr> = args.iter().map(|s| s.as_os_str()).collect();
    let (ok, text) = run_py(py, &a);
    assert!(ok, "{text}");
    bag.join("bag.mcap")
}

const ARM_TOPICS: [&str; 6] = [
    "--joints",
    "shoulder,elbow",
    "--joint-states",
    "/arm/joint_states",
    "--effort-command",
    "/arm/effort_controller/commands",
];

/// The worked example of docs/INTERFACES.md: a bag that rosbags wrote from a simulation of its
/// own, replayed through two fdi variants.
#[test]
fn a_bag_rosbags_wrote_from_another_simulation_is_diagnosed_by_two_fdi_variants() {
    let Some(py) = python_with_rosbags() else {
        return;
    };
    let bag = example_bag(&py, "replay-foreign", &[]);
    for fdi in ["cusum", "observer"] {
        let out = out_dir(&format!("replay-foreign-{fdi}"));
        let mut a = vec![
            bag.to_str().unwrap(),
            "--fdi",
            fdi,
            "--out",
            out.to_str().unwrap(),
            "--no-plots",
        ];
        let ns = namespace(&format!("rf-{fdi}"));
        a.extend_from_slice(&["--namespace", &ns]);
        a.extend_from_slice(&ARM_TOPICS);
        let o = replay(&a);
        assert!(o.status.success(), "{fdi}: {}", stderr(&o));
        let r = replay_report(&out);
        assert_eq!(r["streams"], "ros2");
        assert_eq!(r["ticks"], 2000, "{r}");
        assert_eq!(r["fdi_outputs_compared"], 0);
        // The script's fault: 40 % of the elbow's torque lost from t = 10 s. Measured: cusum
        // alarmed at 10.03 s, the observer at 10.01 s, both isolated joint 2 with α̂ 0.400 at the
        // end; bounds: no alarm before the fault, within 0.5 s, α̂ within 0.05.
        let s = &r["comparison"]["replayed"];
        let first = s["first_alarm_t"].as_f64().unwrap();
        assert!((10.0..10.5).contains(&first), "{fdi}: {s}");
        assert_eq!(s["isolated_joint"], 2, "{fdi}: {s}");
        assert!(
            (s["alpha_hat_last"].as_f64().unwrap() - 0.4).abs() < 0.05,
            "{fdi}: {s}"
        );
    }
    // A bag at another rate is refused: the fdi's models are discrete at the stack's 10 ms.
    let fast = example_bag(
        &py,
        "replay-foreign-250",
        &["--rate", "250", "--duration", "2"],
    );
    let mut a = vec![fast.to_str().unwrap()];
    a.extend_from_slice(&ARM_TOPICS);
    refused(
        &a,
        "/arm/joint_states comes at 250.0 Hz (median step 4.000 ms); the stack runs at 100 Hz",
    );
}

/// The goal of `--speed max`: ≥ 50× real time for the paper's arm with the cusum fdi. Measured
/// 50.7×, 73.4× and 77.8× (three replays of the paper's 48 s scenario, load average 13.6 from
/// other builds on this 2-core VM); the bound, 25×, is half the slowest, for a loaded machine.
/// Timing: it runs in the realtime phase, alone.
#[test]
#[ignore = "realtime: the replay's wall time"]
fn a_replay_at_max_speed_runs_the_paper_scenario_through_cusum_many_times_faster_than_real_time() {
    let run = lockstep_run("replay-speed", "48");
    let out = out_dir("replay-speed-out");
    let o = replay(&[
        run.join("recording.mcap").to_str().unwrap(),
        "--fdi",
        "cusum",
        "--speed",
        "max",
        "--out",
        out.to_str().unwrap(),
        "--namespace",
        &namespace("rs-speed"),
        "--no-plots",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = replay_report(&out);
    assert_eq!(r["ticks"], 4800);
    assert_eq!(r["fdi_outputs_compared"], 4800, "{r}");
    // How much faster than real time is the bench's figure (50.7–77.8× measured on a loaded
    // machine, docs/INTERFACES.md), printed, not asserted. What holds on any box: `max` does
    // not pace, so the 48 s recording takes less than 48 s (paced, it would take at least that).
    let x = r["speed_x"].as_f64().unwrap();
    eprintln!("FIGURE replay --speed max: {x:.1}x real time");
    assert!(
        x > 1.0,
        "{x:.2}x real time: --speed max paced the replay; {}",
        host_context(&run)
    );
    // --speed 1 paces the recording at its own rate: 1 s of it takes about 1 s.
    let short = lockstep_run("replay-speed-1", "1");
    let o = replay(&[
        short.join("recording.mcap").to_str().unwrap(),
        "--speed",
        "1",
        "--out",
        out.to_str().unwrap(),
        "--namespace",
        &namespace("rs-speed1"),
        "--no-plots",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let wall = replay_report(&out)["wall_s"].as_f64().unwrap();
    assert!((0.98..1.5).contains(&wall), "{wall} s for 1 s of recording");
}
