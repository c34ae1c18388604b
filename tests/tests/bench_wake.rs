//! The futex wake-up and iceoryx2's own socket wake-up, each run by `bench` in one go: the bare
//! pair and the whole stack each way, on the same cores with SCHED_FIFO where granted.
//!
//! Which of the two is faster is a measurement, not a test: it moves with the machine (a quiet
//! fresh clone once put the bare futex pair's p50 at 74 µs against the socket pair's 58 µs,
//! while three 60 s runs had it at 0.45–0.78 × the socket's). The figures live in
//! docs/PERFORMANCE.md ("Futex wake-ups and the loan ahead") and `bench --compare-wake` prints
//! them. What this test pins holds on any box: every tick of both variants is a round trip, none
//! is lost, and no wait runs to its timeout instead of ending at the notification.

use stack_tests::*;

fn pct(v: &serde_json::Value, what: &str) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("bench.json has no {what}"))
}

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn futex_and_socket_wake_ups_both_deliver_every_tick_of_a_bench_run() {
    let out = out_dir("bench-wake");
    let v = run_bench(
        &[
            "--duration",
            "4",
            "--sched",
            "rt",
            "--no-witness",
            "--compare-wake",
        ],
        &out,
    );
    assert_eq!(v["wake"], "futex", "the bench's default wake-up");
    // 4 s at 100 Hz: 400 ticks (the four runs of --compare-wake, 40 s of the suite at 10 s); 350
    // leaves room for the start-up the bench does not count.
    // At most 2 misses, as in bench_scale: a VM stall of 5 ms under SCHED_FIFO was seen once in
    // three loaded runs; a wake-up that is lost shows as a miss on every tick.
    for pair in ["bare_iceoryx2", "bare_iceoryx2_socket"] {
        let p = &v[pair];
        let ticks = p["ticks"].as_u64().unwrap_or(0);
        assert!(ticks >= 350, "{pair}: {ticks} ticks in 4 s");
        let misses = p["misses"].as_u64().unwrap_or(u64::MAX);
        assert!(misses <= 2, "{pair}: {misses} misses: {p}");
    }
    for s in ["stack", "stack_socket"] {
        assert_eq!(v[s]["lost_samples"], 0, "{s} lost samples");
        let ticks = v[s]["ticks"].as_u64().unwrap_or(0);
        assert!(ticks >= 350, "{s} ran {ticks} ticks");
        let misses = v[s]["deadline_misses"].as_u64().unwrap_or(u64::MAX);
        assert!(misses <= 2, "{s}: {misses} deadline misses");
    }
    // A notification that did not end the wait would leave each hop to its timeout (the
    // plant's torque budget, milliseconds): the round trip's median would sit near it. Measured
    // p50 47–76 µs either way (docs/PERFORMANCE.md); 1 ms is over ten times that and a tenth of
    // the tick.
    for (key, what) in [
        ("bare_iceoryx2", "round_trip_us"),
        ("bare_iceoryx2_socket", "round_trip_us"),
        ("stack", "state_to_torque_us"),
        ("stack_socket", "state_to_torque_us"),
    ] {
        let p50 = pct(&v[key][what]["p50"], &format!("{key}.{what}.p50"));
        assert!(
            p50 < 1000.0,
            "{key} {what} p50 {p50} µs: a wait ran to its timeout?"
        );
    }
}
