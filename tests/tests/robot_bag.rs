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
