//! `bench`: performance evidence for the stack, measured in one run on the same cores.
//!
//! 1. bare iceoryx2 ping-pong (`StateSample` → `TorqueSample`, the stack's bus, publisher +
//!    event notifier to the peer's inbox, listener `timed_wait`), the pinger ticking at absolute
//!    10 ms deadlines like the plant;
//! 2. the same payloads over a Unix `SOCK_SEQPACKET` socket pair, for reference;
//! 3. the timer floor at 10 ms: `cyclictest` (rt-tests) if installed, else a built-in
//!    `clock_nanosleep(TIMER_ABSTIME)` loop;
//! 4. the full stack (`supervisor run`), reading its `report.json` and `recording.csv`, with a
//!    host witness at the same time (`bench floor` at 1 ms on every core, FIFO rt_priority − 1
//!    with --rt) whose late wake-ups tell the host's stalls from the stack's own outliers
//!    (`--no-witness` turns it off).
//!
//! (1)–(3) run pinned like the stack's `[pinning]` (pinger = plant core, ponger = controller
//! core, timer floor = plant core), once under the default scheduler and once with SCHED_FIFO +
//! mlockall (the `--rt` analogue), so that every ratio compares like with like. The result is a
//! table on stdout and `DIR/bench.json`; docs/PERFORMANCE.md explains each row.
//!
//! The measuring children are this binary re-executed with a hidden subcommand (`bench ping`,
//! `pong`, `uds-ping`, `uds-pong`, `floor`). Their hot loops do not allocate (the HDR histograms
//! and the outlier buffers are allocated before the first tick) and never busy-wait: they sleep to
//! absolute deadlines and block in the listener or in `recv`.

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use ipc_types::bus::{self, Bus};
use ipc_types::services::{event, Inbox, Topic};
use ipc_types::time::{monotonic_ns, sleep_until_ns};
use ipc_types::{signals, Header, StateSample, TorqueSample, TICK_NS};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};
use supervisor::config::Config;
use supervisor::metrics::{Hist, Percentiles};

/// Values above this are listed as outliers.
const OUTLIER_NS: u64 = 1_000_000;
/// Outliers kept per measurement (counted beyond that).
const OUTLIER_CAP: usize = 512;
/// Ticks run before recording in the bench's own ping-pongs and floor (connections, page faults).
const WARMUP_TICKS: u64 = 100;
/// The answer must arrive this long after the deadline, as the plant's default `budget_us`.
const BUDGET_NS: u64 = 5_000_000;
/// The host witness: one `bench floor` per core, sleeping to absolute deadlines at this period…
const WITNESS_PERIOD_US: u64 = 1000;
/// …keeping every wake-up later than this (with its CLOCK_MONOTONIC deadline and wake time)…
const WITNESS_THRESHOLD_US: u64 = 500;
/// …in a buffer of this many, allocated before the first tick.
const WITNESS_CAP: usize = 16_384;
/// Stack outliers listed one by one in `host_witness.attribution.events`.
const ATTRIBUTION_CAP: usize = 200;
/// Witness wake-ups over 1 ms listed per core in bench.json.
const WITNESS_LIST_CAP: usize = 100;

#[derive(Debug, Parser)]
#[command(
    name = "bench",
    about = "Performance evidence: bare iceoryx2 and Unix-socket ping-pong, the 10 ms timer floor \
             and the full stack, under the default scheduler and with SCHED_FIFO + mlockall",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    role: Option<Role>,
    #[command(flatten)]
    opts: BenchOpts,
}

#[derive(Debug, Clone, Args)]
struct BenchOpts {
    /// Seconds per measurement (each of the 4 measurements runs twice: default and rt).
    #[arg(long, default_value_t = 30.0)]
    duration: f64,
    /// Output directory: bench.json, the stack's runs, raw child results and logs.
    #[arg(long, default_value = "out/bench")]
    out: PathBuf,
    /// Stack config (passed to `supervisor run`); its [pinning] is mirrored by the ping-pongs.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Scheduling variants to measure: default, rt or both.
    #[arg(long, default_value = "default,rt", value_delimiter = ',')]
    sched: Vec<String>,
    /// SCHED_FIFO priority of the rt variant (the stack's rt_priority default).
    #[arg(long, default_value_t = 80)]
    rt_priority: i32,
    /// Skip the full-stack runs (only the bare measurements).
    #[arg(long)]
    skip_stack: bool,
    /// Use the built-in timer-floor loop even where cyclictest is installed.
    #[arg(long)]
    no_cyclictest: bool,
    /// Also measure where the stack's extra time goes: the iceoryx2 ping-pong with the stack's
    /// notification fan-out, with that fan-out moved after the round trip, with the pair on two
    /// cores, and the stack with the controller on another core than the plant.
    #[arg(long)]
    investigate: bool,
    /// Do not run the host witness (a 1 ms sleeper per core, SCHED_FIFO rt_priority − 1 with
    /// --rt) next to every full-stack run.
    #[arg(long)]
    no_witness: bool,
}

#[derive(Debug, Subcommand)]
enum Role {
    /// iceoryx2 pinger (plant role).
    #[command(hide = true)]
    Ping(ChildArgs),
    /// iceoryx2 ponger (controller role).
    #[command(hide = true)]
    Pong(ChildArgs),
    /// Unix socket pinger.
    #[command(hide = true)]
    UdsPing(ChildArgs),
    /// Unix socket ponger.
    #[command(hide = true)]
    UdsPong(ChildArgs),
    /// Built-in timer floor.
    #[command(hide = true)]
    Floor(ChildArgs),
    /// A listener standing in for the fdi or the supervisor (`--inbox fdi|supervisor`).
    #[command(hide = true)]
    Sink(ChildArgs),
}

#[derive(Debug, Clone, Args)]
struct ChildArgs {
    #[arg(long, default_value = "bench")]
    namespace: String,
    #[arg(long)]
    core: Option<usize>,
    #[arg(long)]
    rt: bool,
    #[arg(long, default_value_t = 80)]
    rt_priority: i32,
    /// Recorded ticks (after the warm-up).
    #[arg(long, default_value_t = 1000)]
    ticks: u64,
    #[arg(long, default_value_t = WARMUP_TICKS)]
    warmup: u64,
    /// Where the measuring child writes its result (JSON).
    #[arg(long)]
    result: Option<PathBuf>,
    /// Extra notifications of the iceoryx2 ping-pong: none (bare); stack (the plant notifies
    /// controller, fdi and supervisor before it waits, the controller notifies plant and
    /// supervisor, as the stack does today); deferred (only the pair notify each other inside
    /// the round trip; the pinger notifies fdi and supervisor after the answer).
    #[arg(long, default_value = "none", value_parser = ["none", "stack", "deferred", "interleaved"])]
    fanout: String,
    /// State subscribers besides the ponger (the sinks) the pinger waits for.
    #[arg(long, default_value_t = 0)]
    sinks: usize,
    /// Inbox of a sink: fdi or supervisor.
    #[arg(long, default_value = "supervisor", value_parser = ["fdi", "supervisor"])]
    inbox: String,
    /// Tick period of the timer floor (µs): 10 ms like the plant; the host witness uses 1 ms.
    #[arg(long, default_value_t = TICK_NS / 1000)]
    period_us: u64,
    /// Wake-ups (and round trips) above this are kept as outliers (µs).
    #[arg(long, default_value_t = OUTLIER_NS / 1000)]
    outlier_us: u64,
    /// Outliers kept (the buffer is allocated before the first tick; counted beyond).
    #[arg(long, default_value_t = OUTLIER_CAP)]
    outlier_cap: usize,
    /// Timer floor: read the thread's run-queue wait (/proc/thread-self/schedstat) after every
    /// wake-up, so that each outlier says whether the guest had the core busy (long wait) or the
    /// vCPU itself was not running (no wait).
    #[arg(long)]
    runq: bool,
}

/// The socket of a Unix-socket child is always this descriptor.
const UDS_FD: i32 = 3;

fn main() {
    let cli = Cli::parse();
    let r = match &cli.role {
        None => bench(&cli.opts),
        Some(Role::Ping(a)) => ping(a),
        Some(Role::Pong(a)) => pong(a),
        Some(Role::UdsPing(a)) => uds_ping(a),
        Some(Role::UdsPong(a)) => uds_pong(a),
        Some(Role::Floor(a)) => floor(a),
        Some(Role::Sink(a)) => sink(a),
    };
    if let Err(e) = r {
        eprintln!("bench: error: {e:#}");
        std::process::exit(1);
    }
}

// ---------------------------------------------------------------------------------------------
// Measuring children
// ---------------------------------------------------------------------------------------------

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct RtInfo {
    pinned_core: Option<usize>,
    fifo_priority: Option<i32>,
    locked_memory: bool,
    warnings: Vec<String>,
}

fn child_setup(a: &ChildArgs) -> RtInfo {
    signals::install_termination_handler();
    signals::die_with_parent();
    let o = ipc_types::rt::apply(a.core, a.rt, a.rt_priority);
    for w in &o.warnings {
        eprintln!("bench: warning: {w}");
    }
    RtInfo {
        pinned_core: o.pinned_core,
        fifo_priority: o.fifo_priority,
        locked_memory: o.locked_memory,
        warnings: o.warnings,
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Kind {
    RoundTrip,
    TickJitter,
    Miss,
}

/// An outlier as recorded in the hot loop: plain data, no allocation.
#[derive(Debug, Clone, Copy)]
struct RawOutlier {
    tick: u64,
    kind: Kind,
    ns: u64,
    /// Publish of the ping → the pong's publish of its answer (round trips only).
    forward_ns: Option<u64>,
    /// CLOCK_MONOTONIC time of the event.
    at_ns: u64,
    /// The absolute deadline of a late wake-up (tick jitter only; its wake is `at_ns`).
    deadline_ns: Option<u64>,
    /// Time the thread waited in the guest's run queue before this wake-up ran (`--runq`).
    runq_ns: Option<u64>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Outlier {
    tick: u64,
    kind: Kind,
    us: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    forward_us: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    back_us: Option<f64>,
    /// Seconds since the measurement's first recorded tick (absent for cyclictest).
    #[serde(skip_serializing_if = "Option::is_none")]
    at_s: Option<f64>,
    /// cyclictest's histogram has no tick numbers: how many wake-ups took `us`.
    #[serde(skip_serializing_if = "Option::is_none")]
    count: Option<u64>,
    /// A late wake-up's absolute CLOCK_MONOTONIC deadline and wake time (ns), to be matched
    /// against other processes' stamps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    deadline_ns: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    wake_ns: Option<u64>,
    /// Run-queue wait of that wake-up (µs; `--runq` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    runq_us: Option<f64>,
}

/// Every histogram and buffer a measuring loop needs, allocated before the first tick.
struct Meter {
    rtt: Hist,
    forward: Hist,
    back: Hist,
    jitter: Hist,
    outliers: Vec<RawOutlier>,
    outliers_total: u64,
    /// Wake-ups later than 1 ms (whatever the outlier threshold).
    over_1ms: u64,
    misses: u64,
    ticks: u64,
    start_ns: u64,
    /// The last recorded wake-up.
    end_ns: u64,
    /// Outliers kept, and the threshold above which a value is one.
    cap: usize,
    threshold_ns: u64,
}

impl Meter {
    fn new() -> Self {
        Self::with(OUTLIER_CAP, OUTLIER_NS)
    }

    fn with(cap: usize, threshold_ns: u64) -> Self {
        let mut outliers = Vec::with_capacity(cap);
        // Touch the buffer's pages now, not at the first outlier of the hot loop.
        outliers.resize(
            cap,
            RawOutlier {
                tick: 0,
                kind: Kind::TickJitter,
                ns: 0,
                forward_ns: None,
                at_ns: 0,
                deadline_ns: None,
                runq_ns: None,
            },
        );
        outliers.clear();
        Self {
            rtt: Hist::default(),
            forward: Hist::default(),
            back: Hist::default(),
            jitter: Hist::default(),
            outliers,
            outliers_total: 0,
            over_1ms: 0,
            misses: 0,
            ticks: 0,
            start_ns: 0,
            end_ns: 0,
            cap,
            threshold_ns,
        }
    }

    #[inline]
    fn outlier(&mut self, o: RawOutlier) {
        self.outliers_total += 1;
        if self.outliers.len() < self.cap {
            self.outliers.push(o);
        }
    }

    #[inline]
    fn tick(&mut self, k: u64, deadline: u64, wake: u64) {
        self.tick_runq(k, deadline, wake, None);
    }

    /// A wake-up, with the run-queue wait that preceded it where known.
    #[inline]
    fn tick_runq(&mut self, k: u64, deadline: u64, wake: u64, runq_ns: Option<u64>) {
        if self.ticks == 0 {
            self.start_ns = deadline;
        }
        self.ticks += 1;
        self.end_ns = wake;
        let j = wake.saturating_sub(deadline);
        self.jitter.record_ns(j);
        if j > OUTLIER_NS {
            self.over_1ms += 1;
        }
        if j > self.threshold_ns {
            self.outlier(RawOutlier {
                tick: k,
                kind: Kind::TickJitter,
                ns: j,
                forward_ns: None,
                at_ns: wake,
                deadline_ns: Some(deadline),
                runq_ns,
            });
        }
    }

    #[inline]
    fn round_trip(&mut self, k: u64, rtt: u64, forward: u64, at: u64) {
        self.rtt.record_ns(rtt);
        self.forward.record_ns(forward);
        self.back.record_ns(rtt.saturating_sub(forward));
        if rtt > self.threshold_ns {
            self.outlier(RawOutlier {
                tick: k,
                kind: Kind::RoundTrip,
                ns: rtt,
                forward_ns: Some(forward),
                at_ns: at,
                deadline_ns: None,
                runq_ns: None,
            });
        }
    }

    #[inline]
    fn miss(&mut self, k: u64, at: u64) {
        self.misses += 1;
        self.outlier(RawOutlier {
            tick: k,
            kind: Kind::Miss,
            ns: BUDGET_NS,
            forward_ns: None,
            at_ns: at,
            deadline_ns: None,
            runq_ns: None,
        });
    }

    fn result(&self, round_trips: bool, rt: RtInfo) -> ChildResult {
        let us = |ns: u64| ns as f64 / 1000.0;
        ChildResult {
            ticks: self.ticks,
            misses: self.misses,
            round_trip_us: round_trips.then(|| self.rtt.percentiles()),
            forward_us: round_trips.then(|| self.forward.percentiles()),
            back_us: round_trips.then(|| self.back.percentiles()),
            tick_jitter_us: self.jitter.percentiles(),
            outliers: self
                .outliers
                .iter()
                .map(|o| Outlier {
                    tick: o.tick,
                    kind: o.kind,
                    us: us(o.ns),
                    forward_us: o.forward_ns.map(us),
                    back_us: o.forward_ns.map(|f| us(o.ns.saturating_sub(f))),
                    at_s: Some(o.at_ns.saturating_sub(self.start_ns) as f64 / 1e9),
                    count: None,
                    deadline_ns: o.deadline_ns,
                    wake_ns: o.deadline_ns.map(|_| o.at_ns),
                    runq_us: o.runq_ns.map(us),
                })
                .collect(),
            outliers_total: self.outliers_total,
            rt,
            modes: BTreeMap::new(),
            over_1ms: self.over_1ms,
            start_ns: self.start_ns,
            end_ns: self.end_ns,
            cpu_ns: None,
        }
    }
}

/// What a measuring child hands back to the bench.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct ChildResult {
    ticks: u64,
    misses: u64,
    round_trip_us: Option<Percentiles>,
    forward_us: Option<Percentiles>,
    back_us: Option<Percentiles>,
    tick_jitter_us: Percentiles,
    outliers: Vec<Outlier>,
    outliers_total: u64,
    rt: RtInfo,
    /// With `--fanout interleaved`: the result of each fan-out mode.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    modes: BTreeMap<String, ChildResult>,
    /// Wake-ups later than 1 ms, all counted (whatever the outlier threshold and buffer).
    #[serde(default)]
    over_1ms: u64,
    /// CLOCK_MONOTONIC deadline of the first recorded tick and wake-up of the last (ns).
    #[serde(default)]
    start_ns: u64,
    #[serde(default)]
    end_ns: u64,
    /// CPU time of the measuring loop (timer floor only, ns).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    cpu_ns: Option<u64>,
}

fn write_result(a: &ChildArgs, r: &ChildResult) -> Result<()> {
    let text = serde_json::to_string_pretty(r)?;
    match &a.result {
        Some(p) => std::fs::write(p, text).with_context(|| format!("cannot write {}", p.display())),
        None => {
            println!("{text}");
            Ok(())
        }
    }
}

/// Start-up only: polls until the ponger has subscribed to state and published torque.
fn wait_for_pong(bus: &Bus, state_subscribers: usize) -> Result<()> {
    let start = Instant::now();
    loop {
        let subs = bus.subscriber_count::<StateSample>(Topic::State)?;
        let pubs = bus.publisher_count::<TorqueSample>(Topic::Torque)?;
        if subs >= state_subscribers && pubs >= 1 {
            return Ok(());
        }
        if signals::termination_requested() {
            bail!("terminated during start-up");
        }
        if start.elapsed() > Duration::from_secs(20) {
            bail!("the ponger did not connect within 20 s ({subs} subscribers, {pubs} publishers)");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The plant's half of the bare iceoryx2 ping-pong: the plant's tick without the simulation.
fn ping(a: &ChildArgs) -> Result<()> {
    let rt = child_setup(a);
    let bus = Bus::new(&a.namespace, "ping")?;
    let inbox = bus.listener(Inbox::Plant)?;
    let torque_sub = bus.subscriber::<TorqueSample>(Topic::Torque)?;
    let state_pub = bus.publisher::<StateSample>(Topic::State)?;
    let wake_pong = bus.notifier(Inbox::Controller, event::STATE)?;
    let fanout = a.fanout.as_str();
    // The fdi's and the supervisor's inboxes, notified as the plant does (or after the answer).
    let extra = if fanout == "none" {
        vec![]
    } else {
        vec![
            bus.notifier(Inbox::Fdi, event::STATE)?,
            bus.notifier(Inbox::Supervisor, event::STATE)?,
        ]
    };
    // interleaved: tick k runs fan-out mode k % 3 (0 bare, 1 stack, 2 deferred), so that the
    // three compare under the same load.
    let interleaved = fanout == "interleaved";
    let fixed_mode = match fanout {
        "stack" => 1,
        "deferred" => 2,
        _ => 0,
    };
    wait_for_pong(&bus, 1 + a.sinks)?;

    let mut meters = [Meter::new(), Meter::new(), Meter::new()];
    let total = a.warmup + a.ticks;
    let t0 = monotonic_ns() + 2 * TICK_NS;
    for k in 0..total {
        if signals::termination_requested() {
            break;
        }
        let deadline = t0 + k * TICK_NS;
        sleep_until_ns(deadline);
        let wake = monotonic_ns();
        let s = StateSample {
            header: Header::new(k, 0),
            deadline_ns: deadline,
            wake_ns: wake,
            ..Default::default()
        };
        let mode = if interleaved {
            (k % 3) as usize
        } else {
            fixed_mode
        };
        let stamp = bus::publish(&state_pub, s).map_err(anyhow::Error::msg)?;
        let _ = wake_pong.notify();
        if mode == 1 {
            for n in &extra {
                let _ = n.notify();
            }
        }
        let budget_end = deadline + BUDGET_NS;
        let mut answer: Option<(u64, u64)> = None; // (rtt, pong's publish stamp)
        loop {
            while let Ok(Some(t)) = torque_sub.receive() {
                if t.header.tick == k && answer.is_none() {
                    answer = Some((monotonic_ns().saturating_sub(stamp), t.header.stamp_ns));
                }
            }
            if answer.is_some() {
                break;
            }
            let now = monotonic_ns();
            if now >= budget_end || signals::termination_requested() {
                break;
            }
            let _ = bus::wait(&inbox, Duration::from_nanos(budget_end - now));
        }
        bus::drain(&inbox);
        if mode == 2 {
            for n in &extra {
                let _ = n.notify();
            }
        }
        if k < a.warmup {
            continue;
        }
        let m = &mut meters[mode];
        m.tick(k, deadline, wake);
        match answer {
            Some((rtt, pong_stamp)) => {
                m.round_trip(k, rtt, pong_stamp.saturating_sub(stamp), stamp + rtt)
            }
            None => m.miss(k, monotonic_ns()),
        }
    }
    if interleaved {
        let mut r = meters[0].result(true, rt.clone());
        for (name, m) in ["bare", "stack_fanout", "deferred_fanout"]
            .iter()
            .zip(&meters)
        {
            r.modes.insert(name.to_string(), m.result(true, rt.clone()));
        }
        write_result(a, &r)
    } else {
        write_result(a, &meters[fixed_mode].result(true, rt))
    }
}

/// The controller's half: wakes on its inbox, answers the newest state with torque k.
fn pong(a: &ChildArgs) -> Result<()> {
    let _rt = child_setup(a);
    let bus = Bus::new(&a.namespace, "pong")?;
    // Listener and subscriber before the publisher: the pinger starts once it sees the publisher.
    let inbox = bus.listener(Inbox::Controller)?;
    let state_sub = bus.subscriber::<StateSample>(Topic::State)?;
    let wake_ping = bus.notifier(Inbox::Plant, event::TORQUE)?;
    // As the controller: wake the plant, then the supervisor, before waiting again.
    let interleaved = a.fanout == "interleaved";
    let wake_sup = if a.fanout == "stack" || interleaved {
        Some(bus.notifier(Inbox::Supervisor, event::TORQUE)?)
    } else {
        None
    };
    let torque_pub = bus.publisher::<TorqueSample>(Topic::Torque)?;
    while !signals::termination_requested() {
        let _ = bus::wait(&inbox, Duration::from_millis(200));
        let mut newest: Option<StateSample> = None;
        while let Ok(Some(s)) = state_sub.receive() {
            newest = Some(*s);
        }
        let Some(s) = newest else { continue };
        let t = TorqueSample {
            header: Header::new(s.header.tick, 0),
            state_stamp_ns: s.header.stamp_ns,
            ..Default::default()
        };
        bus::publish(&torque_pub, t).map_err(anyhow::Error::msg)?;
        let _ = wake_ping.notify();
        if let Some(n) = &wake_sup {
            if !interleaved || s.header.tick % 3 == 1 {
                let _ = n.notify();
            }
        }
    }
    Ok(())
}

/// Stands in for the fdi or the supervisor: wakes on its inbox and drains what it subscribes to.
fn sink(a: &ChildArgs) -> Result<()> {
    let _rt = child_setup(a);
    let (inbox_id, name) = match a.inbox.as_str() {
        "fdi" => (Inbox::Fdi, "sink-fdi"),
        _ => (Inbox::Supervisor, "sink-supervisor"),
    };
    let bus = Bus::new(&a.namespace, name)?;
    let inbox = bus.listener(inbox_id)?;
    let torque_sub = if inbox_id == Inbox::Supervisor {
        Some(bus.subscriber::<TorqueSample>(Topic::Torque)?)
    } else {
        None
    };
    let state_sub = bus.subscriber::<StateSample>(Topic::State)?;
    let mut seen = 0u64;
    while !signals::termination_requested() {
        let _ = bus::wait(&inbox, Duration::from_millis(200));
        while let Ok(Some(s)) = state_sub.receive() {
            seen = seen.max(s.header.tick);
        }
        if let Some(t) = &torque_sub {
            while let Ok(Some(x)) = t.receive() {
                seen = seen.max(x.header.tick);
            }
        }
    }
    eprintln!("{name}: newest tick seen {seen}");
    Ok(())
}

fn as_bytes<T: Copy>(v: &T) -> &[u8] {
    // SAFETY: T is one of the stack's #[repr(C)] samples: plain 8-byte fields, no padding.
    unsafe { std::slice::from_raw_parts(v as *const T as *const u8, std::mem::size_of::<T>()) }
}

/// Receives one datagram into `v`; returns the byte count or the errno.
fn recv_into<T: Copy>(fd: i32, v: &mut T) -> std::result::Result<usize, i32> {
    // SAFETY: writes at most size_of::<T>() bytes into `v`, whose every bit pattern is valid (u64
    // and f64 fields only).
    let n = unsafe {
        libc::recv(
            fd,
            v as *mut T as *mut libc::c_void,
            std::mem::size_of::<T>(),
            0,
        )
    };
    if n < 0 {
        Err(std::io::Error::last_os_error().raw_os_error().unwrap_or(0))
    } else {
        Ok(n as usize)
    }
}

fn send_from<T: Copy>(fd: i32, v: &T) -> std::result::Result<(), i32> {
    let b = as_bytes(v);
    // SAFETY: sends the bytes of a valid value on our own socket.
    let n = unsafe { libc::send(fd, b.as_ptr() as *const libc::c_void, b.len(), 0) };
    if n == b.len() as isize {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error().raw_os_error().unwrap_or(0))
    }
}

fn uds_ping(a: &ChildArgs) -> Result<()> {
    let rt = child_setup(a);
    let fd = UDS_FD;
    // The budget as a receive timeout: the pinger blocks in recv like the ponger.
    let tv = libc::timeval {
        tv_sec: 0,
        tv_usec: (BUDGET_NS / 1000) as libc::suseconds_t,
    };
    // SAFETY: setsockopt with a valid timeval on our socket.
    let rc = unsafe {
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_RCVTIMEO,
            &tv as *const libc::timeval as *const libc::c_void,
            std::mem::size_of::<libc::timeval>() as libc::socklen_t,
        )
    };
    if rc != 0 {
        bail!(
            "fd {fd} is not the socket pair ({})",
            std::io::Error::last_os_error()
        );
    }
    let mut m = Meter::new();
    let mut answer = TorqueSample::default();
    let total = a.warmup + a.ticks;
    let t0 = monotonic_ns() + 2 * TICK_NS;
    for k in 0..total {
        if signals::termination_requested() {
            break;
        }
        let deadline = t0 + k * TICK_NS;
        sleep_until_ns(deadline);
        let wake = monotonic_ns();
        let mut s = StateSample {
            header: Header::new(k, 0),
            deadline_ns: deadline,
            wake_ns: wake,
            ..Default::default()
        };
        let stamp = monotonic_ns();
        s.header.stamp_ns = stamp;
        if let Err(e) = send_from(fd, &s) {
            bail!("send failed: {}", std::io::Error::from_raw_os_error(e));
        }
        let mut got: Option<(u64, u64)> = None;
        loop {
            match recv_into(fd, &mut answer) {
                Ok(0) => bail!("the ponger closed the socket"),
                Ok(_) if answer.header.tick == k => {
                    got = Some((monotonic_ns().saturating_sub(stamp), answer.header.stamp_ns));
                    break;
                }
                Ok(_) => continue, // a late answer to an earlier tick
                Err(libc::EINTR) if !signals::termination_requested() => continue,
                Err(_) => break, // EAGAIN: budget over (or terminated)
            }
        }
        if k < a.warmup {
            continue;
        }
        m.tick(k, deadline, wake);
        match got {
            Some((rtt, pong_stamp)) => {
                m.round_trip(k, rtt, pong_stamp.saturating_sub(stamp), stamp + rtt)
            }
            None => m.miss(k, monotonic_ns()),
        }
    }
    write_result(a, &m.result(true, rt))
}

fn uds_pong(a: &ChildArgs) -> Result<()> {
    let _rt = child_setup(a);
    let fd = UDS_FD;
    let mut s = StateSample::default();
    loop {
        match recv_into(fd, &mut s) {
            Ok(0) => return Ok(()), // the pinger is done
            Ok(_) => {}
            Err(libc::EINTR) => {
                if signals::termination_requested() {
                    return Ok(());
                }
                continue;
            }
            Err(e) => bail!("recv failed: {}", std::io::Error::from_raw_os_error(e)),
        }
        let t = TorqueSample {
            header: Header {
                stamp_ns: monotonic_ns(),
                ..Header::new(s.header.tick, 0)
            },
            state_stamp_ns: s.header.stamp_ns,
            ..Default::default()
        };
        if let Err(e) = send_from(fd, &t) {
            if e == libc::EPIPE || e == libc::ECONNRESET {
                return Ok(());
            }
            bail!("send failed: {}", std::io::Error::from_raw_os_error(e));
        }
    }
}

/// The thread's run-queue wait so far: the 2nd field of /proc/thread-self/schedstat (ns the
/// thread was runnable but another guest task had its core). Read with `pread` into a stack
/// buffer: no allocation.
struct RunQueue {
    file: File,
    last: Option<u64>,
}

impl RunQueue {
    fn open() -> Option<Self> {
        let mut r = Self {
            file: File::open("/proc/thread-self/schedstat").ok()?,
            last: None,
        };
        r.last = Some(r.read()?);
        Some(r)
    }

    fn read(&self) -> Option<u64> {
        use std::os::unix::fs::FileExt;
        let mut buf = [0u8; 96];
        let n = self.file.read_at(&mut buf, 0).ok()?;
        let text = std::str::from_utf8(&buf[..n]).ok()?;
        text.split_ascii_whitespace().nth(1)?.parse().ok()
    }

    /// The wait since the previous call (mostly: before the wake-up that just ran).
    #[inline]
    fn wait_since_last(&mut self) -> Option<u64> {
        let now = self.read()?;
        let d = self.last.map(|l| now.saturating_sub(l));
        self.last = Some(now);
        d
    }
}

/// The built-in timer floor: absolute deadlines every `--period-us` (10 ms), timer slack 1 ns,
/// wake − deadline. As the host witness it runs until SIGTERM and then writes its result.
fn floor(a: &ChildArgs) -> Result<()> {
    let rt = child_setup(a);
    let period = a.period_us.max(1) * 1000;
    let mut m = Meter::with(a.outlier_cap, a.outlier_us * 1000);
    let mut runq = if a.runq { RunQueue::open() } else { None };
    if a.runq && runq.is_none() {
        eprintln!("bench: warning: /proc/thread-self/schedstat is unreadable; no run-queue waits");
    }
    let total = a.warmup + a.ticks;
    let cpu0 = ipc_types::rt::process_cpu_ns();
    let t0 = monotonic_ns() + 2 * TICK_NS;
    for k in 0..total {
        if signals::termination_requested() {
            break;
        }
        let deadline = t0 + k * period;
        sleep_until_ns(deadline);
        let wake = monotonic_ns();
        // SIGTERM interrupts the sleep: that wake-up is no measurement.
        if signals::termination_requested() {
            break;
        }
        let q = runq.as_mut().and_then(RunQueue::wait_since_last);
        if k >= a.warmup {
            m.tick_runq(k, deadline, wake, q);
        }
    }
    let mut r = m.result(false, rt);
    r.cpu_ns = Some(ipc_types::rt::process_cpu_ns().saturating_sub(cpu0));
    write_result(a, &r)
}

// ---------------------------------------------------------------------------------------------
// The bench: spawning, the stack, the table and bench.json
// ---------------------------------------------------------------------------------------------

/// A child that is killed and reaped whatever happens to the bench.
struct Kid {
    name: String,
    child: Option<Child>,
    log: PathBuf,
}

impl Kid {
    /// Spawns `program args` with stdout and stderr into `log`. The child gets SIGTERM when the
    /// bench dies; `fd`, if given, becomes its descriptor 3; `timer_slack` sets its slack to 1 ns
    /// (inherited by exec: how cyclictest gets the stack's slack).
    fn spawn(
        name: &str,
        program: &Path,
        args: &[String],
        log: &Path,
        fd: Option<i32>,
        timer_slack: bool,
    ) -> Result<Self> {
        let out = File::create(log).with_context(|| format!("cannot create {}", log.display()))?;
        let err = out.try_clone()?;
        let mut cmd = Command::new(program);
        cmd.args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::from(out))
            .stderr(Stdio::from(err));
        // SAFETY: only async-signal-safe calls (prctl, fcntl, dup2) run between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                libc::prctl(
                    libc::PR_SET_PDEATHSIG,
                    libc::SIGTERM as libc::c_ulong,
                    0,
                    0,
                    0,
                );
                if timer_slack {
                    libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0);
                }
                if let Some(fd) = fd {
                    let rc = if fd == UDS_FD {
                        libc::fcntl(fd, libc::F_SETFD, 0)
                    } else {
                        libc::dup2(fd, UDS_FD)
                    };
                    if rc < 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                }
                Ok(())
            });
        }
        // A child's *default* slack is its parent's current slack at fork, and cyclictest
        // resets its current slack to that default: so lower ours around the fork.
        // SAFETY: prctl on the calling thread with integer arguments only.
        let old_slack =
            timer_slack.then(|| unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) });
        if timer_slack {
            // SAFETY: as above.
            unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
        }
        let spawned = cmd.spawn();
        if let Some(old) = old_slack.filter(|&s| s > 0) {
            // SAFETY: as above.
            unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, old as libc::c_ulong, 0, 0, 0) };
        }
        let child =
            spawned.with_context(|| format!("cannot start {name} ({})", program.display()))?;
        Ok(Self {
            name: name.to_string(),
            child: Some(child),
            log: log.to_path_buf(),
        })
    }

    fn log_tail(&self, lines: usize) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let v: Vec<&str> = text.lines().collect();
        v[v.len().saturating_sub(lines)..].join("\n")
    }

    /// Waits for the exit (polling every 100 ms: the bench itself is not measured); kills the
    /// child after `timeout`.
    fn wait(&mut self, timeout: Duration) -> Result<ExitStatus> {
        let start = Instant::now();
        let child = self.child.as_mut().context("child already reaped")?;
        loop {
            if let Some(s) = child.try_wait()? {
                self.child = None;
                return Ok(s);
            }
            if start.elapsed() > timeout {
                let _ = child.kill();
                let _ = child.wait();
                self.child = None;
                bail!(
                    "{} did not finish within {:.0} s and was killed; its log {} ends with:\n{}",
                    self.name,
                    timeout.as_secs_f64(),
                    self.log.display(),
                    self.log_tail(8)
                );
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Waits for a clean exit, or fails with the end of the child's log.
    fn wait_ok(&mut self, timeout: Duration) -> Result<()> {
        let s = self.wait(timeout)?;
        if !s.success() {
            bail!(
                "{} failed ({s}); its log {} ends with:\n{}",
                self.name,
                self.log.display(),
                self.log_tail(12)
            );
        }
        Ok(())
    }

    /// SIGTERM, then SIGKILL after `grace`; always reaps.
    fn stop(&mut self, grace: Duration) {
        if let Some(c) = self.child.as_mut() {
            if let Ok(None) = c.try_wait() {
                // SAFETY: kill on our own unreaped child's pid.
                unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
                let start = Instant::now();
                while start.elapsed() < grace {
                    if let Ok(Some(_)) = c.try_wait() {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
            let _ = c.kill();
            let _ = c.wait();
        }
        self.child = None;
    }
}

impl Drop for Kid {
    fn drop(&mut self) {
        if let Some(c) = self.child.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// CPU time counters of one core from /proc/stat (clock ticks).
#[derive(Debug, Clone, Copy, Default)]
struct CpuTimes {
    total: u64,
    idle: u64,
    steal: u64,
}

#[derive(Debug, Clone)]
struct Snapshot {
    at: Instant,
    load: [f64; 3],
    cpus: Vec<CpuTimes>,
}

fn snapshot() -> Snapshot {
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let mut l = [0.0; 3];
    for (i, v) in load.split_whitespace().take(3).enumerate() {
        l[i] = v.parse().unwrap_or(0.0);
    }
    let stat = std::fs::read_to_string("/proc/stat").unwrap_or_default();
    let mut cpus = vec![];
    for line in stat.lines() {
        let mut f = line.split_whitespace();
        let Some(name) = f.next() else { continue };
        if !(name.starts_with("cpu") && name.len() > 3) {
            continue;
        }
        let v: Vec<u64> = f.map(|x| x.parse().unwrap_or(0)).collect();
        // user nice system idle iowait irq softirq steal guest guest_nice
        let total: u64 = v.iter().take(8).sum();
        cpus.push(CpuTimes {
            total,
            idle: v.get(3).copied().unwrap_or(0) + v.get(4).copied().unwrap_or(0),
            steal: v.get(7).copied().unwrap_or(0),
        });
    }
    Snapshot {
        at: Instant::now(),
        load: l,
        cpus,
    }
}

/// The machine around one measurement: load, how busy each core was, and time stolen by the
/// host (a preempted vCPU: /proc/stat `steal`, 10 ms resolution).
#[derive(Debug, Clone, Default, Serialize)]
struct Env {
    load_before: [f64; 3],
    load_after: [f64; 3],
    /// Non-idle time of each core over the measurement, % (everything: ours and foreign).
    busy_pct: Vec<f64>,
    /// Host steal time of each core over the measurement, ms.
    steal_ms: Vec<f64>,
    wall_s: f64,
}

fn env_between(a: &Snapshot, b: &Snapshot) -> Env {
    let hz = supervisor::procstat::clock_ticks_per_s();
    let mut busy = vec![];
    let mut steal = vec![];
    for (x, y) in a.cpus.iter().zip(&b.cpus) {
        let dt = y.total.saturating_sub(x.total) as f64;
        let di = y.idle.saturating_sub(x.idle) as f64;
        busy.push(if dt > 0.0 {
            round2((dt - di) / dt * 100.0)
        } else {
            0.0
        });
        steal.push(y.steal.saturating_sub(x.steal) as f64 / hz * 1000.0);
    }
    Env {
        load_before: a.load,
        load_after: b.load,
        busy_pct: busy,
        steal_ms: steal,
        wall_s: round2(b.at.duration_since(a.at).as_secs_f64()),
    }
}

fn round2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

#[derive(Debug, Clone, Serialize)]
struct PingPong {
    round_trip_us: Percentiles,
    /// Publish of the ping → the ponger's publish of its answer (across the two processes).
    forward_us: Percentiles,
    /// The ponger's publish → the pinger's receipt.
    back_us: Percentiles,
    /// The pinger's wake − deadline, while ping-ponging.
    tick_jitter_us: Percentiles,
    ticks: u64,
    misses: u64,
    outliers: Vec<Outlier>,
    outliers_total: u64,
    rt: BTreeMap<String, RtInfo>,
    env: Env,
}

#[derive(Debug, Clone, Serialize)]
struct Floor {
    /// "cyclictest …" or "built-in".
    tool: String,
    command: String,
    jitter_us: Percentiles,
    /// cyclictest's own average (µs), where it ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    avg_us: Option<f64>,
    ticks: u64,
    outliers: Vec<Outlier>,
    outliers_total: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    rt: Option<RtInfo>,
    env: Env,
    /// Why cyclictest was not used although installed (it fails where SCHED_FIFO is refused).
    #[serde(skip_serializing_if = "Option::is_none")]
    fallback_reason: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
struct ProcSummary {
    cpu_pct: f64,
    rss_kb_first: u64,
    rss_kb_last: u64,
    rss_kb_max: u64,
    /// RSS growth from the first sample at or after 5 s to the last (kB).
    rss_growth_kb: i64,
    compute_us: Option<Percentiles>,
}

#[derive(Debug, Clone, Serialize)]
struct Stack {
    command: String,
    /// The fdi that ran: the config's active variant, or "none" after a fallback.
    fdi: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    fdi_fallback_reason: Option<String>,
    state_to_torque_us: Percentiles,
    tick_jitter_us: Percentiles,
    /// From recording.csv: state publish → the controller's torque publish, and the rest.
    forward_us: Percentiles,
    back_us: Percentiles,
    state_to_fdi_us: Option<Percentiles>,
    ticks: u64,
    deadline_misses: u64,
    lost_samples: u64,
    /// Warnings of the stack's processes about pinning, SCHED_FIFO or mlockall.
    rt_refusals: Vec<String>,
    processes: BTreeMap<String, ProcSummary>,
    outliers: Vec<Outlier>,
    outliers_total: u64,
    report: PathBuf,
    env: Env,
    /// A 1 ms sleeper per core during the run, and which stack outliers it saw too.
    #[serde(skip_serializing_if = "Option::is_none")]
    host_witness: Option<HostWitness>,
}

#[derive(Debug, Clone, Default, Serialize)]
struct Ratios {
    /// Stack state→torque p99 / bare iceoryx2 round trip p99 (bar: ≤ 1.2).
    stack_vs_bare_p99: Option<f64>,
    /// Stack tick jitter p99.9 / timer floor p99.9 (bar with --rt: ≤ 1.5).
    jitter_vs_floor_p999: Option<f64>,
    /// Bare iceoryx2 round trip p99 / Unix socket round trip p99.
    bare_vs_uds_p99: Option<f64>,
    /// Stack state→torque p50 / bare iceoryx2 p50.
    stack_vs_bare_p50: Option<f64>,
}

#[derive(Debug, Clone, Default, Serialize)]
struct Bars {
    stack_vs_bare_p99_le_1_2: Option<bool>,
    jitter_vs_floor_p999_le_1_5: Option<bool>,
    max_state_to_torque_lt_1ms: Option<bool>,
    cpu_lt_1pct: BTreeMap<String, bool>,
    rss_flat: BTreeMap<String, bool>,
}

#[derive(Debug, Clone, Serialize)]
struct Variant {
    sched: String,
    timer_floor: Floor,
    bare_iceoryx2: PingPong,
    uds: PingPong,
    #[serde(skip_serializing_if = "Option::is_none")]
    stack: Option<Stack>,
    ratios: Ratios,
    bars: Bars,
    /// Everything of this variant that did not get the asked pinning, SCHED_FIFO or mlockall
    /// (empty: all granted). Where SCHED_FIFO was refused, the figures are default-scheduling
    /// figures.
    refused: Vec<String>,
}

/// Where the stack's extra round-trip time goes (`--investigate`).
#[derive(Debug, Clone, Serialize)]
struct Investigation {
    sched: String,
    /// Whether an fdi sink stood in for an fdi (as in the stack run of the same scheduling).
    with_fdi: bool,
    /// One iceoryx2 ping-pong with sinks standing in for the fdi and the supervisor (so state
    /// has the stack's subscribers) whose ticks take turns (k mod 3), all under the same load:
    /// `bare`: the pair notify only each other; `stack_fanout`: as the stack today, the pinger
    /// notifies pong, fdi and supervisor before it waits and the ponger notifies pinger, then
    /// supervisor; `deferred_fanout`: the pair notify only each other inside the round trip and
    /// the pinger notifies fdi and supervisor after the answer.
    interleaved: BTreeMap<String, PingPong>,
    /// The bare ping-pong with the ponger on `split_core`.
    split_cores: PingPong,
    split_core: usize,
    /// The stack with the controller on `split_core`.
    #[serde(skip_serializing_if = "Option::is_none")]
    stack_split: Option<Stack>,
}

#[derive(Debug, Clone, Serialize)]
struct BenchJson {
    date_utc: String,
    command: String,
    host: BTreeMap<String, String>,
    duration_s: f64,
    ticks_per_measurement: u64,
    pinning: BTreeMap<String, Option<usize>>,
    /// The rt variant (SCHED_FIFO + mlockall): the bars are defined with --rt.
    #[serde(flatten)]
    rt: Option<Variant>,
    default_sched: Option<Variant>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    investigation: Vec<Investigation>,
    notes: Vec<String>,
}

/// Everything the measurements share.
struct Ctx {
    opts: BenchOpts,
    exe: PathBuf,
    raw: PathBuf,
    ticks: u64,
    pinning: supervisor::config::Pinning,
    /// The plant's torque budget (`[plant] budget_us`): a miss's interval.
    budget_ns: u64,
    cyclictest: Option<(PathBuf, String)>,
    notes: Vec<String>,
}

impl Ctx {
    fn child_args(&self, ns: &str, core: Option<usize>, rt: bool, result: &Path) -> Vec<String> {
        let mut a = vec![
            "--namespace".into(),
            ns.into(),
            "--ticks".into(),
            self.ticks.to_string(),
            "--result".into(),
            result.display().to_string(),
        ];
        if let Some(c) = core {
            a.extend(["--core".into(), c.to_string()]);
        }
        if rt {
            a.extend([
                "--rt".into(),
                "--rt-priority".into(),
                self.opts.rt_priority.to_string(),
            ]);
        }
        a
    }

    fn timeout(&self) -> Duration {
        Duration::from_secs_f64((self.ticks + WARMUP_TICKS) as f64 * TICK_NS as f64 / 1e9 + 60.0)
    }
}

fn tag(rt: bool) -> &'static str {
    if rt {
        "rt"
    } else {
        "default"
    }
}

fn read_result(p: &Path) -> Result<ChildResult> {
    let t = std::fs::read_to_string(p).with_context(|| format!("no result at {}", p.display()))?;
    serde_json::from_str(&t).with_context(|| format!("{} is not a bench result", p.display()))
}

fn run_bare(ctx: &Ctx, rt: bool) -> Result<PingPong> {
    Ok(run_iceoryx2(ctx, rt, "none", false, ctx.pinning.controller, "iceoryx2")?.0)
}

/// An iceoryx2 ping-pong: pinger on the plant's core, ponger on `pong_core`; with a fan-out,
/// sinks stand in for the supervisor (never rt) and, `with_fdi`, the fdi (rt like the stack's).
fn run_iceoryx2(
    ctx: &Ctx,
    rt: bool,
    fanout: &str,
    with_fdi: bool,
    pong_core: Option<usize>,
    name: &str,
) -> Result<(PingPong, BTreeMap<String, PingPong>)> {
    let ns = format!("bench-{}-{}-{name}", std::process::id(), tag(rt));
    // Interleaved runs three modes in turn: three times the ticks, so each gets the duration.
    let mult = if fanout == "interleaved" { 3 } else { 1 };
    let res = ctx.raw.join(format!("{name}-{}.json", tag(rt)));
    let _ = std::fs::remove_file(&res);
    let unused = ctx.raw.join("unused");
    let sinks = match (fanout, with_fdi) {
        ("none", _) => 0,
        (_, true) => 2,
        (_, false) => 1,
    };
    let fan = [
        "--fanout".to_string(),
        fanout.to_string(),
        "--sinks".into(),
        sinks.to_string(),
    ];
    let a0 = snapshot();
    let mut sinks = vec![];
    if fanout != "none" {
        for (inbox, core, sink_rt) in [
            ("fdi", ctx.pinning.fdi, rt),
            ("supervisor", ctx.pinning.supervisor, false),
        ] {
            if inbox == "fdi" && !with_fdi {
                continue;
            }
            let args = [
                vec!["sink".to_string(), "--inbox".into(), inbox.into()],
                ctx.child_args(&ns, core, sink_rt, &unused),
            ]
            .concat();
            sinks.push(Kid::spawn(
                &format!("{inbox} sink"),
                &ctx.exe,
                &args,
                &ctx.raw.join(format!("{name}-sink-{inbox}-{}.log", tag(rt))),
                None,
                false,
            )?);
        }
    }
    let mut pong = Kid::spawn(
        "iceoryx2 ponger",
        &ctx.exe,
        &[
            vec!["pong".to_string()],
            ctx.child_args(&ns, pong_core, rt, &unused),
            fan.to_vec(),
        ]
        .concat(),
        &ctx.raw.join(format!("{name}-pong-{}.log", tag(rt))),
        None,
        false,
    )?;
    let mut ping_args = [
        vec!["ping".to_string()],
        ctx.child_args(&ns, ctx.pinning.plant, rt, &res),
        fan.to_vec(),
    ]
    .concat();
    if let Some(i) = ping_args.iter().position(|a| a == "--ticks") {
        ping_args[i + 1] = (ctx.ticks * mult).to_string();
    }
    let mut ping = Kid::spawn(
        "iceoryx2 pinger",
        &ctx.exe,
        &ping_args,
        &ctx.raw.join(format!("{name}-ping-{}.log", tag(rt))),
        None,
        false,
    )?;
    ping.wait_ok(ctx.timeout() * mult as u32)?;
    pong.stop(Duration::from_secs(3));
    for k in &mut sinks {
        k.stop(Duration::from_secs(3));
    }
    let b = snapshot();
    let r = read_result(&res)?;
    let mut rts = BTreeMap::new();
    rts.insert("ping".into(), r.rt.clone());
    rts.insert(
        "pong".into(),
        rt_from_log(&pong.log, pong_core, rt.then_some(ctx.opts.rt_priority)),
    );
    let env = env_between(&a0, &b);
    let modes = r
        .modes
        .clone()
        .into_iter()
        .map(|(k, m)| (k, pingpong_from(m, rts.clone(), env.clone())))
        .collect();
    Ok((pingpong_from(r, rts, env), modes))
}

/// The ponger does not write a result: what it managed is read from its warnings.
fn rt_from_log(log: &Path, core: Option<usize>, rt: Option<i32>) -> RtInfo {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let warnings: Vec<String> = text
        .lines()
        .filter_map(|l| l.split_once("warning: ").map(|(_, w)| w.to_string()))
        .collect();
    RtInfo {
        pinned_core: core.filter(|_| !warnings.iter().any(|w| w.contains("pin"))),
        fifo_priority: rt.filter(|_| !warnings.iter().any(|w| w.contains("SCHED_FIFO"))),
        locked_memory: rt.is_some() && !warnings.iter().any(|w| w.contains("mlockall")),
        warnings,
    }
}

fn pingpong_from(r: ChildResult, rt: BTreeMap<String, RtInfo>, env: Env) -> PingPong {
    PingPong {
        round_trip_us: r.round_trip_us.unwrap_or_default(),
        forward_us: r.forward_us.unwrap_or_default(),
        back_us: r.back_us.unwrap_or_default(),
        tick_jitter_us: r.tick_jitter_us,
        ticks: r.ticks,
        misses: r.misses,
        outliers: r.outliers,
        outliers_total: r.outliers_total,
        rt,
        env,
    }
}

fn run_uds(ctx: &Ctx, rt: bool) -> Result<PingPong> {
    let mut fds = [0i32; 2];
    // SAFETY: socketpair writes two descriptors into the array we own.
    let rc = unsafe {
        libc::socketpair(
            libc::AF_UNIX,
            libc::SOCK_SEQPACKET | libc::SOCK_CLOEXEC,
            0,
            fds.as_mut_ptr(),
        )
    };
    if rc != 0 {
        bail!("socketpair failed: {}", std::io::Error::last_os_error());
    }
    let close = |fd: i32| {
        // SAFETY: closing a descriptor we created and no longer use.
        unsafe { libc::close(fd) };
    };
    let res = ctx.raw.join(format!("uds-{}.json", tag(rt)));
    let _ = std::fs::remove_file(&res);
    let a0 = snapshot();
    let spawned = (|| -> Result<(Kid, Kid)> {
        let pong = Kid::spawn(
            "socket ponger",
            &ctx.exe,
            &[
                vec!["uds-pong".to_string()],
                ctx.child_args("x", ctx.pinning.controller, rt, &ctx.raw.join("unused")),
            ]
            .concat(),
            &ctx.raw.join(format!("uds-pong-{}.log", tag(rt))),
            Some(fds[1]),
            false,
        )?;
        let ping = Kid::spawn(
            "socket pinger",
            &ctx.exe,
            &[
                vec!["uds-ping".to_string()],
                ctx.child_args("x", ctx.pinning.plant, rt, &res),
            ]
            .concat(),
            &ctx.raw.join(format!("uds-ping-{}.log", tag(rt))),
            Some(fds[0]),
            false,
        )?;
        Ok((pong, ping))
    })();
    // The children hold their ends now: the ponger sees EOF when the pinger exits.
    close(fds[0]);
    close(fds[1]);
    let (mut pong, mut ping) = spawned?;
    ping.wait_ok(ctx.timeout())?;
    pong.stop(Duration::from_secs(3));
    let b = snapshot();
    let r = read_result(&res)?;
    let mut rts = BTreeMap::new();
    rts.insert("ping".into(), r.rt.clone());
    rts.insert(
        "pong".into(),
        rt_from_log(
            &pong.log,
            ctx.pinning.controller,
            rt.then_some(ctx.opts.rt_priority),
        ),
    );
    Ok(pingpong_from(r, rts, env_between(&a0, &b)))
}

fn find_cyclictest() -> Option<(PathBuf, String)> {
    let path = std::env::var_os("PATH")?;
    for dir in std::env::split_paths(&path).chain([PathBuf::from("/usr/sbin")]) {
        let p = dir.join("cyclictest");
        if p.is_file() {
            let version = Command::new(&p)
                .arg("--help")
                .output()
                .ok()
                .and_then(|o| {
                    let t = String::from_utf8_lossy(&o.stdout).to_string()
                        + &String::from_utf8_lossy(&o.stderr);
                    t.lines()
                        .find(|l| l.starts_with("cyclictest V"))
                        .map(|l| l.trim().to_string())
                })
                .unwrap_or_else(|| "cyclictest".into());
            return Some((p, version));
        }
    }
    None
}

fn run_floor(ctx: &Ctx, rt: bool) -> Result<Floor> {
    let mut fallback_reason = None;
    if let Some((exe, version)) = &ctx.cyclictest {
        match run_cyclictest(ctx, rt, exe, version) {
            Ok(f) => return Ok(f),
            Err(e) => {
                // cyclictest exits where SCHED_FIFO or mlockall is refused; the stack's processes
                // warn and run on, and so does the built-in floor.
                let reason = format!("{e:#}").lines().collect::<Vec<_>>().join(" | ");
                eprintln!("bench: cyclictest failed, using the built-in timer floor: {reason}");
                fallback_reason = Some(reason);
            }
        }
    }
    {
        {
            let res = ctx.raw.join(format!("floor-{}.json", tag(rt)));
            let _ = std::fs::remove_file(&res);
            let a0 = snapshot();
            let args = [
                vec!["floor".to_string()],
                ctx.child_args("x", ctx.pinning.plant, rt, &res),
            ]
            .concat();
            let mut k = Kid::spawn(
                "timer floor",
                &ctx.exe,
                &args,
                &ctx.raw.join(format!("floor-{}.log", tag(rt))),
                None,
                false,
            )?;
            k.wait_ok(ctx.timeout())?;
            let b = snapshot();
            let r = read_result(&res)?;
            Ok(Floor {
                tool: "built-in (clock_nanosleep TIMER_ABSTIME, timer slack 1 ns)".into(),
                command: format!("bench {}", args.join(" ")),
                jitter_us: r.tick_jitter_us,
                avg_us: None,
                ticks: r.ticks,
                outliers: r.outliers,
                outliers_total: r.outliers_total,
                rt: Some(r.rt),
                env: env_between(&a0, &b),
                fallback_reason,
            })
        }
    }
}

/// Histogram range of cyclictest (µs): anything above is an overflow, recorded at its max.
const CT_HIST_US: u64 = 20_000;

fn run_cyclictest(ctx: &Ctx, rt: bool, exe: &Path, version: &str) -> Result<Floor> {
    let mut args: Vec<String> = vec![
        "-i10000".into(),
        format!("-l{}", ctx.ticks),
        "-q".into(),
        format!("-h{CT_HIST_US}"),
        // Leave /dev/cpu_dma_latency alone: the stack does not hold it either (haltpoll idle).
        "--default-system".into(),
    ];
    if let Some(c) = ctx.pinning.plant {
        args.push(format!("-a{c}"));
    }
    if rt {
        args.extend([format!("-p{}", ctx.opts.rt_priority), "-m".into()]);
    } else {
        args.push("--policy=other".into());
    }
    let out = ctx.raw.join(format!("cyclictest-{}.txt", tag(rt)));
    let a0 = snapshot();
    let mut k = Kid::spawn("cyclictest", exe, &args, &out, None, true)?;
    k.wait_ok(ctx.timeout())?;
    let b = snapshot();
    let text = std::fs::read_to_string(&out)?;
    let ct = parse_cyclictest(&text).with_context(|| {
        format!(
            "cannot read cyclictest's histogram in {} (it ends with:\n{})",
            out.display(),
            k.log_tail(8)
        )
    })?;
    Ok(Floor {
        tool: format!("{version} (rt-tests), --default-system, timer slack 1 ns"),
        command: format!("{} {}", exe.display(), args.join(" ")),
        jitter_us: ct.hist.percentiles(),
        avg_us: Some(ct.avg_us),
        ticks: ct.count,
        outliers_total: ct.outliers.iter().map(|(_, n)| n).sum(),
        outliers: ct
            .outliers
            .iter()
            .map(|&(us, n)| Outlier {
                tick: 0,
                kind: Kind::TickJitter,
                us: us as f64,
                forward_us: None,
                back_us: None,
                at_s: None,
                count: Some(n),
                deadline_ns: None,
                wake_ns: None,
                runq_us: None,
            })
            .collect(),
        rt: None,
        env: env_between(&a0, &b),
        fallback_reason: None,
    })
}

struct CyclicResult {
    hist: Hist,
    count: u64,
    avg_us: f64,
    /// (latency µs, count) for buckets above 1 ms; overflows at the max.
    outliers: Vec<(u64, u64)>,
}

fn parse_cyclictest(text: &str) -> Result<CyclicResult> {
    let mut hist = Hist::default();
    let mut count = 0u64;
    let mut avg = f64::NAN;
    let mut max_us = 0u64;
    let mut overflows = 0u64;
    let mut outliers = vec![];
    let mut seen_hist = false;
    let field =
        |l: &str| -> Option<u64> { l.split(':').nth(1)?.split_whitespace().next()?.parse().ok() };
    for l in text.lines() {
        if l.starts_with("# Histogram") && !l.contains("Overflow") {
            seen_hist = true;
        } else if l.starts_with("# Avg Latencies") {
            avg = field(l).map(|v| v as f64).unwrap_or(f64::NAN);
        } else if l.starts_with("# Max Latencies") {
            max_us = field(l).unwrap_or(0);
        } else if l.starts_with("# Histogram Overflows") {
            overflows = field(l).unwrap_or(0);
        } else if !l.starts_with('#') {
            let mut f = l.split_whitespace();
            let (Some(a), Some(b)) = (f.next(), f.next()) else {
                continue;
            };
            let (Ok(us), Ok(n)) = (a.parse::<u64>(), b.parse::<u64>()) else {
                continue;
            };
            for _ in 0..n {
                hist.record_ns(us * 1000);
            }
            count += n;
            if us * 1000 > OUTLIER_NS && n > 0 {
                outliers.push((us, n));
            }
        }
    }
    if !seen_hist || count + overflows == 0 {
        bail!("no histogram");
    }
    for _ in 0..overflows {
        hist.record_ns(max_us * 1000);
    }
    if overflows > 0 {
        outliers.push((max_us, overflows));
    }
    Ok(CyclicResult {
        hist,
        count: count + overflows,
        avg_us: avg,
        outliers,
    })
}

fn pct_from(v: &Value) -> Option<Percentiles> {
    serde_json::from_value(v.clone()).ok()
}

/// What the bench reads from a stack run's recording.csv.
struct StackRec {
    forward: Hist,
    back: Hist,
    /// Tick jitter and round trips above 1 ms (the first [`OUTLIER_CAP`]).
    outliers: Vec<Outlier>,
    outliers_total: u64,
    /// Every such outlier and every deadline miss, with its CLOCK_MONOTONIC interval.
    events: Vec<StackEvent>,
    /// The recording's first deadline (ns): `at_s` counts from here.
    start_ns: u64,
}

/// Reads the legs and the outliers of a stack run from its recording.csv. The `deadline_misses`
/// column is the plant's count before the row's tick advanced, so a miss of tick k shows as the
/// increment in the row after it.
fn stack_recording(path: &Path, budget_ns: u64) -> Result<StackRec> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .context("empty recording")?
        .split(',')
        .collect();
    let col = |n: &str| {
        header
            .iter()
            .position(|h| *h == n)
            .with_context(|| format!("recording.csv has no column {n}"))
    };
    let (c_tick, c_dl, c_wake, c_ss, c_ts, c_rtt, c_tp) = (
        col("tick")?,
        col("deadline_ns")?,
        col("wake_ns")?,
        col("state_stamp_ns")?,
        col("torque_stamp_ns")?,
        col("rtt_prev_ns")?,
        col("torque_present")?,
    );
    let c_miss = col("deadline_misses").ok();
    let (mut fwd, mut back) = (Hist::default(), Hist::default());
    let mut outliers = vec![];
    let mut events = vec![];
    let mut total = 0u64;
    let mut prev: Option<(u64, u64, u64, bool)> = None; // tick, state stamp, torque stamp, present
    let mut prev_misses: Option<u64> = None;
    let mut start = None;
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let g = |i: usize| f.get(i).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
        let tick = g(c_tick);
        let (dl, wake, rtt, ss) = (g(c_dl), g(c_wake), g(c_rtt), g(c_ss));
        let start_ns = *start.get_or_insert(dl);
        let at = |ns: u64| ns.saturating_sub(start_ns) as f64 / 1e9;
        let j = wake.saturating_sub(dl);
        if j > OUTLIER_NS {
            total += 1;
            outliers.push(Outlier {
                tick,
                kind: Kind::TickJitter,
                us: j as f64 / 1000.0,
                forward_us: None,
                back_us: None,
                at_s: Some(at(wake)),
                count: None,
                deadline_ns: Some(dl),
                wake_ns: Some(wake),
                runq_us: None,
            });
            events.push(StackEvent {
                kind: Kind::TickJitter,
                tick,
                at_s: at(dl),
                us: j as f64 / 1000.0,
                span: Span { from: dl, to: wake },
                count: 1,
            });
        }
        // rtt_prev of tick k is tick k−1's round trip.
        if let Some((pt, pss, pts, present)) = prev {
            if rtt > 0 && pt + 1 == tick && present && pts >= pss {
                let fw = pts - pss;
                fwd.record_ns(fw);
                back.record_ns(rtt.saturating_sub(fw));
                if rtt > OUTLIER_NS {
                    total += 1;
                    outliers.push(Outlier {
                        tick: pt,
                        kind: Kind::RoundTrip,
                        us: rtt as f64 / 1000.0,
                        forward_us: Some(fw as f64 / 1000.0),
                        back_us: Some(rtt.saturating_sub(fw) as f64 / 1000.0),
                        at_s: Some(at(pss)),
                        count: None,
                        deadline_ns: None,
                        wake_ns: None,
                        runq_us: None,
                    });
                    events.push(StackEvent {
                        kind: Kind::RoundTrip,
                        tick: pt,
                        at_s: at(pss),
                        us: rtt as f64 / 1000.0,
                        span: Span {
                            from: pss,
                            to: pss + rtt,
                        },
                        count: 1,
                    });
                }
            }
        }
        if let Some(c) = c_miss {
            let n = g(c);
            // A smaller count is a restarted plant: a new baseline, no miss.
            if let (Some(pn), Some((pt, pss, _, _))) = (prev_misses, prev) {
                if n > pn {
                    // Consecutive rows: tick pt missed; a gap: one of the ticks up to this one.
                    let to = if pt + 1 == tick {
                        pss + budget_ns
                    } else {
                        ss.max(pss + budget_ns)
                    };
                    events.push(StackEvent {
                        kind: Kind::Miss,
                        tick: pt,
                        at_s: at(pss),
                        us: to.saturating_sub(pss) as f64 / 1000.0,
                        span: Span { from: pss, to },
                        count: n - pn,
                    });
                }
            }
            prev_misses = Some(n);
        }
        prev = Some((tick, ss, g(c_ts), g(c_tp) == 1));
    }
    outliers.truncate(OUTLIER_CAP);
    Ok(StackRec {
        forward: fwd,
        back,
        outliers,
        outliers_total: total,
        events,
        start_ns: start.unwrap_or(0),
    })
}

// ---------------------------------------------------------------------------------------------
// The host witness
// ---------------------------------------------------------------------------------------------

/// A closed CLOCK_MONOTONIC interval (ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Span {
    from: u64,
    to: u64,
}

impl Span {
    /// Whether the two closed intervals share at least one instant.
    fn overlaps(&self, o: &Span) -> bool {
        self.from <= o.to && o.from <= self.to
    }

    fn within(&self, o: &Span) -> bool {
        o.from <= self.from && self.to <= o.to
    }
}

/// A stack outlier (tick jitter or round trip above 1 ms) or deadline miss, from recording.csv.
#[derive(Debug, Clone, Copy)]
struct StackEvent {
    kind: Kind,
    tick: u64,
    at_s: f64,
    us: f64,
    /// Tick jitter: [deadline, wake]; round trip: [state stamp, + rtt]; miss: [state stamp,
    /// + budget].
    span: Span,
    /// Misses only: more than one where rows are missing.
    count: u64,
}

/// A late wake-up of the witness on `core`: [deadline, wake].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stall {
    core: usize,
    span: Span,
    runq_ns: Option<u64>,
}

impl Stall {
    fn late_ns(&self) -> u64 {
        self.span.to.saturating_sub(self.span.from)
    }

    /// The witness was runnable but the guest ran something else for most of its lateness
    /// (FIFO ≥ its priority, an interrupt storm): not a stall of the vCPU itself.
    fn guest_busy(&self) -> bool {
        self.runq_ns.is_some_and(|q| 2 * q >= self.late_ns())
    }
}

/// The longest witness stall overlapping `span` on `core` (if given), and the longest on any core.
fn overlapping(
    stalls: &[Stall],
    span: Span,
    core: Option<usize>,
) -> (Option<Stall>, Option<Stall>) {
    let mut same: Option<Stall> = None;
    let mut any: Option<Stall> = None;
    for st in stalls.iter().filter(|st| st.span.overlaps(&span)) {
        if any.is_none_or(|a| st.late_ns() > a.late_ns()) {
            any = Some(*st);
        }
        if Some(st.core) == core && same.is_none_or(|a| st.late_ns() > a.late_ns()) {
            same = Some(*st);
        }
    }
    (same, any)
}

#[derive(Debug, Clone, Default, PartialEq, Serialize)]
struct Attribution {
    /// Stack tick jitter and round trips above 1 ms (deadline misses are counted apart).
    stack_outliers: u64,
    /// … whose interval overlaps a late wake-up of the witness on the plant's core: the host
    /// (or something at or above the witness's priority), not the stack.
    seen_by_witness_same_core: u64,
    /// … of those, where the witness waited in the guest's run queue for at least half its
    /// lateness: the guest ran something else on that core (with --rt: FIFO ≥ the witness's
    /// priority, e.g. the stack's own processes), so the vCPU was not stalled.
    same_core_guest_busy: u64,
    /// … overlapping a late wake-up of the witness on any core.
    seen_by_witness_any_core: u64,
    /// … overlapping none, inside the time every witness covered: the stack's own.
    unexplained: u64,
    /// … outside the time every witness covered (neither seen nor unexplained).
    not_covered: u64,
    misses_total: u64,
    /// Deadline misses whose [state stamp, + budget] overlaps a witness stall on any core …
    misses_seen_by_witness: u64,
    /// … on the plant's core.
    misses_seen_by_witness_same_core: u64,
    misses_unexplained: u64,
    /// The first [`ATTRIBUTION_CAP`] outliers and misses, one by one.
    events: Vec<AttributedEvent>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
struct AttributedEvent {
    kind: Kind,
    tick: u64,
    at_s: f64,
    us: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    count: Option<u64>,
    /// The overlapping witness stall: the plant core's if any, else the longest on any core.
    witness_core: Option<usize>,
    witness_late_us: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    witness_runq_us: Option<f64>,
    /// False when the event lies (partly) outside the time every witness covered.
    covered: bool,
}

/// Matches each stack event with the witness stalls (late wake-ups) that overlap it in time.
/// `covered` is the interval every witness was recording.
fn attribute(
    events: &[StackEvent],
    stalls: &[Stall],
    covered: Option<Span>,
    plant_core: Option<usize>,
) -> Attribution {
    let mut a = Attribution::default();
    let us = |ns: u64| round2(ns as f64 / 1000.0);
    for e in events {
        let (same, any) = overlapping(stalls, e.span, plant_core);
        let is_covered = covered.is_some_and(|c| e.span.within(&c));
        if e.kind == Kind::Miss {
            a.misses_total += e.count;
            if any.is_some() {
                a.misses_seen_by_witness += e.count;
            } else if is_covered {
                a.misses_unexplained += e.count;
            }
            if same.is_some() {
                a.misses_seen_by_witness_same_core += e.count;
            }
        } else {
            a.stack_outliers += 1;
            if let Some(s) = same {
                a.seen_by_witness_same_core += 1;
                if s.guest_busy() {
                    a.same_core_guest_busy += 1;
                }
            }
            if any.is_some() {
                a.seen_by_witness_any_core += 1;
            } else if is_covered {
                a.unexplained += 1;
            } else {
                a.not_covered += 1;
            }
        }
        if a.events.len() < ATTRIBUTION_CAP {
            let w = same.or(any);
            a.events.push(AttributedEvent {
                kind: e.kind,
                tick: e.tick,
                at_s: (e.at_s * 1e4).round() / 1e4,
                us: round2(e.us),
                count: (e.kind == Kind::Miss).then_some(e.count),
                witness_core: w.map(|w| w.core),
                witness_late_us: w.map(|w| us(w.late_ns())),
                witness_runq_us: w.and_then(|w| w.runq_ns).map(us),
                covered: is_covered,
            });
        }
    }
    a
}

/// Late wake-ups of one witness that belong together: a stalled 1 ms sleeper catches up with
/// several late ticks in a row, each overlapping the one before. The number of such stalls whose
/// worst wake-up was later than `over_ns`.
fn stall_count(stalls: &[Stall], over_ns: u64) -> u64 {
    let mut v: Vec<&Stall> = stalls.iter().collect();
    v.sort_by_key(|s| s.span.from);
    let mut n = 0;
    let mut cur: Option<(u64, u64)> = None; // end of the stall, its worst lateness
    for s in v {
        match cur {
            Some((end, worst)) if s.span.from <= end => {
                cur = Some((end.max(s.span.to), worst.max(s.late_ns())));
            }
            _ => {
                if cur.is_some_and(|(_, w)| w > over_ns) {
                    n += 1;
                }
                cur = Some((s.span.to, s.late_ns()));
            }
        }
    }
    n + u64::from(cur.is_some_and(|(_, w)| w > over_ns))
}

/// One witness's late wake-up over 1 ms, as listed in bench.json.
#[derive(Debug, Clone, Serialize)]
struct WitnessLate {
    /// Seconds since the stack's first recorded deadline (negative: before it).
    at_s: f64,
    late_us: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    runq_us: Option<f64>,
    deadline_ns: u64,
    wake_ns: u64,
}

#[derive(Debug, Clone, Serialize)]
struct WitnessCore {
    core: usize,
    wakeups: u64,
    /// Wake-ups later than `threshold_us`.
    late: u64,
    late_over_1ms: u64,
    /// Runs of consecutive late wake-ups (one stall and its catch-up) whose worst was > 1 ms.
    stalls_over_1ms: u64,
    /// Wake − deadline of every wake-up.
    wake_late_us: Percentiles,
    /// CPU the witness used on this core, % of the core.
    #[serde(skip_serializing_if = "Option::is_none")]
    cpu_pct: Option<f64>,
    /// Late wake-ups kept (the buffer holds WITNESS_CAP; after it fills, coverage ends).
    kept: usize,
    /// The first WITNESS_LIST_CAP wake-ups later than 1 ms.
    over_1ms: Vec<WitnessLate>,
    rt: RtInfo,
}

#[derive(Debug, Clone, Serialize)]
struct HostWitness {
    period_us: u64,
    threshold_us: u64,
    /// "SCHED_FIFO 79 + mlockall" or "default scheduling".
    scheduling: String,
    fifo_priority: Option<i32>,
    plant_core: Option<usize>,
    /// Seconds (since the stack's first deadline) every witness was recording.
    covered_s: Option<[f64; 2]>,
    cores: Vec<WitnessCore>,
    attribution: Attribution,
    /// Witnesses that failed (no result); the attribution uses the others.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    errors: Vec<String>,
}

/// The witness processes of one stack run.
struct WitnessRun {
    kids: Vec<(usize, Kid, PathBuf)>,
    prio: Option<i32>,
}

/// Starts one witness per online core: `bench floor` at 1 ms, pinned, with --rt at FIFO
/// rt_priority − 1 (it can never preempt the stack) + mlockall. `secs` only bounds it: it is
/// stopped with SIGTERM once the stack has exited.
fn start_witness(ctx: &Ctx, rt: bool, name: &str, secs: f64) -> Result<WitnessRun> {
    let prio = rt.then(|| (ctx.opts.rt_priority - 1).max(1));
    let ticks = (secs * 1e6 / WITNESS_PERIOD_US as f64).ceil() as u64;
    let mut kids = vec![];
    for core in 0..ipc_types::rt::online_cores() {
        let base = format!("witness-{name}-{}-core{core}", tag(rt));
        let res = ctx.raw.join(format!("{base}.json"));
        let _ = std::fs::remove_file(&res);
        let mut args: Vec<String> = vec![
            "floor".into(),
            "--core".into(),
            core.to_string(),
            "--ticks".into(),
            ticks.to_string(),
            "--warmup".into(),
            "10".into(),
            "--period-us".into(),
            WITNESS_PERIOD_US.to_string(),
            "--outlier-us".into(),
            WITNESS_THRESHOLD_US.to_string(),
            "--outlier-cap".into(),
            WITNESS_CAP.to_string(),
            "--runq".into(),
            "--result".into(),
            res.display().to_string(),
        ];
        if let Some(p) = prio {
            args.extend(["--rt".into(), "--rt-priority".into(), p.to_string()]);
        }
        let log = ctx.raw.join(format!("{base}.log"));
        let kid = Kid::spawn(
            &format!("host witness core {core}"),
            &ctx.exe,
            &args,
            &log,
            None,
            false,
        )?;
        kids.push((core, kid, res));
    }
    Ok(WitnessRun { kids, prio })
}

impl WitnessRun {
    /// SIGTERM to every witness at once (each then writes its result), then reap them.
    fn stop(&mut self) {
        for (_, k, _) in &self.kids {
            if let Some(c) = &k.child {
                // SAFETY: kill on our own unreaped child's pid.
                unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
            }
        }
        for (_, k, _) in &mut self.kids {
            k.stop(Duration::from_secs(5));
        }
    }

    /// Stops the witnesses (if not yet), reads their results and matches them with the stack.
    fn finish(mut self, ctx: &Ctx, rec: &StackRec) -> HostWitness {
        self.stop();
        let mut cores = vec![];
        let mut stalls = vec![];
        let mut errors = vec![];
        let mut covered: Option<Span> = None;
        let rel = |ns: u64| (ns as f64 - rec.start_ns as f64) / 1e9;
        for (core, k, res) in &self.kids {
            let r = match read_result(res) {
                Ok(r) => r,
                Err(e) => {
                    errors.push(format!("core {core}: {e:#}; log: {}", k.log_tail(3)));
                    continue;
                }
            };
            let mine: Vec<Stall> = r
                .outliers
                .iter()
                .filter_map(|o| {
                    Some(Stall {
                        core: *core,
                        span: Span {
                            from: o.deadline_ns?,
                            to: o.wake_ns?,
                        },
                        runq_ns: o.runq_us.map(|u| (u * 1000.0).round() as u64),
                    })
                })
                .collect();
            // A full buffer: later stalls are unknown, so this witness covers up to its last.
            let end = if r.outliers_total > r.outliers.len() as u64 {
                mine.iter().map(|s| s.span.to).max().unwrap_or(r.start_ns)
            } else {
                r.end_ns
            };
            let span = Span {
                from: r.start_ns,
                to: end,
            };
            covered = Some(match covered {
                None => span,
                Some(c) => Span {
                    from: c.from.max(span.from),
                    to: c.to.min(span.to),
                },
            });
            let wall = r.end_ns.saturating_sub(r.start_ns);
            cores.push(WitnessCore {
                core: *core,
                wakeups: r.ticks,
                late: r.outliers_total,
                late_over_1ms: r.over_1ms,
                stalls_over_1ms: stall_count(&mine, OUTLIER_NS),
                wake_late_us: r.tick_jitter_us,
                cpu_pct: r
                    .cpu_ns
                    .filter(|_| wall > 0)
                    .map(|c| (c as f64 / wall as f64 * 1e4).round() / 100.0),
                kept: r.outliers.len(),
                over_1ms: mine
                    .iter()
                    .filter(|s| s.late_ns() > OUTLIER_NS)
                    .take(WITNESS_LIST_CAP)
                    .map(|s| WitnessLate {
                        at_s: (rel(s.span.from) * 1e4).round() / 1e4,
                        late_us: round2(s.late_ns() as f64 / 1000.0),
                        runq_us: s.runq_ns.map(|q| round2(q as f64 / 1000.0)),
                        deadline_ns: s.span.from,
                        wake_ns: s.span.to,
                    })
                    .collect(),
                rt: r.rt,
            });
            stalls.extend(mine);
        }
        // Without every core's witness, nothing is "unexplained".
        if !errors.is_empty() {
            covered = None;
        }
        let covered = covered.filter(|c| c.from <= c.to);
        HostWitness {
            period_us: WITNESS_PERIOD_US,
            threshold_us: WITNESS_THRESHOLD_US,
            scheduling: match self.prio {
                Some(p) => format!("SCHED_FIFO {p} + mlockall"),
                None => "default scheduling".into(),
            },
            fifo_priority: self.prio,
            plant_core: ctx.pinning.plant,
            covered_s: covered.map(|c| [round2(rel(c.from)), round2(rel(c.to))]),
            cores,
            attribution: attribute(&rec.events, &stalls, covered, ctx.pinning.plant),
            errors,
        }
    }
}

/// The config for a stack without fdi: the user's config (or none) with `[fdi] active = "none"`.
/// The stack's config for one run: the user's (or none) with, where asked, the controller moved
/// to `controller_core` and the fdi turned off (`[fdi] active = "none"`).
fn stack_config(
    ctx: &Ctx,
    name: &str,
    controller_core: Option<usize>,
    no_fdi: bool,
) -> Result<Option<PathBuf>> {
    if controller_core.is_none() && !no_fdi {
        return Ok(ctx.opts.config.clone());
    }
    let mut t: toml::Table = match &ctx.opts.config {
        Some(p) => std::fs::read_to_string(p)?.parse()?,
        None => toml::Table::new(),
    };
    let mut set = |table: &str, key: &str, v: toml::Value| {
        let e = t
            .entry(table)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(f) = e {
            f.insert(key.into(), v);
        }
    };
    if let Some(c) = controller_core {
        set("pinning", "controller", toml::Value::Integer(c as i64));
    }
    if no_fdi {
        set("fdi", "active", toml::Value::String("none".into()));
    }
    let p = ctx.raw.join(format!("{name}.toml"));
    std::fs::write(&p, toml::to_string(&t)?)?;
    Ok(Some(p))
}

fn run_stack(
    ctx: &Ctx,
    rt: bool,
    active_fdi: &str,
    name: &str,
    controller_core: Option<usize>,
) -> Result<Stack> {
    let sup = ctx
        .exe
        .parent()
        .context("bench has no directory")?
        .join("supervisor");
    if !sup.is_file() {
        bail!(
            "the supervisor binary is missing at {} (cargo build --release --workspace --bins)",
            sup.display()
        );
    }
    let dir = ctx.opts.out.join(format!("{name}-{}", tag(rt)));
    let ns = format!("bench-stack-{}", std::process::id());
    let duration = ctx.ticks as f64 * TICK_NS as f64 / 1e9;
    let mut base: Vec<String> = vec![
        "run".into(),
        "--duration".into(),
        format!("{duration}"),
        "--out".into(),
        dir.display().to_string(),
        "--namespace".into(),
        ns,
        "--no-plots".into(),
        "--quiet".into(),
    ];
    if rt {
        base.push("--rt".into());
    }
    let timeout = Duration::from_secs_f64(duration + 90.0);
    // The witness spans both attempts (a retry without fdi) and is stopped once the stack exits.
    let mut witness = if ctx.opts.no_witness {
        None
    } else {
        let w = start_witness(ctx, rt, name, 2.0 * (duration + 90.0) + 10.0)?;
        // Let every witness reach its first recorded tick before the stack starts.
        std::thread::sleep(Duration::from_millis(300));
        Some(w)
    };
    let attempt = |config: Option<&Path>, log: &str| -> Result<(Env, Vec<String>)> {
        let mut args = base.clone();
        if let Some(c) = config {
            args.extend(["--config".into(), c.display().to_string()]);
        }
        let _ = std::fs::remove_file(dir.join("report.json"));
        let a0 = snapshot();
        let mut k = Kid::spawn(
            "supervisor run",
            &sup,
            &args,
            &ctx.raw.join(log),
            None,
            false,
        )?;
        k.wait_ok(timeout)?;
        Ok((env_between(&a0, &snapshot()), args))
    };
    let cfg = stack_config(ctx, &format!("{name}-{}", tag(rt)), controller_core, false)?;
    let (env, args, fdi, fallback) =
        match attempt(cfg.as_deref(), &format!("{name}-{}.log", tag(rt))) {
            Ok((env, args)) => (env, args, active_fdi.to_string(), None),
            Err(e) => {
                let msg = format!("{e:#}");
                let fdi_related = active_fdi != "none"
                    && ["fdi", "manfis", "model"]
                        .iter()
                        .any(|w| msg.to_lowercase().contains(w));
                if !fdi_related {
                    return Err(e);
                }
                eprintln!(
                    "bench: the stack with fdi '{active_fdi}' failed; retrying without fdi \
                 ([fdi] active = \"none\")"
                );
                let cfg = stack_config(
                    ctx,
                    &format!("{name}-{}-no-fdi", tag(rt)),
                    controller_core,
                    true,
                )?;
                let (env, args) =
                    attempt(cfg.as_deref(), &format!("{name}-{}-no-fdi.log", tag(rt)))
                        .context("the stack failed without fdi too")?;
                let reason: String = msg.lines().take(6).collect::<Vec<_>>().join(" | ");
                (env, args, "none".to_string(), Some(reason))
            }
        };
    if let Some(w) = witness.as_mut() {
        w.stop();
    }
    let report_path = dir.join("report.json");
    let text = std::fs::read_to_string(&report_path)
        .with_context(|| format!("cannot read {}", report_path.display()))?;
    let r: Value = serde_json::from_str(&text)
        .with_context(|| format!("{} is not JSON", report_path.display()))?;
    let p = |v: &Value| pct_from(v).unwrap_or_default();
    let mut processes = BTreeMap::new();
    if let Some(ps) = r["processes"].as_object() {
        for (name, v) in ps {
            let samples: Vec<(f64, f64, u64)> =
                serde_json::from_value(v["samples"].clone()).unwrap_or_default();
            let last = v["rss_kb_last"].as_u64().unwrap_or(0);
            let base_rss = samples
                .iter()
                .find(|s| s.0 >= 5.0)
                .map(|s| s.2)
                .unwrap_or(v["rss_kb_first"].as_u64().unwrap_or(0));
            processes.insert(
                name.clone(),
                ProcSummary {
                    cpu_pct: round2(v["cpu_pct"].as_f64().unwrap_or(f64::NAN)),
                    rss_kb_first: v["rss_kb_first"].as_u64().unwrap_or(0),
                    rss_kb_last: last,
                    rss_kb_max: v["rss_kb_max"].as_u64().unwrap_or(0),
                    rss_growth_kb: last as i64 - base_rss as i64,
                    compute_us: pct_from(&v["compute_us"]).filter(|c| c.count > 0),
                },
            );
        }
    }
    let mut refusals = vec![];
    if let Ok(rd) = std::fs::read_dir(dir.join("logs")) {
        let mut files: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
        files.sort();
        for f in files {
            for l in std::fs::read_to_string(&f).unwrap_or_default().lines() {
                if l.contains("warning") || l.contains("refused") {
                    refusals.push(l.trim().to_string());
                }
            }
        }
    }
    let rec = stack_recording(&dir.join("recording.csv"), ctx.budget_ns)?;
    let host_witness = witness.map(|w| w.finish(ctx, &rec));
    let s2f = p(&r["latency_us"]["state_to_fdi"]);
    Ok(Stack {
        command: format!("{} {}", sup.display(), args.join(" ")),
        fdi,
        fdi_fallback_reason: fallback,
        state_to_torque_us: p(&r["latency_us"]["state_to_torque"]),
        tick_jitter_us: p(&r["tick_jitter_us"]),
        forward_us: rec.forward.percentiles(),
        back_us: rec.back.percentiles(),
        state_to_fdi_us: (s2f.count > 0).then_some(s2f),
        ticks: r["ticks"].as_u64().unwrap_or(0),
        deadline_misses: r["deadline_misses"].as_u64().unwrap_or(0),
        lost_samples: r["lost_samples"].as_u64().unwrap_or(0),
        rt_refusals: refusals,
        processes,
        outliers: rec.outliers,
        outliers_total: rec.outliers_total,
        report: report_path,
        env,
        host_witness,
    })
}

fn ratio(a: f64, b: f64) -> Option<f64> {
    (a > 0.0 && b > 0.0).then(|| (a / b * 1000.0).round() / 1000.0)
}

/// RSS is "flat" when it grows by at most this after the first 5 s (kB).
const RSS_FLAT_KB: i64 = 256;

fn judge(v: &mut Variant) {
    let mut refused = vec![];
    for (what, pp) in [("iceoryx2", &v.bare_iceoryx2), ("socket", &v.uds)] {
        for (who, r) in &pp.rt {
            refused.extend(r.warnings.iter().map(|w| format!("{what} {who}: {w}")));
        }
    }
    if let Some(r) = &v.timer_floor.rt {
        refused.extend(r.warnings.iter().map(|w| format!("timer floor: {w}")));
    }
    if let Some(r) = &v.timer_floor.fallback_reason {
        refused.push(format!("cyclictest: {r}"));
    }
    if let Some(s) = &v.stack {
        refused.extend(s.rt_refusals.iter().map(|w| format!("stack {w}")));
        for c in s.host_witness.iter().flat_map(|h| &h.cores) {
            refused.extend(
                c.rt.warnings
                    .iter()
                    .map(|w| format!("host witness core {}: {w}", c.core)),
            );
        }
    }
    v.refused = refused;
    let bare = &v.bare_iceoryx2.round_trip_us;
    v.ratios.bare_vs_uds_p99 = ratio(bare.p99, v.uds.round_trip_us.p99);
    if let Some(s) = &v.stack {
        v.ratios.stack_vs_bare_p99 = ratio(s.state_to_torque_us.p99, bare.p99);
        v.ratios.stack_vs_bare_p50 = ratio(s.state_to_torque_us.p50, bare.p50);
        v.ratios.jitter_vs_floor_p999 = ratio(s.tick_jitter_us.p999, v.timer_floor.jitter_us.p999);
        v.bars.stack_vs_bare_p99_le_1_2 = v.ratios.stack_vs_bare_p99.map(|r| r <= 1.2);
        v.bars.jitter_vs_floor_p999_le_1_5 = v.ratios.jitter_vs_floor_p999.map(|r| r <= 1.5);
        v.bars.max_state_to_torque_lt_1ms = Some(s.state_to_torque_us.max < 1000.0);
        for (name, p) in &s.processes {
            v.bars.cpu_lt_1pct.insert(name.clone(), p.cpu_pct < 1.0);
            v.bars
                .rss_flat
                .insert(name.clone(), p.rss_growth_kb <= RSS_FLAT_KB);
        }
    }
}

fn measure_variant(
    ctx: &Ctx,
    rt: bool,
    step: &mut usize,
    steps: usize,
    fdi: &str,
) -> Result<Variant> {
    let name = if rt {
        format!("SCHED_FIFO {} + mlockall", ctx.opts.rt_priority)
    } else {
        "default scheduling".to_string()
    };
    let secs = ctx.ticks as f64 / 100.0;
    let mut say = |what: &str| {
        *step += 1;
        eprintln!(
            "bench: [{}/{steps}] {what}, {name}, {secs:.0} s (load {:.2})",
            *step,
            snapshot().load[0]
        );
    };
    say(&format!(
        "timer floor ({})",
        if ctx.cyclictest.is_some() {
            "cyclictest"
        } else {
            "built-in"
        }
    ));
    let timer_floor = run_floor(ctx, rt)?;
    say("bare iceoryx2 ping-pong");
    let bare_iceoryx2 = run_bare(ctx, rt)?;
    say("Unix socket ping-pong");
    let uds = run_uds(ctx, rt)?;
    let stack = if ctx.opts.skip_stack {
        None
    } else {
        say("full stack (supervisor run)");
        Some(run_stack(ctx, rt, fdi, "stack", None)?)
    };
    let mut v = Variant {
        sched: name,
        timer_floor,
        bare_iceoryx2,
        uds,
        stack,
        ratios: Ratios::default(),
        bars: Bars::default(),
        refused: vec![],
    };
    judge(&mut v);
    Ok(v)
}

fn investigate(
    ctx: &Ctx,
    rt: bool,
    step: &mut usize,
    steps: usize,
    fdi: &str,
    with_fdi: bool,
) -> Result<Investigation> {
    let name = if rt {
        format!("SCHED_FIFO {} + mlockall", ctx.opts.rt_priority)
    } else {
        "default scheduling".to_string()
    };
    let plant = ctx.pinning.plant.unwrap_or(0);
    let split_core = (0..ipc_types::rt::online_cores())
        .find(|&c| c != plant)
        .unwrap_or(plant);
    let mut say = |what: &str| {
        *step += 1;
        eprintln!(
            "bench: [{}/{steps}] investigation: {what}, {name} (load {:.2})",
            *step,
            snapshot().load[0]
        );
    };
    say("iceoryx2 ping-pong, bare / stack fan-out / deferred fan-out interleaved (3× duration)");
    let c = ctx.pinning.controller;
    let interleaved = run_iceoryx2(ctx, rt, "interleaved", with_fdi, c, "interleaved")?.1;
    say(&format!("iceoryx2 ping-pong, ponger on core {split_core}"));
    let split_cores = run_iceoryx2(ctx, rt, "none", false, Some(split_core), "split")?.0;
    let stack_split = if ctx.opts.skip_stack {
        None
    } else {
        say(&format!("stack with the controller on core {split_core}"));
        Some(run_stack(ctx, rt, fdi, "stack-split", Some(split_core))?)
    };
    Ok(Investigation {
        sched: name,
        with_fdi,
        interleaved,
        split_cores,
        split_core,
        stack_split,
    })
}

fn bench(o: &BenchOpts) -> Result<()> {
    if !(o.duration >= 1.0 && o.duration.is_finite()) {
        bail!("--duration must be at least 1 s (got {})", o.duration);
    }
    let mut want_default = false;
    let mut want_rt = false;
    for s in &o.sched {
        match s.trim() {
            "default" => want_default = true,
            "rt" => want_rt = true,
            other => bail!("--sched takes default and/or rt, not '{other}'"),
        }
    }
    let cfg = match &o.config {
        Some(p) => Config::load(p)?,
        None => Config::embedded(),
    };
    let fdi = if cfg.fdi_enabled() {
        cfg.fdi.active.clone()
    } else {
        "none".to_string()
    };
    std::fs::create_dir_all(&o.out)
        .with_context(|| format!("cannot create --out {}", o.out.display()))?;
    let raw = o.out.join("raw");
    std::fs::create_dir_all(&raw)?;
    let exe = std::env::current_exe().context("cannot find the bench binary")?;
    let cyclictest = if o.no_cyclictest {
        None
    } else {
        find_cyclictest()
    };
    let mut ctx = Ctx {
        opts: o.clone(),
        exe,
        raw,
        ticks: (o.duration * 100.0).round() as u64,
        pinning: cfg.pinning.clone(),
        budget_ns: cfg.plant.budget_us * 1000,
        cyclictest,
        notes: vec![],
    };
    if ctx.cyclictest.is_none() {
        ctx.notes.push(
            "cyclictest (rt-tests) not found: the timer floor is the built-in clock_nanosleep loop"
                .into(),
        );
    }
    let per_variant = 3 + usize::from(!o.skip_stack);
    let per_investigation = if o.investigate {
        3 + usize::from(!o.skip_stack)
    } else {
        0
    };
    let steps =
        (per_variant + per_investigation) * (usize::from(want_default) + usize::from(want_rt));
    let mut step = 0;
    let started = snapshot();
    let default_sched = if want_default {
        Some(measure_variant(&ctx, false, &mut step, steps, &fdi)?)
    } else {
        None
    };
    let rt_v = if want_rt {
        Some(measure_variant(&ctx, true, &mut step, steps, &fdi)?)
    } else {
        None
    };
    let mut investigation = vec![];
    if o.investigate {
        for rt in [false, true] {
            if (rt && want_rt) || (!rt && want_default) {
                // Mirror the stack run of the same scheduling: with an fdi only if it had one.
                let v = if rt {
                    rt_v.as_ref()
                } else {
                    default_sched.as_ref()
                };
                let with_fdi = match v.and_then(|v| v.stack.as_ref()) {
                    Some(st) => st.fdi != "none",
                    None => fdi != "none",
                };
                investigation.push(investigate(&ctx, rt, &mut step, steps, &fdi, with_fdi)?);
            }
        }
    }
    let ended = snapshot();
    for v in rt_v.iter().chain(default_sched.iter()) {
        if let Some(r) = &v.timer_floor.fallback_reason {
            ctx.notes.push(format!(
                "{}: cyclictest failed, the timer floor is the built-in loop: {r}",
                v.sched
            ));
        }
        if let Some(s) = &v.stack {
            if let Some(r) = &s.fdi_fallback_reason {
                ctx.notes.push(format!(
                    "{}: the stack ran without fdi ([fdi] active = \"none\") because the run with \
                     fdi '{fdi}' failed: {r}",
                    v.sched
                ));
            }
        }
    }
    ctx.notes.push(format!(
        "load average over the bench: {:.2} / {:.2} / {:.2} at start, {:.2} / {:.2} / {:.2} at end",
        started.load[0],
        started.load[1],
        started.load[2],
        ended.load[0],
        ended.load[1],
        ended.load[2]
    ));

    let mut host = BTreeMap::new();
    host.insert("uname".into(), uname());
    host.insert(
        "cores_online".into(),
        ipc_types::rt::online_cores().to_string(),
    );
    let mut pinning = BTreeMap::new();
    pinning.insert("plant".into(), ctx.pinning.plant);
    pinning.insert("controller".into(), ctx.pinning.controller);
    pinning.insert("fdi".into(), ctx.pinning.fdi);
    pinning.insert("supervisor".into(), ctx.pinning.supervisor);
    let json = BenchJson {
        date_utc: utc_now(),
        command: std::env::args().collect::<Vec<_>>().join(" "),
        host,
        duration_s: o.duration,
        ticks_per_measurement: ctx.ticks,
        pinning,
        rt: rt_v,
        default_sched,
        investigation,
        notes: ctx.notes.clone(),
    };
    let path = o.out.join("bench.json");
    std::fs::write(&path, serde_json::to_string_pretty(&json)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    print!("{}", render(&json, &ctx));
    println!("bench.json: {}", path.display());
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Text output
// ---------------------------------------------------------------------------------------------

fn row(s: &mut String, what: &str, sched: &str, p: &Percentiles, n_out: u64) {
    let _ = writeln!(
        s,
        "| {what:<40} | {sched:<7} | {:>8.1} | {:>8.1} | {:>8.1} | {:>8.1} | {:>6} |",
        p.p50, p.p99, p.p999, p.max, n_out
    );
}

fn fmt_ratio(r: Option<f64>, bar: f64) -> String {
    match r {
        Some(r) => format!(
            "{r:.2} (bar ≤ {bar}: {})",
            if r <= bar { "met" } else { "MISSED" }
        ),
        None => "-".into(),
    }
}

/// The host witness's lines under a stack's outliers.
fn witness_block(w: &HostWitness) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "          host witness ({} ms sleeper at {} on each core, same time):",
        w.period_us as f64 / 1000.0,
        w.scheduling
    );
    let cores: Vec<String> = w
        .cores
        .iter()
        .map(|c| {
            format!(
                "core {}: {} late > 1 ms ({} stall{}), max {:.1} ms, p99 {:.0} µs{}",
                c.core,
                c.late_over_1ms,
                c.stalls_over_1ms,
                if c.stalls_over_1ms == 1 { "" } else { "s" },
                c.wake_late_us.max / 1000.0,
                c.wake_late_us.p99,
                c.cpu_pct
                    .map(|p| format!(", CPU {p:.2} %"))
                    .unwrap_or_default()
            )
        })
        .collect();
    let _ = writeln!(s, "            {}", cores.join("; "));
    for e in &w.errors {
        let _ = writeln!(s, "            witness FAILED: {e}");
    }
    let a = &w.attribution;
    let same = match w.plant_core {
        Some(c) => format!(
            "{} coincide with a witness stall on the plant's core {c} (host{}), ",
            a.seen_by_witness_same_core,
            if a.same_core_guest_busy > 0 {
                format!(
                    "; in {} of them the witness waited in the guest's run queue: the guest was \
                     busy, not the host",
                    a.same_core_guest_busy
                )
            } else {
                String::new()
            }
        ),
        None => "(the plant is not pinned) ".into(),
    };
    let _ = writeln!(
        s,
        "            stack outliers > 1 ms: {}, of which {same}{} with one on any core, {} \
         unexplained (the stack's own){}",
        a.stack_outliers,
        a.seen_by_witness_any_core,
        a.unexplained,
        if a.not_covered > 0 {
            format!(", {} outside the witness's time", a.not_covered)
        } else {
            String::new()
        }
    );
    let _ = writeln!(
        s,
        "            deadline misses: {}, {} seen by the witness ({} on the plant's core), {} \
         unexplained",
        a.misses_total,
        a.misses_seen_by_witness,
        a.misses_seen_by_witness_same_core,
        a.misses_unexplained
    );
    s
}

fn render(j: &BenchJson, ctx: &Ctx) -> String {
    let mut s = String::new();
    let variants: Vec<(&str, &Variant)> = j
        .default_sched
        .iter()
        .map(|v| ("default", v))
        .chain(j.rt.iter().map(|v| ("rt", v)))
        .collect();
    let _ = writeln!(
        s,
        "\nbench {} — {} s per measurement ({} ticks at 100 Hz), pinning plant {:?} controller {:?} \
         fdi {:?} supervisor {:?}",
        j.date_utc,
        j.duration_s,
        j.ticks_per_measurement,
        ctx.pinning.plant,
        ctx.pinning.controller,
        ctx.pinning.fdi,
        ctx.pinning.supervisor
    );
    let _ = writeln!(
        s,
        "timer floor: {}",
        variants
            .first()
            .map(|(_, v)| v.timer_floor.tool.as_str())
            .unwrap_or("-")
    );
    let _ = writeln!(s, "\nAll values in µs. >1ms = values above 1 ms.\n");
    let _ = writeln!(
        s,
        "| {:<40} | {:<7} | {:>8} | {:>8} | {:>8} | {:>8} | {:>6} |",
        "measurement", "sched", "p50", "p99", "p99.9", "max", ">1ms"
    );
    let _ = writeln!(
        s,
        "|{:-<42}|{:-<9}|{:->10}|{:->10}|{:->10}|{:->10}|{:->8}|",
        "", "", "", "", "", "", ""
    );
    let count = |o: &[Outlier], k: Kind| -> u64 {
        o.iter()
            .filter(|x| x.kind == k)
            .map(|x| x.count.unwrap_or(1))
            .sum()
    };
    for (tag, v) in &variants {
        let f = &v.timer_floor;
        row(
            &mut s,
            "timer floor: wake − deadline",
            tag,
            &f.jitter_us,
            f.outliers_total,
        );
    }
    for (tag, v) in &variants {
        let b = &v.bare_iceoryx2;
        row(
            &mut s,
            "bare iceoryx2: round trip",
            tag,
            &b.round_trip_us,
            count(&b.outliers, Kind::RoundTrip),
        );
        row(
            &mut s,
            "  forward (ping pub → pong pub)",
            tag,
            &b.forward_us,
            0,
        );
        row(
            &mut s,
            "  pinger tick jitter",
            tag,
            &b.tick_jitter_us,
            count(&b.outliers, Kind::TickJitter),
        );
    }
    for (tag, v) in &variants {
        let u = &v.uds;
        row(
            &mut s,
            "Unix socket: round trip",
            tag,
            &u.round_trip_us,
            count(&u.outliers, Kind::RoundTrip),
        );
    }
    for (tag, v) in &variants {
        if let Some(st) = &v.stack {
            row(
                &mut s,
                "stack: state→torque",
                tag,
                &st.state_to_torque_us,
                count(&st.outliers, Kind::RoundTrip),
            );
            row(
                &mut s,
                "  forward (state pub → torque pub)",
                tag,
                &st.forward_us,
                0,
            );
            row(
                &mut s,
                "stack: tick jitter",
                tag,
                &st.tick_jitter_us,
                count(&st.outliers, Kind::TickJitter),
            );
            if let Some(f) = &st.state_to_fdi_us {
                row(&mut s, "stack: state→fdi", tag, f, 0);
            }
        }
    }
    for inv in &j.investigation {
        let tag = if inv.sched.starts_with("SCHED_FIFO") {
            "rt"
        } else {
            "default"
        };
        for (mode, label) in [
            ("bare", "interleaved: pair-only notify"),
            ("stack_fanout", "interleaved: stack fan-out"),
            ("deferred_fanout", "interleaved: deferred fan-out"),
        ] {
            if let Some(f) = inv.interleaved.get(mode) {
                row(
                    &mut s,
                    label,
                    tag,
                    &f.round_trip_us,
                    count(&f.outliers, Kind::RoundTrip),
                );
                row(&mut s, "  forward", tag, &f.forward_us, 0);
            }
        }
        let sp = &inv.split_cores;
        row(
            &mut s,
            &format!("investigate: iceoryx2, pong on core {}", inv.split_core),
            tag,
            &sp.round_trip_us,
            count(&sp.outliers, Kind::RoundTrip),
        );
        if let Some(st) = &inv.stack_split {
            row(
                &mut s,
                &format!("investigate: stack, ctrl on core {}", inv.split_core),
                tag,
                &st.state_to_torque_us,
                count(&st.outliers, Kind::RoundTrip),
            );
            row(
                &mut s,
                "  stack tick jitter",
                tag,
                &st.tick_jitter_us,
                count(&st.outliers, Kind::TickJitter),
            );
        }
    }
    let _ = writeln!(s, "\nRatios (like with like):");
    for (tag, v) in &variants {
        let _ = writeln!(
            s,
            "  {tag:<7} stack state→torque p99 / bare iceoryx2 p99 = {}",
            fmt_ratio(v.ratios.stack_vs_bare_p99, 1.2)
        );
        let _ = writeln!(
            s,
            "  {tag:<7} stack tick jitter p99.9 / timer floor p99.9 = {}{}",
            fmt_ratio(v.ratios.jitter_vs_floor_p999, 1.5),
            if *tag == "rt" {
                ""
            } else {
                "  (the bar is defined with --rt)"
            }
        );
        let _ = writeln!(
            s,
            "  {tag:<7} bare iceoryx2 p99 / Unix socket p99 = {}",
            v.ratios
                .bare_vs_uds_p99
                .map(|r| format!("{r:.2}"))
                .unwrap_or("-".into())
        );
        if let Some(st) = &v.stack {
            let _ = writeln!(
                s,
                "  {tag:<7} stack max state→torque = {:.0} µs (bar < 1000: {}), deadline misses {}, lost samples {}",
                st.state_to_torque_us.max,
                if st.state_to_torque_us.max < 1000.0 { "met" } else { "MISSED" },
                st.deadline_misses,
                st.lost_samples
            );
        }
    }
    let _ = writeln!(
        s,
        "\nProcesses of the stack (CPU % of one core; RSS kB first → last, growth after 5 s):"
    );
    for (tag, v) in &variants {
        if let Some(st) = &v.stack {
            let _ = writeln!(s, "  {tag} (fdi: {}):", st.fdi);
            for (name, p) in &st.processes {
                let _ = writeln!(
                    s,
                    "    {name:<11} CPU {:>5.2} % {}  RSS {} → {} kB (growth {:+} kB {}){}",
                    p.cpu_pct,
                    if p.cpu_pct < 1.0 {
                        "(<1 %: met)   "
                    } else {
                        "(<1 %: MISSED)"
                    },
                    p.rss_kb_first,
                    p.rss_kb_last,
                    p.rss_growth_kb,
                    if p.rss_growth_kb <= RSS_FLAT_KB {
                        "flat"
                    } else {
                        "GROWING"
                    },
                    p.compute_us
                        .map(|c| format!(", compute p99 {:.1} µs", c.p99))
                        .unwrap_or_default()
                );
            }
            if st.rt_refusals.is_empty() {
                let _ = writeln!(s, "    pinning / SCHED_FIFO / mlockall: nothing refused");
            } else {
                for r in &st.rt_refusals {
                    let _ = writeln!(s, "    refused: {r}");
                }
            }
        }
    }
    let _ = writeln!(s, "\nPinning, SCHED_FIFO and mlockall as asked:");
    for (tag, v) in &variants {
        if v.refused.is_empty() {
            let _ = writeln!(s, "  {tag:<7} all granted");
        } else {
            let _ = writeln!(
                s,
                "  {tag:<7} REFUSED ({} warnings): these figures are not {}",
                v.refused.len(),
                v.sched
            );
            for r in &v.refused {
                let _ = writeln!(s, "            {r}");
            }
        }
    }
    let _ = writeln!(s, "\nOutliers above 1 ms (with the host's steal time and the cores' busy % during each measurement):");
    for (tag, v) in &variants {
        let mut list = |what: &str, o: &[Outlier], total: u64, env: &Env| {
            let _ = write!(
                s,
                "  {tag:<7} {what:<14} {total:>4} | steal {:?} ms, busy {:?} %, load {:.2}→{:.2}",
                env.steal_ms, env.busy_pct, env.load_before[0], env.load_after[0]
            );
            let items: Vec<String> = o
                .iter()
                .take(12)
                .map(|x| {
                    if let Some(n) = x.count {
                        format!("{:.0} µs ×{n}", x.us)
                    } else {
                        let legs = match (x.forward_us, x.back_us) {
                            (Some(f), Some(b)) => format!(" [fwd {f:.0} / back {b:.0}]"),
                            _ => String::new(),
                        };
                        let k = match x.kind {
                            Kind::RoundTrip => "rtt",
                            Kind::TickJitter => "wake",
                            Kind::Miss => "MISS",
                        };
                        format!("{k} {:.0} µs at {:.1} s{legs}", x.us, x.at_s.unwrap_or(0.0))
                    }
                })
                .collect();
            if !items.is_empty() {
                let _ = write!(s, "\n            {}", items.join("; "));
                if o.len() > 12 {
                    let _ = write!(s, "; … (bench.json has up to {OUTLIER_CAP})");
                }
            }
            let _ = writeln!(s);
        };
        list(
            "timer floor",
            &v.timer_floor.outliers,
            v.timer_floor.outliers_total,
            &v.timer_floor.env,
        );
        list(
            "bare iceoryx2",
            &v.bare_iceoryx2.outliers,
            v.bare_iceoryx2.outliers_total,
            &v.bare_iceoryx2.env,
        );
        list(
            "Unix socket",
            &v.uds.outliers,
            v.uds.outliers_total,
            &v.uds.env,
        );
        if let Some(st) = &v.stack {
            list("stack", &st.outliers, st.outliers_total, &st.env);
            if let Some(w) = &st.host_witness {
                s.push_str(&witness_block(w));
            }
        }
    }
    if !j.notes.is_empty() {
        let _ = writeln!(s, "\nNotes:");
        for n in &j.notes {
            let _ = writeln!(s, "  - {n}");
        }
    }
    s
}

fn uname() -> String {
    // SAFETY: uname fills the zeroed struct we own.
    let mut u: libc::utsname = unsafe { std::mem::zeroed() };
    if unsafe { libc::uname(&mut u) } != 0 {
        return "unknown".into();
    }
    let f = |b: &[libc::c_char]| {
        // SAFETY: uname NUL-terminates every field.
        unsafe { std::ffi::CStr::from_ptr(b.as_ptr()) }
            .to_string_lossy()
            .to_string()
    };
    format!(
        "{} {} {} {}",
        f(&u.sysname),
        f(&u.release),
        f(&u.version),
        f(&u.machine)
    )
}

/// The current UTC time as `YYYY-MM-DDTHH:MM:SSZ` (civil-from-days, no date crate).
fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cyclictest_histogram_is_read_with_overflows() {
        let text = "# Histogram\n000040 000010\n000041 000005\n001500 000001\n# Total: 000000016\n\
                    # Min Latencies: 00040\n# Avg Latencies: 00045\n# Max Latencies: 25000\n\
                    # Histogram Overflows: 00002\n# Histogram Overflow at cycle number:\n\
                    # Thread 0: 00003 00009\n";
        let r = parse_cyclictest(text).unwrap();
        assert_eq!(r.count, 18);
        assert_eq!(r.avg_us, 45.0);
        assert_eq!(r.outliers, vec![(1500, 1), (25000, 2)]);
        let p = r.hist.percentiles();
        assert!((p.p50 - 40.0).abs() < 0.1, "{p:?}");
        assert!((p.max - 25000.0).abs() < 30.0, "{p:?}");
    }

    fn span(from: u64, to: u64) -> Span {
        Span { from, to }
    }

    fn stall(core: usize, from: u64, to: u64, runq_ns: Option<u64>) -> Stall {
        Stall {
            core,
            span: span(from, to),
            runq_ns,
        }
    }

    fn event(kind: Kind, from: u64, to: u64) -> StackEvent {
        StackEvent {
            kind,
            tick: from / 10,
            at_s: 0.0,
            us: (to - from) as f64 / 1000.0,
            span: span(from, to),
            count: 1,
        }
    }

    #[test]
    fn spans_overlap_when_closed_intervals_share_an_instant() {
        let a = span(100, 200);
        assert!(a.overlaps(&span(150, 160)), "inside");
        assert!(a.overlaps(&span(50, 250)), "around");
        assert!(a.overlaps(&span(50, 100)), "touching at the start");
        assert!(a.overlaps(&span(200, 300)), "touching at the end");
        assert!(a.overlaps(&span(150, 150)), "an instant inside");
        assert!(!a.overlaps(&span(50, 99)), "1 ns before");
        assert!(!a.overlaps(&span(201, 300)), "1 ns after");
        for (x, y) in [(span(0, 5), span(5, 9)), (span(0, 4), span(5, 9))] {
            assert_eq!(x.overlaps(&y), y.overlaps(&x), "symmetric");
        }
        assert!(span(110, 190).within(&a) && a.within(&a) && !span(99, 150).within(&a));
    }

    #[test]
    fn overlapping_picks_the_longest_stall_per_core() {
        let stalls = [
            stall(0, 1_000, 9_000, None),
            stall(1, 2_000, 3_000, Some(0)),
            stall(1, 2_500, 6_000, Some(0)),
            stall(1, 20_000, 30_000, None),
        ];
        let (same, any) = overlapping(&stalls, span(2_900, 4_000), Some(1));
        assert_eq!(same, Some(stalls[2]));
        assert_eq!(any, Some(stalls[0]));
        // Only another core saw it.
        let (same, any) = overlapping(&stalls, span(8_000, 8_500), Some(1));
        assert_eq!(same, None);
        assert_eq!(any, Some(stalls[0]));
        // Between stalls, and an unpinned plant.
        assert_eq!(
            overlapping(&stalls, span(9_001, 19_999), Some(1)),
            (None, None)
        );
        assert_eq!(
            overlapping(&stalls, span(25_000, 25_001), None),
            (None, Some(stalls[3]))
        );
        assert_eq!(overlapping(&[], span(0, u64::MAX), Some(0)), (None, None));
    }

    #[test]
    fn attribution_counts_seen_unexplained_and_uncovered() {
        let stalls = [
            stall(1, 10_000, 12_000, Some(100)), // host: the run queue was empty
            stall(0, 20_000, 23_000, None),      // another core
            stall(1, 40_000, 42_000, Some(1_500)), // the guest had the core busy
        ];
        let events = [
            event(Kind::TickJitter, 11_000, 13_000), // plant's core
            event(Kind::RoundTrip, 22_000, 24_000),  // any core only
            event(Kind::RoundTrip, 30_000, 31_000),  // unexplained
            event(Kind::TickJitter, 41_999, 45_000), // plant's core, guest busy
            event(Kind::TickJitter, 90_000, 95_000), // after the witnesses stopped
            StackEvent {
                count: 2,
                ..event(Kind::Miss, 9_000, 10_000) // touches the first stall
            },
            event(Kind::Miss, 50_000, 55_000), // unexplained miss
        ];
        let a = attribute(&events, &stalls, Some(span(0, 60_000)), Some(1));
        assert_eq!(a.stack_outliers, 5);
        assert_eq!(a.seen_by_witness_same_core, 2);
        assert_eq!(a.same_core_guest_busy, 1);
        assert_eq!(a.seen_by_witness_any_core, 3);
        assert_eq!(a.unexplained, 1);
        assert_eq!(a.not_covered, 1);
        assert_eq!(a.misses_total, 3);
        assert_eq!(a.misses_seen_by_witness, 2);
        assert_eq!(a.misses_seen_by_witness_same_core, 2);
        assert_eq!(a.misses_unexplained, 1);
        assert_eq!(a.events.len(), events.len());
        assert_eq!(a.events[0].witness_core, Some(1));
        assert_eq!(a.events[0].witness_late_us, Some(2.0));
        assert_eq!(a.events[1].witness_core, Some(0));
        assert_eq!(a.events[2].witness_core, None);
        assert!(!a.events[4].covered);
        // No witness coverage at all: nothing is unexplained.
        let none = attribute(&events, &[], None, Some(1));
        assert_eq!((none.unexplained, none.not_covered), (0, 5));
        assert_eq!(none.misses_unexplained, 0);
    }

    #[test]
    fn a_stall_and_its_catch_up_count_once() {
        // A 3 ms stall of a 1 ms sleeper: three late wake-ups at the same instant.
        let stalls = [
            stall(1, 0, 3_000_000, None),
            stall(1, 1_000_000, 3_000_100, None),
            stall(1, 2_000_000, 3_000_200, None),
            stall(1, 10_000_000, 10_600_000, None), // 0.6 ms: late, not a stall > 1 ms
            stall(1, 20_000_000, 21_500_000, None),
        ];
        assert_eq!(stall_count(&stalls, OUTLIER_NS), 2);
        assert_eq!(stall_count(&stalls, 500_000), 3);
        assert_eq!(stall_count(&[], OUTLIER_NS), 0);
    }

    #[test]
    fn recording_gives_intervals_of_outliers_and_misses() {
        let dir = std::env::temp_dir().join(format!("bench-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("recording.csv");
        // tick, deadline, wake, state stamp, torque stamp, rtt_prev, misses, torque_present
        let rows = [
            (0, 1_000_000, 1_010_000, 1_020_000, 1_030_000, 0, 0, 1),
            (
                1, 11_000_000, 13_000_000, 13_010_000, 13_020_000, 10_000, 0, 1,
            ), // late wake
            (2, 21_000_000, 21_010_000, 21_020_000, 0, 2_000_000, 0, 0), // tick 1's rtt 2 ms
            (3, 31_000_000, 31_010_000, 31_020_000, 31_030_000, 0, 1, 1), // tick 2 missed
        ];
        let mut text = "tick,deadline_ns,wake_ns,state_stamp_ns,torque_stamp_ns,rtt_prev_ns,\
                        deadline_misses,torque_present\n"
            .to_string();
        for r in rows {
            text += &format!(
                "{},{},{},{},{},{},{},{}\n",
                r.0, r.1, r.2, r.3, r.4, r.5, r.6, r.7
            );
        }
        std::fs::write(&p, text).unwrap();
        let rec = stack_recording(&p, BUDGET_NS).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(rec.start_ns, 1_000_000);
        assert_eq!(rec.outliers_total, 2);
        let got: Vec<(Kind, u64, Span)> = rec
            .events
            .iter()
            .map(|e| (e.kind, e.tick, e.span))
            .collect();
        assert_eq!(
            got,
            vec![
                (Kind::TickJitter, 1, span(11_000_000, 13_000_000)),
                (Kind::RoundTrip, 1, span(13_010_000, 15_010_000)),
                (Kind::Miss, 2, span(21_020_000, 26_020_000)),
            ]
        );
    }

    #[test]
    fn utc_dates_are_civil() {
        let s = utc_now();
        assert_eq!(s.len(), 20);
        assert!(s.starts_with("20"));
    }
}
