//! The futex wake-up against iceoryx2's own socket wake-up, measured by `bench` in one run: the
//! bare pair and the whole stack each way, both on the same cores with SCHED_FIFO.

use stack_tests::*;
use std::process::Command;

fn p50(v: &serde_json::Value, what: &str) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("bench.json has no {what}"))
}

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn futex_wake_ups_shorten_the_round_trip_against_sockets_in_the_same_run() {
    let out = out_dir("bench-wake");
    let o = Command::new(bin("bench"))
        .args([
            "--duration",
            "10",
            "--sched",
            "rt",
            "--no-witness",
            "--compare-wake",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("spawn bench");
    assert!(
        o.status.success(),
        "bench failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let text = std::fs::read_to_string(out.join("bench.json")).expect("bench.json");
    let v: serde_json::Value = serde_json::from_str(&text).expect("bench.json parses");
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
    // Measured on this machine kind (docs/PERFORMANCE.md, "Futex wake-ups"): futex / socket
    // p50 0.60–0.68 for the bare pair and 0.50–0.62 for the stack. The bound, 0.9, leaves a
    // third of the gain as margin; a futex path that paid a socket's syscalls again would be
    // near 1.
    assert!(
        bare <= 0.9 * bare_socket,
        "bare pair p50: futex {bare} µs against socket {bare_socket} µs"
    );
    assert!(
        stack <= 0.9 * stack_socket,
        "stack state→torque p50: futex {stack} µs against socket {stack_socket} µs"
    );
}
