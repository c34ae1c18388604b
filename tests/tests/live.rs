//! The live view speaks the Foxglove WebSocket protocol: a client written here from the
//! protocol's description (subprotocol `foxglove.websocket.v1`, JSON text ops, binary
//! `messageData` frames) connects to a running stack's `live` process, subscribes to the state
//! channel and receives every tick at the stack's 100 Hz.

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

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn a_foxglove_client_receives_every_state_tick_at_100_hz() {
    let out = out_dir("live");
    let ns = namespace("live");
    let addr = format!("127.0.0.1:{}", free_port());
    let sup = spawn_run(&ns, &out, &["--duration", "14", "--live", &addr]);
    let mut ws = connect(&addr, Duration::from_secs(20));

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
    let sub_id = 42u32;
    let subscribe = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [{"id": sub_id, "channelId": state["id"]}],
    });
    ws.send(Message::text(subscribe.to_string())).unwrap();

    // Five seconds of samples, timed from the first one received.
    let mut ticks = vec![];
    let mut stamps = vec![];
    let mut first: Option<Instant> = None;
    let window = Duration::from_secs(5);
    let mut last = Instant::now();
    while first.is_none_or(|f| f.elapsed() < window) {
        let Message::Binary(frame) = ws.read().expect("state samples") else {
            continue;
        };
        assert!(frame.len() > 13 && frame[0] == 0x01, "not messageData");
        let sub = u32::from_le_bytes(frame[1..5].try_into().unwrap());
        assert_eq!(sub, sub_id);
        let log_time = u64::from_le_bytes(frame[5..13].try_into().unwrap());
        let msg: serde_json::Value = serde_json::from_slice(&frame[13..]).unwrap();
        first.get_or_insert_with(Instant::now);
        last = Instant::now();
        ticks.push(msg["header"]["tick"].as_u64().unwrap());
        stamps.push(log_time);
    }
    let elapsed = (last - first.unwrap()).as_secs_f64();
    drop(ws);
    let run = sup.wait_with_output().unwrap();
    assert!(run.status.success(), "supervisor: {}", stderr(&run));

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
    let log = std::fs::read_to_string(out.join("logs").join("live.log")).unwrap();
    assert!(log.contains("foxglove.websocket.v1"), "{log}");
}

/// A client that subscribes to every channel and reads until the server goes away; returns the
/// messages it received.
fn subscribe_all(addr: String) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let mut ws = connect(&addr, Duration::from_secs(30));
        let _info = text(&mut ws);
        let adv = text(&mut ws);
        let subs: Vec<serde_json::Value> = adv["channels"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| serde_json::json!({"id": c["id"], "channelId": c["id"]}))
            .collect();
        let sub = serde_json::json!({"op": "subscribe", "subscriptions": subs});
        ws.send(Message::text(sub.to_string())).unwrap();
        let mut n = 0;
        while let Ok(m) = ws.read() {
            n += u64::from(matches!(m, Message::Binary(_)));
        }
        n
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
}

fn rt_run(test: &str, duration_s: u32, extra: &[&str]) -> (Cost, std::path::PathBuf) {
    let out = out_dir(test);
    let ns = namespace(test);
    let d = duration_s.to_string();
    let mut args = vec!["--duration", d.as_str(), "--rt"];
    args.extend_from_slice(extra);
    let sup = spawn_run(&ns, &out, &args);
    let o = sup.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&out);
    let size = |f: &str| std::fs::metadata(out.join(f)).map(|m| m.len()).unwrap_or(0);
    let sup_us = &r["processes"]["supervisor"]["compute_us"];
    (
        Cost {
            state_to_torque_p99_us: r["latency_us"]["state_to_torque"]["p99"].as_f64().unwrap(),
            deadline_misses: r["deadline_misses"].as_u64().unwrap(),
            supervisor_p50_us: sup_us["p50"].as_f64().unwrap(),
            supervisor_p99_us: sup_us["p99"].as_f64().unwrap(),
            mcap_bytes: size("recording.mcap"),
            csv_bytes: size("recording.csv"),
        },
        out,
    )
}

/// docs/PERFORMANCE.md ("The live view and the MCAP recording"): one 60 s `--rt` run each with
/// the live view and a client subscribed to every channel, without it, and without the MCAP.
#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests (1 minute)"]
fn the_live_view_and_the_mcap_recording_cost_the_stack_little() {
    // 20 s runs in the suite (2 000 ticks each: a p99 from 20 samples above it); the documented
    // figures are from LIVE_COST_SECS=60. The bounds below hold for either.
    let secs: u32 = std::env::var("LIVE_COST_SECS")
        .ok()
        .map(|v| {
            v.parse()
                .expect("LIVE_COST_SECS: a whole number of seconds")
        })
        .unwrap_or(20);
    assert!(
        secs >= 15,
        "LIVE_COST_SECS={secs}: the client check needs more than 10 s"
    );
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let (plain, _) = rt_run("cost-plain", secs, &[]);
    let addr = format!("127.0.0.1:{}", free_port());
    let client = subscribe_all(addr.clone());
    let (live, out) = rt_run("cost-live", secs, &["--live", &addr]);
    let received = client.join().unwrap();
    let (nomcap, _) = rt_run("cost-nomcap", secs, &["--no-mcap"]);
    let load2 = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    eprintln!("loadavg before {} after {}", load.trim(), load2.trim());
    eprintln!("without the live view: {plain:?}");
    eprintln!("with the live view and a client ({received} messages received): {live:?}");
    eprintln!("without the MCAP: {nomcap:?}");
    let mcap_per_min = plain.mcap_bytes as f64 * 60.0 / secs as f64;
    eprintln!(
        "MCAP {:.0} kB per minute (CSV {:.0} kB per minute)",
        mcap_per_min / 1e3,
        plain.csv_bytes as f64 * 60.0 / secs as f64 / 1e3
    );
    // Every tick's state, torque, fdi, gains and timing went to the client: 5 per tick at least.
    assert!(
        received >= 5 * 100 * (secs as u64 - 10),
        "the client received {received} messages; {}",
        host_context(&out)
    );
    // Bounds from the measured figures (docs/PERFORMANCE.md) with room for a shared machine:
    // the round trip's p99 with the view at most 1.5 times (or 100 µs more than) the runs
    // without it; deadline misses at most 5 more; the MCAP at most 1.5 times its measured size.
    // Two runs without the view (plain and without the MCAP) give the baseline its own spread:
    // 20 s runs on this VM move by 3× from one to the next with nothing changed (67 and 202 µs
    // beside two busy loops), so one baseline run alone made the bound a coin toss.
    let base = plain
        .state_to_torque_p99_us
        .max(nomcap.state_to_torque_p99_us);
    let bound = (base * 1.5).max(base + 100.0);
    assert!(
        live.state_to_torque_p99_us <= bound,
        "p99 {} µs with the view vs {} / {} µs without (plain / no MCAP); {}",
        live.state_to_torque_p99_us,
        plain.state_to_torque_p99_us,
        nomcap.state_to_torque_p99_us,
        host_context(&out)
    );
    assert!(live.deadline_misses <= plain.deadline_misses + 5);
    assert!(
        mcap_per_min <= MCAP_BYTES_PER_MIN * 1.5,
        "{mcap_per_min} B/min"
    );
    // The supervisor's own compute with the MCAP: measured p50 57 µs (28 µs without it) and
    // p99 0.71 ms (the chunk's compression once every 100 ticks); bounds at +100 µs on the
    // median and 2 ms on the p99 leave room for a shared machine and keep it a fifth of a tick.
    assert!(
        plain.supervisor_p50_us <= nomcap.supervisor_p50_us + 100.0,
        "supervisor p50 {} µs with the MCAP, {} µs without",
        plain.supervisor_p50_us,
        nomcap.supervisor_p50_us
    );
    assert!(
        plain.supervisor_p99_us <= 2000.0,
        "supervisor p99 {} µs with the MCAP",
        plain.supervisor_p99_us
    );
}

/// Bytes of recording.mcap per minute of the default run, measured: 3 405 964 bytes in 60 s
/// with the ROS 2 channels (2 738 914 before them; docs/PERFORMANCE.md).
const MCAP_BYTES_PER_MIN: f64 = 3.41e6;
