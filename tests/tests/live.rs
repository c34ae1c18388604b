//! The live view speaks the Foxglove WebSocket protocol: a client written here from the
//! protocol's description (subprotocol `foxglove.websocket.v1`, JSON text ops, binary
//! `messageData` frames) connects to a running stack's `live` process, subscribes to the state
//! channel and receives every tick at the stack's 100 Hz, and the safety monitor's decisions on
//! the events channel as the run's report has them.

use stack_tests::*;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

type Ws = tungstenite::WebSocket<TcpStream>;

/// Connects (retrying while the stack starts) with the Foxglove subprotocol.
fn connect(addr: &str, timeout: Duration) -> Ws {
    let t0 = Instant::now();
    loop {
        if let Ok(stream) = TcpStream::connect(addr) {
            stream
                .set_read_timeout(Some(Duration::from_secs(3)))
                .unwrap();
            let mut req = format!("ws://{addr}/").into_client_request().unwrap();
            req.headers_mut().insert(
                "Sec-WebSocket-Protocol",
                "foxglove.websocket.v1".parse().unwrap(),
            );
            let (ws, resp) = tungstenite::client(req, stream).expect("websocket handshake");
            assert_eq!(
                resp.headers()
                    .get("Sec-WebSocket-Protocol")
                    .and_then(|v| v.to_str().ok()),
                Some("foxglove.websocket.v1"),
                "the server must accept the Foxglove subprotocol"
            );
            return ws;
        }
        assert!(t0.elapsed() < timeout, "nothing listens on {addr}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn text(ws: &mut Ws) -> serde_json::Value {
    loop {
        match ws.read().expect("a message from the live view") {
            Message::Text(t) => return serde_json::from_str(t.as_str()).unwrap(),
            Message::Ping(_) | Message::Pong(_) => {}
            other => panic!("expected a text op, got {other:?}"),
        }
    }
}

/// The guarded run of the 100 Hz test: a 50 % loss on joint 1 at 3.5 s, after the monitor's
/// 3 s of healthy-level warm-up. In lockstep (`--clock lockstep`, this config, 12 s) the
/// monitor vetoed joint 1 at its isolation (7.51 s: the deficit must hold 0.2 s first) and
/// allowed it at 7.71 s.
const GUARDED: &str =
    "[run.guard]\n[scenario]\nfaults = [{ time = 3.5, joint = 1, alpha = 0.5 }]\n";

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn a_foxglove_client_receives_every_state_tick_at_100_hz() {
    let out = out_dir("live");
    let ns = namespace("live");
    let addr = format!("127.0.0.1:{}", free_port());
    let cfg = config(&out, GUARDED);
    // No fixed end: the stack runs until the client has its window of samples, then the test
    // stops it, so a slow start-up delays the test instead of eating into the window.
    let sup = spawn_until_stopped(
        &ns,
        &out,
        &["--live", &addr, "--config", cfg.to_str().unwrap()],
    );
    let mut ws = connect(&addr, Duration::from_secs(60));

    let info = text(&mut ws);
    assert_eq!(info["op"], "serverInfo", "{info}");
    let adv = text(&mut ws);
    assert_eq!(adv["op"], "advertise", "{adv}");
    let chans = adv["channels"].as_array().unwrap();
    let topics: Vec<&str> = chans.iter().map(|c| c["topic"].as_str().unwrap()).collect();
    for t in [
        "/state", "/torque", "/fdi", "/gains", "/faults", "/timing", "/bands", "/events",
    ] {
        assert!(topics.contains(&t), "{t} not advertised: {topics:?}");
    }
    let state = chans.iter().find(|c| c["topic"] == "/state").unwrap();
    assert_eq!(state["encoding"], "json");
    assert_eq!(state["schemaName"], "ftc.StateSample.v2");
    assert_eq!(state["schemaEncoding"], "jsonschema");
    let events = chans.iter().find(|c| c["topic"] == "/events").unwrap();
    assert_eq!(events["schemaName"], "ftc.Event.v1");
    let (sub_id, events_id) = (42u32, 43u32);
    let subscribe = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [
            {"id": sub_id, "channelId": state["id"]},
            {"id": events_id, "channelId": events["id"]},
        ],
    });
    ws.send(Message::text(subscribe.to_string())).unwrap();

    // Five seconds of samples, timed from the first one received, and on until the monitor
    // has allowed the compensation of the faulty joint (about 8 s into the run).
    let mut ticks = vec![];
    let mut stamps = vec![];
    let mut guard = vec![];
    let mut first: Option<Instant> = None;
    let window = Duration::from_secs(5);
    let mut last = Instant::now();
    let started = Instant::now();
    let allowed = |g: &[serde_json::Value]| {
        g.iter().any(|e| {
            e["joint"] == 1
                && e["detail"]
                    .as_str()
                    .is_some_and(|d| d.starts_with("allowed: "))
        })
    };
    while first.is_none_or(|f| f.elapsed() < window) || !allowed(&guard) {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "no decision of the safety monitor allowing joint 1 reached the client in 60 s; \
             it received {guard:?}; {}",
            host_context(&out)
        );
        let Message::Binary(frame) = ws.read().expect("state samples") else {
            continue;
        };
        assert!(frame.len() > 13 && frame[0] == 0x01, "not messageData");
        let sub = u32::from_le_bytes(frame[1..5].try_into().unwrap());
        let log_time = u64::from_le_bytes(frame[5..13].try_into().unwrap());
        let msg: serde_json::Value = serde_json::from_slice(&frame[13..]).unwrap();
        if sub == events_id {
            if msg["kind"] == "guard" {
                guard.push(msg);
            }
            continue;
        }
        assert_eq!(sub, sub_id);
        first.get_or_insert_with(Instant::now);
        last = Instant::now();
        ticks.push(msg["header"]["tick"].as_u64().unwrap());
        stamps.push(log_time);
    }
    let elapsed = (last - first.unwrap()).as_secs_f64();
    drop(ws);
    sup.stop(&out);

    let gaps: Vec<(u64, u64)> = ticks
        .windows(2)
        .filter(|w| w[1] != w[0] + 1)
        .map(|w| (w[0], w[1]))
        .collect();
    assert!(
        gaps.is_empty(),
        "ticks not consecutive at {gaps:?}; {}",
        host_context(&out)
    );
    // Received rate over the window (the view forwards what it takes on each wake-up of the
    // supervisor's inbox, once a tick, so the ends of the window are uncertain by about one
    // tick, 0.2 % of 5 s) and the rate of the samples' own stamps: both must be the stack's
    // 100 Hz within ±2 Hz.
    let received_hz = (ticks.len() - 1) as f64 / elapsed;
    let span_s = (stamps[stamps.len() - 1] - stamps[0]) as f64 / 1e9;
    let stamped_hz = (ticks.len() - 1) as f64 / span_s;
    eprintln!(
        "{} state samples over {elapsed:.3} s: received {received_hz:.2} Hz, stamped {stamped_hz:.2} Hz",
        ticks.len()
    );
    for (what, hz) in [("received", received_hz), ("stamped", stamped_hz)] {
        assert!(
            (98.0..=102.0).contains(&hz),
            "{what} {hz:.2} Hz; {}",
            host_context(&out)
        );
    }

    // Every decision the client saw is the report's, in order: the same tick, time, joint and
    // figure (NaN, no figure, is JSON null in both), and `VERDICT: why` in the detail. The
    // report may have more: the client stopped reading before the run ended.
    eprintln!("guard events at the client: {guard:?}");
    let r = report(&out);
    let decided = r["guard_events"].as_array().unwrap();
    assert!(
        guard.len() <= decided.len(),
        "{} decisions live, {} in the report",
        guard.len(),
        decided.len()
    );
    for (live, rec) in guard.iter().zip(decided) {
        let detail = format!(
            "{}: {}",
            rec["verdict"].as_str().unwrap(),
            rec["detail"].as_str().unwrap()
        );
        assert_eq!(
            (&live["tick"], &live["t"], &live["joint"], &live["value"]),
            (&rec["tick"], &rec["t"], &rec["joint"], &rec["value"]),
            "live {live} against the report's {rec}"
        );
        assert_eq!(live["detail"].as_str(), Some(detail.as_str()), "{live}");
    }
    let log = std::fs::read_to_string(out.join("logs").join("live.log")).unwrap();
    assert!(log.contains("foxglove.websocket.v1"), "{log}");
    assert!(
        log.contains(&format!(
            "{} safety monitor decisions forwarded, 0 refused, 0 lost",
            decided.len()
        )),
        "the view did not forward each of the {} decisions: {log}",
        decided.len()
    );
}

/// What a client subscribed to every channel received, until the server went away.
#[derive(Debug, Default)]
struct Received {
    /// Messages per channel topic.
    per_topic: std::collections::BTreeMap<String, u64>,
    /// The tick of every /state message, in the order received.
    state_ticks: Vec<u64>,
}

impl Received {
    fn total(&self) -> u64 {
        self.per_topic.values().sum()
    }
}

/// A client that subscribes to every channel and reads until the server goes away; `states`
/// counts the /state messages as they come, for the test to wait on.
fn subscribe_all(
    addr: String,
    states: std::sync::Arc<std::sync::atomic::AtomicU64>,
) -> std::thread::JoinHandle<Received> {
    std::thread::spawn(move || {
        let mut ws = connect(&addr, Duration::from_secs(60));
        let _info = text(&mut ws);
        let adv = text(&mut ws);
        let channels = adv["channels"].as_array().unwrap();
        // Each subscription's id is its channel's id.
        let topic_of: std::collections::BTreeMap<u32, String> = channels
            .iter()
            .map(|c| {
                let id = c["id"].as_u64().unwrap() as u32;
                (id, c["topic"].as_str().unwrap().to_string())
            })
            .collect();
        let subs: Vec<serde_json::Value> = channels
            .iter()
            .map(|c| serde_json::json!({"id": c["id"], "channelId": c["id"]}))
            .collect();
        let sub = serde_json::json!({"op": "subscribe", "subscriptions": subs});
        ws.send(Message::text(sub.to_string())).unwrap();
        let mut got = Received::default();
        while let Ok(m) = ws.read() {
            let Message::Binary(frame) = m else { continue };
            assert!(frame.len() > 13 && frame[0] == 0x01, "not messageData");
            let sub = u32::from_le_bytes(frame[1..5].try_into().unwrap());
            let topic = topic_of.get(&sub).expect("a subscribed channel").clone();
            if topic == "/state" {
                let msg: serde_json::Value = serde_json::from_slice(&frame[13..]).unwrap();
                got.state_ticks
                    .push(msg["header"]["tick"].as_u64().unwrap());
                states.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
            *got.per_topic.entry(topic).or_default() += 1;
        }
        got
    })
}

/// What one `--rt` run cost, from its report.json and recording.mcap.
#[derive(Debug)]
struct Cost {
    state_to_torque_p99_us: f64,
    deadline_misses: u64,
    supervisor_p50_us: f64,
    supervisor_p99_us: f64,
    mcap_bytes: u64,
    csv_bytes: u64,
    ticks: u64,
}

fn cost_of(out: &std::path::Path) -> Cost {
    let r = report(out);
    let size = |f: &str| std::fs::metadata(out.join(f)).map(|m| m.len()).unwrap_or(0);
    let sup_us = &r["processes"]["supervisor"]["compute_us"];
    Cost {
        state_to_torque_p99_us: r["latency_us"]["state_to_torque"]["p99"].as_f64().unwrap(),
        deadline_misses: r["deadline_misses"].as_u64().unwrap(),
        supervisor_p50_us: sup_us["p50"].as_f64().unwrap(),
        supervisor_p99_us: sup_us["p99"].as_f64().unwrap(),
        mcap_bytes: size("recording.mcap"),
        csv_bytes: size("recording.csv"),
        ticks: r["ticks"].as_u64().unwrap(),
    }
}

/// A fixed-length `--rt` run with no peer (nothing in it can race the run's end).
fn rt_run(test: &str, duration_s: u32, extra: &[&str]) -> Cost {
    let out = out_dir(test);
    let ns = namespace(test);
    let d = duration_s.to_string();
    let mut args = vec!["--duration", d.as_str(), "--rt"];
    args.extend_from_slice(extra);
    let sup = spawn_run(&ns, &out, &args);
    let o = sup.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    cost_of(&out)
}

/// An `--rt` run with the live view and a client subscribed to every channel: it runs until
/// the client has received `secs` seconds of state samples, then the test stops it, so the
/// client's connection time never shortens what it receives.
fn rt_run_with_client(test: &str, secs: u32) -> (Cost, Received, std::path::PathBuf) {
    let out = out_dir(test);
    let ns = namespace(test);
    let addr = format!("127.0.0.1:{}", free_port());
    let sup = spawn_until_stopped(&ns, &out, &["--rt", "--live", &addr]);
    let states = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let client = subscribe_all(addr, states.clone());
    let want = 100 * secs as u64;
    wait_until(
        &format!("{want} state samples at the client"),
        &out,
        Duration::from_secs(secs as u64 * 3 + 60),
        || (states.load(std::sync::atomic::Ordering::Relaxed) >= want).then_some(()),
    );
    sup.stop(&out);
    let received = client.join().unwrap();
    (cost_of(&out), received, out)
}

/// docs/PERFORMANCE.md ("The live view and the MCAP recording"): one `--rt` run each without
/// the live view, with it and a client subscribed to every channel, and without the MCAP. The
/// test holds what holds on any machine; the comparison of the three is a printed figure.
#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests (30 s)"]
fn the_live_view_and_the_mcap_recording_cost_the_stack_little() {
    // 8 s runs in the suite (800 ticks each: what is asserted below is per message, not a tail,
    // so a short run sees it as well as a long one); the documented figures are from
    // LIVE_COST_SECS=60. The bounds below hold for either.
    let secs: u32 = std::env::var("LIVE_COST_SECS")
        .ok()
        .map(|v| {
            v.parse()
                .expect("LIVE_COST_SECS: a whole number of seconds")
        })
        .unwrap_or(8);
    assert!(secs >= 5, "LIVE_COST_SECS={secs}: at least 5 s");
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let plain = rt_run("cost-plain", secs, &[]);
    let (live, received, out) = rt_run_with_client("cost-live", secs);
    let nomcap = rt_run("cost-nomcap", secs, &["--no-mcap"]);
    let load2 = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    eprintln!("loadavg before {} after {}", load.trim(), load2.trim());
    eprintln!("without the live view: {plain:?}");
    eprintln!(
        "with the live view and a client ({} messages received: {:?}): {live:?}",
        received.total(),
        received.per_topic
    );
    eprintln!("without the MCAP: {nomcap:?}");
    let mcap_per_min = plain.mcap_bytes as f64 * 60.0 / secs as f64;
    eprintln!(
        "MCAP {:.0} kB per minute (CSV {:.0} kB per minute)",
        mcap_per_min / 1e3,
        plain.csv_bytes as f64 * 60.0 / secs as f64 / 1e3
    );
    // The comparison is a figure, not a bound (a test never asserts that one set-up is faster
    // than another: on a shared machine two runs differ by 3× with nothing changed, see
    // docs/PERFORMANCE.md).
    let base = plain
        .state_to_torque_p99_us
        .max(nomcap.state_to_torque_p99_us);
    eprintln!(
        "FIGURE state→torque p99: with the view {:.1} µs, without {:.1} / {:.1} µs (plain / no \
         MCAP), {:.2} × the larger; supervisor compute p50 with the MCAP {:.1} µs, without \
         {:.1} µs",
        live.state_to_torque_p99_us,
        plain.state_to_torque_p99_us,
        nomcap.state_to_torque_p99_us,
        live.state_to_torque_p99_us / base,
        plain.supervisor_p50_us,
        nomcap.supervisor_p50_us
    );

    // Every message reached the client: every state tick from its first to its last, with no
    // gap, each tick's torque, fdi, gains and timing beside it (the supervisor publishes the
    // gains in force every tick), and the view dropped no frame for it.
    let ticks = &received.state_ticks;
    let gaps: Vec<(u64, u64)> = ticks
        .windows(2)
        .filter(|w| w[1] != w[0] + 1)
        .map(|w| (w[0], w[1]))
        .collect();
    assert!(
        gaps.is_empty(),
        "state ticks missing at the client at {gaps:?}; {}",
        host_context(&out)
    );
    let n_state = ticks.len() as u64;
    assert!(n_state >= 100 * secs as u64, "{n_state} state messages");
    for topic in ["/torque", "/fdi", "/gains", "/timing"] {
        let n = received.per_topic.get(topic).copied().unwrap_or(0);
        // The subscription starts and the stop ends on a tick boundary of each channel in turn:
        // one tick either side. The gains lead by one more: the supervisor publishes the gains
        // for k + 1 once it has tick k, before state k + 1 exists (seen: 2004 gains against
        // 2001 states, in a fresh-clone CI run).
        let lead = u64::from(topic == "/gains");
        assert!(
            n <= n_state + 2 + lead && n + 2 >= n_state,
            "{topic}: {n} messages against {n_state} states: {:?}",
            received.per_topic
        );
    }
    let log = std::fs::read_to_string(out.join("logs").join("live.log")).unwrap();
    assert!(
        log.contains("stopped; 0 frames dropped for slow clients"),
        "the view dropped frames for the client: {log}"
    );
    // No deadline-miss growth with the view: at most 5 more than without it (all three runs
    // measured 0, docs/PERFORMANCE.md).
    assert!(
        live.deadline_misses <= plain.deadline_misses + 5,
        "{} deadline misses with the view, {} without; {}",
        live.deadline_misses,
        plain.deadline_misses,
        host_context(&out)
    );
    assert!(
        mcap_per_min <= MCAP_BYTES_PER_MIN * 1.5,
        "{mcap_per_min} B/min"
    );
    // The supervisor's own compute with the MCAP, against the 10 ms tick: measured p50 57 µs
    // and p99 0.71 ms (the chunk's compression once every 100 ticks). Bounds: the p50 within a
    // tenth of a tick (1 ms, 17× the measured) and the p99 within a fifth (2 ms), with and
    // without the view.
    for (what, c) in [("without the view", &plain), ("with the view", &live)] {
        assert!(
            c.supervisor_p50_us <= 1000.0 && c.supervisor_p99_us <= 2000.0,
            "supervisor compute {what}: p50 {} µs, p99 {} µs; {}",
            c.supervisor_p50_us,
            c.supervisor_p99_us,
            host_context(&out)
        );
    }
    assert!(live.ticks >= 100 * secs as u64, "{} ticks", live.ticks);
}

/// Bytes of recording.mcap per minute of the default run, measured: 3 405 964 bytes in 60 s
/// with the ROS 2 channels (2 738 914 before them; docs/PERFORMANCE.md).
const MCAP_BYTES_PER_MIN: f64 = 3.41e6;

/// The Panda's joints, root to tip, as its URDF names them.
const PANDA_JOINTS: [&str; 7] = [
    "panda_joint1",
    "panda_joint2",
    "panda_joint3",
    "panda_joint4",
    "panda_joint5",
    "panda_joint6",
    "panda_joint7",
];

/// Advertise's channel of `topic`, checked as a JSON channel with a JSON Schema.
fn channel<'a>(adv: &'a serde_json::Value, topic: &str, schema: &str) -> &'a serde_json::Value {
    let c = adv["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == topic)
        .unwrap_or_else(|| panic!("{topic} not advertised: {adv}"));
    assert_eq!(c["encoding"], "json", "{c}");
    assert_eq!(c["schemaName"], schema, "{c}");
    assert_eq!(c["schemaEncoding"], "jsonschema", "{c}");
    let s: serde_json::Value = serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
    assert!(s["properties"].is_object(), "{s}");
    c
}

/// One `messageData` frame on `sub`: its log time and its JSON.
fn message(frame: &[u8], sub: u32) -> (u64, serde_json::Value) {
    assert!(frame.len() > 13 && frame[0] == 0x01, "not messageData");
    assert_eq!(u32::from_le_bytes(frame[1..5].try_into().unwrap()), sub);
    let log_time = u64::from_le_bytes(frame[5..13].try_into().unwrap());
    (log_time, serde_json::from_slice(&frame[13..]).unwrap())
}

/// docs/INTERFACES.md ("The live view of an n-joint run"): `supervisor robot run --live` on a
/// Panda at 1 kHz serves /joint_states with the URDF's seven joint names, every tenth tick (the
/// documented 100 Hz), arrays of seven finite numbers.
#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn a_foxglove_client_sees_a_1_khz_panda_at_the_documented_100_hz() {
    let out = out_dir("live-v3");
    let ns = namespace("live-v3");
    let addr = format!("127.0.0.1:{}", free_port());
    let child = std::process::Command::new(bin("supervisor"))
        .args(["robot", "run", "--robot", "panda", "--rate", "1000"])
        .args(["--duration", UNTIL_STOPPED_S, "--namespace", &ns, "--out"])
        .arg(&out)
        .args(["--no-plots", "--live", &addr])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn supervisor robot run");
    let sup = Running::from(child);
    let mut ws = connect(&addr, Duration::from_secs(60));
    let info = text(&mut ws);
    assert_eq!(info["op"], "serverInfo", "{info}");
    let adv = text(&mut ws);
    assert_eq!(adv["op"], "advertise", "{adv}");
    let js = channel(&adv, "/joint_states", "ftc.JointStates.v3");
    channel(&adv, "/torque", "ftc.TorqueSample.v3");
    channel(&adv, "/fdi", "ftc.FdiSample.v3");
    channel(&adv, "/gains", "ftc.GainsSample.v3");
    let sub_id = 7u32;
    let subscribe = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [{"id": sub_id, "channelId": js["id"]}],
    });
    ws.send(Message::text(subscribe.to_string())).unwrap();

    // 400 samples: 4 s at 100 Hz, counted from the first one, so a slow start-up only delays.
    let want = 400;
    let (mut ticks, mut stamps) = (vec![], vec![]);
    let (mut first, mut last) = (None, Instant::now());
    while ticks.len() < want {
        let Message::Binary(frame) = ws.read().expect("joint states") else {
            continue;
        };
        let (log_time, m) = message(&frame, sub_id);
        first.get_or_insert_with(Instant::now);
        last = Instant::now();
        let names: Vec<&str> = m["name"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_str().unwrap())
            .collect();
        assert_eq!(names, PANDA_JOINTS, "{m}");
        for field in ["position", "velocity", "effort"] {
            let v = m[field].as_array().unwrap();
            assert_eq!(v.len(), 7, "{field}: {m}");
            assert!(
                v.iter().all(|x| x.as_f64().is_some_and(f64::is_finite)),
                "{field}: {m}"
            );
        }
        ticks.push(m["header"]["tick"].as_u64().unwrap());
        stamps.push(log_time);
    }
    let elapsed = (last - first.unwrap()).as_secs_f64();
    drop(ws);
    sup.stop(&out);

    // Evenly stepped: every tenth tick of the 1 kHz run, none lost.
    let off: Vec<(u64, u64)> = ticks
        .windows(2)
        .filter(|w| w[1] != w[0] + 10)
        .map(|w| (w[0], w[1]))
        .collect();
    assert!(
        off.is_empty() && ticks[0] % 10 == 0,
        "not every tenth tick: first {}, steps off at {off:?}; {}",
        ticks[0],
        host_context(&out)
    );
    // The ends of the window are uncertain by a wake-up of the view (1 ms of 4 s).
    let received_hz = (ticks.len() - 1) as f64 / elapsed;
    let stamped_hz = (ticks.len() - 1) as f64 / ((stamps[want - 1] - stamps[0]) as f64 / 1e9);
    eprintln!("{want} joint states over {elapsed:.3} s: received {received_hz:.2} Hz, stamped {stamped_hz:.2} Hz");
    for (what, hz) in [("received", received_hz), ("stamped", stamped_hz)] {
        assert!(
            (98.0..=102.0).contains(&hz),
            "{what} {hz:.2} Hz; {}",
            host_context(&out)
        );
    }
    let log = std::fs::read_to_string(out.join("logs").join("live.log")).unwrap();
    assert!(log.contains("7 joints at 1000 Hz"), "{log}");
    assert!(log.contains(" 0 samples refused"), "{log}");
    // docs/PERFORMANCE.md: the view's CPU 2.25–3.36 % of a core in 20 s runs; bound 15 %
    // (4.5× the largest). The loop's round trip with the view (p99 49–74 µs measured; how it
    // compares with a run without the view is a figure, not a test) within the 1 ms period.
    let cpu: f64 = log
        .split("live: CPU ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no CPU line in the view's log: {log}"));
    assert!(cpu < 15.0, "the view took {cpu} % of a core");
    let r = report(&out);
    let p99 = r["round_trip_us"]["p99"]
        .as_f64()
        .expect("round_trip_us.p99");
    assert!(
        p99 < 100.0 * 10.0,
        "state → torque p99 {p99} µs with the view"
    );
}

/// A `live --contract v3` beside a peer that publishes bad v3 samples: only those that pass
/// `ipc_types::validate_v3` reach the client; the others are counted in the view's log, the
/// first by name.
#[test]
fn the_v3_view_forwards_no_sample_that_fails_validation() {
    use ipc_types::services::{Inbox, Topic};
    use ipc_types::{samples_v3::header_v3, StateSampleV3, TorqueSampleV3};
    let out = out_dir("live-v3-bad");
    let ns = namespace("live-v3-bad");
    let addr = format!("127.0.0.1:{}", free_port());
    let log = out.join("live.log");
    let view = std::process::Command::new(bin("live"))
        .args(["--contract", "v3", "--namespace", &ns, "--addr", &addr])
        .args(["--joint-names=a,b,c", "--rate", "100", "--max-rate", "100"])
        .stdout(std::fs::File::create(&log).unwrap())
        .stderr(std::fs::File::options().append(true).open(&log).unwrap())
        .spawn()
        .expect("spawn live");
    // Stopped by SIGTERM below, or by the guard when an assertion fails first.
    let view = Running::from(view);
    let mut ws = connect(&addr, Duration::from_secs(30));
    let _info = text(&mut ws);
    let adv = text(&mut ws);
    let js = channel(&adv, "/joint_states", "ftc.JointStates.v3");
    let subscribe = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [{"id": 1, "channelId": js["id"]}],
    });
    ws.send(Message::text(subscribe.to_string())).unwrap();
    ws.get_mut()
        .set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();

    let bus = node::bus::Bus::new(&ns, "badpeer").unwrap();
    let state = bus
        .outlet::<StateSampleV3>(Topic::State, &[Inbox::Supervisor])
        .unwrap();
    let torque = bus
        .outlet::<TorqueSampleV3>(Topic::Torque, &[Inbox::Supervisor])
        .unwrap();
    let good = |tick: u64| {
        let mut s = StateSampleV3 {
            header: header_v3(tick),
            joints: 3,
            rate_hz: 100.0,
            t: tick as f64 / 100.0,
            ..Default::default()
        };
        s.q[..3].copy_from_slice(&[0.1, 0.2, 0.3]);
        s
    };
    let read = |ws: &mut Ws| -> Option<u64> {
        match ws.read() {
            Ok(Message::Binary(f)) => Some(message(&f, 1).1["header"]["tick"].as_u64().unwrap()),
            Ok(_) => None,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                None
            }
            Err(e) => panic!("the view went away: {e}"),
        }
    };
    // Until the subscription is in force (the server takes it on its own thread): good samples
    // with ticks from 1000 on, until one arrives.
    let t0 = Instant::now();
    let mut probe = 1000;
    loop {
        state.send(good(probe)).unwrap();
        probe += 1;
        if read(&mut ws).is_some_and(|t| t >= 1000) {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "no sample reached the client"
        );
    }
    let mut bad = vec![];
    let mut s = good(1);
    s.q[1] = f64::NAN;
    bad.push(s);
    let mut s = good(2);
    s.joints = 7;
    bad.push(s);
    let mut s = good(3);
    s.q[5] = 1.0; // beyond the 3 joints in use
    bad.push(s);
    let mut s = good(4);
    s.rate_hz = 1000.0;
    bad.push(s);
    let mut s = good(5);
    s.header.layout_version = 2;
    bad.push(s);
    state.send(good(0)).unwrap();
    for s in bad {
        state.send(s).unwrap();
    }
    let mut t = TorqueSampleV3 {
        header: header_v3(6),
        joints: 3,
        ..Default::default()
    };
    t.tau[0] = f64::INFINITY;
    torque.send(t).unwrap();
    state.send(good(9)).unwrap();
    let mut got = vec![];
    while got.last() != Some(&9) {
        if let Some(t) = read(&mut ws) {
            if t < 1000 {
                got.push(t);
            }
        }
        assert!(t0.elapsed() < Duration::from_secs(30), "received {got:?}");
    }
    assert_eq!(got, [0, 9], "only the valid samples are forwarded");
    drop(ws);
    let pid = view.id();
    // SAFETY: our own child, not yet reaped.
    unsafe { libc::kill(pid as i32, libc::SIGTERM) };
    let text = wait_until(
        "the view's exit line",
        &out,
        Duration::from_secs(10),
        || {
            let t = std::fs::read_to_string(&log).unwrap_or_default();
            t.contains("samples refused").then_some(t)
        },
    );
    drop(view);
    assert!(text.contains(", 6 samples refused"), "{text}");
    assert!(
        text.contains(
            "refused a state sample (counted, not forwarded): field 'q' of joint 2 is not finite"
        ),
        "{text}"
    );
}
