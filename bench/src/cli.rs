//! The command line: the bench's options and the hidden subcommands of its measuring children.

use crate::{OUTLIER_CAP, OUTLIER_NS, WARMUP_TICKS};
use clap::{Args, Parser, Subcommand};
use ipc_types::TICK_NS;
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "bench",
    about = "Performance evidence: bare iceoryx2 and Unix-socket ping-pong, the 10 ms timer floor \
             and the full stack, under the default scheduler and with SCHED_FIFO + mlockall",
    args_conflicts_with_subcommands = true
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) role: Option<Role>,
    #[command(flatten)]
    pub(crate) opts: BenchOpts,
}

#[derive(Debug, Clone, Args)]
pub(crate) struct BenchOpts {
    /// Seconds per measurement (each of the 4 measurements runs twice: default and rt).
    #[arg(long, default_value_t = 30.0)]
    pub(crate) duration: f64,
    /// Output directory: bench.json, the stack's runs, raw child results and logs.
    #[arg(long, default_value = "out/bench")]
    pub(crate) out: PathBuf,
    /// Stack config (passed to `supervisor run`); its [pinning] is mirrored by the ping-pongs.
    #[arg(long)]
    pub(crate) config: Option<PathBuf>,
    /// Scheduling variants to measure: default, rt or both.
    #[arg(long, default_value = "default,rt", value_delimiter = ',')]
    pub(crate) sched: Vec<String>,
    /// How the iceoryx2 pair and the stack wake each other (the stack's `--wake`).
    #[arg(long, value_enum, default_value_t = node::wake::WakeBackend::default())]
    pub(crate) wake: node::wake::WakeBackend,
    /// Also run the stack with `--wake socket` (iceoryx2's default wake-up) in the same run, as
    /// `stack_socket` (the bare pair on sockets is always measured beside a futex bench).
    #[arg(long)]
    pub(crate) compare_wake: bool,
    /// SCHED_FIFO priority of the rt variant (the stack's rt_priority default).
    #[arg(long, default_value_t = 80)]
    pub(crate) rt_priority: i32,
    /// Skip the full-stack runs (only the bare measurements).
    #[arg(long)]
    pub(crate) skip_stack: bool,
    /// Use the built-in timer-floor loop even where cyclictest is installed.
    #[arg(long)]
    pub(crate) no_cyclictest: bool,
    /// Also measure where the stack's extra time goes: the iceoryx2 ping-pong with the stack's
    /// notification fan-out, with that fan-out moved after the round trip, with the pair on two
    /// cores, and the stack with the controller on another core than the plant.
    #[arg(long)]
    pub(crate) investigate: bool,
    /// Do not run the host witness (a 1 ms sleeper per core, SCHED_FIFO rt_priority − 1 with
    /// --rt) next to every full-stack run.
    #[arg(long)]
    pub(crate) no_witness: bool,
    /// Measure how the cost grows instead of the bars (docs/PERFORMANCE.md, "How the cost
    /// grows"): viewers, payload sizes and stacks at once; writes the `scale` key of
    /// DIR/bench.json (keeping its other keys) and DIR/scale_*.png. Runs with SCHED_FIFO +
    /// mlockall when --sched lists rt (the default), else under the default scheduler.
    #[arg(long)]
    pub(crate) scale: bool,
    /// Sections of --scale to run.
    #[arg(
        long,
        default_value = "subscribers,payload,stacks",
        value_delimiter = ','
    )]
    pub(crate) scale_sections: Vec<String>,
    /// Seconds per point and round of the subscribers and payload sections.
    #[arg(long, default_value_t = 2.0)]
    pub(crate) scale_duration: f64,
    /// Rounds per point (the median is kept; the points take turns within each round).
    #[arg(long, default_value_t = 3)]
    pub(crate) scale_repeats: usize,
    /// Extra passive viewers on the state service, per point.
    #[arg(long, default_value = "0,1,4,16", value_delimiter = ',')]
    pub(crate) scale_viewers: Vec<usize>,
    /// Payload sizes (bytes, K = KiB, M = MiB).
    #[arg(long, default_value = "64,4K,64K,1M,4M", value_delimiter = ',', value_parser = parse_size_arg)]
    pub(crate) scale_payloads: Vec<usize>,
    /// Numbers of complete stacks run at once.
    #[arg(long, default_value = "1,2,4,8", value_delimiter = ',')]
    pub(crate) scale_stacks: Vec<usize>,
    /// Seconds each stacks point runs.
    #[arg(long, default_value_t = 10.0)]
    pub(crate) scale_stack_duration: f64,
}

fn parse_size_arg(s: &str) -> Result<usize, String> {
    crate::scale::stats::parse_size(s)
}

#[derive(Debug, Subcommand)]
pub(crate) enum Role {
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
    /// A passive viewer of the state service that records each state's delivery delay.
    #[command(hide = true)]
    Viewer(ChildArgs),
    /// The same over a Unix socket (descriptor 3).
    #[command(hide = true)]
    UdsViewer(ChildArgs),
    /// iceoryx2 payload sender (loan a slice, write in place, send).
    #[command(hide = true)]
    PayloadSend(ChildArgs),
    /// iceoryx2 payload receiver (reads every byte).
    #[command(hide = true)]
    PayloadRecv(ChildArgs),
    /// Unix stream socket payload sender (descriptor 3).
    #[command(hide = true)]
    UdsPayloadSend(ChildArgs),
    /// Unix stream socket payload receiver (descriptor 3).
    #[command(hide = true)]
    UdsPayloadRecv(ChildArgs),
    /// A plain memcpy loop per `--sizes`.
    #[command(hide = true)]
    Memcpy(ChildArgs),
}

#[derive(Debug, Clone, Args)]
pub(crate) struct ChildArgs {
    #[arg(long, default_value = "bench")]
    pub(crate) namespace: String,
    /// The iceoryx2 pair's wake-ups (the stack's `--wake`).
    #[arg(long, value_enum, default_value_t = node::wake::WakeBackend::default())]
    pub(crate) wake: node::wake::WakeBackend,
    #[arg(long)]
    pub(crate) core: Option<usize>,
    #[arg(long)]
    pub(crate) rt: bool,
    #[arg(long, default_value_t = 80)]
    pub(crate) rt_priority: i32,
    /// Recorded ticks (after the warm-up).
    #[arg(long, default_value_t = 1000)]
    pub(crate) ticks: u64,
    #[arg(long, default_value_t = WARMUP_TICKS)]
    pub(crate) warmup: u64,
    /// Where the measuring child writes its result (JSON).
    #[arg(long)]
    pub(crate) result: Option<PathBuf>,
    /// Extra notifications of the iceoryx2 ping-pong: none (bare); stack (the plant notifies
    /// controller, fdi and supervisor before it waits, the controller notifies plant and
    /// supervisor, as the stack does today); deferred (only the pair notify each other inside
    /// the round trip; the pinger notifies fdi and supervisor after the answer).
    /// viewers: only the pair inside the round trip; after the answer the pinger wakes the
    /// supervisor's inbox, where the `--sinks` viewers listen.
    #[arg(long, default_value = "none", value_parser = ["none", "stack", "deferred", "interleaved", "viewers"])]
    pub(crate) fanout: String,
    /// State subscribers besides the ponger (the sinks) the pinger waits for.
    #[arg(long, default_value_t = 0)]
    pub(crate) sinks: usize,
    /// Inbox of a sink: fdi or supervisor.
    #[arg(long, default_value = "supervisor", value_parser = ["fdi", "supervisor"])]
    pub(crate) inbox: String,
    /// Tick period of the timer floor (µs): 10 ms like the plant; the host witness uses 1 ms.
    #[arg(long, default_value_t = TICK_NS / 1000)]
    pub(crate) period_us: u64,
    /// Wake-ups (and round trips) above this are kept as outliers (µs).
    #[arg(long, default_value_t = OUTLIER_NS / 1000)]
    pub(crate) outlier_us: u64,
    /// Outliers kept (the buffer is allocated before the first tick; counted beyond).
    #[arg(long, default_value_t = OUTLIER_CAP)]
    pub(crate) outlier_cap: usize,
    /// Timer floor: read the thread's run-queue wait (/proc/thread-self/schedstat) after every
    /// wake-up, so that each outlier says whether the guest had the core busy (long wait) or the
    /// vCPU itself was not running (no wait).
    #[arg(long)]
    pub(crate) runq: bool,
    /// Unix-socket pinger: viewer sockets on descriptors 4, 5, … that get each state after the
    /// answer.
    #[arg(long, default_value_t = 0)]
    pub(crate) viewers: usize,
    /// A viewer's number (its node name).
    #[arg(long, default_value_t = 0)]
    pub(crate) index: usize,
    /// Payload size in bytes (payload sender and receiver).
    #[arg(long, default_value_t = 64)]
    pub(crate) bytes: usize,
    /// Copy sizes of the memcpy loop (bytes).
    #[arg(long, value_delimiter = ',')]
    pub(crate) sizes: Vec<usize>,
}
