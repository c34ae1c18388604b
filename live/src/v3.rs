//! The n-joint stack (wire contract v3, `supervisor robot run`): subscribes to its v3 services
//! and serves them as `/joint_states`, `/torque`, `/fdi` and `/gains`, every joint array cut to
//! the arm's n joints (the wire's 8 slots would show a Panda as an 8-joint arm with a dead
//! joint). Every sample is checked with `ipc_types::validate_v3` against the n and the rate the
//! view was started for, as the stack's own receivers check them; a refused sample is counted,
//! never forwarded.

use crate::protocol::ChannelInfo;
use crate::server::Hub;
use ipc_types::services::{Inbox, Topic};
use ipc_types::{validate_v3, FdiSampleV3, GainsSampleV3, Header, StateSampleV3, TorqueSampleV3};
use node::bus::{self, Bus};
use serde_json::{json, Value};
use std::io::Write;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// Channel ids, in the order of [`channels`].
const JOINT_STATES: u32 = 1;
const TORQUE: u32 = 2;
const FDI: u32 = 3;
const GAINS: u32 = 4;

/// What the feed needs to know of the arm.
pub struct Arm {
    pub names: Vec<String>,
    pub rate_hz: f64,
    /// Forward the ticks k with k % every == 0 (1: every tick).
    pub every: u64,
}

/// The forwarding step for a client rate of at most `max_hz`: the smallest whole step that
/// brings the stack's rate down to it, so the forwarded ticks are evenly spaced.
pub fn step_for(rate_hz: f64, max_hz: f64) -> u64 {
    ((rate_hz / max_hz) - 1e-9).ceil().max(1.0) as u64
}

/// Counts of the feed, printed in the log at exit.
#[derive(Default)]
pub struct Counts {
    pub forwarded: AtomicU64,
    pub refused: AtomicU64,
}

fn header_schema() -> Value {
    let int = |d: &str| json!({"type": "integer", "description": d});
    json!({"type": "object", "required": ["layout_version", "instance", "tick", "stamp_ns"],
    "properties": {
        "layout_version": int("layout version of the producer (3)"),
        "instance": int("producer instance id"),
        "tick": int("the tick this sample belongs to"),
        "stamp_ns": int("CLOCK_MONOTONIC ns at which the producer published it"),
    }})
}

fn schema(title: &str, doc: &str, fields: &[(&str, &str, &str)]) -> String {
    let mut props = serde_json::Map::new();
    props.insert("header".into(), header_schema());
    for (name, kind, d) in fields {
        let v = match *kind {
            "joints" => json!({"type": "array", "items": {"type": "number"},
                "minItems": 1, "maxItems": 8, "description": format!("{d} (one per joint, root to tip)")}),
            "names" => json!({"type": "array", "items": {"type": "string"},
                "minItems": 1, "maxItems": 8, "description": d}),
            k => json!({"type": k, "description": d}),
        };
        props.insert((*name).into(), v);
    }
    let mut required = vec!["header"];
    required.extend(fields.iter().map(|f| f.0));
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": doc,
        "type": "object",
        "properties": props,
        "required": required,
    })
    .to_string()
}

/// The channels of the v3 view, with ids 1.. in this order.
pub fn channels() -> Vec<ChannelInfo> {
    let list = [
        (
            "/joint_states",
            "ftc.JointStates.v3",
            schema(
                "ftc.JointStates.v3",
                "Plant state at the tick's deadline, as sensor_msgs/JointState names it",
                &[
                    ("t", "number", "simulated time k / rate_hz, s"),
                    ("name", "names", "joint names from the URDF, root to tip"),
                    ("position", "joints", "measured q, rad or m"),
                    ("velocity", "joints", "measured q̇, rad/s or m/s"),
                    (
                        "effort",
                        "joints",
                        "torque the drives delivered over the last interval, N·m or N",
                    ),
                    (
                        "deadline_misses",
                        "integer",
                        "plant deadline misses since start",
                    ),
                    (
                        "rtt_prev_ns",
                        "integer",
                        "state→torque round trip of the last tick, ns",
                    ),
                ],
            ),
        ),
        (
            "/torque",
            "ftc.TorqueSample.v3",
            schema(
                "ftc.TorqueSample.v3",
                "Controller command for the tick",
                &[
                    ("tau", "joints", "commanded torque τ_k, N·m or N"),
                    ("q_ref", "joints", "reference q_d(t_k), rad or m"),
                    (
                        "gains_seq",
                        "integer",
                        "sequence number of the gains in force",
                    ),
                    (
                        "comp_bounded",
                        "integer",
                        "joint-ticks the comp guard bounded",
                    ),
                    ("compute_ns", "integer", "controller compute time, ns"),
                ],
            ),
        ),
        (
            "/fdi",
            "ftc.FdiSample.v3",
            schema(
                "ftc.FdiSample.v3",
                "The n-joint diagnosis of the tick",
                &[
                    ("r", "joints", "generalized-momentum residual, N·m or N"),
                    (
                        "alpha_hat",
                        "joints",
                        "α̂ of the isolated joint (0 elsewhere)",
                    ),
                    ("alpha_fit", "joints", "R² of f̂ = α̂·τ on the isolated joint"),
                    ("payload_kg", "number", "payload the diagnosis believes, kg"),
                    ("alarm", "integer", "1 while an alarm is up"),
                    (
                        "isolated_joint",
                        "integer",
                        "isolated joint, 1-based (0: none)",
                    ),
                    (
                        "alarm_s",
                        "number",
                        "time the alarm was raised, s (−1: none)",
                    ),
                    ("compute_ns", "integer", "fdi compute time, ns"),
                ],
            ),
        ),
        (
            "/gains",
            "ftc.GainsSample.v3",
            schema(
                "ftc.GainsSample.v3",
                "The gains and compensation in force from effective_tick",
                &[
                    ("seq", "integer", "gain set sequence number"),
                    ("effective_tick", "integer", "first tick the gains apply"),
                    (
                        "effort_margin",
                        "number",
                        "comp guard's effort fraction (0: none)",
                    ),
                    ("kp", "joints", "Kp, 1/s²"),
                    ("kv", "joints", "Kv, 1/s"),
                    ("ki", "joints", "Ki, 1/s³"),
                    (
                        "comp",
                        "joints",
                        "torque-loss compensation factor (1 = none)",
                    ),
                ],
            ),
        ),
    ];
    list.into_iter()
        .enumerate()
        .map(|(i, (topic, name, schema))| ChannelInfo {
            id: i as u32 + 1,
            topic: topic.into(),
            schema_name: name.into(),
            schema,
        })
        .collect()
}

/// A JSON object written into a reused buffer: the first `,` is the writer's to skip.
struct Obj<'a>(&'a mut Vec<u8>);

impl<'a> Obj<'a> {
    fn new(buf: &'a mut Vec<u8>, h: &Header) -> Self {
        buf.clear();
        let _ = write!(
            buf,
            "{{\"header\":{{\"layout_version\":{},\"instance\":{},\"tick\":{},\"stamp_ns\":{}}}",
            h.layout_version, h.instance, h.tick, h.stamp_ns
        );
        Self(buf)
    }
    fn u(&mut self, k: &str, v: u64) -> &mut Self {
        let _ = write!(self.0, ",\"{k}\":{v}");
        self
    }
    fn f(&mut self, k: &str, v: f64) -> &mut Self {
        let _ = write!(self.0, ",\"{k}\":");
        num(self.0, v);
        self
    }
    fn arr(&mut self, k: &str, v: &[f64]) -> &mut Self {
        let _ = write!(self.0, ",\"{k}\":[");
        for (i, x) in v.iter().enumerate() {
            if i > 0 {
                self.0.push(b',');
            }
            num(self.0, *x);
        }
        self.0.push(b']');
        self
    }
    /// Pre-encoded JSON (the joint names, encoded once).
    fn raw(&mut self, k: &str, json: &[u8]) -> &mut Self {
        let _ = write!(self.0, ",\"{k}\":");
        self.0.extend_from_slice(json);
        self
    }
    fn end(&mut self) {
        self.0.push(b'}');
    }
}

/// As report::channels: the shortest text that reads back to the same bits; null off the reals
/// (validation refuses those anyway).
fn num(buf: &mut Vec<u8>, v: f64) {
    if v.is_finite() {
        let _ = write!(buf, "{v:?}");
    } else {
        buf.extend_from_slice(b"null");
    }
}

pub fn encode_state(s: &StateSampleV3, n: usize, names: &[u8], buf: &mut Vec<u8>) {
    Obj::new(buf, &s.header)
        .f("t", s.t)
        .raw("name", names)
        .arr("position", &s.q[..n])
        .arr("velocity", &s.qd[..n])
        .arr("effort", &s.tau_applied_prev[..n])
        .u("deadline_misses", s.deadline_misses)
        .u("rtt_prev_ns", s.rtt_prev_ns)
        .end();
}

pub fn encode_torque(s: &TorqueSampleV3, n: usize, buf: &mut Vec<u8>) {
    Obj::new(buf, &s.header)
        .arr("tau", &s.tau[..n])
        .arr("q_ref", &s.q_ref[..n])
        .u("gains_seq", s.gains_seq)
        .u("comp_bounded", s.comp_bounded)
        .u("compute_ns", s.compute_ns)
        .end();
}

pub fn encode_fdi(s: &FdiSampleV3, n: usize, buf: &mut Vec<u8>) {
    Obj::new(buf, &s.header)
        .arr("r", &s.r[..n])
        .arr("alpha_hat", &s.alpha_hat[..n])
        .arr("alpha_fit", &s.alpha_fit[..n])
        .f("payload_kg", s.payload_kg)
        .u("alarm", s.alarm.into())
        .u("isolated_joint", s.isolated_joint.into())
        .f("alarm_s", s.alarm_s)
        .u("compute_ns", s.compute_ns)
        .end();
}

pub fn encode_gains(s: &GainsSampleV3, n: usize, buf: &mut Vec<u8>) {
    Obj::new(buf, &s.header)
        .u("seq", s.seq)
        .u("effective_tick", s.effective_tick)
        .f("effort_margin", s.effort_margin)
        .arr("kp", &s.kp[..n])
        .arr("kv", &s.kv[..n])
        .arr("ki", &s.ki[..n])
        .arr("comp", &s.comp[..n])
        .end();
}

/// Wakes on the supervisor's inbox, which the plant rings once torque k is in, as the two-joint
/// view does; `max_wait` bounds the sleep when no ring comes.
pub fn run(
    namespace: &str,
    hub: &Hub,
    arm: &Arm,
    counts: &Counts,
    max_wait: Duration,
) -> anyhow::Result<()> {
    let n = arm.names.len();
    let bus = Bus::new(namespace, "live")?;
    let wake = bus.listener(Inbox::Supervisor)?;
    let state = bus.subscriber::<StateSampleV3>(Topic::State)?;
    let torque = bus.subscriber::<TorqueSampleV3>(Topic::Torque)?;
    let fdi = bus.subscriber::<FdiSampleV3>(Topic::Fdi)?;
    let gains = bus.subscriber::<GainsSampleV3>(Topic::Gains)?;
    let wall = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0);
    let offset = wall - node::time::monotonic_ns() as i64;
    let to_wall = |mono: u64| (mono as i64 + offset).max(0) as u64;
    let names = serde_json::to_vec(&arm.names)?;
    let mut buf = Vec::with_capacity(2048);
    let mut first_refusal = None;
    let due = |h: &Header| h.tick.is_multiple_of(arm.every);
    // One accounting for every channel: a refusal is logged once, and counted.
    let mut check = |r: Result<(), validate_v3::SampleErrorV3>, what: &str| match r {
        Ok(()) => true,
        Err(e) => {
            if first_refusal.is_none() {
                eprintln!("live: refused a {what} sample (counted, not forwarded): {e}");
                first_refusal = Some(e);
            }
            counts.refused.fetch_add(1, Ordering::Relaxed);
            false
        }
    };
    let sent = |ch: u32, h: &Header, buf: &[u8]| {
        hub.publish(ch, to_wall(h.stamp_ns), buf);
        counts.forwarded.fetch_add(1, Ordering::Relaxed);
    };
    while !node::signals::termination_requested() {
        bus::wait(&wake, max_wait).map_err(anyhow::Error::msg)?;
        // Validated before the decimation: the refusal count is of every sample, not of the
        // forwarded ones.
        while let Ok(Some(s)) = state.receive() {
            if check(validate_v3::state(&s, n, arm.rate_hz), "state") && due(&s.header) {
                encode_state(&s, n, &names, &mut buf);
                sent(JOINT_STATES, &s.header, &buf);
            }
        }
        while let Ok(Some(t)) = torque.receive() {
            if check(validate_v3::torque(&t, n), "torque") && due(&t.header) {
                encode_torque(&t, n, &mut buf);
                sent(TORQUE, &t.header, &buf);
            }
        }
        while let Ok(Some(f)) = fdi.receive() {
            if check(validate_v3::fdi(&f, n), "fdi") && due(&f.header) {
                encode_fdi(&f, n, &mut buf);
                sent(FDI, &f.header, &buf);
            }
        }
        // The gains change only on an fdi's answer, which the supervisor publishes each tick
        // it has one; the start-up set (tick 0) is always due.
        while let Ok(Some(g)) = gains.receive() {
            if check(validate_v3::gains(&g, n), "gains") && due(&g.header) {
                encode_gains(&g, n, &mut buf);
                sent(GAINS, &g.header, &buf);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::samples_v3::header_v3;

    #[test]
    fn channel_ids_follow_the_list() {
        let chs = channels();
        for (id, topic) in [
            (JOINT_STATES, "/joint_states"),
            (TORQUE, "/torque"),
            (FDI, "/fdi"),
            (GAINS, "/gains"),
        ] {
            assert_eq!(chs[id as usize - 1].topic, topic);
        }
    }

    #[test]
    fn messages_hold_n_joints_and_match_their_schema() {
        let mut s = StateSampleV3 {
            header: header_v3(30),
            joints: 3,
            rate_hz: 1000.0,
            ..Default::default()
        };
        s.q[..3].copy_from_slice(&[0.1, -0.2, 1.0 / 3.0]);
        let names = serde_json::to_vec(&["a", "b\"c", "d"]).unwrap();
        let mut buf = vec![];
        encode_state(&s, 3, &names, &mut buf);
        let v: Value = serde_json::from_slice(&buf).unwrap();
        assert_eq!(v["header"]["tick"], 30);
        assert_eq!(v["name"], json!(["a", "b\"c", "d"]));
        assert_eq!(v["position"].as_array().unwrap().len(), 3);
        assert_eq!(v["position"][2].as_f64(), Some(1.0 / 3.0));
        let schema: Value = serde_json::from_str(&channels()[0].schema).unwrap();
        for k in schema["required"].as_array().unwrap() {
            assert!(v.get(k.as_str().unwrap()).is_some(), "{k} missing: {v}");
        }
        let mut f = FdiSampleV3 {
            header: header_v3(30),
            joints: 3,
            ..Default::default()
        };
        f.alarm_s = f64::NAN;
        encode_fdi(&f, 3, &mut buf);
        let v: Value = serde_json::from_slice(&buf).unwrap();
        assert_eq!(v["alarm_s"], Value::Null);
        assert_eq!(v["r"].as_array().unwrap().len(), 3);
        for (enc, i) in [
            (
                Box::new(|b: &mut Vec<u8>| encode_torque(&TorqueSampleV3::default(), 3, b))
                    as Box<dyn Fn(&mut Vec<u8>)>,
                1,
            ),
            (Box::new(|b: &mut Vec<u8>| encode_fdi(&f, 3, b)), 2),
            (
                Box::new(|b: &mut Vec<u8>| encode_gains(&GainsSampleV3::default(), 3, b)),
                3,
            ),
        ] {
            enc(&mut buf);
            let v: Value = serde_json::from_slice(&buf).unwrap();
            let schema: Value = serde_json::from_str(&channels()[i].schema).unwrap();
            for k in schema["required"].as_array().unwrap() {
                assert!(v.get(k.as_str().unwrap()).is_some(), "{k} missing: {v}");
            }
        }
    }

    #[test]
    fn the_step_brings_the_rate_down_to_at_most_the_client_rate() {
        assert_eq!(step_for(1000.0, 100.0), 10);
        assert_eq!(step_for(100.0, 100.0), 1);
        assert_eq!(step_for(50.0, 100.0), 1);
        assert_eq!(step_for(500.0, 100.0), 5);
        assert_eq!(step_for(250.0, 100.0), 3);
    }
}
