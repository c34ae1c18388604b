//! What the recording costs per tick and per minute: the stack's JSON channels against the ROS 2
//! CDR channels, on 60 s of the paper's scenario run in process (`sim`, the observer fdi).
//!
//!     cargo run --release -p report --example recording_cost
//!
//! Prints, for each encoding, bytes per tick and encode time per tick (p50, p99), then the whole
//! `McapRecorder::tick` (every channel, zstd chunks closed each second) per tick and the file's
//! size per minute. A benchmark, not a test: figures vary with the machine and its load.

use report::mcap::{McapRecorder, RunInfo, Seen};
use report::{channels, ros2};
use std::time::Instant;

fn pct(v: &mut [u64], p: f64) -> f64 {
    v.sort_unstable();
    v[((v.len() as f64 - 1.0) * p).round() as usize] as f64 / 1e3
}

fn main() {
    let mut cfg = sim::LoopConfig::paper(1, ftc::FtcRule::Comp);
    cfg.scenario.duration = 60.0;
    let mut diag = fdi::methods::build(fdi::methods::Method::Observer, None, 1).unwrap();
    let mut recs = vec![];
    sim::run(&cfg, Some(diag.as_mut()), |r| recs.push(*r));
    // Stamps as a realtime run has them (10 ms apart), for the recorder's time mapping.
    for (k, r) in recs.iter_mut().enumerate() {
        let ns = 1_000_000_000 + k as u64 * 10_000_000;
        r.state.header.stamp_ns = ns;
        r.state.deadline_ns = ns;
        r.torque.header.stamp_ns = ns + 50_000;
        if let Some(f) = &mut r.fdi {
            f.header.stamp_ns = ns + 150_000;
        }
        r.gains.header.stamp_ns = ns + 200_000;
    }
    let n = recs.len();
    let mut buf = Vec::with_capacity(4096);
    let (mut json_ns, mut cdr_ns) = (vec![], vec![]);
    let (mut json_b, mut cdr_b) = (0usize, 0usize);
    for _ in 0..3 {
        json_ns.clear();
        cdr_ns.clear();
        json_b = 0;
        cdr_b = 0;
        for r in &recs {
            let t0 = Instant::now();
            channels::STATE.encode(&r.state, &mut buf);
            json_b += buf.len();
            channels::TORQUE.encode(&r.torque, &mut buf);
            json_b += buf.len();
            if let Some(f) = &r.fdi {
                channels::FDI.encode(f, &mut buf);
                json_b += buf.len();
            }
            channels::GAINS.encode(&r.gains, &mut buf);
            json_b += buf.len();
            channels::TIMING.encode(&r.state, &mut buf);
            json_b += buf.len();
            json_ns.push(t0.elapsed().as_nanos() as u64);
            let t0 = Instant::now();
            let s = &r.state;
            ros2::encode_joint_state(
                s.header.stamp_ns,
                &s.q,
                &s.qd,
                &s.tau_applied_prev,
                &mut buf,
            )
            .unwrap();
            cdr_b += buf.len();
            ros2::encode_effort_command(&r.torque.tau, &mut buf).unwrap();
            cdr_b += buf.len();
            cdr_ns.push(t0.elapsed().as_nanos() as u64);
        }
    }
    println!("{n} ticks (60 s at 100 Hz, 2 joints), third pass:");
    println!(
        "JSON /state /torque /fdi /gains /timing: {:.0} B/tick, encode p50 {:.2} / p99 {:.2} µs per tick",
        json_b as f64 / n as f64,
        pct(&mut json_ns, 0.5),
        pct(&mut json_ns, 0.99)
    );
    println!(
        "CDR  /joint_states /effort_command:     {:.0} B/tick, encode p50 {:.2} / p99 {:.2} µs per tick",
        cdr_b as f64 / n as f64,
        pct(&mut cdr_ns, 0.5),
        pct(&mut cdr_ns, 0.99)
    );
    let dir = std::env::temp_dir().join(format!("recording-cost-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("r.mcap");
    let info = RunInfo {
        facts: Default::default(),
        config_toml: "",
        monotonic_now_ns: 1_000_000_000,
    };
    let mut m = McapRecorder::create(&path, &info, None).unwrap();
    let mut tick_ns = vec![];
    for r in &recs {
        let t0 = Instant::now();
        m.tick(r, true, Seen::default()).unwrap();
        tick_ns.push(t0.elapsed().as_nanos() as u64);
    }
    m.finish("{}").unwrap();
    let size = std::fs::metadata(&path).unwrap().len();
    println!(
        "McapRecorder::tick (all channels, zstd): p50 {:.2} / p99 {:.2} / max {:.0} µs; file {:.3} MB per minute",
        pct(&mut tick_ns, 0.5),
        pct(&mut tick_ns, 0.99),
        pct(&mut tick_ns, 1.0),
        size as f64 / 1e6 * 60.0 / (n as f64 * 0.01)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
