//! Files of the n-joint diagnosis's fitted model ([`RobotObserverModel`]): JSON, so that a user
//! can read the bands per joint and see which robot, URDF and rate they belong to. A file that is
//! not JSON, of another format, with a missing or mistyped field, or with settings the model
//! refuses is a clear error naming the file; the robot it was fitted on is checked when it is
//! used ([`RobotObserverModel::check`]), where the running robot is known.

use crate::robot_observer::RobotObserverModel;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The `format` every file carries; bumped whenever [`RobotObserverModel`] changes shape.
pub const FORMAT: &str = "ftc.robot-observer.v1";

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    format: String,
    /// How the bands were fitted (free text for the reader: seeds, motion, margin).
    fitted_on: String,
    model: RobotObserverModel,
}

pub fn save(path: &Path, model: &RobotObserverModel, fitted_on: &str) -> Result<(), String> {
    let f = File {
        format: FORMAT.into(),
        fitted_on: fitted_on.into(),
        model: model.clone(),
    };
    let text = serde_json::to_string_pretty(&f).map_err(|e| {
        format!(
            "cannot encode the diagnosis model for {}: {e}",
            path.display()
        )
    })?;
    std::fs::write(path, text + "\n").map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// Loads a model and its `fitted_on` note.
pub fn load(path: &Path) -> Result<(RobotObserverModel, String), String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read diagnosis model {}: {e}", path.display()))?;
    // The format first, so that a file of another version says so rather than which field of
    // this version it lacks.
    let format = serde_json::from_str::<serde_json::Value>(&text)
        .map_err(|e| format!("{} is not a JSON diagnosis model: {e}", path.display()))?
        .get("format")
        .and_then(|f| f.as_str().map(String::from));
    match format.as_deref() {
        Some(FORMAT) => {}
        Some(other) => {
            return Err(format!(
                "{} has format '{other}'; this build reads '{FORMAT}' (refit the bands)",
                path.display()
            ))
        }
        None => {
            return Err(format!(
                "{} has no \"format\" field: not an n-joint diagnosis model",
                path.display()
            ))
        }
    }
    let f: File = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let m = &f.model;
    let bad = |what: String| Err(format!("{}: {what}", path.display()));
    if m.bands.is_empty() || m.bands.len() > robot::MAX_JOINTS {
        return bad(format!(
            "{} joint bands; a robot has 1 to {}",
            m.bands.len(),
            robot::MAX_JOINTS
        ));
    }
    for (j, (lo, hi)) in m.bands.iter().enumerate() {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return bad(format!(
                "joint {} band [{lo}, {hi}] is not finite low < high",
                j + 1
            ));
        }
    }
    if !(m.rate_hz.is_finite() && m.rate_hz > 0.0) {
        return bad(format!("rate_hz = {} is not a positive rate", m.rate_hz));
    }
    Ok((f.model, f.fitted_on))
}

#[cfg(test)]
mod tests {
    use super::*;
    use robot::{Options, Robot};

    fn dir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("ftc-robot-model-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn model() -> RobotObserverModel {
        let r = Robot::shipped("ur5", &Options::default()).unwrap();
        let mut m = RobotObserverModel::uncalibrated(&r, 500.0);
        m.bands = (0..6).map(|j| (-0.1 - j as f64, 0.2 + j as f64)).collect();
        m
    }

    #[test]
    fn a_model_round_trips_exactly_with_its_note() {
        let d = dir("rt");
        let p = d.join("ur5.json");
        save(&p, &model(), "seeds 2–6").unwrap();
        let (m, note) = load(&p).unwrap();
        assert_eq!(m, model());
        assert_eq!(note, "seeds 2–6");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn bad_files_are_refused_naming_the_problem() {
        let d = dir("bad");
        let p = d.join("m.json");
        save(&p, &model(), "").unwrap();
        let good = std::fs::read_to_string(&p).unwrap();
        let cases: Vec<(String, &str)> = vec![
            ("FTCFDIM\0 binary".into(), "is not a JSON diagnosis model"),
            ("{}".into(), "no \"format\" field"),
            (
                good.replace(FORMAT, "ftc.robot-observer.v0"),
                "format 'ftc.robot-observer.v0'",
            ),
            (good.replace("\"k_o\"", "\"k_0\""), "k_0"),
            (good.replace("-0.1,", "\"low\","), "invalid type"),
            (good.replace("-0.1,", "0.5,"), "joint 1 band [0.5, 0.2]"),
            (good.replace("500.0", "-500.0"), "rate_hz = -500"),
            (
                good[..good.len() / 2].to_string(),
                "is not a JSON diagnosis model",
            ),
        ];
        for (text, want) in cases {
            std::fs::write(&p, &text).unwrap();
            let e = load(&p).unwrap_err();
            assert!(e.contains(want) && e.contains("m.json"), "{want}: {e}");
        }
        let e = load(&d.join("missing.json")).unwrap_err();
        assert!(e.contains("cannot read diagnosis model"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }
}
