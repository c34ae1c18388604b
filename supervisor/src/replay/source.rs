//! What `supervisor replay` feeds the fdi: the ticks of a recording, read from the stack's own
//! channels (`/state`, `/torque`, `/fdi`: every field, bit for bit) or from a ROS 2 bag's
//! `sensor_msgs/msg/JointState` and `std_msgs/msg/Float64MultiArray` topics (a bag someone
//! else's robot wrote, or the stack's own through its ROS 2 channels).
//!
//! Every problem with the file is one line naming the file and what is wrong; a torn file (its
//! writer killed, its last chunk cut) is read up to its last complete chunk.

use anyhow::{anyhow, bail, Context};
use ipc_types::{FdiSample, Header, StateSample, TorqueSample, DT, NO_TICK};
use report::ros2;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

/// Which streams of the file to replay.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum From {
    /// The stack's own channels when the file has them, else the ROS 2 topics.
    Auto,
    /// The stack's `/state`, `/torque` and `/fdi` channels.
    Stack,
    /// The ROS 2 joint-state and effort-command topics.
    Ros2,
}

/// Where the ROS 2 streams are and how their joints map onto the stack's.
#[derive(Debug, Clone)]
pub struct Ros2Topics {
    pub joint_states: String,
    pub effort_command: String,
    /// The bag's names of the stack's joints 1 and 2, in that order. The command's `data` is
    /// taken in this order too (a Float64MultiArray carries no names).
    pub joints: Vec<String>,
}

/// One tick as recorded.
#[derive(Debug, Clone, Copy)]
pub struct Tick {
    pub state: StateSample,
    pub torque: Option<TorqueSample>,
    /// The recorded fdi's output, to compare with (none in a foreign bag).
    pub fdi: Option<FdiSample>,
}

#[derive(Debug, Clone)]
pub struct Recorded {
    pub ticks: Vec<Tick>,
    /// "stack" or "ros2".
    pub streams: &'static str,
    /// The file had its footer (false: read up to its last complete chunk).
    pub complete: bool,
    /// The recording's fdi variant and ftc rule (its `run` metadata), when it says.
    pub facts: BTreeMap<String, String>,
}

/// A message of a stream that matters, in file order.
struct Msg {
    topic: String,
    encoding: String,
    log_time: u64,
    data: Vec<u8>,
}

/// Reads `path` into ticks.
pub fn read(path: &Path, from: From, topics: &Ros2Topics) -> anyhow::Result<Recorded> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {name}"))?;
    if bytes.len() < 8 || &bytes[..8] != b"\x89MCAP0\r\n" {
        bail!("{name}: not an MCAP file (no MCAP magic at its start)");
    }
    let complete = bytes.len() > 16 && bytes.ends_with(b"\x89MCAP0\r\n");
    let stream =
        ::mcap::MessageStream::new(&bytes).map_err(|e| anyhow!("{name}: not an MCAP file: {e}"))?;
    let mut msgs = vec![];
    let mut topics_seen: BTreeMap<String, String> = BTreeMap::new();
    for m in stream {
        // A torn tail: everything before it is whole (chunks are written whole).
        let Ok(m) = m else { break };
        let schema = m
            .channel
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        topics_seen.entry(m.channel.topic.clone()).or_insert(schema);
        msgs.push(Msg {
            topic: m.channel.topic.clone(),
            encoding: m.channel.message_encoding.clone(),
            log_time: m.log_time,
            data: m.data.into_owned(),
        });
    }
    let facts = run_facts(&bytes);
    let has_stack = msgs
        .iter()
        .any(|m| m.topic == "/state" && m.encoding == "json");
    let use_stack = match from {
        From::Stack if !has_stack => bail!(
            "{name}: no /state channel of the stack (topics: {}); use --from ros2",
            list(&topics_seen)
        ),
        From::Stack => true,
        From::Ros2 => false,
        From::Auto => has_stack,
    };
    let ticks = if use_stack {
        stack_ticks(&name, &msgs)?
    } else {
        let mut ticks = ros2_ticks(&name, &msgs, &topics_seen, topics)?;
        if has_stack {
            // The stack's own recording read through its ROS 2 topics: its /fdi outputs are
            // still the ones to compare with.
            let own = stack_ticks(&name, &msgs)?;
            for (t, o) in ticks.iter_mut().zip(&own) {
                t.fdi = o.fdi.filter(|f| f.header.tick == t.state.header.tick);
            }
        }
        ticks
    };
    if ticks.is_empty() {
        bail!("{name}: no complete tick in the file");
    }
    Ok(Recorded {
        ticks,
        streams: if use_stack { "stack" } else { "ros2" },
        complete,
        facts,
    })
}

fn list(t: &BTreeMap<String, String>) -> String {
    if t.is_empty() {
        return "none".into();
    }
    t.iter()
        .map(|(k, v)| {
            if v.is_empty() {
                k.clone()
            } else {
                format!("{k} ({v})")
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The `run` metadata record of a stack recording (absent in a foreign bag).
fn run_facts(bytes: &[u8]) -> BTreeMap<String, String> {
    let Ok(records) = ::mcap::read::LinearReader::new(bytes) else {
        return BTreeMap::new();
    };
    for r in records {
        match r {
            Ok(::mcap::records::Record::Metadata(m)) if m.name == "run" => return m.metadata,
            Ok(_) => {}
            Err(_) => break,
        }
    }
    BTreeMap::new()
}

// --- the stack's own channels -------------------------------------------------------------

fn field<'a>(v: &'a Value, path: &str) -> Option<&'a Value> {
    path.split('.').try_fold(v, |cur, p| cur.get(p))
}

struct Json<'a> {
    v: &'a Value,
    name: &'a str,
    index: usize,
    topic: &'a str,
}

impl Json<'_> {
    fn missing(&self, p: &str) -> anyhow::Error {
        anyhow!(
            "{}: message {} on {}: no field '{p}' of the right type",
            self.name,
            self.index,
            self.topic
        )
    }
    fn u(&self, p: &str) -> anyhow::Result<u64> {
        field(self.v, p)
            .and_then(Value::as_u64)
            .ok_or_else(|| self.missing(p))
    }
    fn u32(&self, p: &str) -> anyhow::Result<u32> {
        Ok(self.u(p)? as u32)
    }
    fn f(&self, p: &str) -> anyhow::Result<f64> {
        field(self.v, p)
            .and_then(Value::as_f64)
            .ok_or_else(|| self.missing(p))
    }
    fn f2(&self, p: &str) -> anyhow::Result<[f64; 2]> {
        let a = field(self.v, p)
            .and_then(Value::as_array)
            .filter(|a| a.len() == 2)
            .ok_or_else(|| self.missing(p))?;
        match (a[0].as_f64(), a[1].as_f64()) {
            (Some(x), Some(y)) => Ok([x, y]),
            _ => Err(self.missing(p)),
        }
    }
    fn header(&self) -> anyhow::Result<Header> {
        Ok(Header {
            layout_version: self.u32("header.layout_version")?,
            instance: self.u32("header.instance")?,
            tick: self.u("header.tick")?,
            stamp_ns: self.u("header.stamp_ns")?,
        })
    }
}

fn state_of(j: &Json) -> anyhow::Result<StateSample> {
    Ok(StateSample {
        header: j.header()?,
        deadline_ns: j.u("deadline_ns")?,
        wake_ns: j.u("wake_ns")?,
        t: j.f("t")?,
        q: j.f2("q")?,
        qd: j.f2("qd")?,
        tau_cmd_prev: j.f2("tau_cmd_prev")?,
        tau_applied_prev: j.f2("tau_applied_prev")?,
        fault_alpha: j.f2("fault_alpha")?,
        torque_tick_prev: j.u("torque_tick_prev")?,
        deadline_misses: j.u("deadline_misses")?,
        safety_mode: j.u("safety_mode")?,
        compute_ns: j.u("compute_ns")?,
        rtt_prev_ns: j.u("rtt_prev_ns")?,
        q_true: j.f2("q_true")?,
        qd_true: j.f2("qd_true")?,
    })
}

fn torque_of(j: &Json) -> anyhow::Result<TorqueSample> {
    Ok(TorqueSample {
        header: j.header()?,
        state_stamp_ns: j.u("state_stamp_ns")?,
        tau: j.f2("tau")?,
        q_ref: j.f2("q_ref")?,
        qd_ref: j.f2("qd_ref")?,
        kp: j.f2("kp")?,
        ki: j.f2("ki")?,
        kv: j.f2("kv")?,
        comp: j.f2("comp")?,
        gains_seq: j.u("gains_seq")?,
        compute_ns: j.u("compute_ns")?,
    })
}

fn fdi_of(j: &Json) -> anyhow::Result<FdiSample> {
    Ok(FdiSample {
        header: j.header()?,
        state_stamp_ns: j.u("state_stamp_ns")?,
        r_q: j.f2("r_q")?,
        r_qd: j.f2("r_qd")?,
        r_q_dot: j.f2("r_q_dot")?,
        f_hat: j.f2("f_hat")?,
        alpha_hat: j.f2("alpha_hat")?,
        alarm: j.u32("alarm")?,
        isolated_joint: j.u32("isolated_joint")?,
        detection_tick: j.u("detection_tick")?,
        valid: j.u32("valid")?,
        method: j.u32("method")?,
        compute_ns: j.u("compute_ns")?,
    })
}

fn stack_ticks(name: &str, msgs: &[Msg]) -> anyhow::Result<Vec<Tick>> {
    let mut ticks: Vec<Tick> = vec![];
    for (index, m) in msgs.iter().enumerate() {
        let topic = m.topic.as_str();
        if m.encoding != "json" || !matches!(topic, "/state" | "/torque" | "/fdi") {
            continue;
        }
        let v: Value = serde_json::from_slice(&m.data)
            .map_err(|e| anyhow!("{name}: message {index} on {topic} is not JSON: {e}"))?;
        let j = Json {
            v: &v,
            name,
            index,
            topic,
        };
        // A tick's /torque and /fdi follow its /state (the recorder's order).
        match topic {
            "/state" => ticks.push(Tick {
                state: state_of(&j)?,
                torque: None,
                fdi: None,
            }),
            "/torque" => {
                let t = torque_of(&j)?;
                if let Some(last) = ticks
                    .last_mut()
                    .filter(|l| l.state.header.tick == t.header.tick)
                {
                    last.torque = Some(t);
                }
            }
            _ => {
                let f = fdi_of(&j)?;
                if let Some(last) = ticks
                    .last_mut()
                    .filter(|l| l.state.header.tick == f.header.tick)
                {
                    last.fdi = Some(f);
                }
            }
        }
    }
    Ok(ticks)
}

// --- ROS 2 topics -------------------------------------------------------------------------

/// How far the median step between joint states may be from the stack's 10 ms (0.5 %).
const RATE_TOLERANCE: f64 = 0.005;

fn ros2_ticks(
    name: &str,
    msgs: &[Msg],
    seen: &BTreeMap<String, String>,
    t: &Ros2Topics,
) -> anyhow::Result<Vec<Tick>> {
    for (topic, ty, flag) in [
        (&t.joint_states, ros2::JOINT_STATE_TYPE, "--joint-states"),
        (
            &t.effort_command,
            ros2::FLOAT64_MULTI_ARRAY_TYPE,
            "--effort-command",
        ),
    ] {
        match seen.get(topic) {
            None => bail!(
                "{name}: no topic '{topic}' (topics: {}); name it with {flag}",
                list(seen)
            ),
            Some(s) if s != ty => bail!("{name}: topic '{topic}' is {s}, not {ty}"),
            _ => {}
        }
    }
    if t.joints.len() != 2 {
        bail!(
            "--joints names {} joints ({}); the stack's arm has 2",
            t.joints.len(),
            t.joints.join(",")
        );
    }
    // In log-time order (a bag's writer may interleave topics); a stable sort keeps a
    // recording's order where stamps tie.
    let mut order: Vec<&Msg> = msgs
        .iter()
        .filter(|m| m.topic == t.joint_states || m.topic == t.effort_command)
        .collect();
    order.sort_by_key(|m| m.log_time);
    let mut ticks: Vec<Tick> = vec![];
    let mut index: Option<[usize; 2]> = None;
    let mut stamps: Vec<u64> = vec![];
    for (n, m) in order.iter().enumerate() {
        if m.topic == t.joint_states {
            let js = ros2::decode_joint_state(&m.data)
                .map_err(|e| anyhow!("{name}: message {n} on {}: {e}", m.topic))?;
            let idx = match index {
                Some(i) => i,
                None => {
                    let find = |j: &String| js.name.iter().position(|x| x == j);
                    match (find(&t.joints[0]), find(&t.joints[1])) {
                        (Some(a), Some(b)) => *index.insert([a, b]),
                        _ => bail!(
                            "{name}: {} names the joints [{}], not {} (set --joints)",
                            m.topic,
                            js.name.join(", "),
                            t.joints.join(",")
                        ),
                    }
                }
            };
            let need = idx[0].max(idx[1]) + 1;
            if js.position.len() < need || js.velocity.len() < need {
                bail!(
                    "{name}: message {n} on {}: {} positions and {} velocities for {} names",
                    m.topic,
                    js.position.len(),
                    js.velocity.len(),
                    js.name.len()
                );
            }
            let k = ticks.len() as u64;
            let pick = |v: &[f64]| [v[idx[0]], v[idx[1]]];
            let stamp = js.header.stamp.ns();
            stamps.push(stamp);
            let prev_tau = ticks.last().and_then(|l| l.torque).map(|t| t.tau);
            let state = StateSample {
                header: Header {
                    stamp_ns: stamp,
                    ..Header::new(k, 0)
                },
                deadline_ns: stamp,
                wake_ns: stamp,
                t: k as f64 * DT,
                q: pick(&js.position),
                qd: pick(&js.velocity),
                tau_cmd_prev: prev_tau.unwrap_or_default(),
                tau_applied_prev: if js.effort.len() >= need {
                    pick(&js.effort)
                } else {
                    [0.0; 2]
                },
                torque_tick_prev: if prev_tau.is_some() { k - 1 } else { NO_TICK },
                ..Default::default()
            };
            ticks.push(Tick {
                state,
                torque: None,
                fdi: None,
            });
        } else {
            let c = ros2::decode_float64_multi_array(&m.data)
                .map_err(|e| anyhow!("{name}: message {n} on {}: {e}", m.topic))?;
            if c.data.len() < 2 {
                bail!(
                    "{name}: message {n} on {}: {} values, the arm has 2 joints",
                    m.topic,
                    c.data.len()
                );
            }
            // The command answers the newest state.
            if let Some(last) = ticks.last_mut() {
                last.torque = Some(TorqueSample {
                    header: Header {
                        stamp_ns: m.log_time,
                        ..Header::new(last.state.header.tick, 0)
                    },
                    state_stamp_ns: last.state.header.stamp_ns,
                    tau: [c.data[0], c.data[1]],
                    comp: [1.0; 2],
                    ..Default::default()
                });
            }
        }
    }
    check_rate(name, &t.joint_states, &stamps)?;
    Ok(ticks)
}

/// The joint states must come at the stack's rate: the fdi's models are discrete at 10 ms.
fn check_rate(name: &str, topic: &str, stamps: &[u64]) -> anyhow::Result<()> {
    if stamps.len() < 3 {
        return Ok(());
    }
    let mut steps: Vec<i64> = stamps
        .windows(2)
        .map(|w| w[1] as i64 - w[0] as i64)
        .collect();
    steps.sort_unstable();
    let median = steps[steps.len() / 2] as f64 * 1e-9;
    if (median - DT).abs() > RATE_TOLERANCE * DT {
        bail!(
            "{name}: {topic} comes at {:.1} Hz (median step {:.3} ms); the stack runs at {:.0} Hz: \
             resample the bag to {:.0} ms steps",
            1.0 / median,
            median * 1e3,
            1.0 / DT,
            DT * 1e3
        );
    }
    Ok(())
}
