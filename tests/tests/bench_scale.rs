//! `bench --scale` end to end with tiny durations: every point is measured, nothing is lost or
//! corrupted, the plots are written, and zero-copy beats the socket at 4 MiB.

use stack_tests::*;

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn bench_scale_measures_every_point_without_loss_and_zero_copy_wins_at_4_mib() {
    let out = out_dir("bench-scale");
    let v = run_bench(
        &[
            "--scale",
            "--sched",
            "rt",
            "--scale-sections",
            "subscribers,payload",
            "--scale-duration",
            "1",
            "--scale-repeats",
            "1",
            "--scale-viewers",
            "0,2",
            "--scale-payloads",
            "64,4M",
        ],
        &out,
    );
    let s = &v["scale"];

    let subs = s["subscribers"]["points"]
        .as_array()
        .expect("subscriber points");
    let mut seen: Vec<(u64, String)> = subs
        .iter()
        .map(|p| {
            (
                p["viewers"].as_u64().unwrap(),
                p["transport"].as_str().unwrap().into(),
            )
        })
        .collect();
    seen.sort();
    assert_eq!(
        seen,
        vec![
            (0, "iceoryx2".into()),
            (0, "unix_socket".into()),
            (2, "iceoryx2".into()),
            (2, "unix_socket".into())
        ]
    );
    for p in subs {
        // 1 s at 100 Hz after the warm-up: 100 ticks, each a round trip or a deadline miss (no
        // answer within the 5 ms budget), and each state at every viewer. A miss is the host's
        // (one in three runs beside two busy loops, SCHED_FIFO granted: a 5 ms stall of the VM),
        // so up to 2 are allowed; a pong that does not answer misses all 100.
        let (count, misses) = (
            p["round_trip_us"]["count"].as_u64().unwrap(),
            p["misses"].as_u64().unwrap(),
        );
        assert_eq!(count + misses, 100, "{p}");
        assert!(misses <= 2, "{misses} deadline misses: {p}");
        assert_eq!(p["lost_deliveries"], 0, "{p}");
    }

    let pl = s["payload"]["points"].as_array().expect("payload points");
    assert_eq!(pl.len(), 4);
    for p in pl {
        assert_eq!(p["sent"], 100, "{p}");
        assert_eq!(p["lost"], 0, "{p}");
        assert_eq!(p["corrupt"], 0, "{p}");
        assert!(p["memcpy_us"].as_f64().unwrap() > 0.0, "{p}");
    }
    let one_way = |t: &str| {
        pl.iter()
            .find(|p| p["bytes"] == 4 << 20 && p["transport"] == t)
            .map(|p| p["one_way_us"]["p50"].as_f64().unwrap())
            .unwrap()
    };
    // Measured p50 36.7 µs against 531.5 µs (14 ×; docs/PERFORMANCE.md, "How the cost grows")
    // and 21 against 556 µs in a 1 s run under a load of 7: the bound only asks that zero-copy
    // win, a margin of 14 × or more.
    assert!(
        one_way("iceoryx2") < one_way("unix_socket"),
        "iceoryx2 {} µs, socket {} µs",
        one_way("iceoryx2"),
        one_way("unix_socket")
    );
    for f in ["scale_subscribers.png", "scale_payload.png"] {
        assert!(
            out.join(f)
                .metadata()
                .map(|m| m.len() > 10_000)
                .unwrap_or(false),
            "{f}"
        );
    }
    assert!(
        !out.join("scale_stacks.png").exists(),
        "stacks were not asked for"
    );
}
