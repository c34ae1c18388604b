//! An n-joint arm's ROS 2 bag read for a diagnosis: the joint states matched to a URDF's chain
//! by name, the commands, the rate from the stamps ([`to_bag`], what `supervisor robot replay`
//! and `fdi eval --recordings` both feed the observer), and the bag's ground truth if it has
//! one ([`read_bag_file`]).

use crate::robot_bag_truth::{parse_truth, GroundTruth, TRUTH_TOPIC};
use crate::ros2;
use anyhow::{bail, Context, Result};
use ipc_types::samples_v3::MAX_JOINTS;
use std::collections::BTreeMap;
use std::path::Path;

/// What the bag holds, in the URDF's joint order.
pub struct Bag {
    pub rate_hz: f64,
    pub q: Vec<[f64; MAX_JOINTS]>,
    pub qd: Vec<[f64; MAX_JOINTS]>,
    pub tau: Vec<[f64; MAX_JOINTS]>,
}

impl Bag {
    /// The time of tick k as the replay gives it to the fdi: on the rate's grid, not the
    /// stamps (which jitter in a real log).
    pub fn t(&self, k: usize) -> f64 {
        k as f64 * (1.0 / self.rate_hz)
    }
}

/// A bag's streams as [`read_bag_file`] found them, in file order.
#[derive(Debug, Default)]
pub struct BagFile {
    /// Log times (ns) of the joint states.
    pub stamps: Vec<u64>,
    pub states: Vec<ros2::JointState>,
    pub commands: Vec<ros2::Float64MultiArray>,
    /// None: the bag has no [`TRUTH_TOPIC`] (a real robot's log).
    pub truth: Option<GroundTruth>,
    /// Kinds of truth message this reader skipped.
    pub truth_skipped: Vec<String>,
    /// The file ends with its footer; false: torn (a writer that was killed), read up to the
    /// last complete chunk.
    pub complete: bool,
    /// Every topic of the file with its schema name, for the message that says which are
    /// missing.
    pub topics: BTreeMap<String, String>,
}

/// Reads the joint states on `joint_states`, the commands on `commands` and the ground truth of
/// `path`. A torn file is read up to its last complete chunk (`complete` false); a file that is
/// not MCAP, or whose messages do not decode as their types, is an error naming the file.
pub fn read_bag_file(path: &Path, joint_states: &str, commands: &str) -> Result<BagFile> {
    let data = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    if !data.starts_with(::mcap::MAGIC) {
        bail!(
            "{} is not an MCAP file (no MCAP magic at its start)",
            path.display()
        );
    }
    let mut f = BagFile {
        // Only a finished file ends with the magic after its footer.
        complete: data.len() > 2 * ::mcap::MAGIC.len() && data.ends_with(::mcap::MAGIC),
        ..Default::default()
    };
    let stream = ::mcap::MessageStream::new(&data)
        .with_context(|| format!("{}: a damaged MCAP file", path.display()))?;
    let mut truth = Vec::new();
    for m in stream {
        // A torn tail: every chunk before it is whole.
        let Ok(m) = m else {
            f.complete = false;
            break;
        };
        let topic = m.channel.topic.as_str();
        let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
        if !f.topics.contains_key(topic) {
            f.topics.insert(topic.to_string(), schema.to_string());
        }
        if topic == joint_states {
            f.stamps.push(m.log_time);
            f.states
                .push(ros2::decode_joint_state(&m.data).with_context(|| {
                    format!(
                        "{}: {topic} message {} as sensor_msgs/msg/JointState",
                        path.display(),
                        f.states.len()
                    )
                })?);
        } else if topic == commands {
            f.commands
                .push(ros2::decode_float64_multi_array(&m.data).with_context(|| {
                    format!(
                        "{}: {topic} message {} as std_msgs/msg/Float64MultiArray",
                        path.display(),
                        f.commands.len()
                    )
                })?);
        } else if topic == TRUTH_TOPIC {
            if schema != ros2::STRING_TYPE {
                bail!(
                    "{}: {TRUTH_TOPIC} is a {schema}, not the std_msgs/msg/String of the \
                     ground truth",
                    path.display()
                );
            }
            truth.push(ros2::decode_string(&m.data).with_context(|| {
                format!(
                    "{}: {TRUTH_TOPIC} message {} as std_msgs/msg/String",
                    path.display(),
                    truth.len()
                )
            })?);
        }
    }
    if !truth.is_empty() {
        let (t, skipped) =
            parse_truth(&truth).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        f.truth = Some(t);
        f.truth_skipped = skipped;
    }
    Ok(f)
}

/// A real log's stamps jitter; a sample more than this far off its period is a gap.
const PERIOD_TOLERANCE: f64 = 0.25;

/// The joint states and commands of `path` for the joints `names` (the URDF's chain) and the
/// rate from the stamps. Refuses, naming the problem, what would make a diagnosis of the bag
/// wrong: a missing joint, a command of another length, a gap, stamps that do not advance.
pub fn to_bag(
    path: &Path,
    js_topic: &str,
    ec_topic: &str,
    names: &[String],
    stamps: Vec<u64>,
    states: &[ros2::JointState],
    commands: &[ros2::Float64MultiArray],
) -> Result<Bag> {
    let n = names.len();
    let Some(first) = states.first() else {
        bail!(
            "{}: no {js_topic} messages (sensor_msgs/msg/JointState)",
            path.display()
        );
    };
    if states.len() < 2 {
        bail!(
            "{}: one {js_topic} message; a replay needs at least two",
            path.display()
        );
    }
    // A driver that leaves the names empty publishes in its own order: accepted only when the
    // count says it can be nothing else.
    let index: Vec<usize> = if first.name.is_empty() && first.position.len() == n {
        (0..n).collect()
    } else {
        names
            .iter()
            .map(|want| {
                first.name.iter().position(|h| h == want).with_context(|| {
                    format!(
                        "{}: {js_topic} has no joint named '{want}' (it has: {}); the robot's \
                         chain is {}",
                        path.display(),
                        first.name.join(", "),
                        names.join(", ")
                    )
                })
            })
            .collect::<Result<_>>()?
    };
    // Header stamps are the sensor's time; a bag without them falls back to the log time.
    let t: Vec<u64> = if states.iter().all(|s| s.header.stamp.ns() == 0) {
        stamps
    } else {
        states.iter().map(|s| s.header.stamp.ns()).collect()
    };
    // The mean of the periods near the median: a driver's stamps jitter around the period (the
    // median itself can sit a jitter away from it, the mean of them all does not) and a gap,
    // refused below, must not bias it.
    let periods: Vec<f64> = t.windows(2).map(|w| w[1] as f64 - w[0] as f64).collect();
    let mut sorted = periods.clone();
    sorted.sort_unstable_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let near: Vec<f64> = periods
        .iter()
        .copied()
        .filter(|p| (p - median).abs() <= PERIOD_TOLERANCE * median)
        .collect();
    let period = near.iter().sum::<f64>() / near.len().max(1) as f64;
    if period.is_nan() || period <= 0.0 {
        bail!("{}: the {js_topic} stamps do not advance", path.display());
    }
    let t0 = t[0];
    let rate_hz = (1e9 / period).round();
    for (k, w) in t.windows(2).enumerate() {
        let p = w[1] as f64 - w[0] as f64;
        if (p - period).abs() > PERIOD_TOLERANCE * period {
            bail!(
                "{}: {js_topic} message {} (at {:.4} s) comes {:.3} ms after the one before, \
                 against a period of {:.3} ms ({rate_hz} Hz): the replay needs one sample per \
                 period (a dropped sample or a pause in the log)",
                path.display(),
                k + 1,
                (w[1].saturating_sub(t0)) as f64 / 1e9,
                p / 1e6,
                period / 1e6
            );
        }
    }
    if commands.len() + 1 < states.len() {
        bail!(
            "{}: {} {ec_topic} messages for {} joint states: each state but the last needs its \
             command",
            path.display(),
            commands.len(),
            states.len()
        );
    }
    let mut bag = Bag {
        rate_hz,
        q: Vec::with_capacity(states.len()),
        qd: Vec::with_capacity(states.len()),
        tau: Vec::with_capacity(states.len()),
    };
    for (k, s) in states.iter().enumerate() {
        if s.name != first.name || s.position.len() != first.position.len() {
            bail!(
                "{}: {js_topic} message {k} names other joints than the first",
                path.display()
            );
        }
        if !s.name.is_empty() && s.position.len() != s.name.len() {
            bail!(
                "{}: {js_topic} message {k} has {} positions for {} names",
                path.display(),
                s.position.len(),
                s.name.len()
            );
        }
        if s.velocity.len() != s.position.len() {
            bail!(
                "{}: {js_topic} message {k} has {} velocities for {} positions: the observer \
                 needs both",
                path.display(),
                s.velocity.len(),
                s.position.len()
            );
        }
        let (mut q, mut qd) = ([0.0; MAX_JOINTS], [0.0; MAX_JOINTS]);
        for (j, &i) in index.iter().enumerate() {
            q[j] = s.position[i];
            qd[j] = s.velocity[i];
        }
        bag.q.push(q);
        bag.qd.push(qd);
    }
    for (k, c) in commands.iter().take(states.len()).enumerate() {
        if c.data.len() != n {
            bail!(
                "{}: {ec_topic} message {k} has {} values for the {n} joints {}",
                path.display(),
                c.data.len(),
                names.join(", ")
            );
        }
        let mut tau = [0.0; MAX_JOINTS];
        tau[..n].copy_from_slice(&c.data);
        bag.tau.push(tau);
    }
    Ok(bag)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot_bag_truth::TruthEvent;
    use sim::robot_loop::RobotTrace;

    /// `ticks` ticks of two joints at 1 kHz.
    fn trace(ticks: usize) -> RobotTrace {
        let col = |f: &dyn Fn(usize) -> f64| vec![(0..ticks).map(f).collect::<Vec<_>>(); 2];
        RobotTrace {
            t: (0..ticks).map(|k| k as f64 / 1000.0).collect(),
            q: col(&|k| k as f64),
            qd: col(&|_| 0.5),
            tau: col(&|k| -(k as f64)),
            effort: col(&|_| 0.0),
            ..Default::default()
        }
    }

    #[test]
    fn the_ground_truth_reads_back_in_time_order_and_a_torn_bag_up_to_its_last_chunk() {
        let dir = std::env::temp_dir().join(format!("ftc-bag-read-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("truth.mcap");
        let names = vec!["a".to_string(), "b".to_string()];
        let truth = GroundTruth {
            robot: "two".into(),
            joints: names.clone(),
            rate_hz: 1000.0,
            events: vec![
                TruthEvent::Fault {
                    t_s: 0.0105,
                    joint: 2,
                    name: "b".into(),
                    alpha: 0.5,
                },
                // After the last tick: written after it, at its own time.
                TruthEvent::Fault {
                    t_s: 99.0,
                    joint: 1,
                    name: "a".into(),
                    alpha: 0.3,
                },
            ],
        };
        crate::robot_bag::write_robot_bag_with(&p, &names, &trace(20_000), Some(&truth)).unwrap();
        let f = read_bag_file(&p, ros2::JOINT_STATES, ros2::EFFORT_COMMAND).unwrap();
        assert!(f.complete);
        assert_eq!((f.states.len(), f.commands.len()), (20_000, 20_000));
        assert_eq!(f.truth.as_ref(), Some(&truth));
        assert_eq!(f.topics[TRUTH_TOPIC], ros2::STRING_TYPE);
        // The file is in log time order, the truth included.
        let data = std::fs::read(&p).unwrap();
        let times: Vec<u64> = ::mcap::MessageStream::new(&data)
            .unwrap()
            .map(|m| m.unwrap().log_time)
            .collect();
        assert!(times.windows(2).all(|w| w[0] <= w[1]));
        let bag = to_bag(
            &p,
            ros2::JOINT_STATES,
            ros2::EFFORT_COMMAND,
            &names,
            f.stamps,
            &f.states,
            &f.commands,
        )
        .unwrap();
        assert_eq!(
            (bag.rate_hz, bag.q.len(), bag.t(1500)),
            (1000.0, 20_000, 1.5)
        );

        // Cut inside the last chunks, as a killed writer leaves it: whole chunks only.
        let torn = dir.join("torn.mcap");
        std::fs::write(&torn, &data[..data.len() * 2 / 3]).unwrap();
        let t = read_bag_file(&torn, ros2::JOINT_STATES, ros2::EFFORT_COMMAND).unwrap();
        assert!(!t.complete);
        assert!(
            t.states.len() > 1000 && t.states.len() < 20_000,
            "{} states",
            t.states.len()
        );
        assert_eq!(t.states[..], f.states[..t.states.len()]);
        // Not MCAP at all.
        let e = read_bag_file(&dir.join("truth.mcap").with_extension("x"), "", "")
            .err()
            .unwrap();
        assert!(e.to_string().contains("cannot read"), "{e}");
        std::fs::write(dir.join("text.mcap"), "hello").unwrap();
        let e = read_bag_file(&dir.join("text.mcap"), "", "").err().unwrap();
        assert!(e.to_string().contains("is not an MCAP file"), "{e}");
    }
}
