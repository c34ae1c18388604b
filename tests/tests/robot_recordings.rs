//! `fdi eval --recordings DIR` over real recordings: lockstep Panda runs of the multiprocess
//! stack (`supervisor robot run`), each leaving its ROS 2 bag with its ground truth, scored in
//! process by fdi-lab with the same observer the runs' fdi process ran. Fails on the code
//! before it: `fdi eval` had no `--recordings` and the bags no ground truth.
//!
//! Multiprocess: `#[ignore]`d in phase 1, run alone in phase 2 of scripts/test.

use serde_json::Value;
use stack_tests::*;
use std::path::Path;

/// The runs: (directory, `--fault`s, extra options). Lockstep, so each is the same on any box.
const RUNS: [(&str, &[&str], &[&str]); 5] = [
    ("fault-j4", &["4:0.5@2"], &[]),
    ("fault-j2", &["2:0.3@2.5"], &[]),
    ("fault-j6-comp", &["6:0.4@3"], &["--comp"]),
    ("healthy-a", &[], &[]),
    ("healthy-b", &[], &["--seed", "7"]),
];
const DURATION: &str = "4";

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn fdi_eval(args: &[&str]) -> std::process::Output {
    std::process::Command::new(bin("fdi"))
        .arg("eval")
        .args(args)
        .output()
        .expect("spawn fdi")
}

/// Records the runs under `dir` with the model `model`; each leaves DIR/NAME/recording.mcap,
/// report.json and fdi-model.json.
fn record(dir: &Path, model: &str) {
    for (name, faults, extra) in RUNS {
        let out = dir.join(name);
        let ns = namespace(&format!("rec-{name}"));
        let mut a = vec!["robot", "run", "--robot", "panda", "--clock", "lockstep"];
        a.extend([
            "--duration",
            DURATION,
            "--fdi",
            "observer",
            "--fdi-model",
            model,
        ]);
        a.extend([
            "--no-plots",
            "--namespace",
            &ns,
            "--out",
            out.to_str().unwrap(),
        ]);
        for f in faults {
            a.extend(["--fault", f]);
        }
        a.extend(extra.iter().copied());
        let o = supervisor(&a);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        assert!(
            nodes_of(&ns).is_empty(),
            "{name}: iceoryx2 nodes left behind"
        );
    }
}

/// Five recorded runs (three faults on joints 4, 2 and 6, one of them compensated, and two
/// healthy runs) scored by `fdi eval --recordings`: every bag's alarms and isolations are its
/// run's own report.json's, to the bit, and the scores are what those reports imply: 3 of 3
/// detected and isolated, delays from the true onsets, no false alarm or isolation. The same
/// scores with the model taken from beside each bag. A torn copy is scored up to its last
/// chunk, and bad files get one line each.
#[test]
#[ignore = "multiprocess: phase 2 of scripts/test"]
fn fdi_eval_recordings_scores_each_bag_as_its_run_diagnosed_it() {
    let root = out_dir("robot-recordings");
    let model = root.join("model.json");
    // One model for every run, fitted in process once.
    let o = supervisor(&[
        "robot",
        "sim",
        "--robot",
        "panda",
        "--duration",
        DURATION,
        "--fdi",
        "observer",
        "--calibration-runs",
        "2",
        "--save-model",
        model.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let dir = root.join("runs");
    record(&dir, model.to_str().unwrap());

    let out = root.join("eval");
    let o = fdi_eval(&[
        "--recordings",
        dir.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout).to_string();
    eprintln!("{table}");
    let got = report(&out);
    let files = got["files"].as_array().unwrap();
    assert_eq!(files.len(), 5, "{got}");
    assert_eq!(got["refused"].as_array().map(Vec::len), Some(0));

    let (mut want_det, mut want_iso) = (vec![], vec![]);
    for (name, faults, _) in RUNS {
        let row = files
            .iter()
            .find(|r| {
                r["file"]
                    .as_str()
                    .unwrap()
                    .ends_with(&format!("{name}/recording.mcap"))
            })
            .unwrap_or_else(|| panic!("no row for {name}"));
        let run = report(&dir.join(name));
        let d = &run["diagnosis"];
        assert_eq!(row["ticks"], 4000, "{name}");
        assert_eq!(row["complete"], true);
        assert_eq!(row["ground_truth"], true);
        // The same alarms and isolations as the run's fdi process, exactly.
        let alarms = f64s(&d["alarms_s"]);
        assert_eq!(f64s(&row["diagnosed"]["alarms_s"]), alarms, "{name}");
        let isolations: Vec<(f64, u64)> = d["isolations"]
            .as_array()
            .unwrap()
            .iter()
            .map(|i| (i["t_s"].as_f64().unwrap(), i["joint"].as_u64().unwrap()))
            .collect();
        let ours: Vec<(f64, u64)> = row["diagnosed"]["isolations"]
            .as_array()
            .unwrap()
            .iter()
            .map(|i| (i[0].as_f64().unwrap(), i[1].as_u64().unwrap()))
            .collect();
        assert_eq!(ours, isolations, "{name}");
        // The ground truth in the bag is what the run was told.
        let truth = row["truth"].as_array().unwrap();
        assert_eq!(truth.len(), faults.len(), "{name}: {truth:?}");
        let s = &row["score"];
        match faults.first() {
            None => {
                assert!(s["case"].is_null());
                assert_eq!((alarms.len(), isolations.len()), (0, 0), "{name}: {d}");
            }
            Some(f) => {
                let (j, rest) = f.split_once(':').unwrap();
                let (alpha, onset) = rest.split_once('@').unwrap();
                let (j, alpha, onset): (u64, f64, f64) = (
                    j.parse().unwrap(),
                    alpha.parse().unwrap(),
                    onset.parse().unwrap(),
                );
                assert_eq!(truth[0]["kind"], "fault");
                assert_eq!(
                    (truth[0]["joint"].as_u64(), truth[0]["alpha"].as_f64()),
                    (Some(j), Some(alpha))
                );
                assert_eq!(truth[0]["t_s"].as_f64(), Some(onset));
                // What the run's report implies: its first alarm and its first isolation, of
                // the faulty joint, after the onset and within the limit.
                let det = *alarms.iter().find(|&&t| t >= onset).unwrap();
                let iso = isolations.iter().find(|i| i.0 >= onset).unwrap();
                assert_eq!(iso.1, j, "{name}: {d}");
                assert!(det - onset < 2.0 && iso.0 - onset < 2.0, "{name}: {d}");
                let c = &s["case"];
                assert_eq!(c["detected_s"].as_f64(), Some(det), "{name}");
                assert_eq!(c["detection_delay_s"].as_f64(), Some(det - onset));
                assert_eq!(c["isolated_s"].as_f64(), Some(iso.0), "{name}");
                assert_eq!(c["isolation_delay_s"].as_f64(), Some(iso.0 - onset));
                want_det.push(det - onset);
                want_iso.push(iso.0 - onset);
                assert!(alarms.iter().all(|&t| t >= onset), "{name}: a false alarm");
            }
        }
        assert_eq!(
            (s["false_alarms"].as_u64(), s["false_isolations"].as_u64()),
            (Some(0), Some(0))
        );
    }
    let sum = &got["summary"];
    assert_eq!(
        (sum["cases"].as_u64(), sum["files_scored"].as_u64()),
        (Some(3), Some(5))
    );
    for k in ["detection", "isolation"] {
        assert_eq!(
            (sum[k]["k"].as_u64(), sum[k]["n"].as_u64()),
            (Some(3), Some(3)),
            "{k}"
        );
    }
    let p = |v: &mut Vec<f64>, q: f64| {
        v.sort_by(f64::total_cmp);
        v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
    };
    assert_eq!(
        sum["detection_delay_s"]["p50"].as_f64(),
        Some(p(&mut want_det, 0.5))
    );
    assert_eq!(
        sum["detection_delay_s"]["p95"].as_f64(),
        Some(p(&mut want_det, 0.95))
    );
    assert_eq!(
        sum["isolation_delay_s"]["p50"].as_f64(),
        Some(p(&mut want_iso, 0.5))
    );
    assert_eq!(
        sum["isolation_delay_s"]["p95"].as_f64(),
        Some(p(&mut want_iso, 0.95))
    );
    assert_eq!(sum["false_alarms"]["alarms"], 0);
    assert_eq!(sum["false_isolations"]["alarms"], 0);
    // Armed hours: 3 s of each 4 s run (the observer arms at 1 s), before the onsets for the
    // false alarms' exposure.
    let hours = sum["false_isolations"]["hours"].as_f64().unwrap();
    assert!((hours - 5.0 * 3.0 / 3600.0).abs() < 1e-12, "{hours}");
    let healthy = sum["false_alarms"]["hours"].as_f64().unwrap();
    assert!(
        (healthy - (1.0 + 1.5 + 2.0 + 3.0 + 3.0) / 3600.0).abs() < 1e-12,
        "{healthy}"
    );
    let csv = std::fs::read_to_string(out.join("files.csv")).unwrap();
    assert_eq!(csv.lines().count(), 6, "{csv}");

    // Without --model: each run's own fdi-model.json beside its bag, the same scores.
    let beside = root.join("eval-beside");
    let o = fdi_eval(&[
        "--recordings",
        dir.to_str().unwrap(),
        "--out",
        beside.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(report(&beside)["summary"], got["summary"]);

    // Bad input: a torn copy (scored up to its last complete chunk), a file that is not MCAP, a
    // bag of another robot, each one line; the rest still scored.
    let bad = root.join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    let whole = std::fs::read(dir.join("fault-j4/recording.mcap")).unwrap();
    std::fs::write(bad.join("torn.mcap"), &whole[..whole.len() * 3 / 5]).unwrap();
    std::fs::write(bad.join("notes.mcap"), "not a bag\n").unwrap();
    let ur5 = bad.join("ur5.mcap");
    let o = supervisor(&[
        "robot",
        "sim",
        "--robot",
        "ur5",
        "--duration",
        "1.5",
        "--record",
        ur5.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bad_out = root.join("eval-bad");
    let o = fdi_eval(&[
        "--recordings",
        bad.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--out",
        bad_out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    eprintln!("{text}");
    let r = report(&bad_out);
    let refused: Vec<String> = r["refused"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["error"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(refused.len(), 2, "{refused:?}");
    assert!(refused[0].ends_with("notes.mcap is not an MCAP file (no MCAP magic at its start)"));
    assert!(refused[1].contains("has no joint named 'panda_joint1' (it has: shoulder_pan_joint"));
    for line in &refused {
        assert_eq!(line.lines().count(), 1, "{line}");
        assert!(text.contains(&format!("refused: {line}")), "{text}");
    }
    let torn = &r["files"][0];
    assert_eq!(torn["complete"], false);
    let ticks = torn["ticks"].as_u64().unwrap();
    assert!(ticks > 0 && ticks < 4000, "{ticks}");
    assert!(
        text.contains("torn: scored up to its last complete chunk"),
        "{text}"
    );
    let empty = root.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = fdi_eval(&[
        "--recordings",
        empty.to_str().unwrap(),
        "--out",
        bad_out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("no .mcap file in it or below it"),
        "{}",
        stderr(&o)
    );
}
