//! The futex wake-up against iceoryx2's own socket wake-up, measured by `bench` in one run: the
//! bare pair and the whole stack each way, both on the same cores with SCHED_FIFO.

use stack_tests::*;

fn p50(v: &serde_json::Value, what: &str) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("bench.json has no {what}"))
}

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn futex_wake_ups_shorten_the_round_trip_against_sockets_in_the_same_run() {
    let out = out_dir("bench-wake");
    let v = run_bench(
        &[
            "--duration",
            "10",
            "--sched",
            "rt",
            "--no-witness",
            "--compare-wake",
        ],
        &out,
    );
    assert_eq!(v["wake"], "futex", "the bench's default wake-up");
    let bare = p50(&v["bare_iceoryx2"]["round_trip_us"]["p50"], "bare p50");
    let bare_socket = p50(
        &v["bare_iceoryx2_socket"]["round_trip_us"]["p50"],
        "socket bare p50",
    );
    let stack = p50(&v["stack"]["state_to_torque_us"]["p50"], "stack p50");
    let stack_socket = p50(
        &v["stack_socket"]["state_to_torque_us"]["p50"],
        "socket stack p50",
    );
    for s in ["stack", "stack_socket"] {
        assert_eq!(v[s]["lost_samples"], 0, "{s} lost samples");
        assert!(v[s]["ticks"].as_u64().unwrap() >= 900, "{s} ran short");
    }
    // Measured on this machine kind, futex / socket p50 in one bench run (docs/PERFORMANCE.md,
    // "Futex wake-ups"): the stack 0.62 (10 s) and 0.53–0.67 (three 60 s runs), the bare pair
    // 0.78 (10 s) and 0.45–0.78 (60 s). The stack's bound, 0.9, is a third above the largest
    // measured ratio; a futex path that paid a socket's syscalls again would be near 1. The bare
    // pair moves more from run to run, so it is only held to "not slower".
    assert!(
        bare <= bare_socket,
        "bare pair p50: futex {bare} µs against socket {bare_socket} µs"
    );
    assert!(
        stack <= 0.9 * stack_socket,
        "stack state→torque p50: futex {stack} µs against socket {stack_socket} µs"
    );
}
