//! The `fdi-lab` command line (also reached as `fdi train|eval|dataset|anfis`): bad input is one clear error line and a non-zero exit, never a
//! panic; `anfis fit` / `anfis predict` work on CSV like MATLAB's anfis / evalfis.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fdi(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fdi-lab"))
        .args(args)
        .output()
        .expect("the fdi-lab binary runs")
}

/// The `fdi` process binary beside fdi-lab (scripts/test builds every binary first).
fn fdi_process_binary() -> PathBuf {
    let p = Path::new(env!("CARGO_BIN_EXE_fdi-lab")).with_file_name("fdi");
    assert!(
        p.is_file(),
        "{} is missing: build every binary first (cargo build --release --workspace --bins)",
        p.display()
    );
    p
}

#[test]
fn fdi_forwards_offline_commands_to_fdi_lab_with_its_exit_code() {
    let bin = fdi_process_binary();
    let out = Command::new(&bin)
        .args(["train", "--help"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(help.contains("--out"), "not fdi-lab's train help: {help}");
    // A bad option is fdi-lab's error, with fdi-lab's exit code, through the exec.
    let out = Command::new(&bin)
        .args(["eval", "--seed", "not-a-number"])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // `serve` stays in the process binary.
    let out = Command::new(&bin)
        .args(["serve", "--help"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stdout).contains("--method"));
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fdi-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Fails with exactly one stderr line that contains `needle`, and no panic.
fn assert_one_line_error(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "succeeded: {err}");
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(lines[0].contains(needle), "'{}' lacks '{needle}'", lines[0]);
}

fn write_csv(path: &Path, rows: usize, nan_at: Option<usize>) {
    let mut s = String::from("x1,x2,y\n");
    for i in 0..rows {
        let (a, b) = ((i as f64 * 0.37).sin(), (i as f64 * 0.11).cos());
        let y = if nan_at == Some(i) {
            "NaN".to_string()
        } else {
            format!("{}", 1.5 * a - 0.5 * b * b + 0.2)
        };
        s += &format!("{a},{b},{y}\n");
    }
    std::fs::write(path, s).unwrap();
}

#[test]
fn anfis_fit_then_predict_reports_a_small_rmse_and_prints_predictions_without_a_target() {
    let d = tmp("fit");
    let data = d.join("train.csv");
    write_csv(&data, 300, None);
    let model = d.join("m.anfis");
    let out = fdi(&[
        "anfis",
        "fit",
        "--data",
        data.to_str().unwrap(),
        "--inputs",
        "x1,x2",
        "--target",
        "y",
        "--epochs",
        "5",
        "--out",
        model.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = fdi(&[
        "anfis",
        "predict",
        "--model",
        model.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let rmse: f64 = text
        .split_whitespace()
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no rmse in '{text}'"));
    assert!(rmse < 0.05, "rmse {rmse}");
    // Without the target column: one prediction per row under a header.
    let inputs_only = d.join("x.csv");
    std::fs::write(&inputs_only, "x2,x1\n0.5,0.1\n-0.2,0.3\n").unwrap();
    let out = fdi(&[
        "anfis",
        "predict",
        "--model",
        model.to_str().unwrap(),
        "--data",
        inputs_only.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3, "{text}");
    assert_eq!(lines[0], "y");
    let p: f64 = lines[1].parse().unwrap();
    let truth = 1.5 * 0.1 - 0.5 * 0.25 + 0.2;
    assert!((p - truth).abs() < 0.1, "prediction {p} vs {truth}");
    std::fs::remove_dir_all(&d).ok();
}

/// Rows of sin(x1) + x2/2 (+ noise), deterministic.
fn write_noisy_csv(path: &Path, rows: usize, noise: f64, seed: u64) {
    let mut state = seed;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut s = String::from("x1,x2,y\n");
    for _ in 0..rows {
        let (a, b) = (4.0 * next() - 2.0, 4.0 * next() - 2.0);
        let y = a.sin() + 0.5 * b + noise * (3.46 * next() - 1.73);
        s += &format!("{a},{b},{y}\n");
    }
    std::fs::write(path, s).unwrap();
}

/// Rows of a two-link-like data set with the shape: six correlated inputs τ1, τ2, q1,
/// q2, q̇1, q̇2 along `runs` smooth trajectories of `rows` ticks each, and a target that is
/// mostly affine in them (a next-step residual: a torque term, gravity cos q1, a small
/// velocity product) plus noise. Deterministic for a seed.
fn write_six_input_csv(path: &Path, runs: usize, rows: usize, seed: u64) {
    let mut state = seed;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut s = String::from("tau1,tau2,q1,q2,qd1,qd2,y\n");
    for _ in 0..runs {
        let (a1, a2, w1, w2, p1, p2) = (
            0.3 + 0.5 * next(),
            0.3 + 0.6 * next(),
            0.5 + 2.0 * next(),
            0.5 + 2.0 * next(),
            std::f64::consts::TAU * next(),
            std::f64::consts::TAU * next(),
        );
        for k in 0..rows {
            let t = k as f64 * 0.02;
            let (q1, q2) = (a1 * (w1 * t + p1).sin(), a2 * (w2 * t + p2).sin());
            let (qd1, qd2) = (a1 * w1 * (w1 * t + p1).cos(), a2 * w2 * (w2 * t + p2).cos());
            let tau1 = 12.0 * q1.cos() + 3.0 * qd1 + 0.5 * (next() - 0.5);
            let tau2 = 4.0 * (q1 + q2).cos() + 1.5 * qd2 + 0.5 * (next() - 0.5);
            let y = 1e-3
                * (tau1 - 0.6 * tau2 - 11.0 * q1.cos() + 0.4 * q2 - 0.2 * qd1 + 0.1 * qd1 * qd2)
                + 2e-4 * (next() - 0.5);
            s += &format!("{tau1},{tau2},{q1},{q2},{qd1},{qd2},{y}\n");
        }
    }
    std::fs::write(path, s).unwrap();
}

/// The number after `key` in `text` (e.g. "chosen epoch 12" → 12).
fn number_after(text: &str, key: &str) -> f64 {
    let rest = &text[text
        .find(key)
        .unwrap_or_else(|| panic!("no '{key}' in {text}"))
        + key.len()..];
    rest.split(|c: char| !(c.is_ascii_digit() || c == '.' || c == 'e' || c == '-'))
        .find(|t| !t.is_empty())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no number after '{key}' in {text}"))
}

#[test]
fn anfis_fit_with_checking_data_keeps_the_lowest_checking_error_and_prints_the_linear_baseline() {
    let d = tmp("check");
    let (train, check, model) = (d.join("tr.csv"), d.join("ck.csv"), d.join("m.anfis"));
    // 60 noisy rows for 16 rules: with MATLAB's least squares (a fixed λ = 1e-6 toward 0, and
    // the ANFIS written whatever it checks), the training error falls every epoch, the checking
    // error turns up (an overfit the linear fit does not suffer).
    write_noisy_csv(&train, 60, 0.3, 7);
    write_noisy_csv(&check, 300, 0.0, 8);
    let fit = |extra: &[&str]| {
        let mut a = vec![
            "anfis",
            "fit",
            "--data",
            train.to_str().unwrap(),
            "--inputs",
            "x1,x2",
            "--target",
            "y",
            "--out",
            model.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        let out = fdi(&a);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let text = fit(&[
        "--check",
        check.to_str().unwrap(),
        "--mfs",
        "4",
        "--epochs",
        "30",
        "--ridge",
        "1e-6",
        "--fallback",
        "no",
    ]);
    let chosen = number_after(&text, "chosen epoch ") as usize;
    // The chosen epoch is the one the checking curve's lowest value names, and it is not the
    // last epoch although the training error's lowest is.
    let ck_line = text
        .lines()
        .find(|l| l.starts_with("checking RMSE"))
        .unwrap();
    assert_eq!(number_after(ck_line, "(epoch ") as usize, chosen, "{text}");
    let tr_line = text
        .lines()
        .find(|l| l.starts_with("training RMSE"))
        .unwrap();
    assert_eq!(number_after(tr_line, "(epoch ") as usize, 30, "{text}");
    assert!(chosen < 30, "{text}");
    assert!(text.contains("(lowest checking error)"), "{text}");
    // The written model is that epoch's: its RMSE on the checking data is the curve's lowest.
    let lowest = number_after(ck_line, "lowest ");
    let out = fdi(&[
        "anfis",
        "predict",
        "--model",
        model.to_str().unwrap(),
        "--data",
        check.to_str().unwrap(),
    ]);
    let pred = String::from_utf8_lossy(&out.stdout);
    let rmse = number_after(&pred, "rmse ");
    assert!((rmse - lowest).abs() <= 1e-6 * lowest, "{rmse} vs {lowest}");
    // The baseline is printed on the checking data; here the overfit ANFIS loses to it.
    let base = text
        .lines()
        .find(|l| l.starts_with("checking data, 300 rows"))
        .unwrap_or_else(|| panic!("{text}"));
    let lin = number_after(base, "linear least squares (y = w·x + b) RMSE ");
    assert!(lin < lowest, "{base}");
    assert!(base.contains("worse than the linear fit"), "{base}");
    // Without checking data the baseline is on the training data; every --init works.
    for init in ["grid", "quantile", "kmeans"] {
        let text = fit(&["--init", init]);
        assert!(text.contains("(lowest training error)"), "{text}");
        assert!(text.contains("training data, 60 rows"), "{text}");
        assert!(text.contains(&format!("init {init}")), "{text}");
    }
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn bad_checking_data_is_one_clear_line() {
    let d = tmp("badcheck");
    let train = d.join("tr.csv");
    write_noisy_csv(&train, 40, 0.1, 3);
    let m = d.join("m.anfis");
    let fit = |check: &Path| {
        fdi(&[
            "anfis",
            "fit",
            "--data",
            train.to_str().unwrap(),
            "--check",
            check.to_str().unwrap(),
            "--inputs",
            "x1,x2",
            "--target",
            "y",
            "--out",
            m.to_str().unwrap(),
        ])
    };
    let file = |name: &str, body: &str| {
        let p = d.join(name);
        std::fs::write(&p, body).unwrap();
        p
    };
    let out = fit(&file("cols.csv", "x1,y\n0.1,0.2\n"));
    assert_one_line_error(&out, "column 'x2' is not in the header");
    assert_one_line_error(&out, "--check");
    let out = fit(&file("nan.csv", "x1,x2,y\n0.1,0.2,0.3\n0.1,NaN,0.3\n"));
    assert_one_line_error(&out, "line 3, column 'x2': 'NaN' is not a finite number");
    let out = fit(&file("rows.csv", "x1,x2,y\n"));
    assert_one_line_error(&out, "has a header but no data rows");
    let out = fit(&file("empty.csv", ""));
    assert_one_line_error(&out, "is empty (no header line)");
    let out = fit(&d.join("missing.csv"));
    assert_one_line_error(&out, "cannot read");
    assert!(!m.exists(), "a model was written despite the errors");
    let out = fdi(&[
        "anfis",
        "fit",
        "--data",
        train.to_str().unwrap(),
        "--inputs",
        "x1,x2",
        "--target",
        "y",
        "--init",
        "fcm",
        "--out",
        m.to_str().unwrap(),
    ]);
    assert_one_line_error(&out, "unknown MF initialisation 'fcm'");
    for bad in ["abc", "nan", "inf"] {
        let out = fdi(&[
            "anfis",
            "fit",
            "--data",
            train.to_str().unwrap(),
            "--inputs",
            "x1,x2",
            "--target",
            "y",
            "--ridge",
            bad,
            "--out",
            m.to_str().unwrap(),
        ]);
        assert_one_line_error(&out, "neither auto nor a finite number");
    }
    assert!(!m.exists(), "a model was written despite the errors");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn bad_input_is_one_clear_line() {
    let d = tmp("bad");
    let data = d.join("d.csv");
    write_csv(&data, 50, None);
    let m = d.join("m.anfis");
    let (data_s, m_s) = (data.to_str().unwrap(), m.to_str().unwrap());
    let out = fdi(&[
        "anfis", "fit", "--data", data_s, "--inputs", "x1,nope", "--target", "y", "--out", m_s,
    ]);
    assert_one_line_error(&out, "column 'nope'");
    let nan = d.join("nan.csv");
    write_csv(&nan, 50, Some(7));
    let out = fdi(&[
        "anfis",
        "fit",
        "--data",
        nan.to_str().unwrap(),
        "--inputs",
        "x1,x2",
        "--target",
        "y",
        "--out",
        m_s,
    ]);
    assert_one_line_error(&out, "line 9, column 'y'");
    // fdi train --profile: protocol v2's splits; the paper protocol's options are refused
    // before anything runs.
    let model = d.join("m.fdim");
    let train = |extra: &[&str]| {
        let mut a = vec!["train", "--out", model.to_str().unwrap(), "--quiet"];
        a.extend_from_slice(extra);
        fdi(&a)
    };
    assert_one_line_error(
        &train(&["--profile", "lab"]),
        "plant profile 'lab' is unknown",
    );
    assert_one_line_error(
        &train(&["--profile", "realistic", "--alphas", "0.5"]),
        "--alphas belongs to the paper's protocol",
    );
    assert_one_line_error(
        &train(&["--profile", "realistic", "--gains", "paper-literal"]),
        "--gains belongs to the paper's protocol",
    );
    assert_one_line_error(
        &train(&["--profile", "realistic", "--paper-literal"]),
        "--paper-literal belongs to the paper's protocol",
    );
    assert_one_line_error(
        &train(&["--paper-literal", "--arm-at=-1"]),
        "--arm-at must be a number of seconds >= 0",
    );
    assert!(!model.exists());
    // The like-for-like row runs the paper's gains on a model trained with them: not the
    // built-in (damped) one, and not under other gains.
    let out = fdi(&["eval", "--out", d.to_str().unwrap(), "--paper-literal"]);
    assert_one_line_error(
        &out,
        "--paper-literal needs a model trained with the paper's gains",
    );
    let out = fdi(&[
        "eval",
        "--out",
        d.to_str().unwrap(),
        "--paper-literal",
        "--gains",
        "damped",
    ]);
    assert_one_line_error(&out, "--paper-literal runs the paper's printed gains");
    let out = fdi(&["eval", "--out", d.to_str().unwrap(), "--method", "magic"]);
    assert_one_line_error(&out, "unknown fdi method 'magic'");
    let out = fdi(&["eval", "--out", d.to_str().unwrap(), "--ftc", "sometimes"]);
    assert_one_line_error(&out, "unknown FTC rule 'sometimes'");
    let out = fdi(&["eval", "--out", d.to_str().unwrap(), "--alphas", "0.5,1.5"]);
    assert_one_line_error(&out, "outside (0, 1)");
    // Options of one protocol are refused under the other, before anything runs.
    let out = fdi(&[
        "eval",
        "--out",
        d.to_str().unwrap(),
        "--profile",
        "realistic",
    ]);
    assert_one_line_error(&out, "--profile belongs to --protocol v2");
    let v2 = |extra: &[&str]| {
        let mut a = vec!["eval", "--protocol", "v2", "--out", d.to_str().unwrap()];
        a.extend_from_slice(extra);
        fdi(&a)
    };
    assert_one_line_error(
        &v2(&["--alphas", "0.5"]),
        "--alphas belongs to --protocol paper",
    );
    // v2 takes --gains too (docs/FTC.md runs the paper's printed gains), and names a bad one.
    assert_one_line_error(&v2(&["--gains", "fast"]), "unknown gain preset 'fast'");
    assert_one_line_error(
        &v2(&["--paper-literal"]),
        "--paper-literal and --min-amplitude belong to --protocol paper",
    );
    let out = fdi(&[
        "eval",
        "--out",
        d.to_str().unwrap(),
        "--min-amplitude",
        "1.5",
    ]);
    assert_one_line_error(&out, "--min-amplitude must be in [0, 1) rad");
    let out = fdi(&["eval", "--out", d.to_str().unwrap(), "--gains", "fast"]);
    assert_one_line_error(&out, "unknown gain preset 'fast'");
    assert_one_line_error(&v2(&["--profile", "lab"]), "plant profile 'lab' is unknown");
    assert_one_line_error(&v2(&["--hours", "0"]), "--hours must be a positive number");
    assert_one_line_error(&v2(&["--per-bin", "0"]), "--per-bin must be at least 1");
    assert_one_line_error(&v2(&["--method", "magic"]), "unknown fdi method 'magic'");
    // A damaged model file.
    let broken = d.join("broken.fdim");
    let mut bytes = fdi::methods::DEFAULT_MODEL.to_vec();
    bytes.truncate(bytes.len() / 2);
    std::fs::write(&broken, bytes).unwrap();
    let out = fdi(&[
        "eval",
        "--out",
        d.to_str().unwrap(),
        "--model",
        broken.to_str().unwrap(),
    ]);
    assert_one_line_error(&out, "truncated");
    let out = fdi(&[
        "anfis",
        "predict",
        "--model",
        broken.to_str().unwrap(),
        "--data",
        data_s,
    ]);
    assert_one_line_error(&out, "bad magic");
    let out = fdi(&[
        "anfis",
        "predict",
        "--model",
        d.join("none").to_str().unwrap(),
        "--data",
        data_s,
    ]);
    assert_one_line_error(&out, "cannot read");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn eval_v2_runs_the_gains_and_rules_it_is_given() {
    // One healthy run and one case per family and bin: the flags must reach the report.
    let d = tmp("eval-v2-gains");
    let out = fdi(&[
        "eval",
        "--protocol",
        "v2",
        "--out",
        d.to_str().unwrap(),
        "--gains",
        "paper-literal",
        "--hours",
        "0.01",
        "--per-bin",
        "1",
        "--method",
        "observer",
        "--ftc",
        "none,gs-iso",
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(d.join("eval.txt")).unwrap();
    assert!(text.contains("controller gains paper-literal"), "{text}");
    assert!(
        text.lines()
            .any(|l| l.trim_start().starts_with("gs-iso") && l.contains("5 cases")),
        "{text}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("eval.json")).unwrap()).unwrap();
    assert_eq!(json["gains"], "paper-literal");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn dataset_exports_the_documented_columns() {
    let d = tmp("dataset");
    let csv = d.join("rows.csv");
    let out = fdi(&[
        "dataset",
        "--out",
        csv.to_str().unwrap(),
        "--stride",
        "200",
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let header = text.lines().next().unwrap();
    assert!(header.starts_with(
        "traj,tick,t,tau1,tau2,q1_prev,q2_prev,qd1_prev,qd2_prev,q1,q2,qd1,qd2,fault_joint,alpha,f1,f2"
    ));
    // 76 healthy runs, ticks 200, 400, ... 4600 (t >= 1 s): 23 rows each.
    assert_eq!(text.lines().count(), 1 + 76 * 23);
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn anfis_fit_with_checking_data_never_writes_a_model_that_checks_worse_than_the_linear_fit() {
    // Issue 25's situation in small: 6 inputs, 2 MFs each (64 rules, 448 consequents), 400
    // training rows from 4 trajectories of a nearly affine target. MATLAB's least squares
    // (λ = 1e-6 toward 0, the old and only behaviour) fits the training rows' noise and checks
    // worse than the linear fit on 2 other trajectories; the model written with --check must
    // not.
    let d = tmp("six");
    let (train, check, model) = (d.join("tr.csv"), d.join("ck.csv"), d.join("m.anfis"));
    write_six_input_csv(&train, 4, 100, 11);
    write_six_input_csv(&check, 2, 150, 12);
    let fit = |extra: &[&str]| {
        let mut a = vec![
            "anfis",
            "fit",
            "--data",
            train.to_str().unwrap(),
            "--check",
            check.to_str().unwrap(),
            "--inputs",
            "tau1,tau2,q1,q2,qd1,qd2",
            "--target",
            "y",
            "--epochs",
            "10",
            "--out",
            model.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        let out = fdi(&a);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        let base = text
            .lines()
            .find(|l| l.starts_with("checking data, 300 rows"))
            .unwrap_or_else(|| panic!("{text}"))
            .to_string();
        let lin = number_after(&base, "linear least squares (y = w·x + b) RMSE ");
        let out = fdi(&[
            "anfis",
            "predict",
            "--model",
            model.to_str().unwrap(),
            "--data",
            check.to_str().unwrap(),
        ]);
        let written = number_after(&String::from_utf8_lossy(&out.stdout), "rmse ");
        (text, lin, written)
    };
    for init in ["grid", "quantile", "kmeans"] {
        // The default: the written model checks no worse than the linear fit, and says which
        // it is with both RMSEs.
        let (text, lin, written) = fit(&["--init", init]);
        assert!(
            written <= lin * (1.0 + 1e-9),
            "{init}: {written} > {lin}\n{text}"
        );
        let line = text
            .lines()
            .find(|l| l.starts_with("written: "))
            .unwrap_or_else(|| panic!("{text}"));
        assert!(line.contains("checking RMSE"), "{line}");
        // The old least squares alone: worse than the linear fit by far (measured 20×, 109×,
        // 107× for grid, quantile, k-means).
        let (text, lin_old, old) = fit(&["--init", init, "--ridge", "1e-6", "--fallback", "no"]);
        assert_eq!(lin_old, lin);
        assert!(old > 10.0 * lin, "{init}: {old} vs {lin}\n{text}");
        assert!(text.contains("worse than the linear fit"), "{text}");
        assert!(!text.contains("written: "), "{text}");
        // With the fallback, that model gives way to the linear fit, which is then what the
        // file holds: its checking RMSE is the printed baseline's.
        let (text, _, fell_back) = fit(&["--init", init, "--ridge", "1e-6"]);
        assert!(text.contains("written: the linear fit"), "{text}");
        assert!(
            (fell_back - lin).abs() <= 1e-6 * lin,
            "{fell_back} vs {lin}"
        );
        // The ridge chosen on the checking data does a little better than either (measured
        // 0.977, 0.990, 0.982 × the linear fit's 1.471e-4 for grid, quantile, k-means: the
        // target's nonlinearity is small beside its noise).
        assert!(written < 0.995 * lin, "{init}: {written} vs {lin}\n{text}");
        assert!(written > 0.95 * lin, "{init}: {written} vs {lin}\n{text}");
    }
    std::fs::remove_dir_all(&d).ok();
}
