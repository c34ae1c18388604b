//! `supervisor robot`: a round trip id → fd through CSV files returns the accelerations it
//! started from, `mass` agrees with `id`, and bad input is one error line naming the file and
//! the line, with a non-zero exit.

use std::path::PathBuf;
use std::process::{Command, Output};

fn supervisor(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_supervisor"))
        .args(args)
        .output()
        .unwrap()
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("robot-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn read(p: &std::path::Path) -> (String, Vec<Vec<f64>>) {
    let t = std::fs::read_to_string(p).unwrap();
    let mut l = t.lines();
    let h = l.next().unwrap().to_string();
    let rows = l
        .map(|r| r.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    (h, rows)
}

/// Each case (extra arguments after `base`, a part of the message) is one error line.
fn refusals(base: &[&str], cases: &[(Vec<&str>, &str)]) {
    for (args, want) in cases {
        let mut a = base.to_vec();
        a.extend(args);
        let e = error_line(&supervisor(&a));
        assert!(e.contains(want), "{a:?}: {e}");
    }
}

fn error_line(o: &Output) -> String {
    assert!(!o.status.success(), "exit 0 for bad input");
    let e = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(e.lines().count(), 1, "one error line: {e}");
    e
}

#[test]
fn id_then_fd_returns_the_accelerations() {
    let d = dir("roundtrip");
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/../robots/panda.urdf");
    let mut text = String::new();
    let cols = ["q", "qd", "qdd"];
    let header: Vec<String> = cols
        .iter()
        .flat_map(|p| (1..=7).map(move |i| format!("{p}{i}")))
        .collect();
    text += &(header.join(",") + "\n");
    for k in 0..50 {
        let row: Vec<String> = (0..21)
            .map(|i| {
                let x = ((k * 21 + i) as f64 * 0.618).sin();
                // q4 of the Panda lives in [-3.07, -0.07]: keep the states inside the limits.
                if i == 3 {
                    format!("{}", -1.5 + 0.5 * x)
                } else {
                    format!("{x}")
                }
            })
            .collect();
        text += &(row.join(",") + "\n");
    }
    let states = d.join("states.csv");
    std::fs::write(&states, &text).unwrap();
    let tau = d.join("tau.csv");
    let o = supervisor(&[
        "robot",
        "id",
        "--urdf",
        urdf,
        "--tip",
        "panda_hand_tcp",
        "--csv",
        states.to_str().unwrap(),
        "--out",
        tau.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (h, taus) = read(&tau);
    assert_eq!(h, "tau1,tau2,tau3,tau4,tau5,tau6,tau7");
    assert_eq!(taus.len(), 50);
    // 17 significant digits: every value round-trips.
    let first = std::fs::read_to_string(&tau)
        .unwrap()
        .lines()
        .nth(1)
        .unwrap()
        .to_string();
    assert!(
        first
            .split(',')
            .all(|c| c.split('e').next().unwrap().trim_start_matches('-').len() == 18),
        "{first}"
    );
    // fd's input: q, qd from the states, tau from id.
    let (_, xs) = read(&states);
    let mut fd_in = String::new();
    let names: Vec<String> = ["q", "qd", "tau"]
        .iter()
        .flat_map(|p| (1..=7).map(move |i| format!("{p}{i}")))
        .collect();
    fd_in += &(names.join(",") + "\n");
    for (x, t) in xs.iter().zip(&taus) {
        let row: Vec<String> = x[..14]
            .iter()
            .chain(t)
            .map(|v| format!("{v:.16e}"))
            .collect();
        fd_in += &(row.join(",") + "\n");
    }
    let fd_csv = d.join("fd-in.csv");
    std::fs::write(&fd_csv, fd_in).unwrap();
    let qdd = d.join("qdd.csv");
    let o = supervisor(&[
        "robot",
        "fd",
        "--robot",
        "panda",
        "--csv",
        fd_csv.to_str().unwrap(),
        "--out",
        qdd.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (h, qdds) = read(&qdd);
    assert_eq!(h, "qdd1,qdd2,qdd3,qdd4,qdd5,qdd6,qdd7");
    let mut worst = 0.0f64;
    for (x, a) in xs.iter().zip(&qdds) {
        for i in 0..7 {
            worst = worst.max((a[i] - x[14 + i]).abs());
        }
    }
    eprintln!("fd(id(qdd)) − qdd: max {worst:.2e} rad/s²");
    // Measured 8.5e-14 rad/s² through the 17-digit text; the bound is 100× that.
    assert!(worst < 1e-11, "fd(id(qdd)) differs from qdd by {worst:e}");
    // mass: symmetric with a positive diagonal, M's names row-major.
    let qs = d.join("q.csv");
    let qtext: String = std::iter::once(
        (1..=7)
            .map(|i| format!("q{i}"))
            .collect::<Vec<_>>()
            .join(","),
    )
    .chain(xs.iter().map(|x| {
        x[..7]
            .iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(",")
    }))
    .collect::<Vec<_>>()
    .join("\n");
    std::fs::write(&qs, qtext).unwrap();
    let m = d.join("m.csv");
    let o = supervisor(&[
        "robot",
        "mass",
        "--robot",
        "panda",
        "--csv",
        qs.to_str().unwrap(),
        "--out",
        m.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (h, ms) = read(&m);
    assert!(h.starts_with("m11,m12,") && h.ends_with(",m77"), "{h}");
    for row in &ms {
        assert_eq!(row.len(), 49);
        for i in 0..7 {
            assert!(row[i * 7 + i] > 0.0);
            for j in 0..7 {
                assert_eq!(row[i * 7 + j], row[j * 7 + i]);
            }
        }
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_input_is_one_error_line_naming_file_and_line() {
    let d = dir("bad");
    let p = |n: &str| d.join(n).to_str().unwrap().to_string();
    let out = p("out.csv");
    // A missing URDF.
    let e = error_line(&supervisor(&[
        "robot",
        "info",
        "--urdf",
        "/no/such/arm.urdf",
    ]));
    assert!(e.contains("cannot read /no/such/arm.urdf"), "{e}");
    // A tip that does not exist.
    let e = error_line(&supervisor(&[
        "robot", "info", "--robot", "ur5", "--tip", "hand",
    ]));
    assert!(e.contains("tip link 'hand' does not exist"), "{e}");
    // A URDF with a loop.
    let looped = r#"<robot name="r">
      <link name="a"/><link name="b"/>
      <joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <joint name="j2" type="revolute"><parent link="b"/><child link="a"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
    </robot>"#;
    std::fs::write(p("loop.urdf"), looped).unwrap();
    let e = error_line(&supervisor(&["robot", "info", "--urdf", &p("loop.urdf")]));
    assert!(e.contains("loop.urdf") && e.contains("loop"), "{e}");
    // A CSV with the wrong column count on line 3.
    std::fs::write(p("short.csv"), "q1,q2\n0.1,0.2\n0.3\n").unwrap();
    let e = error_line(&supervisor(&[
        "robot",
        "mass",
        "--robot",
        "paper-2link",
        "--csv",
        &p("short.csv"),
        "--out",
        &out,
    ]));
    assert!(e.contains("short.csv:3: 1 values, want 2"), "{e}");
    // A non-finite value.
    std::fs::write(p("nan.csv"), "q1,q2\n0.1,NaN\n").unwrap();
    let e = error_line(&supervisor(&[
        "robot",
        "mass",
        "--robot",
        "paper-2link",
        "--csv",
        &p("nan.csv"),
        "--out",
        &out,
    ]));
    assert!(
        e.contains("nan.csv:2: column q2 is NaN: must be finite"),
        "{e}"
    );
    // A header that names other columns.
    std::fs::write(p("hdr.csv"), "q1,qd1\n0.1,0.2\n").unwrap();
    let e = error_line(&supervisor(&[
        "robot",
        "mass",
        "--robot",
        "paper-2link",
        "--csv",
        &p("hdr.csv"),
        "--out",
        &out,
    ]));
    assert!(e.contains("hdr.csv:1: column 2 is 'qd1', want 'q2'"), "{e}");
    assert!(
        !d.join("out.csv").exists(),
        "no output written for bad input"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// `supervisor robot sim`: the Panda at 1 kHz in the in-process loop prints one row per joint,
/// and each bad value is one error line naming it.
#[test]
fn sim_runs_the_panda_and_refuses_bad_values_by_name() {
    let o = supervisor(&["robot", "sim", "--robot", "panda", "--duration", "2"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        out.contains("panda (7 joints), 1000 Hz, 2000 ticks"),
        "{out}"
    );
    for j in 1..=7 {
        assert!(out.contains(&format!("panda_joint{j} ")), "{out}");
    }
    refusals(
        &["robot", "sim", "--robot", "panda", "--duration", "1"],
        &[
            (
                vec!["--fault", "9:0.5@1"],
                "fault on joint 9: the robot 'panda' has joints 1..=7",
            ),
            (vec!["--rate", "2000"], "rate 2000 Hz is outside 50–1000 Hz"),
            (
                vec!["--home", "0,0"],
                "--home has 2 values for the 7-joint robot 'panda'",
            ),
            (
                vec!["--traj", "sin:0.1:1"],
                "--traj: 1 trajectory entries for 7 joints",
            ),
            (
                vec!["--fault", "4:half@1"],
                "--fault '4:half@1' is not JOINT:ALPHA@T",
            ),
            (
                vec!["--traj", "hold,hold,hold,sin:2.5:1,hold,hold,hold"],
                "joint 4 ('panda_joint4'): the reference reaches",
            ),
        ],
    );
}

/// `supervisor robot sim --fdi observer --comp`: the documented Panda run (docs/ROBOTS.md)
/// fits its bands, isolates joint 4 with its α̂ and compensates it alone; the two-joint methods
/// and a comp without a diagnosis are refused by name.
#[test]
fn sim_diagnoses_and_compensates_the_panda_and_refuses_two_joint_methods() {
    let base = [
        "robot",
        "sim",
        "--robot",
        "panda",
        "--fault",
        "4:0.5@5",
        "--duration",
        "12",
    ];
    let mut a = base.to_vec();
    a.extend(["--fdi", "observer", "--comp"]);
    let o = supervisor(&a);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for want in [
        "bands fitted on 5 healthy runs (seeds 2–6, 55000 samples)",
        "  alarm at 5.009 s\n",
        "  joint 4 (panda_joint4) isolated at 5.109 s, α̂ 0.507 (fit R² 1.000)\n",
        "comp peak per joint: 1.000 1.000 1.000 2.013 1.000 1.000 1.000",
        "      4  panda_joint4                    3.620e-4            1.072e-1",
    ] {
        assert!(out.contains(want), "missing {want:?} in\n{out}");
    }
    refusals(
        &base,
        &[
            (vec!["--fdi", "cusum"], "--fdi cusum: a two-joint method"),
            (vec!["--fdi", "manfis"], "--fdi manfis: a two-joint method"),
            (vec!["--fdi", "magic"], "--fdi 'magic': unknown"),
            (
                vec!["--comp"],
                "--comp acts on a diagnosis: add --fdi observer",
            ),
            (
                vec!["--fdi", "observer", "--calibration-runs", "0"],
                "--calibration-runs must be at least 1",
            ),
        ],
    );
}

/// A fitted model saved with `--save-model` diagnoses the same run again from the file, names
/// its robot, URDF and rate, and is refused on another robot, rate or URDF with both sides named.
#[test]
fn a_saved_diagnosis_model_is_reused_and_refused_on_another_robot_rate_or_urdf() {
    let d = dir("model");
    let model = d.join("panda.json");
    let m = model.to_str().unwrap();
    let run = |extra: &[&str]| {
        let mut a = vec![
            "robot",
            "sim",
            "--robot",
            "panda",
            "--fault",
            "4:0.5@5",
            "--duration",
            "8",
            "--fdi",
            "observer",
        ];
        a.extend(extra);
        supervisor(&a)
    };
    let o = run(&["--save-model", m]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&model).unwrap();
    for want in [
        "\"format\": \"ftc.robot-observer.v1\"",
        "\"robot\": \"panda\"",
        "\"rate_hz\": 1000.0",
        "\"urdf_crc32\"",
    ] {
        assert!(text.contains(want), "missing {want} in {text}");
    }
    let iso = |o: &Output| {
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter(|l| l.contains("isolated at") || l.contains("alarm at"))
            .map(String::from)
            .collect::<Vec<_>>()
    };
    let fitted = iso(&o);
    assert_eq!(fitted.len(), 2, "{fitted:?}");
    let again = run(&["--fdi-model", m]);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert_eq!(
        iso(&again),
        fitted,
        "the same bands diagnose the same run the same way"
    );
    assert!(String::from_utf8_lossy(&again.stdout).contains(&format!("from {m} (bands fitted")));

    let e = error_line(&supervisor(&[
        "robot",
        "sim",
        "--robot",
        "ur5",
        "--duration",
        "2",
        "--fdi",
        "observer",
        "--fdi-model",
        m,
    ]));
    assert!(
        e.contains("fitted on the robot 'panda'") && e.contains("'ur5"),
        "{e}"
    );
    let e = error_line(&run(&["--fdi-model", m, "--rate", "500"]));
    assert!(e.contains("1000 Hz") && e.contains("500 Hz"), "{e}");
    // The Panda's URDF with one damping value edited: same name, another URDF.
    let urdf = robot::shipped::find("panda").unwrap().urdf;
    let edited = d.join("panda-edited.urdf");
    std::fs::write(
        &edited,
        urdf.replacen("damping=\"0.003\"", "damping=\"0.004\"", 1),
    )
    .unwrap();
    let e = error_line(&supervisor(&[
        "robot",
        "sim",
        "--urdf",
        edited.to_str().unwrap(),
        "--tip",
        "panda_hand_tcp",
        "--duration",
        "2",
        "--fdi",
        "observer",
        "--fdi-model",
        m,
    ]));
    assert!(e.contains("CRC-32") && e.contains("refit"), "{e}");
    std::fs::write(&model, "{\"format\": \"something else\"}").unwrap();
    let e = error_line(&run(&["--fdi-model", m]));
    assert!(e.contains("format 'something else'"), "{e}");
    let e = error_line(&run(&["--fdi-model", m, "--save-model", m]));
    assert!(e.contains("--save-model writes fitted bands"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

/// `--payload KG@T --payload-max KG`: the Panda picks up 0.6 kg at 5 s with every joint
/// healthy; the diagnosis says so and isolates nothing. Bad values are refused by name.
#[test]
fn sim_recognizes_a_payload_and_refuses_bad_payload_values() {
    let base = ["robot", "sim", "--robot", "panda", "--duration", "8"];
    let mut a = base.to_vec();
    a.extend([
        "--payload",
        "0.6@5",
        "--fdi",
        "observer",
        "--payload-max",
        "3",
    ]);
    let o = supervisor(&a);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        out.contains(
            "  alarm at 5.011 s\n  payload change recognized at 5.111 s: the arm now carries \
             0.585 kg (no joint isolated)"
        ),
        "{out}"
    );
    assert!(!out.contains("isolated at"), "{out}");
    // Without the hypothesis the payload isolates healthy joint 5, and comp boosts it far
    // beyond its final α̂ (docs/ROBOTS.md, "seen and left alone").
    let mut a = base.to_vec();
    a.extend(["--payload", "0.6@5", "--fdi", "observer", "--comp"]);
    let out = String::from_utf8_lossy(&supervisor(&a).stdout).to_string();
    assert!(
        out.contains("joint 5 (panda_joint5) isolated at 5.111 s, α̂ 0.148 (fit R² 0.447)"),
        "{out}"
    );
    assert!(
        out.contains("comp peak per joint: 1.000 1.000 1.000 1.000 5.302 1.000 1.000"),
        "{out}"
    );
    // The guard holds the badly fitting isolation back part of the time: a lower peak.
    a.push("--guard");
    let out = String::from_utf8_lossy(&supervisor(&a).stdout).to_string();
    assert!(
        out.contains(
            "guard: isolations held back 2634 ticks (fit R² < 0.9), commands bounded 0 ticks"
        ),
        "{out}"
    );
    assert!(
        out.contains("comp peak per joint: 1.000 1.000 1.000 1.000 3.026 1.000 1.000"),
        "{out}"
    );
    refusals(
        &base,
        &[
            (vec!["--payload", "heavy"], "--payload 'heavy' is not KG@T"),
            (vec!["--payload", "-1@2"], "payload: "),
            (
                vec!["--payload-max", "3"],
                "belong to a diagnosis: add --fdi observer",
            ),
            (
                vec!["--fdi", "observer", "--payload-max", "-1"],
                "payload_max_kg = -1 is not a mass",
            ),
            (
                vec!["--fdi", "observer", "--guard"],
                "--guard guards the compensation: add --comp",
            ),
        ],
    );
}

/// `--plot FILE.png` writes the run's figure (a PNG of the stated size), and says where.
#[test]
fn sim_plots_the_run() {
    let d = dir("plot");
    let png = d.join("panda.png");
    let o = supervisor(&[
        "robot",
        "sim",
        "--robot",
        "panda",
        "--fault",
        "4:0.5@2",
        "--duration",
        "4",
        "--fdi",
        "observer",
        "--comp",
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("plot: {}", png.display())));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // IHDR: width and height, big endian.
    let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    assert_eq!((w, h), (1600, 1100));
    let _ = std::fs::remove_dir_all(&d);
}

/// `--instance SEED --mass-spread S`: the run drives a drawn instance of the arm, its bands
/// fitted on train instances; an instance without a population, one of the train instances,
/// and a spread outside [0, 1) are refused by name.
#[test]
fn sim_drives_a_drawn_instance_with_bands_from_a_population() {
    let base = ["robot", "sim", "--robot", "panda", "--duration", "12"];
    let mut a = base.to_vec();
    a.extend([
        "--instance",
        "204",
        "--mass-spread",
        "0.1",
        "--fdi",
        "observer",
        "--calibration-runs",
        "20",
    ]);
    let o = supervisor(&a);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("instance 204: body scales "), "{out}");
    assert!(
        out.contains(
            "bands fitted on 20 healthy runs of train instances 100–119 (body masses ±10 %"
        ),
        "{out}"
    );
    assert!(out.contains("  no alarm\n"), "{out}");
    refusals(
        &base,
        &[
            (vec!["--instance", "3"], "--instance 3 needs a population"),
            (
                vec![
                    "--instance",
                    "102",
                    "--mass-spread",
                    "0.1",
                    "--fdi",
                    "observer",
                ],
                "--instance 102 is one the bands are fitted on (train instances 100–104)",
            ),
            (
                vec!["--mass-spread", "1.5"],
                "--mass-spread 1.5 is outside [0, 1)",
            ),
        ],
    );
}
