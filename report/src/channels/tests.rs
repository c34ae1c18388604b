//! Tests of the channels: schema names, bit-exact floats, schemas that list exactly the encoded
//! fields, and the event tracker.

use super::*;
use iceoryx2::prelude::ZeroCopySend;
use ipc_types::{FaultCommand, FdiSample, GainsSample, StateSample, TorqueSample};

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
