//! `bridge latency`: how long a state sample takes from its publication in the stack to a Zenoh
//! subscriber (CLOCK_MONOTONIC at receipt − the sample's `stamp_ns`; both ends on one kernel,
//! as on loopback or across network namespaces of one machine). Prints one JSON object. Takes
//! the state of either contract (v2, 200 bytes; v3, 424).

use crate::keys::{self, Channel};
use crate::mirror;
use crate::wire;
use crate::zconfig::{self, Role, ZenohArgs};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, clap::Args)]
pub struct LatencyArgs {
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// The stack's namespace, as in its keys.
    #[arg(long, default_value = ipc_types::services::DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// State samples to measure.
    #[arg(long, default_value_t = 500)]
    pub count: usize,
    /// Seconds to wait for them.
    #[arg(long, default_value_t = 30.0)]
    pub timeout: f64,
}

/// The measured latencies, summarized.
#[derive(Debug, serde::Serialize, PartialEq)]
pub struct Summary {
    pub count: usize,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    /// Ticks missing between the first and the last sample received.
    pub gaps: u64,
}

/// Nearest-rank percentiles of latencies in ns, and the tick gaps.
pub fn summarize(lat_ns: &mut [u64], ticks: &[u64]) -> Option<Summary> {
    if lat_ns.is_empty() {
        return None;
    }
    lat_ns.sort_unstable();
    let pct = |p: f64| {
        let i = ((p * lat_ns.len() as f64).ceil() as usize).clamp(1, lat_ns.len()) - 1;
        lat_ns[i] as f64 / 1e3
    };
    let gaps = ticks
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0]).saturating_sub(1))
        .sum();
    Some(Summary {
        count: lat_ns.len(),
        p50_us: pct(0.50),
        p99_us: pct(0.99),
        max_us: *lat_ns.last().expect("not empty") as f64 / 1e3,
        gaps,
    })
}

pub fn run(a: &LatencyArgs) -> anyhow::Result<()> {
    node::signals::install_termination_handler();
    let robot = zconfig::robot(&a.zenoh)?;
    let session = zconfig::open(&a.zenoh, Role::Connector)?;
    let key = keys::key(&robot, &a.namespace, Channel::State);
    let (_subs, rx) = mirror::subscribe(&session, std::slice::from_ref(&key))?;
    let deadline = Instant::now() + Duration::from_secs_f64(a.timeout.max(0.0));
    let mut lat = Vec::with_capacity(a.count);
    let mut ticks = Vec::with_capacity(a.count);
    while lat.len() < a.count && !node::signals::termination_requested() {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break;
        }
        let Ok((_, payload)) = rx.recv_timeout(left.min(Duration::from_millis(200))) else {
            continue;
        };
        let now = node::time::monotonic_ns();
        // Either contract's state: the header is all this needs.
        let h = wire::state_header(&payload)?;
        lat.push(now.saturating_sub(h.stamp_ns));
        ticks.push(h.tick);
    }
    let s = summarize(&mut lat, &ticks)
        .ok_or_else(|| anyhow::anyhow!("no state sample on {key} within {} s", a.timeout))?;
    println!("{}", serde_json::to_string(&s)?);
    if s.count < a.count {
        anyhow::bail!(
            "only {} of {} samples on {key} within {} s",
            s.count,
            a.count,
            a.timeout
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank_and_gaps_count_missing_ticks() {
        let mut lat: Vec<u64> = (1..=100).map(|i| i * 1000).collect();
        let s = summarize(&mut lat, &[1, 2, 3, 7, 8]).unwrap();
        assert_eq!(s.count, 100);
        assert_eq!(s.p50_us, 50.0);
        assert_eq!(s.p99_us, 99.0);
        assert_eq!(s.max_us, 100.0);
        assert_eq!(s.gaps, 3);
        assert!(summarize(&mut [], &[]).is_none());
    }
}
