//! The recording as a ROS 2 bag, and `supervisor replay`.
//!
//! The bag side is checked by an independent reader: the Python `rosbags` package, through
//! scripts/ros2_bag_check.py. The interpreter is `$FTC_PYTHON` (`.ci/run` points it at a venv
//! holding rosbags==0.11.9), else `python3`; without the package the tests skip and say why,
//! except under `CI=true`, where they fail.

use stack_tests::*;
use std::process::Command;

fn python() -> String {
    std::env::var("FTC_PYTHON").unwrap_or_else(|_| "python3".into())
}

fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// The interpreter, if it has rosbags; None (after saying why) when the test skips.
fn python_with_rosbags() -> Option<String> {
    let py = python();
    let o = Command::new(&py)
        .args(["-c", "import rosbags.highlevel"])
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
        "{py} has no rosbags package ({why}); pip install rosbags==0.11.9 (.ci/run does so into \
         a venv) and set FTC_PYTHON"
    );
    assert!(!in_ci(), "CI=true: the ROS 2 bag test must run, but {msg}");
    eprintln!("skipped: {msg}");
    None
}

fn script(name: &str) -> std::path::PathBuf {
    bin_dir().join("../../scripts").join(name)
}

fn run_py(py: &str, args: &[&std::ffi::OsStr]) -> (bool, String) {
    let o = Command::new(py)
        .args(args)
        .output()
        .expect("run python");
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
