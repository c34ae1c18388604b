//! `fdi eval --recordings DIR`: the shipped n-joint diagnosis (`fdi::robot_observer`, with the
//! payload and contact hypotheses its model turns on) run over every ROS 2 bag of a directory,
//! in process and exactly as `supervisor robot replay` feeds the `fdi robot` process (tick k:
//! the bag's q, q̇ of k and the command of k − 1, t = k / rate), and scored against the ground
//! truth each bag carries (`report::robot_bag_truth`) with protocol v2's statistics
//! (docs/FDI.md, "Definitions"; docs/ROBOTS.md, "Scoring a directory of recordings").
//!
//! Per bag with a fault, one case, on its first fault (T, joint j):
//! - **false alarm**: an alarm rising before T (anywhere in a bag without a fault);
//! - **detected**: an alarm rising in [T, T + limit]; delay from T;
//! - **isolated**: an isolation of j in [T, T + limit]; delay from T;
//! - **false isolation**: every isolation of a joint with no fault in force at its time (before
//!   T any joint; after it any other joint than the faults begun by then), wherever it falls.
//!
//! A bag without ground truth (a real robot's log) is taken as healthy: scored for false alarms
//! and false isolations only. Rates are per hour of armed time (from the model's `arm_after_s`
//! to the bag's end; for false alarms only the part before T).

use crate::stats::{AlarmRate, Rate, Spread};
use fdi::robot_observer::{RobotObserver, RobotObserverModel};
use report::robot_bag_read::{read_bag_file, to_bag, BagFile};
use report::robot_bag_truth::{GroundTruth, TruthEvent};
use robot::Robot;
use serde::Serialize;
use sim::diagnosis_log::DiagnosisLog;
use std::path::{Path, PathBuf};

/// After this long past the onset an undetected (unisolated) case counts as missed (s): a
/// diagnosis that answers later than the compensation could still help is no answer.
pub const DEFAULT_MISS_AFTER_S: f64 = 2.0;

/// What a bag is read and scored with.
#[derive(Debug, Clone)]
pub struct RecordingsConfig {
    pub joint_states: String,
    pub effort_command: String,
    pub miss_after_s: f64,
}

impl Default for RecordingsConfig {
    fn default() -> Self {
        Self {
            joint_states: report::ros2::JOINT_STATES.into(),
            effort_command: report::ros2::EFFORT_COMMAND.into(),
            miss_after_s: DEFAULT_MISS_AFTER_S,
        }
    }
}

/// One bag's case: its first fault and what the diagnosis did about it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Case {
    pub onset_s: f64,
    /// 1-based.
    pub joint: usize,
    pub alpha: f64,
    pub detected_s: Option<f64>,
    pub detection_delay_s: Option<f64>,
    pub isolated_s: Option<f64>,
    pub isolation_delay_s: Option<f64>,
}

/// A bag's diagnosis against its ground truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Score {
    pub case: Option<Case>,
    pub false_alarms: u64,
    pub false_isolations: u64,
    /// Armed time before the first fault (the whole armed time without one), s.
    pub healthy_armed_s: f64,
    pub armed_s: f64,
}

/// What the diagnosis did over a bag: every alarm's rise and every isolation (1-based joint).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Diagnosed {
    pub alarms_s: Vec<f64>,
    pub isolations: Vec<(f64, usize)>,
    /// (time, payload believed, kg) per payload change recognized.
    pub payload_changes: Vec<(f64, f64)>,
    pub contacts_s: Vec<f64>,
}

/// Scores `d` over a bag of `duration_s` against `truth` (None: a real log, taken as healthy).
/// Faults whose onset is at or after the bag's end never happened in it.
pub fn score(
    truth: Option<&GroundTruth>,
    duration_s: f64,
    arm_after_s: f64,
    d: &Diagnosed,
    miss_after_s: f64,
) -> Score {
    let faults: Vec<(f64, usize, f64)> = truth
        .map(|g| g.faults().filter(|f| f.0 < duration_s).collect())
        .unwrap_or_default();
    let first = faults.first().copied();
    let healthy_end = first.map_or(duration_s, |f| f.0);
    let within = |t: f64, onset: f64| t >= onset && t <= onset + miss_after_s;
    let case = first.map(|(onset, joint, alpha)| {
        let detected_s = d.alarms_s.iter().copied().find(|&t| within(t, onset));
        let isolated_s = d
            .isolations
            .iter()
            .find(|&&(t, j)| j == joint && within(t, onset))
            .map(|i| i.0);
        Case {
            onset_s: onset,
            joint,
            alpha,
            detected_s,
            detection_delay_s: detected_s.map(|t| t - onset),
            isolated_s,
            isolation_delay_s: isolated_s.map(|t| t - onset),
        }
    });
    let false_isolations = d
        .isolations
        .iter()
        .filter(|&&(t, j)| !faults.iter().any(|f| f.0 <= t && f.1 == j))
        .count() as u64;
    Score {
        case,
        false_alarms: d.alarms_s.iter().filter(|&&t| t < healthy_end).count() as u64,
        false_isolations,
        healthy_armed_s: (healthy_end - arm_after_s).max(0.0),
        armed_s: (duration_s - arm_after_s).max(0.0),
    }
}

/// One bag, scored.
#[derive(Debug, Clone, Serialize)]
pub struct FileRow {
    pub file: String,
    pub robot: String,
    pub joints: usize,
    pub rate_hz: f64,
    pub ticks: usize,
    pub duration_s: f64,
    /// false: torn, scored up to its last complete chunk.
    pub complete: bool,
    pub ground_truth: bool,
    /// Every event of its ground truth, as the bag has it.
    pub truth: Vec<TruthEvent>,
    pub diagnosed: Diagnosed,
    pub score: Score,
    pub model: String,
    pub notes: Vec<String>,
}

/// A bag that could not be scored, and why (one line).
#[derive(Debug, Clone, Serialize)]
pub struct Refused {
    pub file: String,
    pub error: String,
}

/// The diagnosis of one bag.
pub struct Job<'a> {
    pub path: &'a Path,
    pub robot: &'a Robot,
    pub model: &'a RobotObserverModel,
    pub model_name: &'a str,
}

/// Reads `path` (bad input an error line, never a panic) and runs the observer over it.
pub fn read(path: &Path, cfg: &RecordingsConfig) -> Result<BagFile, String> {
    let f = read_bag_file(path, &cfg.joint_states, &cfg.effort_command)
        .map_err(|e| format!("{e:#}"))?;
    if f.states.is_empty() {
        let has: Vec<String> = f.topics.iter().map(|(t, s)| format!("{t} ({s})")).collect();
        return Err(format!(
            "{}: no {} (sensor_msgs/msg/JointState) messages{}; it has: {} (--joint-states \
             TOPIC names another)",
            path.display(),
            cfg.joint_states,
            if f.complete {
                ""
            } else {
                " in its complete chunks (torn)"
            },
            if has.is_empty() {
                "no messages".into()
            } else {
                has.join(", ")
            }
        ));
    }
    Ok(f)
}

/// The diagnosis of `job` over the bag `f`, scored.
pub fn diagnose(job: &Job, f: BagFile, cfg: &RecordingsConfig) -> Result<FileRow, String> {
    let (path, robot) = (job.path, job.robot);
    let n = robot.dof();
    let names: Vec<String> = robot.joints().iter().map(|j| j.name.clone()).collect();
    let bag = to_bag(
        path,
        &cfg.joint_states,
        &cfg.effort_command,
        &names,
        f.stamps,
        &f.states,
        &f.commands,
    )
    .map_err(|e| format!("{e:#}"))?;
    job.model
        .check(robot, bag.rate_hz)
        .map_err(|e| format!("{}: {} Hz: {e}", path.display(), bag.rate_hz))?;
    let mut obs = RobotObserver::new(robot.clone(), job.model.clone(), bag.rate_hz)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut log = DiagnosisLog::default();
    let ticks = bag.q.len();
    for k in 0..ticks {
        let t = bag.t(k);
        let tau = (k > 0).then(|| &bag.tau[k - 1][..n]);
        let d = obs.step(t, &bag.q[k][..n], &bag.qd[k][..n], tau);
        log.record(t, &d);
    }
    let run = log.finish(vec![1.0; n], (0, 0));
    let diagnosed = Diagnosed {
        alarms_s: run.alarms_s,
        isolations: run.isolations.iter().map(|i| (i.0, i.1 + 1)).collect(),
        payload_changes: run.payload_changes,
        contacts_s: run.contacts.iter().map(|c| c.0).collect(),
    };
    let duration_s = ticks as f64 / bag.rate_hz;
    let mut notes = Vec::new();
    if !f.complete {
        notes.push(format!(
            "torn: scored up to its last complete chunk ({ticks} ticks, {duration_s:.3} s)"
        ));
    }
    match &f.truth {
        None => notes.push("no ground truth: scored for false alarms only".into()),
        Some(g) => {
            if g.robot != robot.name() {
                notes.push(format!(
                    "its ground truth names the robot '{}', scored as '{}' (the joint names \
                     match)",
                    g.robot,
                    robot.name()
                ));
            }
            for (t, j, _) in g.faults().filter(|f| f.0 >= duration_s) {
                notes.push(format!(
                    "the fault on joint {j} at {t} s is after the bag's end: not scored"
                ));
            }
            if g.faults().filter(|f| f.0 < duration_s).count() > 1 {
                notes.push(
                    "scored on its first fault; later faults' joints are no false isolations"
                        .into(),
                );
            }
        }
    }
    if !f.truth_skipped.is_empty() {
        notes.push(format!(
            "ground-truth kinds this reader does not know, skipped: {}",
            f.truth_skipped.join(", ")
        ));
    }
    let score = score(
        f.truth.as_ref(),
        duration_s,
        job.model.arm_after_s,
        &diagnosed,
        cfg.miss_after_s,
    );
    Ok(FileRow {
        file: path.display().to_string(),
        robot: robot.name().to_string(),
        joints: n,
        rate_hz: bag.rate_hz,
        ticks,
        duration_s,
        complete: f.complete,
        ground_truth: f.truth.is_some(),
        truth: f.truth.map(|g| g.events).unwrap_or_default(),
        diagnosed,
        score,
        model: job.model_name.to_string(),
        notes,
    })
}

/// Every `.mcap` file under `dir` (recursively: a rosbag2 directory holds its .mcap inside), in
/// path order.
pub fn list_recordings(dir: &Path) -> Result<Vec<PathBuf>, String> {
    fn walk(d: &Path, out: &mut Vec<PathBuf>) -> Result<(), String> {
        let rd = std::fs::read_dir(d).map_err(|e| format!("cannot list {}: {e}", d.display()))?;
        for e in rd {
            let p = e
                .map_err(|e| format!("cannot list {}: {e}", d.display()))?
                .path();
            if p.is_dir() {
                walk(&p, out)?;
            } else if p.extension().is_some_and(|x| x == "mcap") {
                out.push(p);
            }
        }
        Ok(())
    }
    if !dir.is_dir() {
        return Err(format!("--recordings {}: not a directory", dir.display()));
    }
    let mut out = Vec::new();
    walk(dir, &mut out)?;
    out.sort();
    if out.is_empty() {
        return Err(format!(
            "--recordings {}: no .mcap file in it or below it",
            dir.display()
        ));
    }
    Ok(out)
}

/// The statistics over a directory, as protocol v2 reports them.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub files_scored: usize,
    pub files_refused: usize,
    pub files_torn: usize,
    pub files_without_truth: usize,
    /// Bags with a fault inside them (one case each).
    pub cases: usize,
    pub detection: Rate,
    pub isolation: Rate,
    pub detection_delay_s: Spread,
    pub isolation_delay_s: Spread,
    /// Per hour of armed time before the first fault.
    pub false_alarms: AlarmRate,
    /// Per hour of armed time.
    pub false_isolations: AlarmRate,
    pub miss_after_s: f64,
}

pub fn summarize(rows: &[FileRow], refused: usize, miss_after_s: f64) -> Summary {
    let cases: Vec<&Case> = rows.iter().filter_map(|r| r.score.case.as_ref()).collect();
    let n = cases.len() as u64;
    let det: Vec<f64> = cases.iter().filter_map(|c| c.detection_delay_s).collect();
    let iso: Vec<f64> = cases.iter().filter_map(|c| c.isolation_delay_s).collect();
    let sum = |f: &dyn Fn(&Score) -> f64| rows.iter().map(|r| f(&r.score)).sum::<f64>();
    Summary {
        files_scored: rows.len(),
        files_refused: refused,
        files_torn: rows.iter().filter(|r| !r.complete).count(),
        files_without_truth: rows.iter().filter(|r| !r.ground_truth).count(),
        cases: cases.len(),
        detection: Rate::new(det.len() as u64, n),
        isolation: Rate::new(iso.len() as u64, n),
        detection_delay_s: Spread::of(&det),
        isolation_delay_s: Spread::of(&iso),
        false_alarms: AlarmRate::new(
            sum(&|s| s.false_alarms as f64) as u64,
            sum(&|s| s.healthy_armed_s) / 3600.0,
        ),
        false_isolations: AlarmRate::new(
            sum(&|s| s.false_isolations as f64) as u64,
            sum(&|s| s.armed_s) / 3600.0,
        ),
        miss_after_s,
    }
}

#[cfg(test)]
#[path = "recordings_tests.rs"]
mod tests;
