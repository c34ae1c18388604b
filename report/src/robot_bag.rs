//! An n-joint in-process run (`supervisor robot sim --record FILE.mcap`) as a ROS 2 bag: the same
//! standard topics as the stack's recording.mcap, for any arm's joints, so that `rosbags`,
//! `ros2 bag` or Foxglove open it.
//!
//! - `/joint_states` (`sensor_msgs/msg/JointState`): the URDF's joint names, the measured
//!   position and velocity at each tick, and as effort what the drives delivered over the tick
//!   that ended there;
//! - `/effort_command` (`std_msgs/msg/Float64MultiArray`): the command sent for the tick.
//!
//! Stamps are the run's simulated time (ns from 0), not wall time: the run is not in real time.

use crate::robot_bag_truth::{GroundTruth, TruthEvent, TRUTH_TOPIC};
use crate::ros2;
use anyhow::{Context, Result};
use sim::robot_loop::RobotTrace;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

/// Writes `trace` to `path`; returns the messages written per topic.
pub fn write_robot_bag(path: &Path, joint_names: &[String], trace: &RobotTrace) -> Result<u64> {
    write_robot_bag_with(path, joint_names, trace, None)
}

/// [`write_robot_bag`] with the run's ground truth on [`TRUTH_TOPIC`] (docs/INTERFACES.md): its
/// `recording` message with the first tick, each event at its onset (log time) before the first
/// tick at or after it, an event after the last tick after it.
pub fn write_robot_bag_with(
    path: &Path,
    joint_names: &[String],
    trace: &RobotTrace,
    truth: Option<&GroundTruth>,
) -> Result<u64> {
    let n = joint_names.len();
    if trace.q.len() != n || trace.tau.len() != n {
        anyhow::bail!(
            "the trace has {} joints, the robot {n} names",
            trace.q.len()
        );
    }
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = ::mcap::WriteOptions::new()
        .compression(Some(::mcap::Compression::Zstd))
        .profile("ros2")
        .create(BufWriter::new(file))?;
    let meta = BTreeMap::from([("offered_qos_profiles".to_string(), String::new())]);
    let js = w.add_schema(
        ros2::JOINT_STATE_TYPE,
        "ros2msg",
        ros2::JOINT_STATE_MSGDEF.as_bytes(),
    )?;
    let js = w.add_channel(js, ros2::JOINT_STATES, "cdr", &meta)?;
    let ec = w.add_schema(
        ros2::FLOAT64_MULTI_ARRAY_TYPE,
        "ros2msg",
        ros2::FLOAT64_MULTI_ARRAY_MSGDEF.as_bytes(),
    )?;
    let ec = w.add_channel(ec, ros2::EFFORT_COMMAND, "cdr", &meta)?;
    let gt = match truth {
        Some(_) => {
            let s = w.add_schema(ros2::STRING_TYPE, "ros2msg", ros2::STRING_MSGDEF.as_bytes())?;
            Some(w.add_channel(s, TRUTH_TOPIC, "cdr", &meta)?)
        }
        None => None,
    };
    // The truth's messages in the order they are written: the header first.
    let mut pending = truth
        .map(|g| std::iter::once(g.header()).chain(g.events.iter().cloned()))
        .into_iter()
        .flatten()
        .peekable();
    let mut gt_seq = 0u32;
    // A time in s as log time (ns); a negative one at 0.
    let ns = |t: f64| (t.max(0.0) * 1e9).round() as u64;
    let mut floor: Option<u64> = None;
    let mut write_truth =
        |w: &mut ::mcap::Writer<BufWriter<std::fs::File>>, e: &TruthEvent, at: u64| -> Result<()> {
            let Some(ch) = gt else { return Ok(()) };
            let mut buf = Vec::new();
            ros2::encode_string(&serde_json::to_string(e)?, &mut buf)?;
            w.write_to_known_channel(
                &::mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: gt_seq,
                    log_time: at,
                    publish_time: at,
                },
                &buf,
            )?;
            gt_seq += 1;
            Ok(())
        };
    let names: Vec<&str> = joint_names.iter().map(|s| s.as_str()).collect();
    let (mut q, mut qd, mut eff, mut tau) =
        (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut buf = Vec::new();
    for (k, t) in trace.t.iter().enumerate() {
        for j in 0..n {
            q[j] = trace.q[j][k];
            qd[j] = trace.qd[j][k];
            eff[j] = trace.effort[j][k];
            tau[j] = trace.tau[j][k];
        }
        let stamp = (t * 1e9).round() as u64;
        // The header goes with the first tick; an event before the first tick at its onset.
        while let Some(e) =
            pending.next_if(|e| matches!(e, TruthEvent::Recording { .. }) || e.t_s() <= *t)
        {
            // At its onset, but never before a tick already written: the file stays in log
            // time order.
            let at = if matches!(e, TruthEvent::Recording { .. }) {
                stamp
            } else {
                floor.unwrap_or(stamp).max(ns(e.t_s()))
            };
            write_truth(&mut w, &e, at)?;
        }
        floor = Some(stamp);
        let header = |channel_id, sequence| ::mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: stamp,
            publish_time: stamp,
        };
        ros2::encode_joint_state_of(stamp, &names, &q, &qd, &eff, &mut buf)?;
        w.write_to_known_channel(&header(js, k as u32), &buf)?;
        ros2::encode_effort_command_of(&tau, &mut buf)?;
        w.write_to_known_channel(&header(ec, k as u32), &buf)?;
    }
    for e in pending {
        write_truth(&mut w, &e, floor.unwrap_or(0).max(ns(e.t_s())))?;
    }
    w.finish()?;
    Ok(trace.t.len() as u64)
}

/// What [`read_topics`] returns: (log times ns, joint states, commands), in file order.
pub type BagStreams = (
    Vec<u64>,
    Vec<ros2::JointState>,
    Vec<ros2::Float64MultiArray>,
);

/// Reads the `/joint_states` and `/effort_command` of such a bag back with this crate's own
/// decoder.
pub fn read_robot_bag(path: &Path) -> Result<BagStreams> {
    read_topics(path, ros2::JOINT_STATES, ros2::EFFORT_COMMAND)
}

/// As [`read_robot_bag`], from any bag: its `sensor_msgs/msg/JointState` topic `joint_states`
/// and its `std_msgs/msg/Float64MultiArray` topic `commands`. A message that does not decode
/// as its type is an error naming the topic and the message's place in the file.
pub fn read_topics(path: &Path, joint_states: &str, commands: &str) -> Result<BagStreams> {
    let data = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    if !data.starts_with(::mcap::MAGIC) {
        anyhow::bail!(
            "{} is not an MCAP file (no MCAP magic at its start)",
            path.display()
        );
    }
    let (mut stamps, mut states, mut cmds) = (Vec::new(), Vec::new(), Vec::new());
    let stream = ::mcap::MessageStream::new(&data)
        .with_context(|| format!("{}: a damaged MCAP file", path.display()))?;
    for m in stream {
        let m = m.with_context(|| format!("{}: a damaged MCAP record", path.display()))?;
        let topic = m.channel.topic.as_str();
        if topic == joint_states {
            stamps.push(m.log_time);
            states.push(ros2::decode_joint_state(&m.data).with_context(|| {
                format!(
                    "{}: {topic} message {} as sensor_msgs/msg/JointState",
                    path.display(),
                    states.len()
                )
            })?);
        } else if topic == commands {
            cmds.push(ros2::decode_float64_multi_array(&m.data).with_context(|| {
                format!(
                    "{}: {topic} message {} as std_msgs/msg/Float64MultiArray",
                    path.display(),
                    cmds.len()
                )
            })?);
        }
    }
    Ok((stamps, states, cmds))
}
