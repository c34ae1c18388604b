//! `recording.mcap`: the run in the format robotics tools open (Foxglove, PlotJuggler, the `mcap`
//! CLI and Python package). One JSON channel per service plus derived timing, residual bands and
//! events ([`crate::channels`]); the config and the report as attachments, the run's facts and the
//! CSV column map as metadata.
//!
//! Written through like the CSV: a chunk (zstd) is closed after every [`CHUNK_TICKS`] ticks and
//! handed to the OS, so a supervisor killed by SIGKILL leaves a file that a streaming reader reads up to
//! its last closed chunk; at most the ticks of the open chunk are lost. Only a finished file has
//! the summary and footer that let a reader seek.
//!
//! Message order inside the file is the tick order: a tick's `/state` comes first, then its
//! `/torque`, `/fdi` (each only if it reached the supervisor), `/gains`, `/timing`, `/bands`
//! and its `/events`; a fault command is written when it is published, before the state of the
//! tick that publishes it. [`read`] relies on this order.

use crate::channels::{self, Bands, Event, EventTracker};
use crate::record::Recording;
use crate::ros2;
use ipc_types::FaultCommand;
use sim::TickRecord;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// Ticks per chunk: one second of run, the most a SIGKILL can take from the file.
pub const CHUNK_TICKS: u64 = 100;

/// Where each CSV column is in the MCAP: (column, topic, field path). `present` stands for "a
/// message of this topic exists for the tick". Written into the file's `csv_columns` metadata so
/// that any reader can rebuild the CSV table; a unit test keeps it equal to the CSV schema.
pub const CSV_SOURCES: &[(&str, &str, &str)] = &[
    ("tick", "/state", "header.tick"),
    ("t", "/state", "t"),
    ("deadline_ns", "/state", "deadline_ns"),
    ("wake_ns", "/state", "wake_ns"),
    ("state_stamp_ns", "/state", "header.stamp_ns"),
    ("q1", "/state", "q[0]"),
    ("q2", "/state", "q[1]"),
    ("qd1", "/state", "qd[0]"),
    ("qd2", "/state", "qd[1]"),
    ("q1_ref", "/torque", "q_ref[0]"),
    ("q2_ref", "/torque", "q_ref[1]"),
    ("qd1_ref", "/torque", "qd_ref[0]"),
    ("qd2_ref", "/torque", "qd_ref[1]"),
    ("tau1", "/torque", "tau[0]"),
    ("tau2", "/torque", "tau[1]"),
    ("tau_applied1_prev", "/state", "tau_applied_prev[0]"),
    ("tau_applied2_prev", "/state", "tau_applied_prev[1]"),
    ("alpha1_true", "/state", "fault_alpha[0]"),
    ("alpha2_true", "/state", "fault_alpha[1]"),
    ("q1_true", "/state", "q_true[0]"),
    ("q2_true", "/state", "q_true[1]"),
    ("qd1_true", "/state", "qd_true[0]"),
    ("qd2_true", "/state", "qd_true[1]"),
    ("torque_stamp_ns", "/torque", "header.stamp_ns"),
    ("rtt_prev_ns", "/state", "rtt_prev_ns"),
    ("fdi_present", "/fdi", "present"),
    ("fdi_instance", "/fdi", "header.instance"),
    ("fdi_stamp_ns", "/fdi", "header.stamp_ns"),
    ("r_q1", "/fdi", "r_q[0]"),
    ("r_q2", "/fdi", "r_q[1]"),
    ("r_qd1", "/fdi", "r_qd[0]"),
    ("r_qd2", "/fdi", "r_qd[1]"),
    ("r_qdot1", "/fdi", "r_q_dot[0]"),
    ("r_qdot2", "/fdi", "r_q_dot[1]"),
    ("alarm", "/fdi", "alarm"),
    ("isolated_joint", "/fdi", "isolated_joint"),
    ("f_hat1", "/fdi", "f_hat[0]"),
    ("f_hat2", "/fdi", "f_hat[1]"),
    ("alpha_hat1", "/fdi", "alpha_hat[0]"),
    ("alpha_hat2", "/fdi", "alpha_hat[1]"),
    ("kp1", "/gains", "kp[0]"),
    ("kp2", "/gains", "kp[1]"),
    ("ki1", "/gains", "ki[0]"),
    ("ki2", "/gains", "ki[1]"),
    ("kv1", "/gains", "kv[0]"),
    ("kv2", "/gains", "kv[1]"),
    ("comp1", "/gains", "comp[0]"),
    ("comp2", "/gains", "comp[1]"),
    ("gains_seq", "/gains", "seq"),
    ("safety_mode", "/state", "safety_mode"),
    ("deadline_misses", "/state", "deadline_misses"),
    ("plant_compute_ns", "/state", "compute_ns"),
    ("controller_compute_ns", "/torque", "compute_ns"),
    ("fdi_compute_ns", "/fdi", "compute_ns"),
    ("torque_present", "/torque", "present"),
];

#[derive(Debug, thiserror::Error)]
pub enum McapError {
    #[error("cannot create {path}")]
    Create {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot read {path}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Format {
        path: String,
        source: ::mcap::McapError,
    },
    #[error("writing the MCAP recording")]
    Write(#[from] ::mcap::McapError),
    #[error("encoding a ROS 2 message")]
    Ros2(#[from] crate::ros2::Ros2Error),
    #[error("{path}: message {index} on {topic} is not the JSON of its schema: {detail}")]
    Message {
        path: String,
        index: usize,
        topic: String,
        detail: String,
    },
}

/// When the supervisor saw each sample of a tick (CLOCK_MONOTONIC ns): the messages' publish
/// time.
#[derive(Debug, Clone, Copy, Default)]
pub struct Seen {
    pub state_ns: u64,
    pub torque_ns: u64,
    pub fdi_ns: u64,
}

/// The run's facts written before the first tick.
pub struct RunInfo<'a> {
    /// Key/value facts (clock, seed, namespace, …): the `run` metadata record.
    pub facts: BTreeMap<String, String>,
    /// The effective config as TOML: the `config.toml` attachment.
    pub config_toml: &'a str,
    /// CLOCK_MONOTONIC now, to map the samples' stamps to wall time once for the run.
    pub monotonic_now_ns: u64,
}

#[derive(Debug, Clone, Copy)]
struct Ids {
    state: u16,
    torque: u16,
    fdi: u16,
    gains: u16,
    faults: u16,
    timing: u16,
    bands: u16,
    events: u16,
    joint_states: u16,
    effort_command: u16,
}

/// Writes `recording.mcap` as the run goes.
pub struct McapRecorder {
    w: ::mcap::Writer<BufWriter<File>>,
    ids: Ids,
    buf: Vec<u8>,
    /// Wall-clock ns minus CLOCK_MONOTONIC ns, taken once when the recording starts.
    wall_offset_ns: i64,
    seq: u32,
    ticks_in_chunk: u64,
    events: EventTracker,
    /// Events due for the tick being written (kept to reuse the allocation).
    pending: Vec<Event>,
    bands: Option<fdi::detect::Thresholds>,
    ticks: u64,
    /// Wall ns of the first tick's deadline, and that tick's simulated time: the origin of the
    /// ROS 2 stamps.
    sim_origin_ns: Option<u64>,
    first_t: Option<f64>,
}

impl McapRecorder {
    pub fn create(
        path: &Path,
        info: &RunInfo,
        bands: Option<fdi::detect::Thresholds>,
    ) -> Result<Self, McapError> {
        let file = File::create(path).map_err(|source| McapError::Create {
            path: path.display().to_string(),
            source,
        })?;
        let opts = ::mcap::WriteOptions::new()
            .compression(Some(::mcap::Compression::Zstd))
            // Chunks close on the recorder's tick count, not on size.
            .chunk_size(None)
            // Compress inline on the supervisor's own core: zstd's worker threads would run on
            // whatever core is free, the plant's included.
            .compression_threads(0)
            // A chunk is built in memory and written whole: seeking back to patch its length
            // would leave a chunk of length u64::MAX at the tail of a killed writer's file,
            // which readers refuse, instead of a tail they can drop.
            .disable_seeking(true)
            // A ROS 2 bag (rosbags refuses any other profile) with two standard channels.
            .profile("ros2");
        let mut w = opts.create(BufWriter::with_capacity(256 * 1024, file))?;
        // The stack's own channels are JSON without a schema record (schema id 0, which the
        // MCAP spec allows for JSON and Foxglove plots as any JSON): ROS 2 readers know only
        // ros2msg/ros2idl schemas and refuse a file that has a jsonschema one, while they skip a
        // schemaless channel. The JSON Schemas travel in the `json_schemas` metadata instead.
        let ch = channels::all();
        let mut ids = [0u16; 8];
        for (i, (topic, _, _)) in ch.iter().enumerate() {
            ids[i] = w.add_channel(0, topic, "json", &BTreeMap::new())?;
        }
        let ros = |w: &mut ::mcap::Writer<_>, topic, ty, def: &str| -> Result<u16, McapError> {
            let sid = w.add_schema(ty, "ros2msg", def.as_bytes())?;
            // rosbag2 tells the QoS a topic was offered with; an empty list is "unknown".
            let meta = BTreeMap::from([("offered_qos_profiles".to_string(), String::new())]);
            Ok(w.add_channel(sid, topic, "cdr", &meta)?)
        };
        let joint_states = ros(
            &mut w,
            ros2::JOINT_STATES,
            ros2::JOINT_STATE_TYPE,
            ros2::JOINT_STATE_MSGDEF,
        )?;
        let effort_command = ros(
            &mut w,
            ros2::EFFORT_COMMAND,
            ros2::FLOAT64_MULTI_ARRAY_TYPE,
            ros2::FLOAT64_MULTI_ARRAY_MSGDEF,
        )?;
        let schemas: BTreeMap<String, String> = ch
            .iter()
            .map(|(topic, _, schema)| (topic.to_string(), schema.clone()))
            .collect();
        w.write_metadata(&::mcap::records::Metadata {
            name: "json_schemas".into(),
            metadata: schemas,
        })?;
        let ids = Ids {
            state: ids[0],
            torque: ids[1],
            fdi: ids[2],
            gains: ids[3],
            faults: ids[4],
            timing: ids[5],
            bands: ids[6],
            events: ids[7],
            joint_states,
            effort_command,
        };
        let wall = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as i64)
            .unwrap_or(0);
        let wall_offset_ns = wall - info.monotonic_now_ns as i64;
        let mut facts = info.facts.clone();
        facts.insert("wall_minus_monotonic_ns".into(), wall_offset_ns.to_string());
        w.write_metadata(&::mcap::records::Metadata {
            name: "run".into(),
            metadata: facts,
        })?;
        let map: BTreeMap<String, String> = CSV_SOURCES
            .iter()
            .map(|(c, t, p)| (c.to_string(), format!("{t} {p}")))
            .collect();
        w.write_metadata(&::mcap::records::Metadata {
            name: "csv_columns".into(),
            metadata: map,
        })?;
        let order: BTreeMap<String, String> = [(
            "order".to_string(),
            crate::record::columns().collect::<Vec<_>>().join(","),
        )]
        .into();
        w.write_metadata(&::mcap::records::Metadata {
            name: "csv_column_order".into(),
            metadata: order,
        })?;
        w.attach(&::mcap::Attachment {
            log_time: wall.max(0) as u64,
            create_time: wall.max(0) as u64,
            name: "config.toml".into(),
            media_type: "application/toml".into(),
            data: info.config_toml.as_bytes().into(),
        })?;
        w.flush()?;
        Ok(Self {
            w,
            ids,
            buf: Vec::with_capacity(2048),
            wall_offset_ns,
            seq: 0,
            ticks_in_chunk: 0,
            events: EventTracker::default(),
            pending: Vec::with_capacity(8),
            bands,
            ticks: 0,
            sim_origin_ns: None,
            first_t: None,
        })
    }

    fn wall(&self, monotonic_ns: u64) -> u64 {
        (monotonic_ns as i64 + self.wall_offset_ns).max(0) as u64
    }

    fn put(&mut self, channel: u16, stamp_ns: u64, seen_ns: u64) -> Result<(), McapError> {
        self.seq = self.seq.wrapping_add(1);
        let header = ::mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.seq,
            log_time: self.wall(stamp_ns),
            publish_time: self.wall(seen_ns),
        };
        self.w.write_to_known_channel(&header, &self.buf)?;
        Ok(())
    }

    /// One finalized tick, as the CSV row of the same tick holds it: `gains` carry the stamp
    /// they were published with.
    pub fn tick(
        &mut self,
        r: &TickRecord,
        torque_present: bool,
        seen: Seen,
    ) -> Result<(), McapError> {
        let s = &r.state;
        let stamp = s.header.stamp_ns;
        channels::STATE.encode(s, &mut self.buf);
        self.put(self.ids.state, stamp, seen.state_ns)?;
        if torque_present {
            channels::TORQUE.encode(&r.torque, &mut self.buf);
            self.put(self.ids.torque, r.torque.header.stamp_ns, seen.torque_ns)?;
        }
        if let Some(f) = &r.fdi {
            channels::FDI.encode(f, &mut self.buf);
            self.put(self.ids.fdi, f.header.stamp_ns, seen.fdi_ns)?;
        }
        let g = r.gains.header.stamp_ns;
        channels::GAINS.encode(&r.gains, &mut self.buf);
        self.put(self.ids.gains, g, g)?;
        // The same tick as the ROS 2 messages a ROS user's tools read (crate::ros2).
        // The ROS stamp is the tick's time on the stack's 10 ms grid, from the first tick's
        // deadline: in realtime the deadline itself, in lockstep the simulated time (the log time
        // stays when the sample was published, as on every channel).
        let ns = |t: f64| (t * 1e9).round() as u64;
        let origin = *self
            .sim_origin_ns
            .get_or_insert_with(|| (s.deadline_ns as i64 + self.wall_offset_ns).max(0) as u64)
            - ns(self.first_t.unwrap_or(s.t));
        self.first_t.get_or_insert(s.t);
        ros2::encode_joint_state(
            origin + ns(s.t),
            &s.q,
            &s.qd,
            &s.tau_applied_prev,
            &mut self.buf,
        )?;
        self.put(self.ids.joint_states, stamp, seen.state_ns)?;
        if torque_present {
            ros2::encode_effort_command(&r.torque.tau, &mut self.buf)?;
            self.put(
                self.ids.effort_command,
                r.torque.header.stamp_ns,
                seen.torque_ns,
            )?;
        }
        channels::TIMING.encode(s, &mut self.buf);
        self.put(self.ids.timing, stamp, seen.state_ns)?;
        if s.header.tick.checked_rem(channels::BANDS_EVERY) == Some(0) && self.bands.is_some() {
            let b = Bands {
                tick: s.header.tick,
                thr: self.bands,
            };
            channels::BANDS.encode(&b, &mut self.buf);
            self.put(self.ids.bands, stamp, seen.state_ns)?;
        }
        let mut pending = std::mem::take(&mut self.pending);
        self.events.state(s, |e| pending.push(e));
        if let Some(f) = &r.fdi {
            self.events.fdi(f, s.t, |e| pending.push(e));
        }
        for e in pending.drain(..) {
            self.event_at(&e, stamp)?;
        }
        self.pending = pending;
        self.ticks += 1;
        self.ticks_in_chunk += 1;
        if self.ticks_in_chunk == CHUNK_TICKS {
            // Closes the chunk (compressing it) and hands it to the OS: from here on a kill of
            // this process loses none of it. Between ticks, so every chunk holds whole ticks.
            self.w.flush()?;
            self.ticks_in_chunk = 0;
        }
        Ok(())
    }

    /// A fault command as published (with its stamp).
    pub fn fault(&mut self, c: &FaultCommand) -> Result<(), McapError> {
        channels::FAULTS.encode(c, &mut self.buf);
        let st = c.header.stamp_ns;
        self.put(self.ids.faults, st, st)
    }

    /// An event the supervisor knows of beyond what the samples show (a restart), at the
    /// stamp of the state of its tick.
    pub fn event_at(&mut self, e: &Event, stamp_ns: u64) -> Result<(), McapError> {
        channels::EVENTS.encode(e, &mut self.buf);
        self.put(self.ids.events, stamp_ns, stamp_ns)
    }

    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Attaches the report and writes the summary and footer.
    pub fn finish(mut self, report_json: &str) -> Result<(), McapError> {
        let now = self.wall(0).max(
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos() as u64)
                .unwrap_or(0),
        );
        self.w.attach(&::mcap::Attachment {
            log_time: now,
            create_time: now,
            name: "report.json".into(),
            media_type: "application/json".into(),
            data: report_json.as_bytes().into(),
        })?;
        self.w.finish()?;
        Ok(())
    }
}

/// What [`read`] found besides the table.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadInfo {
    /// The file ends with its footer (false: the writer was killed; read up to the last chunk).
    pub complete: bool,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    /// The events, in order.
    pub events: Vec<(u64, String)>,
}

/// Looks a field path (`header.tick`, `q[0]`, `t`) up in a decoded message.
pub fn lookup(v: &serde_json::Value, path: &str) -> Option<f64> {
    let mut cur = v;
    for part in path.split('.') {
        let (name, idx) = match part.find('[') {
            Some(i) => (
                &part[..i],
                part[i + 1..part.len() - 1].parse::<usize>().ok(),
            ),
            None => (part, None),
        };
        cur = cur.get(name)?;
        if let Some(i) = idx {
            cur = cur.get(i)?;
        }
    }
    cur.as_f64()
}

/// Reads `recording.mcap` back into the CSV's table (same columns, same values), reading a
/// killed run's file up to its last complete chunk.
pub fn read(path: &Path) -> Result<(Recording, ReadInfo), McapError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| McapError::Read {
        path: name.clone(),
        source,
    })?;
    let stream = ::mcap::MessageStream::new(&bytes).map_err(|source| McapError::Format {
        path: name.clone(),
        source,
    })?;
    let columns: Vec<String> = crate::record::columns().map(String::from).collect();
    let mut data: Vec<Vec<f64>> = vec![vec![]; columns.len()];
    // Only a finished file ends with the magic after its footer.
    let mut info = ReadInfo {
        complete: bytes.len() > 16 && bytes.ends_with(b"\x89MCAP0\r\n"),
        ..Default::default()
    };
    // The messages of the tick being assembled, by topic.
    let mut tick: BTreeMap<&'static str, serde_json::Value> = BTreeMap::new();
    let topics: [&'static str; 4] = ["/state", "/torque", "/fdi", "/gains"];
    let flush = |tick: &mut BTreeMap<&'static str, serde_json::Value>, data: &mut Vec<Vec<f64>>| {
        if !tick.contains_key("/state") {
            tick.clear();
            return;
        }
        for (c, (_, topic, p)) in CSV_SOURCES.iter().enumerate() {
            let msg = tick.get(topic);
            let v = match (*p, msg) {
                ("present", m) => m.is_some() as u8 as f64,
                (_, Some(m)) => lookup(m, p).unwrap_or(0.0),
                (_, None) => 0.0,
            };
            data[c].push(v);
        }
        tick.clear();
    };
    for (index, m) in stream.enumerate() {
        // A torn tail (the writer was killed): everything before it is whole.
        let Ok(m) = m else { break };
        let topic = m.channel.topic.as_str();
        *info.messages.entry(topic.to_string()).or_default() += 1;
        let Some(&t) = topics
            .iter()
            .find(|&&t| t == topic)
            .or(if topic == "/events" {
                Some(&"/events")
            } else {
                None
            })
        else {
            continue;
        };
        let v: serde_json::Value =
            serde_json::from_slice(&m.data).map_err(|e| McapError::Message {
                path: name.clone(),
                index,
                topic: topic.to_string(),
                detail: e.to_string(),
            })?;
        if t == "/events" {
            let kind = v.get("kind").and_then(|k| k.as_str()).unwrap_or("?");
            let k = lookup(&v, "tick").unwrap_or(0.0) as u64;
            info.events.push((k, kind.to_string()));
            continue;
        }
        if t == "/state" {
            flush(&mut tick, &mut data);
        }
        tick.insert(t, v);
    }
    flush(&mut tick, &mut data);
    // A reader that stopped at a torn chunk may have the state of a tick without its other
    // messages only if the tick straddled the chunk boundary, which the writer never does (a
    // chunk closes between ticks), so every tick read is whole.
    Ok((Recording { columns, data }, info))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::Recorder;

    #[test]
    fn the_column_map_is_the_csv_schema() {
        let mapped: Vec<&str> = CSV_SOURCES.iter().map(|(c, _, _)| *c).collect();
        assert_eq!(mapped, crate::record::columns().collect::<Vec<_>>());
    }

    fn tick(k: u64) -> (TickRecord, bool) {
        let mut r = TickRecord {
            state: Default::default(),
            torque: Default::default(),
            fdi: (!k.is_multiple_of(3)).then(FdiSample::default),
            gains: Default::default(),
        };
        r.state.header.tick = k;
        r.state.header.stamp_ns = 1_000_000_000 + k * 10_000_000;
        r.state.t = k as f64 * 0.01;
        r.state.q = [(k as f64).sin() / 3.0, 1e-300 * k as f64];
        r.state.fault_alpha = [0.0, if k >= 50 { 0.3 } else { 0.0 }];
        r.torque.header.tick = k;
        r.torque.tau = [0.1 + 0.2 * k as f64, -7.0];
        r.torque.compute_ns = 1234 + k;
        if let Some(f) = &mut r.fdi {
            f.header.instance = 1;
            f.header.tick = k;
            f.r_q_dot = [k as f64 / 7.0, -1.0 / 3.0];
            f.alarm = (k >= 60) as u32;
        }
        r.gains.kp = [100.0 + k as f64 / 9.0, 200.0];
        r.gains.seq = k;
        // As the supervisor records it: a torque that never arrived is all zeros.
        let present = !k.is_multiple_of(5);
        if !present {
            r.torque = Default::default();
        }
        (r, present)
    }

    use ipc_types::FdiSample;

    #[test]
    fn the_mcap_holds_the_csv_bit_for_bit_and_a_killed_file_reads_to_its_last_chunk() {
        let dir = std::env::temp_dir().join(format!("mcap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let info = RunInfo {
            facts: BTreeMap::new(),
            config_toml: "[run]\n",
            monotonic_now_ns: 1_000_000_000,
        };
        let mut csv = Recorder::create(&dir.join("r.csv")).unwrap();
        let mut m = McapRecorder::create(&dir.join("r.mcap"), &info, None).unwrap();
        let mut killed = vec![];
        for k in 0..250 {
            let (r, torque) = tick(k);
            csv.row(&r, torque).unwrap();
            m.tick(&r, torque, Seen::default()).unwrap();
            if k == 249 {
                // What a SIGKILL now would leave: the open chunk (ticks 200..249) is not there.
                killed = std::fs::read(dir.join("r.mcap")).unwrap();
            }
        }
        csv.flush().unwrap();
        m.finish("{}").unwrap();
        let from_csv = Recording::read(&dir.join("r.csv")).unwrap();
        let (from_mcap, info) = read(&dir.join("r.mcap")).unwrap();
        assert!(info.complete);
        assert_eq!(from_mcap.columns, from_csv.columns);
        for (c, name) in from_csv.columns.iter().enumerate() {
            let a: Vec<u64> = from_csv.data[c].iter().map(|v| v.to_bits()).collect();
            let b: Vec<u64> = from_mcap.data[c].iter().map(|v| v.to_bits()).collect();
            assert_eq!(a, b, "column {name}");
        }
        assert_eq!(info.messages["/state"], 250);
        assert_eq!(info.messages["/torque"], 200);
        assert!(info.events.contains(&(50, "fault_injected".into())));
        assert!(info.events.contains(&(61, "detection".into())));

        std::fs::write(dir.join("killed.mcap"), &killed).unwrap();
        let (part, pinfo) = read(&dir.join("killed.mcap")).unwrap();
        assert!(!pinfo.complete);
        assert_eq!(
            part.col("tick").unwrap(),
            &from_csv.col("tick").unwrap()[..200]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
