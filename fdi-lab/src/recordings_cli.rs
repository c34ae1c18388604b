//! `fdi-lab eval --recordings DIR`: which robot and diagnosis model each bag is scored with, the
//! printed table, report.json and files.csv (the scoring itself: `fdi_lab::recordings`).

use anyhow::{bail, Context, Result};
use fdi::robot_observer::RobotObserverModel;
use fdi_lab::recordings::{
    self, diagnose, list_recordings, summarize, FileRow, Job, RecordingsConfig, Refused, Summary,
};
use robot::Robot;
use serde::Serialize;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// The options of `eval --recordings`, taken out of `EvalArgs`.
pub struct RecordingsArgs {
    pub dir: PathBuf,
    pub robot: Option<String>,
    pub urdf: Option<PathBuf>,
    pub model: Option<PathBuf>,
    pub method: Option<String>,
    pub out: PathBuf,
    pub cfg: RecordingsConfig,
}

/// The diagnosis model a run leaves beside its recording (`supervisor robot run --out DIR`).
const SIBLING_MODEL: &str = "fdi-model.json";

#[derive(Serialize)]
struct Report<'a> {
    recordings: String,
    method: &'static str,
    /// --model, or "fdi-model.json beside each bag".
    model: String,
    joint_states: &'a str,
    effort_command: &'a str,
    summary: &'a Summary,
    files: &'a [FileRow],
    refused: &'a [Refused],
}

fn load_robot(robot: Option<&str>, urdf: Option<&Path>) -> Result<Robot> {
    let opts = robot::Options::default();
    Ok(match (urdf, robot) {
        (Some(p), _) => Robot::from_urdf_file(p, &opts)?,
        (None, Some(name)) => Robot::shipped(name, &opts)?,
        (None, None) => unreachable!("the caller names one"),
    })
}

fn load_model(path: &Path) -> Result<(RobotObserverModel, String), String> {
    fdi::robot_model_file::load(path).map(|(m, _)| (m, path.display().to_string()))
}

/// One bag: read, with the robot and model given or found, diagnosed and scored; an error line
/// otherwise.
fn score_file(
    path: &Path,
    cfg: &RecordingsConfig,
    (robot, model): (Option<&Robot>, Option<&(RobotObserverModel, String)>),
    shipped: &mut Vec<Robot>,
) -> Result<FileRow, String> {
    let f = recordings::read(path, cfg)?;
    let sibling;
    let (model, model_name) = match model {
        Some((m, n)) => (m, n.as_str()),
        None => {
            let p = path.with_file_name(SIBLING_MODEL);
            if !p.is_file() {
                return Err(format!(
                    "{}: no diagnosis model: give --model FILE (supervisor robot run leaves \
                     OUT/fdi-model.json, supervisor robot sim --save-model writes one) or put \
                     one beside the bag as {SIBLING_MODEL}",
                    path.display()
                ));
            }
            sibling = load_model(&p).map_err(|e| format!("{}: {e}", path.display()))?;
            (&sibling.0, sibling.1.as_str())
        }
    };
    let robot = match robot {
        Some(r) => r,
        None => {
            if !shipped.iter().any(|r| r.name() == model.robot) {
                let r = Robot::shipped(&model.robot, &robot::Options::default()).map_err(|e| {
                    format!(
                        "{}: the model's robot '{}' is not a shipped one ({e}): give --robot \
                         NAME or --urdf FILE",
                        path.display(),
                        model.robot
                    )
                })?;
                shipped.push(r);
            }
            shipped
                .iter()
                .find(|r| r.name() == model.robot)
                .expect("pushed above")
        }
    };
    let job = Job {
        path,
        robot,
        model,
        model_name,
    };
    diagnose(&job, f, cfg)
}

pub fn cmd_eval_recordings(a: RecordingsArgs) -> Result<()> {
    if let Some(m) = a.method.as_deref().filter(|m| *m != "observer") {
        bail!(
            "--method {m}: the n-joint diagnosis a recording is scored with is 'observer' (the \
             two-joint methods belong to --protocol paper|v2|v3)"
        );
    }
    if !(a.cfg.miss_after_s.is_finite() && a.cfg.miss_after_s > 0.0) {
        bail!(
            "--miss-after must be a positive number of seconds, got {}",
            a.cfg.miss_after_s
        );
    }
    let files = list_recordings(&a.dir).map_err(anyhow::Error::msg)?;
    let given_robot = match (&a.robot, &a.urdf) {
        (None, None) => None,
        (r, u) => Some(load_robot(r.as_deref(), u.as_deref())?),
    };
    let given_model = a
        .model
        .as_deref()
        .map(load_model)
        .transpose()
        .map_err(anyhow::Error::msg)?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    // Shipped robots named by the models, loaded once each.
    let mut shipped: Vec<Robot> = Vec::new();
    let (mut rows, mut refused) = (Vec::new(), Vec::new());
    for path in &files {
        let given = (given_robot.as_ref(), given_model.as_ref());
        match score_file(path, &a.cfg, given, &mut shipped) {
            Ok(r) => rows.push(r),
            Err(error) => refused.push(Refused {
                file: path.display().to_string(),
                error,
            }),
        }
    }
    let summary = summarize(&rows, refused.len(), a.cfg.miss_after_s);
    let report = Report {
        recordings: a.dir.display().to_string(),
        method: "observer",
        model: a
            .model
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_else(|| format!("{SIBLING_MODEL} beside each bag")),
        joint_states: &a.cfg.joint_states,
        effort_command: &a.cfg.effort_command,
        summary: &summary,
        files: &rows,
        refused: &refused,
    };
    let write = |name: &str, body: &str| -> Result<()> {
        let p = a.out.join(name);
        std::fs::write(&p, body).with_context(|| format!("cannot write {}", p.display()))
    };
    write(
        "report.json",
        &(serde_json::to_string_pretty(&report)? + "\n"),
    )?;
    write("files.csv", &csv(&rows, &refused))?;
    let mut text = render(&a.dir, &rows, &refused, &summary);
    let _ = writeln!(
        text,
        "report: {}, per-file rows: {}",
        a.out.join("report.json").display(),
        a.out.join("files.csv").display()
    );
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => return Err(e.into()),
        _ => {}
    }
    if rows.is_empty() {
        bail!("none of the {} recordings could be scored", files.len());
    }
    Ok(())
}

fn opt(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.3}"))
}

/// A cell of files.csv: quoted when it holds a separator.
fn cell(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// One row per bag: the scored ones with their figures (times in s, `{:?}` digits so that a
/// reader gets the bits), the refused ones with their error.
pub fn csv(rows: &[FileRow], refused: &[Refused]) -> String {
    let mut s = String::from(
        "file,status,robot,joints,rate_hz,ticks,duration_s,ground_truth,fault_joint,fault_alpha,\
         onset_s,detected_s,detection_delay_s,isolated_s,isolation_delay_s,false_alarms,\
         false_isolations,healthy_armed_s,armed_s,alarms_s,isolations,note\n",
    );
    let f = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:?}"));
    for r in rows {
        let c = r.score.case.as_ref();
        let alarms: Vec<String> = r
            .diagnosed
            .alarms_s
            .iter()
            .map(|t| format!("{t:?}"))
            .collect();
        let isos: Vec<String> = r
            .diagnosed
            .isolations
            .iter()
            .map(|(t, j)| format!("{j}@{t:?}"))
            .collect();
        let _ = writeln!(
            s,
            "{},{},{},{},{:?},{},{:?},{},{},{},{},{},{},{},{},{},{},{:?},{:?},{},{},{}",
            cell(&r.file),
            if r.complete { "scored" } else { "scored-torn" },
            cell(&r.robot),
            r.joints,
            r.rate_hz,
            r.ticks,
            r.duration_s,
            r.ground_truth,
            c.map_or(String::new(), |c| c.joint.to_string()),
            f(c.map(|c| c.alpha)),
            f(c.map(|c| c.onset_s)),
            f(c.and_then(|c| c.detected_s)),
            f(c.and_then(|c| c.detection_delay_s)),
            f(c.and_then(|c| c.isolated_s)),
            f(c.and_then(|c| c.isolation_delay_s)),
            r.score.false_alarms,
            r.score.false_isolations,
            r.score.healthy_armed_s,
            r.score.armed_s,
            alarms.join(";"),
            isos.join(";"),
            cell(&r.notes.join("; ")),
        );
    }
    for r in refused {
        let _ = writeln!(
            s,
            "{},refused,,,,,,,,,,,,,,,,,,,,{}",
            cell(&r.file),
            cell(&r.error)
        );
    }
    s
}

/// A path shown relative to the directory scored.
fn short<'a>(dir: &Path, file: &'a str) -> &'a str {
    Path::new(file)
        .strip_prefix(dir)
        .ok()
        .and_then(|p| p.to_str())
        .unwrap_or(file)
}

fn rate(r: &fdi_lab::stats::Rate) -> String {
    if r.n == 0 {
        return "no case (no bag with a fault)".into();
    }
    format!(
        "{}/{} = {:.1} % [{:.1}, {:.1}] (Wilson 95 %)",
        r.k,
        r.n,
        100.0 * r.rate,
        100.0 * r.ci95[0],
        100.0 * r.ci95[1]
    )
}

fn per_hour(a: &fdi_lab::stats::AlarmRate, what: &str) -> String {
    if a.hours <= 0.0 {
        return format!("{} (no time {what})", a.alarms);
    }
    format!(
        "{} in {:.4} h {what} = {:.3} /h (≤ {:.1} /h, exact Poisson 95 %)",
        a.alarms, a.hours, a.per_hour, a.per_hour_upper95
    )
}

fn spread(s: &fdi_lab::stats::Spread) -> String {
    if s.n == 0 {
        return "none".into();
    }
    format!(
        "p50 {:.3} s, p95 {:.3} s, max {:.3} s (n {})",
        s.p50, s.p95, s.max, s.n
    )
}

fn bags(n: usize) -> String {
    format!("{n} bag{}", if n == 1 { "" } else { "s" })
}

pub fn render(dir: &Path, rows: &[FileRow], refused: &[Refused], s: &Summary) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "fdi eval --recordings {}: {} scored ({} torn, {} without ground truth), {} \
         refused; method observer",
        dir.display(),
        bags(s.files_scored),
        s.files_torn,
        s.files_without_truth,
        s.files_refused
    );
    let w = rows
        .iter()
        .map(|r| short(dir, &r.file).chars().count())
        .max()
        .unwrap_or(4)
        .max(4);
    let _ = writeln!(
        o,
        "  {:<w$}  {:>7}  {:<16}  {:>9}  {:>16}  {:>9}  {:>9}  {:>6}  {:>6}",
        "file", "s", "fault", "alarm s", "isolated", "det. s", "iso. s", "f.al.", "f.iso."
    );
    for r in rows {
        let c = r.score.case.as_ref();
        let fault = match c {
            Some(c) => format!("{}: α {:.2} @ {:.3}", c.joint, c.alpha, c.onset_s),
            None if r.ground_truth => "none".into(),
            None => "no truth".into(),
        };
        let iso = match (c.and_then(|c| c.isolated_s), r.diagnosed.isolations.first()) {
            (Some(t), _) => format!("{} @ {t:.3}", c.map_or(0, |c| c.joint)),
            (None, Some((t, j))) => format!("({j} @ {t:.3})"),
            (None, None) => "-".into(),
        };
        let alarm = match c {
            Some(c) => opt(c.detected_s),
            None => opt(r.diagnosed.alarms_s.first().copied()),
        };
        let _ = writeln!(
            o,
            "  {:<w$}  {:>7.3}  {:<16}  {:>9}  {:>16}  {:>9}  {:>9}  {:>6}  {:>6}",
            short(dir, &r.file),
            r.duration_s,
            fault,
            alarm,
            iso,
            opt(c.and_then(|c| c.detection_delay_s)),
            opt(c.and_then(|c| c.isolation_delay_s)),
            r.score.false_alarms,
            r.score.false_isolations,
        );
        for n in &r.notes {
            let _ = writeln!(o, "  {:<w$}  {n}", "");
        }
    }
    for r in refused {
        let _ = writeln!(o, "  refused: {}", r.error);
    }
    let _ = writeln!(
        o,
        "detection  {}, delay from the onset {}",
        rate(&s.detection),
        spread(&s.detection_delay_s)
    );
    let _ = writeln!(
        o,
        "isolation  {}, delay from the onset {}",
        rate(&s.isolation),
        spread(&s.isolation_delay_s)
    );
    let _ = writeln!(
        o,
        "  (a case not detected or isolated within {} s of its onset counts as missed)",
        s.miss_after_s
    );
    let _ = writeln!(
        o,
        "false alarms      {}",
        per_hour(&s.false_alarms, "armed before a fault")
    );
    let _ = writeln!(
        o,
        "false isolations  {}",
        per_hour(&s.false_isolations, "armed")
    );
    o
}
