//! The channels a run is seen through outside the stack: topic names, JSON Schemas and the JSON
//! encoding of each message. `recording.mcap` ([`crate::mcap`]) and the live Foxglove view (crate
//! `live`) both take them from here, so a layout made on a recording works live and the other way
//! round. docs/INTERFACES.md ("Channels of the recording and the live view") lists them.
//!
//! Every channel is a table of fields with the accessor that reads each from its sample: the
//! schema, the encoder and the documentation come from the same table, as the CSV's columns do
//! in [`crate::record`]. Encoding writes into a caller's buffer and allocates nothing once that
//! buffer has grown to a message's size.

use ipc_types::{FaultCommand, FdiSample, GainsSample, Header, StateSample, TorqueSample};
use std::io::Write;

/// One field's value as the encoder writes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Val<'a> {
    U(u64),
    F(f64),
    /// A joint pair, written as a JSON array of two numbers.
    F2([f64; 2]),
    S(&'a str),
}

/// One field of a channel's messages.
pub struct Field<T: 'static> {
    pub name: &'static str,
    pub get: for<'a> fn(&'a T) -> Val<'a>,
    /// Unit and meaning, the schema's `description`.
    pub doc: &'static str,
}

/// A channel: its topic, its schema's name, and its fields in order.
pub struct Channel<T: 'static> {
    pub topic: &'static str,
    /// Named after the sample type; for the stack's samples it is their iceoryx2 type name.
    pub schema_name: &'static str,
    pub doc: &'static str,
    /// The sample header, written as a nested `header` object when the sample has one.
    pub header: Option<fn(&T) -> &Header>,
    pub fields: &'static [Field<T>],
}

const HEADER_FIELDS: [(&str, &str); 4] = [
    ("layout_version", "layout version of the producer"),
    (
        "instance",
        "producer instance id (the fdi instance during a swap; 0 elsewhere)",
    ),
    ("tick", "the tick this sample belongs to"),
    (
        "stamp_ns",
        "CLOCK_MONOTONIC ns at which the producer published it",
    ),
];

fn header_vals(h: &Header) -> [u64; 4] {
    [
        h.layout_version as u64,
        h.instance as u64,
        h.tick,
        h.stamp_ns,
    ]
}

fn write_f64(buf: &mut Vec<u8>, v: f64) {
    // Debug prints the shortest text that reads back to the same bits, and it is valid JSON for
    // every finite value (`1.0`, `1e-300`); JSON has no NaN or infinity.
    if v.is_finite() {
        let _ = write!(buf, "{v:?}");
    } else {
        buf.extend_from_slice(b"null");
    }
}

fn write_str(buf: &mut Vec<u8>, s: &str) {
    buf.push(b'"');
    for c in s.chars() {
        match c {
            '"' => buf.extend_from_slice(b"\\\""),
            '\\' => buf.extend_from_slice(b"\\\\"),
            c if (c as u32) < 0x20 => {
                let _ = write!(buf, "\\u{:04x}", c as u32);
            }
            c => {
                let mut b = [0u8; 4];
                buf.extend_from_slice(c.encode_utf8(&mut b).as_bytes());
            }
        }
    }
    buf.push(b'"');
}

impl<T: Default> Channel<T> {
    /// The message as one JSON object, into `buf` (cleared first).
    pub fn encode(&self, v: &T, buf: &mut Vec<u8>) {
        buf.clear();
        buf.push(b'{');
        let mut first = true;
        if let Some(h) = self.header {
            let vals = header_vals(h(v));
            buf.extend_from_slice(b"\"header\":{");
            for (i, ((name, _), x)) in HEADER_FIELDS.iter().zip(vals).enumerate() {
                if i > 0 {
                    buf.push(b',');
                }
                let _ = write!(buf, "\"{name}\":{x}");
            }
            buf.push(b'}');
            first = false;
        }
        for f in self.fields {
            if !first {
                buf.push(b',');
            }
            first = false;
            let _ = write!(buf, "\"{}\":", f.name);
            match (f.get)(v) {
                Val::U(x) => {
                    let _ = write!(buf, "{x}");
                }
                Val::F(x) => write_f64(buf, x),
                Val::F2([a, b]) => {
                    buf.push(b'[');
                    write_f64(buf, a);
                    buf.push(b',');
                    write_f64(buf, b);
                    buf.push(b']');
                }
                Val::S(s) => write_str(buf, s),
            }
        }
        buf.push(b'}');
    }

    /// The JSON Schema (draft 2020-12) of the messages, as text.
    pub fn json_schema(&self) -> String {
        use serde_json::{json, Map, Value};
        let mut props = Map::new();
        let mut required = vec![];
        if self.header.is_some() {
            let mut h = Map::new();
            for (name, doc) in HEADER_FIELDS {
                h.insert(name.into(), json!({"type": "integer", "description": doc}));
            }
            props.insert(
                "header".into(),
                json!({"type": "object", "properties": h,
                       "required": HEADER_FIELDS.iter().map(|(n, _)| *n).collect::<Vec<_>>()}),
            );
            required.push("header");
        }
        for f in self.fields {
            let ty = match f.kind() {
                Kind::Integer => json!({"type": "integer", "description": f.doc}),
                Kind::Number => json!({"type": "number", "description": f.doc}),
                Kind::Pair => json!({"type": "array", "items": {"type": "number"},
                    "minItems": 2, "maxItems": 2,
                    "description": format!("{} (joints 1 and 2)", f.doc)}),
                Kind::String => json!({"type": "string", "description": f.doc}),
            };
            props.insert(f.name.into(), ty);
            required.push(f.name);
        }
        let v: Value = json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": self.schema_name,
            "description": self.doc,
            "type": "object",
            "properties": props,
            "required": required,
        });
        v.to_string()
    }

    /// Flattened field paths in order (`header.tick`, `q[0]`, …): what a plot can address.
    pub fn paths(&self) -> Vec<String> {
        let mut out = vec![];
        if self.header.is_some() {
            out.extend(HEADER_FIELDS.iter().map(|(n, _)| format!("header.{n}")));
        }
        for f in self.fields {
            match f.kind() {
                Kind::Pair => {
                    out.push(format!("{}[0]", f.name));
                    out.push(format!("{}[1]", f.name));
                }
                _ => out.push(f.name.to_string()),
            }
        }
        out
    }
}

/// A field's JSON type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Integer,
    Number,
    Pair,
    String,
}

impl Val<'_> {
    pub fn kind(&self) -> Kind {
        match self {
            Val::U(_) => Kind::Integer,
            Val::F(_) => Kind::Number,
            Val::F2(_) => Kind::Pair,
            Val::S(_) => Kind::String,
        }
    }
}

impl<T: Default> Field<T> {
    /// Each accessor returns one variant for every sample, so a default sample tells the type.
    pub fn kind(&self) -> Kind {
        (self.get)(&T::default()).kind()
    }
}

macro_rules! field {
    ($name:literal, |$s:ident| $e:expr, $doc:literal) => {
        Field {
            name: $name,
            get: |$s| $e,
            doc: $doc,
        }
    };
}

/// Plant → all, once per tick.
pub const STATE: Channel<StateSample> = Channel {
    topic: "/state",
    schema_name: "ftc.StateSample.v2",
    doc: "Plant state at the tick's deadline (measured, and the ground truth for recording)",
    header: Some(|s| &s.header),
    fields: &[
        field!(
            "deadline_ns",
            |s| Val::U(s.deadline_ns),
            "absolute deadline of this tick, CLOCK_MONOTONIC ns"
        ),
        field!(
            "wake_ns",
            |s| Val::U(s.wake_ns),
            "when the plant woke for this tick, CLOCK_MONOTONIC ns"
        ),
        field!("t", |s| Val::F(s.t), "simulated time t_k = k * 10 ms, s"),
        field!("q", |s| Val::F2(s.q), "measured joint positions, rad"),
        field!("qd", |s| Val::F2(s.qd), "measured joint velocities, rad/s"),
        field!(
            "tau_cmd_prev",
            |s| Val::F2(s.tau_cmd_prev),
            "torque commanded over the previous interval as received, N m"
        ),
        field!(
            "tau_applied_prev",
            |s| Val::F2(s.tau_applied_prev),
            "torque applied over the previous interval (ground truth), N m"
        ),
        field!(
            "fault_alpha",
            |s| Val::F2(s.fault_alpha),
            "ground truth joint-fault factor alpha (0 = healthy)"
        ),
        field!(
            "torque_tick_prev",
            |s| Val::U(s.torque_tick_prev),
            "tick of the torque used over the previous interval (u64::MAX: none)"
        ),
        field!(
            "deadline_misses",
            |s| Val::U(s.deadline_misses),
            "deadline misses since the plant started"
        ),
        field!(
            "safety_mode",
            |s| Val::U(s.safety_mode),
            "0 normal, 1 holding the last torque, 2 braking"
        ),
        field!(
            "compute_ns",
            |s| Val::U(s.compute_ns),
            "plant compute time of the previous tick, ns"
        ),
        field!(
            "rtt_prev_ns",
            |s| Val::U(s.rtt_prev_ns),
            "previous tick's state-to-torque round trip, ns (0: none)"
        ),
        field!(
            "q_true",
            |s| Val::F2(s.q_true),
            "ground truth joint positions, rad"
        ),
        field!(
            "qd_true",
            |s| Val::F2(s.qd_true),
            "ground truth joint velocities, rad/s"
        ),
    ],
};

/// Controller → plant, once per tick.
pub const TORQUE: Channel<TorqueSample> = Channel {
    topic: "/torque",
    schema_name: "ftc.TorqueSample.v2",
    doc: "Computed-torque PID output of eq. (3) with the references and the gains in force",
    header: Some(|s| &s.header),
    fields: &[
        field!(
            "state_stamp_ns",
            |s| Val::U(s.state_stamp_ns),
            "stamp_ns of the state this torque answers"
        ),
        field!("tau", |s| Val::F2(s.tau), "commanded joint torque, N m"),
        field!("q_ref", |s| Val::F2(s.q_ref), "reference position, rad"),
        field!("qd_ref", |s| Val::F2(s.qd_ref), "reference velocity, rad/s"),
        field!("kp", |s| Val::F2(s.kp), "proportional gain in force, 1/s^2"),
        field!("ki", |s| Val::F2(s.ki), "integral gain in force, 1/s^3"),
        field!("kv", |s| Val::F2(s.kv), "derivative gain in force, 1/s"),
        field!(
            "comp",
            |s| Val::F2(s.comp),
            "torque-loss compensation factor in force (1 = none)"
        ),
        field!(
            "gains_seq",
            |s| Val::U(s.gains_seq),
            "sequence number of the gains in force"
        ),
        field!(
            "compute_ns",
            |s| Val::U(s.compute_ns),
            "controller compute time, ns"
        ),
    ],
};

/// fdi → supervisor, once per tick.
pub const FDI: Channel<FdiSample> = Channel {
    topic: "/fdi",
    schema_name: "ftc.FdiSample.v2",
    doc: "Residuals, alarm, isolation and the fault-function estimate of the fdi",
    header: Some(|s| &s.header),
    fields: &[
        field!(
            "state_stamp_ns",
            |s| Val::U(s.state_stamp_ns),
            "stamp_ns of the state this output answers"
        ),
        field!("r_q", |s| Val::F2(s.r_q), "position residual, rad"),
        field!("r_qd", |s| Val::F2(s.r_qd), "velocity residual, rad/s"),
        field!(
            "r_q_dot",
            |s| Val::F2(s.r_q_dot),
            "derivative of the position residual, rad/s"
        ),
        field!(
            "f_hat",
            |s| Val::F2(s.f_hat),
            "fault function estimate (torque lost), N m"
        ),
        field!(
            "alpha_hat",
            |s| Val::F2(s.alpha_hat),
            "estimated fault factor of the isolated joint"
        ),
        field!(
            "alarm",
            |s| Val::U(s.alarm as u64),
            "1 once a residual left its band"
        ),
        field!(
            "isolated_joint",
            |s| Val::U(s.isolated_joint as u64),
            "0 none yet, 1 or 2"
        ),
        field!(
            "detection_tick",
            |s| Val::U(s.detection_tick),
            "tick of the alarm (u64::MAX: none)"
        ),
        field!(
            "valid",
            |s| Val::U(s.valid as u64),
            "1 when warmed up and finite"
        ),
        field!(
            "method",
            |s| Val::U(s.method as u64),
            "1 M-ANFIS, 2 momentum observer, other external"
        ),
        field!(
            "compute_ns",
            |s| Val::U(s.compute_ns),
            "fdi compute time, ns"
        ),
    ],
};

/// Supervisor → controller.
pub const GAINS: Channel<GainsSample> = Channel {
    topic: "/gains",
    schema_name: "ftc.GainsSample.v2",
    doc: "Gains and torque-loss compensation the FTC rule publishes (eq. 5 with the eq. 9 ramp)",
    header: Some(|s| &s.header),
    fields: &[
        field!("seq", |s| Val::U(s.seq), "sequence number of this gain set"),
        field!(
            "effective_tick",
            |s| Val::U(s.effective_tick),
            "first tick at which these gains apply"
        ),
        field!("kp", |s| Val::F2(s.kp), "proportional gain, 1/s^2"),
        field!("ki", |s| Val::F2(s.ki), "integral gain, 1/s^3"),
        field!("kv", |s| Val::F2(s.kv), "derivative gain, 1/s"),
        field!(
            "comp",
            |s| Val::F2(s.comp),
            "torque-loss compensation factor (1 = none)"
        ),
        field!(
            "fdi_stamp_ns",
            |s| Val::U(s.fdi_stamp_ns),
            "stamp_ns of the fdi sample that caused this gain set"
        ),
    ],
};

/// Supervisor → plant.
pub const FAULTS: Channel<FaultCommand> = Channel {
    topic: "/faults",
    schema_name: "ftc.FaultCommand.v2",
    doc: "Joint-fault commands of the scenario (eq. 4)",
    header: Some(|s| &s.header),
    fields: &[
        field!("joint", |s| Val::U(s.joint as u64), "joint 1 or 2"),
        field!(
            "family",
            |s| Val::U(s.family as u64),
            "0 abrupt, 1 incipient, 2 intermittent"
        ),
        field!("alpha", |s| Val::F(s.alpha), "torque-loss factor alpha"),
        field!(
            "start_time",
            |s| Val::F(s.start_time),
            "simulated time T of the switch, s"
        ),
        field!("seq", |s| Val::U(s.seq), "command sequence number"),
        field!(
            "ramp_s",
            |s| Val::F(s.ramp_s),
            "incipient: seconds until alpha is reached"
        ),
        field!(
            "period_s",
            |s| Val::F(s.period_s),
            "intermittent: seconds of one cycle"
        ),
        field!(
            "duty",
            |s| Val::F(s.duty),
            "intermittent: fraction of a cycle the fault is on"
        ),
    ],
};

/// Derived from each state sample: the stack's timing in the units a plot wants.
pub const TIMING: Channel<StateSample> = Channel {
    topic: "/timing",
    schema_name: "ftc.Timing.v1",
    doc: "Tick timing derived from each state sample: wake-up jitter, round trip, plant compute",
    header: None,
    fields: &[
        field!("tick", |s| Val::U(s.header.tick), "the tick"),
        field!(
            "jitter_us",
            |s| Val::F(s.wake_ns.saturating_sub(s.deadline_ns) as f64 / 1e3),
            "wake-up after the deadline, us (0 in lockstep)"
        ),
        field!(
            "rtt_prev_us",
            |s| Val::F(s.rtt_prev_ns as f64 / 1e3),
            "previous tick's state-to-torque round trip, us"
        ),
        field!(
            "plant_compute_us",
            |s| Val::F(s.compute_ns as f64 / 1e3),
            "plant compute time, us"
        ),
        field!(
            "deadline_misses",
            |s| Val::U(s.deadline_misses),
            "deadline misses since the plant started"
        ),
    ],
};

/// The residual bands of the fdi in force, repeated so that a plot draws them as lines.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Bands {
    pub tick: u64,
    pub thr: Option<fdi::detect::Thresholds>,
}

fn band(
    b: &Bands,
    f: impl Fn(&fdi::detect::Thresholds) -> [(f64, f64); 2],
    hi: bool,
) -> Val<'static> {
    let v = b.thr.as_ref().map(f).unwrap_or_default();
    Val::F2(if hi {
        [v[0].1, v[1].1]
    } else {
        [v[0].0, v[1].0]
    })
}

/// How often the bands are repeated, in ticks (1 s).
pub const BANDS_EVERY: u64 = 100;

pub const BANDS: Channel<Bands> = Channel {
    topic: "/bands",
    schema_name: "ftc.ResidualBands.v1",
    doc: "Detection bands [lo, hi] of each residual (eqs. 1-2), repeated every second",
    header: None,
    fields: &[
        field!("tick", |b| Val::U(b.tick), "the tick"),
        field!(
            "r_q_lo",
            |b| band(b, |t| t.r_q, false),
            "low band of r_q, rad"
        ),
        field!(
            "r_q_hi",
            |b| band(b, |t| t.r_q, true),
            "high band of r_q, rad"
        ),
        field!(
            "r_qd_lo",
            |b| band(b, |t| t.r_qd, false),
            "low band of r_qd, rad/s"
        ),
        field!(
            "r_qd_hi",
            |b| band(b, |t| t.r_qd, true),
            "high band of r_qd, rad/s"
        ),
        field!(
            "r_q_dot_lo",
            |b| band(b, |t| t.r_q_dot, false),
            "low band of r_q_dot, rad/s"
        ),
        field!(
            "r_q_dot_hi",
            |b| band(b, |t| t.r_q_dot, true),
            "high band of r_q_dot, rad/s"
        ),
    ],
};

/// What happened at a tick, as the events channel tells it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum EventKind {
    /// A joint's true fault factor changed to a non-zero value.
    #[default]
    FaultInjected,
    /// A joint's true fault factor went back to zero.
    FaultCleared,
    /// The selected fdi raised its alarm.
    Detection,
    /// The selected fdi isolated a joint.
    Isolation,
    /// Another fdi instance took over.
    Swap,
    /// The supervisor restarted a process.
    Restart,
    /// The plant counted deadline misses since the previous tick.
    DeadlineMiss,
    /// The FTC safety monitor allowed, vetoed, held, reverted or released a joint's rule.
    Guard,
}

impl EventKind {
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::FaultInjected => "fault_injected",
            EventKind::FaultCleared => "fault_cleared",
            EventKind::Detection => "detection",
            EventKind::Isolation => "isolation",
            EventKind::Swap => "swap",
            EventKind::Restart => "restart",
            EventKind::DeadlineMiss => "deadline_miss",
            EventKind::Guard => "guard",
        }
    }
}

/// One event. `detail` is free text (the restarted process, the fdi swapped to).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Event {
    pub tick: u64,
    pub t: f64,
    pub kind: EventKind,
    /// The joint concerned (0: none).
    pub joint: u64,
    /// α of a fault, α̂ of an isolation, the number of misses; 0 elsewhere.
    pub value: f64,
    pub detail: String,
}

pub const EVENTS: Channel<Event> = Channel {
    topic: "/events",
    schema_name: "ftc.Event.v1",
    doc:
        "Fault injected or cleared, detection, isolation, fdi swap, process restart, deadline miss, safety monitor decision",
    header: None,
    fields: &[
        field!("tick", |e| Val::U(e.tick), "the tick"),
        field!("t", |e| Val::F(e.t), "simulated time, s"),
        field!(
            "kind",
            |e| Val::S(e.kind.as_str()),
            "fault_injected, fault_cleared, detection, isolation, swap, restart, deadline_miss or guard"
        ),
        field!("joint", |e| Val::U(e.joint), "joint concerned (0: none)"),
        field!(
            "value",
            |e| Val::F(e.value),
            "alpha of a fault, alpha_hat of an isolation, number of deadline misses"
        ),
        field!(
            "detail",
            |e| Val::S(&e.detail),
            "free text: the process restarted, the fdi swapped to"
        ),
    ],
};

/// Derives the events a stream of samples shows: fault edges, detection and isolation of the
/// selected fdi, fdi instance changes and deadline misses. The recorder and the live view both
/// run it, so both tell the same story; restarts are known only to the supervisor.
#[derive(Debug, Clone, Default)]
pub struct EventTracker {
    alpha: [f64; 2],
    misses: Option<u64>,
    alarm: bool,
    isolated: u64,
    instance: Option<u32>,
}

impl EventTracker {
    /// Events of one state sample (call once per tick, in order).
    pub fn state(&mut self, s: &StateSample, mut emit: impl FnMut(Event)) {
        let ev = |kind, joint, value| Event {
            tick: s.header.tick,
            t: s.t,
            kind,
            joint,
            value,
            detail: String::new(),
        };
        for j in 0..2 {
            let a = s.fault_alpha[j];
            if a != self.alpha[j] {
                let kind = if a > 0.0 {
                    EventKind::FaultInjected
                } else {
                    EventKind::FaultCleared
                };
                emit(ev(kind, j as u64 + 1, a));
            }
        }
        self.alpha = s.fault_alpha;
        if let Some(m) = self.misses {
            if s.deadline_misses > m {
                emit(ev(
                    EventKind::DeadlineMiss,
                    0,
                    (s.deadline_misses - m) as f64,
                ));
            }
        }
        self.misses = Some(s.deadline_misses);
    }

    /// Events of one output of the selected fdi, with its tick's simulated time.
    pub fn fdi(&mut self, f: &FdiSample, t: f64, mut emit: impl FnMut(Event)) {
        let ev = |kind, joint, value| Event {
            tick: f.header.tick,
            t,
            kind,
            joint,
            value,
            detail: String::new(),
        };
        if self.instance.is_some_and(|i| i != f.header.instance) {
            emit(Event {
                detail: format!("fdi instance {}", f.header.instance),
                ..ev(EventKind::Swap, 0, 0.0)
            });
        }
        self.instance = Some(f.header.instance);
        let alarm = f.alarm == 1;
        if alarm && !self.alarm {
            emit(ev(EventKind::Detection, 0, 0.0));
        }
        let iso = f.isolated_joint as u64;
        if alarm && iso != 0 && iso != self.isolated {
            emit(ev(EventKind::Isolation, iso, f.alpha_hat[iso as usize - 1]));
        }
        self.alarm = alarm;
        self.isolated = if alarm { iso } else { 0 };
    }
}

fn doc_line<T: Default>(c: &Channel<T>) -> String {
    let mut fields: Vec<&str> = vec![];
    if c.header.is_some() {
        fields.push("header");
    }
    fields.extend(c.fields.iter().map(|f| f.name));
    format!(
        "- `{}` (`{}`): {}. Fields: `{}`.",
        c.topic,
        c.schema_name,
        c.doc,
        fields.join(", ")
    )
}

/// One line per channel (topic, schema, what it holds, its fields), as docs/INTERFACES.md
/// lists them; a test keeps the two equal.
pub fn doc_lines() -> Vec<String> {
    vec![
        doc_line(&STATE),
        doc_line(&TORQUE),
        doc_line(&FDI),
        doc_line(&GAINS),
        doc_line(&FAULTS),
        doc_line(&TIMING),
        doc_line(&BANDS),
        doc_line(&EVENTS),
    ]
}

/// Every channel's topic, schema name and JSON Schema, in the order a writer adds them.
pub fn all() -> Vec<(&'static str, &'static str, String)> {
    vec![
        (STATE.topic, STATE.schema_name, STATE.json_schema()),
        (TORQUE.topic, TORQUE.schema_name, TORQUE.json_schema()),
        (FDI.topic, FDI.schema_name, FDI.json_schema()),
        (GAINS.topic, GAINS.schema_name, GAINS.json_schema()),
        (FAULTS.topic, FAULTS.schema_name, FAULTS.json_schema()),
        (TIMING.topic, TIMING.schema_name, TIMING.json_schema()),
        (BANDS.topic, BANDS.schema_name, BANDS.json_schema()),
        (EVENTS.topic, EVENTS.schema_name, EVENTS.json_schema()),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::prelude::ZeroCopySend;

    fn decoded<T: Default>(c: &Channel<T>, v: &T) -> serde_json::Value {
        let mut buf = vec![];
        c.encode(v, &mut buf);
        serde_json::from_slice(&buf)
            .unwrap_or_else(|e| panic!("{}: {e}: {}", c.topic, String::from_utf8_lossy(&buf)))
    }

    #[test]
    fn schema_names_are_the_iceoryx2_type_names() {
        // SAFETY: type_name only returns the static string given to the derive.
        unsafe {
            assert_eq!(STATE.schema_name, StateSample::type_name());
            assert_eq!(TORQUE.schema_name, TorqueSample::type_name());
            assert_eq!(FDI.schema_name, FdiSample::type_name());
            assert_eq!(GAINS.schema_name, GainsSample::type_name());
            assert_eq!(FAULTS.schema_name, FaultCommand::type_name());
        }
    }

    #[test]
    fn floats_read_back_bit_for_bit_and_every_path_resolves() {
        let mut s = StateSample::default();
        s.header.tick = u64::MAX;
        s.header.stamp_ns = 1_234_567_890_123;
        s.t = 0.1 + 0.2;
        s.q = [-1e-300, std::f64::consts::PI];
        s.qd_true = [1e300, -0.0];
        s.tau_cmd_prev = [f64::NAN, 2.5];
        let v = decoded(&STATE, &s);
        assert_eq!(v["header"]["tick"].as_u64(), Some(u64::MAX));
        assert_eq!(v["t"].as_f64().unwrap().to_bits(), (0.1f64 + 0.2).to_bits());
        assert_eq!(
            v["q"][0].as_f64().unwrap().to_bits(),
            (-1e-300f64).to_bits()
        );
        assert_eq!(v["q"][1].as_f64(), Some(std::f64::consts::PI));
        assert_eq!(v["qd_true"][0].as_f64(), Some(1e300));
        // JSON has no NaN: it is written as null rather than as invalid JSON.
        assert!(v["tau_cmd_prev"][0].is_null());
        for p in STATE.paths() {
            assert!(
                crate::mcap::lookup(&v, &p).is_some() || p == "tau_cmd_prev[0]",
                "{p}"
            );
        }
    }

    #[test]
    fn every_schema_lists_exactly_the_encoded_fields() {
        fn check<T: Default>(c: &Channel<T>) {
            let schema: serde_json::Value = serde_json::from_str(&c.json_schema()).unwrap();
            assert_eq!(schema["title"], c.schema_name);
            let props = schema["properties"].as_object().unwrap();
            let msg = decoded(c, &T::default());
            let keys: Vec<&String> = msg.as_object().unwrap().keys().collect();
            assert_eq!(props.keys().collect::<Vec<_>>(), keys, "{}", c.topic);
            for (k, p) in props {
                let ok = match p["type"].as_str().unwrap() {
                    "integer" => msg[k].is_u64(),
                    "number" => msg[k].is_f64(),
                    "array" => msg[k].as_array().is_some_and(|a| a.len() == 2),
                    "string" => msg[k].is_string(),
                    "object" => msg[k].is_object(),
                    other => panic!("{other}"),
                };
                assert!(ok, "{} {k}: {p} vs {}", c.topic, msg[k]);
            }
        }
        check(&STATE);
        check(&TORQUE);
        check(&FDI);
        check(&GAINS);
        check(&FAULTS);
        check(&TIMING);
        check(&BANDS);
        check(&EVENTS);
        let e = Event {
            detail: "a \"quoted\"\nline".into(),
            ..Default::default()
        };
        assert_eq!(decoded(&EVENTS, &e)["detail"], "a \"quoted\"\nline");
    }

    #[test]
    fn the_tracker_tells_fault_detection_isolation_swap_and_misses_once_each() {
        let mut tr = EventTracker::default();
        let mut got = vec![];
        let mut s = StateSample::default();
        let mut f = FdiSample::default();
        for k in 0..10u64 {
            s.header.tick = k;
            s.fault_alpha = if (3..8).contains(&k) {
                [0.0, 0.5]
            } else {
                [0.0; 2]
            };
            s.deadline_misses = if k >= 6 { 2 } else { 0 };
            f.header.tick = k;
            f.header.instance = if k >= 9 { 2 } else { 1 };
            f.alarm = (k >= 4) as u32;
            f.isolated_joint = if k >= 5 { 2 } else { 0 };
            f.alpha_hat = [0.0, 0.45];
            tr.state(&s, |e| got.push((e.tick, e.kind, e.joint)));
            tr.fdi(&f, 0.0, |e| got.push((e.tick, e.kind, e.joint)));
        }
        use EventKind::*;
        assert_eq!(
            got,
            [
                (3, FaultInjected, 2),
                (4, Detection, 0),
                (5, Isolation, 2),
                (6, DeadlineMiss, 0),
                (8, FaultCleared, 2),
                (9, Swap, 0),
            ]
        );
    }
}

#[cfg(test)]
mod layout_tests {
    use super::*;

    /// docs/INTERFACES.md lists the channels for users of Foxglove and of the MCAP: it must be
    /// these tables.
    #[test]
    fn the_documented_channels_are_the_tables() {
        let doc = include_str!("../../docs/INTERFACES.md").replace("\n  ", " ");
        if std::env::var_os("PRINT_CHANNEL_DOC").is_some() {
            println!("{}", doc_lines().join("\n"));
        }
        for line in doc_lines() {
            assert_eq!(
                doc.matches(&line).count(),
                1,
                "docs/INTERFACES.md must list this channel exactly once:\n{line}"
            );
        }
    }

    /// Every series of the shipped Foxglove layout (docs/foxglove/ftc-layout.json) names a
    /// channel and a field that exist, so the layout cannot drift from the schemas.
    #[test]
    fn the_foxglove_layout_plots_only_fields_that_exist() {
        let layout: serde_json::Value =
            serde_json::from_str(include_str!("../../docs/foxglove/ftc-layout.json")).unwrap();
        let known: Vec<(&str, Vec<String>)> = vec![
            (STATE.topic, STATE.paths()),
            (TORQUE.topic, TORQUE.paths()),
            (FDI.topic, FDI.paths()),
            (GAINS.topic, GAINS.paths()),
            (FAULTS.topic, FAULTS.paths()),
            (TIMING.topic, TIMING.paths()),
            (BANDS.topic, BANDS.paths()),
            (EVENTS.topic, EVENTS.paths()),
        ];
        let mut n = 0;
        for (id, panel) in layout["configById"].as_object().unwrap() {
            for s in panel["paths"].as_array().into_iter().flatten() {
                let v = s["value"].as_str().unwrap();
                let (topic, field) = v.split_at(v.find('.').unwrap());
                let paths = &known
                    .iter()
                    .find(|(t, _)| *t == topic)
                    .unwrap_or_else(|| panic!("{id}: no channel {topic}"))
                    .1;
                assert!(paths.iter().any(|p| *p == field[1..]), "{id}: {v}");
                n += 1;
            }
            if let Some(t) = panel.get("topicPath").and_then(|t| t.as_str()) {
                assert!(known.iter().any(|(k, _)| *k == t), "{id}: {t}");
            }
        }
        assert!(n >= 30, "{n} series");
    }
}
