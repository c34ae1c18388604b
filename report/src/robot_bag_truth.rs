//! The ground truth of a simulated n-joint run, carried in its ROS 2 bag so that a diagnosis can
//! be scored on the recording alone (`fdi eval --recordings DIR`): topic [`TRUTH_TOPIC`], type
//! `std_msgs/msg/String`, each message's `data` one JSON object with a `kind`.
//!
//! - `recording` (first, at the first tick's time): the schema, the robot, its joint names, the
//!   rate and how many events follow. Its presence is what tells a simulated healthy run (ground
//!   truth: nothing happened) from a real robot's log (no ground truth at all).
//! - `fault` (joint 1-based, α, onset `t_s`): eq. (4) from `t_s` on, the drive delivering
//!   (1 − α) of its command.
//! - `payload`, `contact`, `encoder_spike`, `friction_drift`: the nuisances the plant was given
//!   (not faults: a diagnosis that isolates a joint for one of them misdiagnoses).
//!
//! Each event is logged at its onset, in the file's time order (before the first tick at or
//! after it). A String in CDR rather than a schemaless JSON channel: the bag stays a ROS 2 bag
//! whose every topic `rosbags`, `ros2 bag` and Foxglove decode (they skip or refuse a channel
//! that is not CDR), at the cost of a JSON parse of a few messages per run.

use serde::{Deserialize, Serialize};
use sim::robot_loop::RobotLoopConfig;

pub const TRUTH_TOPIC: &str = "/ftc/faults";
/// The `schema` of the `recording` message; a reader refuses another.
pub const TRUTH_SCHEMA: &str = "ftc.faults.v1";

/// One message of [`TRUTH_TOPIC`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TruthEvent {
    Recording {
        schema: String,
        robot: String,
        joints: Vec<String>,
        rate_hz: f64,
        /// Events after this message.
        events: usize,
    },
    Fault {
        t_s: f64,
        /// 1-based, as `--fault JOINT:ALPHA@T` names it.
        joint: usize,
        name: String,
        alpha: f64,
    },
    Payload {
        t_s: f64,
        mass_kg: f64,
        /// In the tip frame (m).
        com: [f64; 3],
    },
    Contact {
        t_s: f64,
        /// At the tip, root frame (N).
        force: [f64; 3],
        duration_s: f64,
    },
    EncoderSpike {
        t_s: f64,
        joint: usize,
        name: String,
        rad: f64,
    },
    FrictionDrift {
        t_s: f64,
        /// Relative change reached at `over_s`.
        change: f64,
        over_s: f64,
    },
}

/// The kinds a reader of [`TRUTH_SCHEMA`] knows; a message of another kind is skipped, not an
/// error, so that a later writer's additions do not make old readers refuse its bags.
pub const KNOWN_KINDS: [&str; 6] = [
    "recording",
    "fault",
    "payload",
    "contact",
    "encoder_spike",
    "friction_drift",
];

impl TruthEvent {
    /// When it happens (s from the run's start); the `recording` message at 0.
    pub fn t_s(&self) -> f64 {
        match self {
            Self::Recording { .. } => 0.0,
            Self::Fault { t_s, .. }
            | Self::Payload { t_s, .. }
            | Self::Contact { t_s, .. }
            | Self::EncoderSpike { t_s, .. }
            | Self::FrictionDrift { t_s, .. } => *t_s,
        }
    }
}

/// A run's ground truth: the `recording` message and the events, in time order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GroundTruth {
    pub robot: String,
    pub joints: Vec<String>,
    pub rate_hz: f64,
    pub events: Vec<TruthEvent>,
}

impl GroundTruth {
    /// What the plant of `cfg` is told to do, for the robot `robot` with the joints `names`.
    pub fn of_run(robot: &str, names: &[String], cfg: &RobotLoopConfig) -> Self {
        let name = |j: usize| names.get(j).cloned().unwrap_or_default();
        let p = &cfg.plant;
        let mut events: Vec<TruthEvent> = p
            .faults
            .iter()
            .map(|f| TruthEvent::Fault {
                t_s: f.start_s,
                joint: f.joint + 1,
                name: name(f.joint),
                alpha: f.alpha,
            })
            .collect();
        events.extend(p.payload.iter().map(|m| TruthEvent::Payload {
            t_s: m.start_s,
            mass_kg: m.mass_kg,
            com: m.com,
        }));
        let nu = &p.nuisance;
        events.extend(nu.contacts.iter().map(|c| TruthEvent::Contact {
            t_s: c.start_s,
            force: c.force,
            duration_s: c.duration_s,
        }));
        events.extend(nu.spikes.iter().map(|s| TruthEvent::EncoderSpike {
            t_s: s.at_s,
            joint: s.joint + 1,
            name: name(s.joint),
            rad: s.rad,
        }));
        events.extend(nu.friction_drift.iter().map(|d| TruthEvent::FrictionDrift {
            t_s: 0.0,
            change: d.change,
            over_s: d.over_s,
        }));
        // Stable: events at one time keep the order above.
        events.sort_by(|a, b| a.t_s().total_cmp(&b.t_s()));
        Self {
            robot: robot.to_string(),
            joints: names.to_vec(),
            rate_hz: p.rate_hz,
            events,
        }
    }

    /// The opening message.
    pub fn header(&self) -> TruthEvent {
        TruthEvent::Recording {
            schema: TRUTH_SCHEMA.into(),
            robot: self.robot.clone(),
            joints: self.joints.clone(),
            rate_hz: self.rate_hz,
            events: self.events.len(),
        }
    }

    /// The faults, in onset order.
    pub fn faults(&self) -> impl Iterator<Item = (f64, usize, f64)> + '_ {
        self.events.iter().filter_map(|e| match e {
            TruthEvent::Fault {
                t_s, joint, alpha, ..
            } => Some((*t_s, *joint, *alpha)),
            _ => None,
        })
    }
}

/// Reads the messages of [`TRUTH_TOPIC`] (their `data`, in file order) back into a ground
/// truth; the names of skipped unknown kinds beside it. The first message must be the
/// `recording` one of this schema.
pub fn parse_truth(messages: &[String]) -> Result<(GroundTruth, Vec<String>), String> {
    let mut out = GroundTruth::default();
    let mut skipped = Vec::new();
    for (i, m) in messages.iter().enumerate() {
        let v: serde_json::Value = serde_json::from_str(m)
            .map_err(|e| format!("{TRUTH_TOPIC} message {i} is not JSON: {e}"))?;
        let kind = v
            .get("kind")
            .and_then(|k| k.as_str())
            .unwrap_or("")
            .to_string();
        if !KNOWN_KINDS.contains(&kind.as_str()) {
            skipped.push(kind);
            continue;
        }
        let e: TruthEvent = serde_json::from_value(v)
            .map_err(|e| format!("{TRUTH_TOPIC} message {i} ({kind}): {e}"))?;
        match (i, e) {
            (
                0,
                TruthEvent::Recording {
                    schema,
                    robot,
                    joints,
                    rate_hz,
                    ..
                },
            ) => {
                if schema != TRUTH_SCHEMA {
                    return Err(format!(
                        "{TRUTH_TOPIC} is of schema '{schema}', this reader knows \
                         '{TRUTH_SCHEMA}'"
                    ));
                }
                (out.robot, out.joints, out.rate_hz) = (robot, joints, rate_hz);
            }
            (0, _) => {
                return Err(format!(
                    "{TRUTH_TOPIC} does not open with its 'recording' message"
                ))
            }
            (_, TruthEvent::Recording { .. }) => {
                return Err(format!(
                    "{TRUTH_TOPIC} message {i}: a second 'recording' message"
                ))
            }
            (_, e) => out.events.push(e),
        }
    }
    Ok((out, skipped))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_event_survives_its_json_and_a_foreign_kind_is_skipped() {
        let t = GroundTruth {
            robot: "panda".into(),
            joints: vec!["a".into(), "b".into()],
            rate_hz: 1000.0,
            events: vec![
                TruthEvent::FrictionDrift {
                    t_s: 0.0,
                    change: -0.3,
                    over_s: 12.0,
                },
                TruthEvent::Fault {
                    t_s: 0.1 + 0.2,
                    joint: 2,
                    name: "b".into(),
                    alpha: 0.5,
                },
                TruthEvent::Payload {
                    t_s: 4.0,
                    mass_kg: 0.6,
                    com: [0.0; 3],
                },
                TruthEvent::Contact {
                    t_s: 5.0,
                    force: [0.0, 0.0, -20.0],
                    duration_s: 0.2,
                },
                TruthEvent::EncoderSpike {
                    t_s: 6.0,
                    joint: 1,
                    name: "a".into(),
                    rad: 3.5e-3,
                },
            ],
        };
        let mut msgs: Vec<String> = std::iter::once(t.header())
            .chain(t.events.iter().cloned())
            .map(|e| serde_json::to_string(&e).unwrap())
            .collect();
        assert!(msgs[2].contains(r#""kind":"fault""#), "{}", msgs[2]);
        msgs.push(r#"{"kind":"later_addition","x":1}"#.into());
        let (back, skipped) = parse_truth(&msgs).unwrap();
        assert_eq!(back, t);
        assert_eq!(skipped, ["later_addition"]);
        assert_eq!(back.faults().collect::<Vec<_>>(), [(0.1 + 0.2, 2, 0.5)]);
        let e = parse_truth(&msgs[1..]).unwrap_err();
        assert!(e.contains("does not open with its 'recording'"), "{e}");
        let e = parse_truth(&["{".into()]).unwrap_err();
        assert!(e.contains("message 0 is not JSON"), "{e}");
        let bad = msgs[0].replace(TRUTH_SCHEMA, "ftc.faults.v9");
        assert!(parse_truth(&[bad]).unwrap_err().contains("ftc.faults.v9"));
    }
}
