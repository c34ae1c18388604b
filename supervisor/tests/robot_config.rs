//! `supervisor run --config FILE` with a `[robot]` section: the n-joint stack, equal to the
//! same run from the command line (lockstep is deterministic: the recordings are compared byte
//! for byte), and every bad value in the file one error line naming the file and the key.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn supervisor(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_supervisor"))
        .args(args)
        .output()
        .unwrap()
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("robot-config-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

fn report(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap()
}

const PANDA_LOCKSTEP: &str = r#"
[robot]
name = "panda"
home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
traj = ["sin:0.2:0.5", "hold", "sin:0.1:0.7", "sin:0.3:0.8", "hold", "hold", "hold"]
gains = "damped"

[run]
rate_hz = 1000
duration = 3.0
clock = "lockstep"
seed = 2
ftc = "comp"

[scenario]
faults = [{ time = 1.5, joint = 4, alpha = 0.5 }]
"#;

/// The file and the equivalent command line give the same run: the same recording byte for
/// byte, the same per-joint figures and diagnosis.
#[test]
fn a_robot_config_runs_as_the_equivalent_command_line() {
    let d = dir("equal");
    let cfg = d.join("panda-lockstep.toml");
    std::fs::write(&cfg, PANDA_LOCKSTEP).unwrap();
    let ns = format!("rcfg{}a", std::process::id());
    let (out1, out2) = (d.join("from-config"), d.join("from-cli"));
    let o = supervisor(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--namespace",
        &ns,
        "--out",
        out1.to_str().unwrap(),
        "--no-plots",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = supervisor(&[
        "run",
        "--robot",
        "panda",
        "--namespace",
        &ns,
        "--out",
        out2.to_str().unwrap(),
        "--no-plots",
        "--quiet",
        "--rate",
        "1000",
        "--duration",
        "3",
        "--clock",
        "lockstep",
        "--seed",
        "2",
        "--ftc",
        "comp",
        "--fault",
        "4:0.5@1.5",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // `supervisor run` takes no --home/--traj: the file's are compared with `robot run`'s,
    // which is `supervisor run --robot` with --fdi observer --comp.
    let o3 = supervisor(&[
        "robot",
        "run",
        "--robot",
        "panda",
        "--namespace",
        &ns,
        "--out",
        d.join("robot-run").to_str().unwrap(),
        "--no-plots",
        "--rate",
        "1000",
        "--duration",
        "3",
        "--clock",
        "lockstep",
        "--seed",
        "2",
        "--fault",
        "4:0.5@1.5",
        "--home=0.0,-0.785,0.0,-2.356,0.0,1.571,0.785",
        "--traj=sin:0.2:0.5,hold,sin:0.1:0.7,sin:0.3:0.8,hold,hold,hold",
        "--gains",
        "damped",
        "--fdi",
        "observer",
        "--comp",
    ]);
    assert!(o3.status.success(), "{}", stderr(&o3));
    let out3 = d.join("robot-run");
    let csv = |p: &Path| std::fs::read(p.join("recording.csv")).unwrap();
    assert_eq!(csv(&out1), csv(&out3), "the file's run is robot run's");
    let (r1, r3) = (report(&out1), report(&out3));
    for k in [
        "robot",
        "rate_hz",
        "clock",
        "ticks",
        "ticks_seen",
        "per_joint",
        "split_s",
    ] {
        assert_eq!(r1[k], r3[k], "{k}");
    }
    assert_eq!(r1["diagnosis"]["isolations"], r3["diagnosis"]["isolations"]);
    assert_eq!(r1["diagnosis"]["alarms_s"], r3["diagnosis"]["alarms_s"]);
    assert_eq!(r1["diagnosis"]["isolations"][0]["joint"], 4);
    assert_eq!(r1["ticks_seen"], 3000);

    // The same file without its home and traj is `supervisor run --robot panda`, and an option
    // beside the file wins over it (here the seed).
    let plain = PANDA_LOCKSTEP
        .lines()
        .filter(|l| !l.starts_with("home") && !l.starts_with("traj"))
        .collect::<Vec<_>>()
        .join("\n")
        .replace("seed = 2", "seed = 7");
    let cfg2 = d.join("panda-plain.toml");
    std::fs::write(&cfg2, plain).unwrap();
    let out4 = d.join("plain-config");
    let o = supervisor(&[
        "run",
        "--config",
        cfg2.to_str().unwrap(),
        "--seed",
        "2",
        "--namespace",
        &ns,
        "--out",
        out4.to_str().unwrap(),
        "--no-plots",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        csv(&out4),
        csv(&out2),
        "the file's run is supervisor run --robot's"
    );
    let (r4, r2) = (report(&out4), report(&out2));
    assert_eq!(r4["per_joint"], r2["per_joint"]);
    assert_eq!(r4["diagnosis"]["isolations"], r2["diagnosis"]["isolations"]);
    let _ = std::fs::remove_dir_all(&d);
}

/// Each bad file is refused before any process starts, in one line naming the file and the
/// key, with a non-zero exit.
#[test]
fn a_bad_robot_config_is_one_error_line_naming_the_key() {
    let d = dir("bad");
    let base = "[robot]\nname = \"panda\"\n";
    let cases: Vec<(String, &str)> = vec![
        (format!("{base}colour = \"red\"\n"), "robot: unknown field `colour`"),
        (format!("{base}[run]\nspeed = 2\n"), "run: unknown field `speed`"),
        ("[robot]\n".into(), "[robot] needs name = \"panda\""),
        (
            format!("{base}urdf = \"robots/panda.urdf\"\n"),
            "robot.name and robot.urdf are both set",
        ),
        ("[robot]\nname = \"kuka\"\n".into(), "robot.name: unknown robot 'kuka'"),
        (
            format!("{base}home = [0.0, 0.0]\n"),
            "robot.home: 2 values for the 7-joint robot 'panda'",
        ),
        (
            format!("{base}traj = [\"hold\"]\n"),
            "robot.traj: 1 entries for the 7-joint robot 'panda'",
        ),
        (
            format!("{base}traj = [\"hold\", \"hold\", \"hold\", \"sin:2.5:1\", \"hold\", \"hold\", \"hold\"]\n"),
            "robot.traj: joint 4 ('panda_joint4'): the reference reaches",
        ),
        (
            format!("{base}[run]\nrate_hz = 2000\n"),
            "run.rate_hz: rate 2000 Hz is outside 50–1000 Hz",
        ),
        (
            format!("{base}[run]\nrate_hz = 20\n"),
            "run.rate_hz: rate 20 Hz is outside 50–1000 Hz",
        ),
        (
            format!("{base}[run]\nduration = -1.0\n"),
            "run.duration: -1 s is not a positive time",
        ),
        (
            format!("{base}[run]\nftc = \"gs\"\n"),
            "run.ftc = \"gs\": gain scheduling is the paper arm's two-joint rule",
        ),
        (
            format!("{base}[run]\nftc = \"none\"\n[run.guard]\n"),
            "run.guard guards the compensation",
        ),
        (
            format!("{base}[run.guard]\nmin_fit = 0.5\n"),
            "run.guard.min_fit: the n-joint guard takes no settings yet",
        ),
        (
            format!("{base}[run]\nwake = \"socket\"\n"),
            "run.wake is a setting of the paper's two-joint stack",
        ),
        (
            format!("{base}[plant]\nprofile = \"realistic\"\n"),
            "plant.profile is a setting of the paper's two-joint stack",
        ),
        (
            format!("{base}[plant]\nq0 = [0.1, 0.0]\n"),
            "plant.q0 is a setting of the paper's two-joint stack",
        ),
        (
            format!("{base}[plant]\nuncertainty = 0.7\n"),
            "plant.uncertainty: uncertainty bound 0.7 is outside [0, 0.5)",
        ),
        (
            format!("{base}[scenario]\ntrajectory = \"cos:0.8:0.5:0,sin:0.8:0.5:0\"\n"),
            "scenario.trajectory is a setting of the paper's two-joint stack",
        ),
        (
            format!("{base}[scenario]\nswaps = [{{ time = 1.0, to = \"observer\" }}]\n"),
            "scenario.swaps is a setting of the paper's two-joint stack",
        ),
        (
            format!("{base}[controller]\nkp = [1.0, 2.0]\n"),
            "controller is a setting of the paper's two-joint stack",
        ),
        (
            format!("{base}[fdi]\nactive = \"cusum\"\n"),
            "fdi is a setting of the paper's two-joint stack",
        ),
        (
            format!("{base}[scenario]\nfaults = [{{ time = 1.0, joint = 9, alpha = 0.5 }}]\n"),
            "scenario.faults: fault on joint 9: the robot 'panda' has joints 1..=7",
        ),
        (
            format!("{base}[scenario]\nfaults = [{{ time = 1.0, joint = 4, alpha = 1.5 }}]\n"),
            "scenario.faults: fault on joint 4: alpha 1.5 is outside [0, 1]",
        ),
        (
            format!("{base}[scenario]\nfaults = [{{ time = 1.0, joint = 0, alpha = 0.5 }}]\n"),
            "scenario.faults[0].joint = 0: joints count from 1",
        ),
        (
            format!("{base}[scenario]\nfaults = [{{ time = 1.0, joint = 4, alpha = 0.5, family = \"incipient\", ramp_s = 2.0 }}]\n"),
            "scenario.faults[0].family is a setting of the paper's two-joint stack",
        ),
        (
            format!("{base}[scenario]\nfaults = [{{ tick = 1000, joint = 4, alpha = 0.5 }}]\n"),
            "unknown field `tick`",
        ),
        (
            format!("{base}payload = \"heavy\"\n"),
            "robot.payload: payload 'heavy' is not KG@T",
        ),
        (
            format!("{base}payload = {{ kg = 0.6 }}\n"),
            "robot.payload: missing field `time`",
        ),
        (
            format!("{base}gains = \"stiff\"\n"),
            "robot.gains: unknown variant `stiff`",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let cfg = d.join(format!("bad-{i}.toml"));
        std::fs::write(&cfg, text).unwrap();
        let out = d.join(format!("out-{i}"));
        let o = supervisor(&[
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--namespace",
            "rcfgbad",
        ]);
        let e = stderr(&o);
        assert!(!o.status.success(), "{text}: exit 0");
        assert_eq!(e.lines().count(), 1, "{text}: one error line: {e}");
        assert!(
            e.contains(want) && e.contains(&format!("bad-{i}.toml")),
            "{text}: want {want:?} and the file in {e}"
        );
        assert!(!out.join("logs").exists(), "{text}: a process was started");
    }
    // --robot beside a two-joint file refuses the file's two-joint keys by name too.
    let e = stderr(&supervisor(&[
        "run",
        "--robot",
        "panda",
        "--config",
        concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/configs/swaps-20.toml"),
    ]));
    assert!(e.contains("scenario.swaps is a setting"), "{e}");
    // A [robot] file is not a soak's.
    let cfg = d.join("soak.toml");
    std::fs::write(&cfg, "[robot]\nname = \"panda\"\n").unwrap();
    let e = stderr(&supervisor(&["soak", "--config", cfg.to_str().unwrap()]));
    assert!(e.contains("[robot] selects the n-joint"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

/// The shipped example, `supervisor run --config docs/configs/panda.toml --clock lockstep`: the
/// figures docs/ROBOTS.md ("From a config file") prints for it. Lockstep is deterministic; the
/// bounds are the printed digits.
#[test]
fn the_shipped_panda_config_gives_the_documented_run() {
    let d = dir("shipped");
    let cfg = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/configs/panda.toml");
    let ns = format!("rcfg{}s", std::process::id());
    let out = d.join("out");
    let o = supervisor(&[
        "run",
        "--config",
        cfg,
        "--clock",
        "lockstep",
        "--no-plots",
        "--namespace",
        &ns,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&out);
    assert_eq!(
        (r["ticks_seen"].as_u64(), r["deadline_misses"].as_u64()),
        (Some(12000), Some(0))
    );
    let d = &r["diagnosis"];
    assert_eq!(d["alarms_s"], serde_json::json!([5.009]), "{d}");
    let iso = &d["isolations"][0];
    assert_eq!(
        (iso["joint"].as_u64(), iso["t_s"].as_f64()),
        (Some(4), Some(5.109)),
        "{d}"
    );
    let near = |v: &serde_json::Value, want: f64, digits: f64| {
        let got = v.as_f64().unwrap();
        assert!(
            (got - want).abs() <= 0.5 * digits,
            "{got} against the printed {want}"
        );
    };
    near(&iso["alpha_hat"], 0.507, 1e-3);
    near(&d["comp_peak"][3], 2.013, 1e-3);
    for (j, want) in [(0, 1.215e-2), (3, 1.072e-1), (5, 2.652e-1), (6, 4.913e-2)] {
        near(&r["per_joint"][j]["rms_after_rad"], want, want * 1e-3);
    }
}
