use super::*;
use report::robot_bag_truth::TruthEvent;
use sim::robot_loop::RobotTrace;

fn fault_at(t_s: f64, joint: usize) -> TruthEvent {
    TruthEvent::Fault {
        t_s,
        joint,
        name: format!("j{joint}"),
        alpha: 0.5,
    }
}

fn truth(events: Vec<TruthEvent>) -> GroundTruth {
    GroundTruth {
        robot: "r".into(),
        joints: vec![],
        rate_hz: 1000.0,
        events,
    }
}

#[test]
fn a_case_is_scored_from_its_true_onset_and_every_wrong_isolation_is_false() {
    let d = Diagnosed {
        // One alarm before the fault (false), the detection 10 ms after it.
        alarms_s: vec![1.5, 3.01],
        // A wrong joint first (false), then the faulty one.
        isolations: vec![(3.05, 2), (3.11, 4)],
        ..Default::default()
    };
    let g = truth(vec![fault_at(3.0, 4)]);
    let s = score(Some(&g), 6.0, 1.0, &d, 2.0);
    let c = s.case.clone().unwrap();
    assert_eq!(
        (c.joint, c.detected_s, c.isolated_s),
        (4, Some(3.01), Some(3.11))
    );
    assert!((c.detection_delay_s.unwrap() - 0.01).abs() < 1e-12);
    assert_eq!((s.false_alarms, s.false_isolations), (1, 1));
    assert_eq!((s.healthy_armed_s, s.armed_s), (2.0, 5.0));

    // Past the limit: missed, though the diagnosis answered at last.
    let late = Diagnosed {
        alarms_s: vec![5.5],
        isolations: vec![(5.6, 4)],
        ..Default::default()
    };
    let s = score(Some(&g), 6.0, 1.0, &late, 2.0);
    let c = s.case.unwrap();
    assert_eq!((c.detected_s, c.isolated_s), (None, None));
    assert_eq!(
        (s.false_alarms, s.false_isolations),
        (0, 0),
        "late is not false"
    );

    // A second fault's joint, isolated after its onset, is no false isolation; before it, it is.
    let two = truth(vec![fault_at(3.0, 4), fault_at(4.0, 1)]);
    let d = Diagnosed {
        alarms_s: vec![3.01],
        isolations: vec![(3.5, 1), (4.2, 1)],
        ..Default::default()
    };
    assert_eq!(score(Some(&two), 6.0, 1.0, &d, 2.0).false_isolations, 1);
}

#[test]
fn a_log_without_truth_or_with_its_fault_after_the_end_is_healthy() {
    let d = Diagnosed {
        alarms_s: vec![2.0, 7.0],
        isolations: vec![(2.1, 3)],
        ..Default::default()
    };
    let s = score(None, 8.0, 1.0, &d, 2.0);
    assert_eq!(s.case, None);
    assert_eq!((s.false_alarms, s.false_isolations), (2, 1));
    assert_eq!((s.healthy_armed_s, s.armed_s), (7.0, 7.0));
    let after = truth(vec![fault_at(8.0, 4)]);
    assert_eq!(score(Some(&after), 8.0, 1.0, &d, 2.0), s);
    // A bag shorter than the arming time has no armed time, not a negative one.
    assert_eq!(
        score(None, 0.5, 1.0, &Diagnosed::default(), 2.0).armed_s,
        0.0
    );
}

#[test]
fn the_summary_has_protocol_v2s_rates_and_spreads() {
    let row = |case: Option<Case>, fa: u64, fi: u64| FileRow {
        file: "f".into(),
        robot: "r".into(),
        joints: 7,
        rate_hz: 1000.0,
        ticks: 0,
        duration_s: 0.0,
        complete: true,
        ground_truth: true,
        truth: vec![],
        diagnosed: Diagnosed::default(),
        score: Score {
            case,
            false_alarms: fa,
            false_isolations: fi,
            healthy_armed_s: 1800.0,
            armed_s: 3600.0,
        },
        model: "m".into(),
        notes: vec![],
    };
    let case = |det: Option<f64>, iso: Option<f64>| Case {
        onset_s: 3.0,
        joint: 4,
        alpha: 0.5,
        detected_s: det.map(|d| 3.0 + d),
        detection_delay_s: det,
        isolated_s: iso.map(|d| 3.0 + d),
        isolation_delay_s: iso,
    };
    let rows = [
        row(Some(case(Some(0.01), Some(0.1))), 0, 0),
        row(Some(case(Some(0.03), None)), 0, 1),
        row(None, 1, 0),
    ];
    let s = summarize(&rows, 2, 2.0);
    assert_eq!((s.cases, s.files_scored, s.files_refused), (2, 3, 2));
    assert_eq!((s.detection.k, s.detection.n), (2, 2));
    assert_eq!((s.isolation.k, s.isolation.n), (1, 2));
    assert_eq!(
        (s.detection_delay_s.p50, s.detection_delay_s.max),
        (0.01, 0.03)
    );
    assert_eq!((s.false_alarms.alarms, s.false_alarms.hours), (1, 1.5));
    assert_eq!(
        (s.false_isolations.alarms, s.false_isolations.hours),
        (1, 3.0)
    );
    assert!((s.false_isolations.per_hour_upper95 - 4.743_864_6 / 3.0).abs() < 1e-6);
}

fn panda() -> Robot {
    Robot::shipped("panda", &robot::Options::default()).unwrap()
}

/// A bag of `ticks` ticks of the joints `names` at 1 kHz, at rest, with `truth`.
fn bag(dir: &Path, file: &str, names: &[String], ticks: usize, g: Option<&GroundTruth>) -> PathBuf {
    let n = names.len();
    let col = |v: f64| vec![vec![v; ticks]; n];
    let trace = RobotTrace {
        t: (0..ticks).map(|k| k as f64 / 1000.0).collect(),
        q: col(0.1),
        qd: col(0.0),
        tau: col(0.0),
        effort: col(0.0),
        ..Default::default()
    };
    let p = dir.join(file);
    report::robot_bag::write_robot_bag_with(&p, names, &trace, g).unwrap();
    p
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ftc-recordings-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(path: &Path, robot: &Robot, model: &RobotObserverModel) -> Result<FileRow, String> {
    let cfg = RecordingsConfig::default();
    let f = read(path, &cfg)?;
    let job = Job {
        path,
        robot,
        model,
        model_name: "m",
    };
    diagnose(&job, f, &cfg)
}

#[test]
fn bad_input_gets_one_line_each_and_a_torn_bag_is_scored_up_to_its_last_chunk() {
    let d = tmp("bad");
    let e = list_recordings(&d).unwrap_err();
    assert!(e.contains("no .mcap file in it or below it"), "{e}");
    let e = list_recordings(&d.join("nowhere")).unwrap_err();
    assert!(e.contains("not a directory"), "{e}");

    let robot = panda();
    let model = RobotObserverModel::uncalibrated(&robot, 1000.0);
    let names: Vec<String> = robot.joints().iter().map(|j| j.name.clone()).collect();
    let g = truth(vec![fault_at(1.0, 4)]);
    // A good one, below a subdirectory as a rosbag2 directory holds it.
    std::fs::create_dir_all(d.join("rosbag2")).unwrap();
    let good = bag(&d.join("rosbag2"), "a.mcap", &names, 30_000, Some(&g));
    let r = run(&good, &robot, &model).unwrap();
    assert!(r.complete && r.ground_truth);
    assert_eq!((r.ticks, r.duration_s, r.rate_hz), (30_000, 30.0, 1000.0));
    assert_eq!(r.truth, g.events);
    let c = r.score.case.as_ref().unwrap();
    assert_eq!((c.joint, c.onset_s, c.detected_s), (4, 1.0, None));

    std::fs::write(d.join("notes.mcap"), "not a bag").unwrap();
    let e = run(&d.join("notes.mcap"), &robot, &model).unwrap_err();
    assert!(
        e.ends_with("notes.mcap is not an MCAP file (no MCAP magic at its start)"),
        "{e}"
    );

    // Other topics only: names what it has.
    let other = bag(&d, "other.mcap", &names, 10, None);
    let cfg = RecordingsConfig {
        joint_states: "/arm/joint_states".into(),
        ..Default::default()
    };
    let e = read(&other, &cfg).err().unwrap();
    assert!(
        e.contains(
            "no /arm/joint_states (sensor_msgs/msg/JointState) messages; it has: \
                    /effort_command (std_msgs/msg/Float64MultiArray), /joint_states \
                    (sensor_msgs/msg/JointState)"
        ),
        "{e}"
    );

    // Another robot's joints.
    let ur5: Vec<String> = Robot::shipped("ur5", &robot::Options::default())
        .unwrap()
        .joints()
        .iter()
        .map(|j| j.name.clone())
        .collect();
    let arm = bag(&d, "ur5.mcap", &ur5, 100, None);
    let e = run(&arm, &robot, &model).unwrap_err();
    assert!(
        e.contains("has no joint named 'panda_joint1' (it has: shoulder_pan_joint"),
        "{e}"
    );

    // A model of another rate.
    let m500 = RobotObserverModel::uncalibrated(&robot, 500.0);
    let e = run(&good, &robot, &m500).unwrap_err();
    assert!(e.contains("1000 Hz"), "{e}");

    // Torn: the last chunks cut off, as a killed writer leaves it.
    let whole = std::fs::read(&good).unwrap();
    let torn = d.join("torn.mcap");
    std::fs::write(&torn, &whole[..whole.len() / 2]).unwrap();
    let t = run(&torn, &robot, &model).unwrap();
    assert!(!t.complete);
    assert!(t.ticks > 1000 && t.ticks < 30_000, "{} ticks", t.ticks);
    assert!(
        t.notes[0].starts_with("torn: scored up to its last complete chunk"),
        "{:?}",
        t.notes
    );
    // Cut before its first chunk ends: nothing to score, said so.
    std::fs::write(&torn, &whole[..200]).unwrap();
    let e = run(&torn, &robot, &model).unwrap_err();
    assert!(e.contains("in its complete chunks (torn)"), "{e}");

    let files = list_recordings(&d).unwrap();
    let shown: Vec<String> = files
        .iter()
        .map(|p| p.strip_prefix(&d).unwrap().display().to_string())
        .collect();
    assert_eq!(
        shown,
        [
            "notes.mcap",
            "other.mcap",
            "rosbag2/a.mcap",
            "torn.mcap",
            "ur5.mcap"
        ]
    );
}
