//! Nuisances through the multiprocess stack (`supervisor robot run`): the plant process takes
//! the encoder outliers, contacts and friction drift the supervisor is given, and the fdi
//! process the contact hypothesis and the friction adaptation through its model file, so a
//! lockstep run diagnoses as the in-process loop with the same events and model does.
//!
//! The lockstep runs are `#[ignore]`d in phase 1 and run alone in phase 2 of scripts/test; the
//! refusals start no process and run in phase 1.

use node::robot_args::ModelArgs;
use sim::robot_loop::run_robot;
use stack_tests::*;
use supervisor::robot_setup::{LoopArgs, NuisanceArgs};

/// The shipped Panda with 0.5 N·m Coulomb and 0.1 N·m·s/rad viscous friction on every joint,
/// written where the run can read it (the shipped file's friction would make drift invisible).
fn friction_urdf(out: &std::path::Path) -> std::path::PathBuf {
    let text = include_str!("../../robots/panda.urdf").replace(
        r#"damping="0.003" friction="0.0""#,
        r#"damping="0.1" friction="0.5""#,
    );
    let p = out.join("panda-friction.urdf");
    std::fs::write(&p, text).unwrap();
    p
}

fn loop_args(urdf: &std::path::Path, duration: f64) -> LoopArgs {
    LoopArgs {
        model: ModelArgs {
            urdf: Some(urdf.to_path_buf()),
            robot: None,
            tip: Some("panda_hand_tcp".into()),
            gravity: None,
        },
        rate: 1000.0,
        duration,
        home: None,
        traj: None,
        faults: vec![],
        gains: "damped".into(),
        uncertainty: 0.05,
        seed: 1,
        payload: None,
    }
}

fn ms(t: &[f64]) -> Vec<u64> {
    t.iter().map(|t| (t * 1000.0).round() as u64).collect()
}

/// `robot run --clock lockstep` on the friction Panda with `extra`; returns the report's alarms
/// and isolated joints, and those of the in-process loop with the run's own model and events.
fn lockstep(test: &str, extra: &[&str], nz: NuisanceArgs) -> [(Vec<f64>, Vec<u64>); 2] {
    let out = out_dir(test);
    let ns = namespace(test);
    let urdf = friction_urdf(&out);
    let mut args = vec!["robot", "run", "--urdf", urdf.to_str().unwrap()];
    args.extend(["--tip", "panda_hand_tcp", "--clock", "lockstep"]);
    args.extend(["--duration", "12", "--fdi", "observer", "--no-plots"]);
    args.extend(["--namespace", &ns, "--out", out.to_str().unwrap()]);
    args.extend(extra);
    let o = supervisor(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(nodes_of(&ns).is_empty(), "iceoryx2 nodes left behind");
    let d = &report(&out)["diagnosis"];
    let got = (
        d["alarms_s"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect(),
        d["isolations"]
            .as_array()
            .unwrap()
            .iter()
            .map(|i| i["joint"].as_u64().unwrap())
            .collect(),
    );
    let (model, _) = fdi::robot_model_file::load(&out.join("fdi-model.json")).unwrap();
    let (robot, mut cfg) = loop_args(&urdf, 12.0).setup().unwrap();
    cfg.plant.nuisance = nz.nuisances(&robot).unwrap();
    cfg.fdi = Some(model);
    let run = run_robot(robot.clone(), robot, &cfg).unwrap();
    let want = run.diagnosis.unwrap();
    let want = (
        want.alarms_s,
        want.isolations.iter().map(|i| i.1 as u64 + 1).collect(),
    );
    [got, want]
}

/// −30 % friction drift over 12 s on the CLI's default motion: without the adaptation the
/// processes alarm at 5.592 s and isolate the healthy joint 1, with `--friction-adapt on` they
/// raise no alarm; both exactly as the in-process loop with the run's model and drift.
#[test]
#[ignore = "multiprocess: phase 2 of scripts/test"]
fn friction_drift_reaches_the_plant_process_and_the_adaptation_the_fdi_process() {
    let drift = NuisanceArgs {
        friction_drift: Some("-0.3@12".into()),
        ..Default::default()
    };
    let [got, want] = lockstep(
        "robot-drift",
        &["--friction-drift", "-0.3@12"],
        drift.clone(),
    );
    assert_eq!(got, want);
    assert_eq!((ms(&got.0), got.1), (vec![5592], vec![1]));
    let [got, want] = lockstep(
        "robot-drift-adapt",
        &["--friction-drift", "-0.3@12", "--friction-adapt", "on"],
        drift,
    );
    assert_eq!(got, want);
    assert_eq!(got, (vec![], vec![]));
}

/// An encoder outlier (5 mrad on joint 2 at 3 s) and a contact (25 N for 0.3 s at 6 s) reach
/// the plant process: the run's diagnosis (contact hypothesis on, 50 N) is the in-process
/// loop's with the same events.
#[test]
#[ignore = "multiprocess: phase 2 of scripts/test"]
fn encoder_outliers_and_contacts_reach_the_plant_process() {
    let nz = NuisanceArgs {
        encoder_spikes: vec!["2:5@3".into()],
        contacts: vec!["0,15,-20@6:0.3".into()],
        contact_max: 50.0,
        ..Default::default()
    };
    let [got, want] = lockstep(
        "robot-spike-contact",
        &[
            "--encoder-spike",
            "2:5@3",
            "--contact",
            "0,15,-20@6:0.3",
            "--contact-max",
            "50",
        ],
        nz,
    );
    eprintln!("spike and contact: {got:?}");
    assert_eq!(got, want);
    // The contact's alarm at 6.001 s, no isolation: the v3 sample has no field for a contact,
    // so the process's shows as an alarm raised for the window and dropped, nothing isolated.
    assert_eq!((ms(&got.0), got.1), (vec![6001], vec![]));
}

/// Bad nuisance options are one line naming the option, before any process starts.
#[test]
fn a_robot_run_refuses_bad_nuisances_before_spawning() {
    for (args, want) in [
        (
            vec!["--encoder-spike", "9:1@2"],
            "--encoder-spike: encoder spike on joint 9: the robot 'panda' has joints 1..=7",
        ),
        (
            vec!["--contact", "0,0@5:0.3"],
            "--contact: contact '0,0@5:0.3' is not FX,FY,FZ@T:DUR_S",
        ),
        (
            vec!["--friction-drift", "-1.5@12"],
            "--friction-drift: friction drift: change -1.5 is not finite and above −1",
        ),
        (
            vec!["--friction-adapt", "on"],
            "--contact-max and --friction-adapt belong to a diagnosis: add --fdi observer",
        ),
        (
            vec!["--fdi", "observer", "--friction-adapt", "2,1.5,0.1"],
            "max_change = 1.5 must be below 1",
        ),
        (
            vec!["--fdi", "observer", "--contact-max", "-5"],
            "--contact-max: contact_max_n = -5 is not a force ≥ 0",
        ),
        (
            vec!["--fdi-command", "true", "--contact-max", "50"],
            "set the shipped diagnosis; --fdi-command runs your own",
        ),
    ] {
        robot_run_refuses("robot-nuisance-refusals", &args, want);
    }
}
