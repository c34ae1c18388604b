//! `supervisor run`: spawns the set, assembles every tick from the samples, applies the FTC
//! rule, records, measures, and shuts the set down cleanly.
//!
//! The session's parts: [`launch`] (the children's command lines), [`finalize`] (tick assembly
//! and finalization), [`swap`] (fdi swaps and control requests), [`watch`] (hangs, deaths,
//! restarts) and [`measure`] (meters, the report and the summary).

pub(crate) mod finalize;
pub(crate) mod launch;
mod measure;
mod swap;
mod watch;

pub use measure::summary;

use crate::config::{Config, ProcessFault, SwapSpec};
use anyhow::{bail, Context};
use finalize::Ticks;
use ftc::FtcSupervisor;
use ipc_types::services::{Inbox, Topic};
use ipc_types::{
    ControlRequest, ControlResponse, FaultCommand, FdiSample, GainsSample, GuardEventSample,
    Header, StateSample, TorqueSample, DT,
};
use launch::{Children, Launcher};
use measure::{Meters, ProcMeters, StatusLine};
use node::bus::{self, Bus};
use node::cli::Clock;
use node::signals;
use node::spawn::{self, ChildProc};
use node::startup::{self, Waited};
use report::mcap::McapRecorder;
use report::metrics::Report;
use report::record::Recorder;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use swap::Swap;
use watch::Watch;

#[derive(Debug, Clone)]
pub struct RunOptions {
    pub config: Config,
    pub out: PathBuf,
    pub namespace: String,
    /// Show the live status line (only drawn when stderr is a terminal).
    pub status_line: bool,
    /// Render the PNG plots into `out` at the end.
    pub plots: bool,
    /// Also write `recording.mcap`.
    pub mcap: bool,
    /// Spawn the live view (crate `live`) serving the Foxglove WebSocket protocol here.
    pub live: Option<String>,
    /// Spawn `bridge serve` with these extra arguments (docs/INTERFACES.md, "Over Zenoh").
    pub bridge: Option<Vec<String>>,
}

pub fn run(opts: &RunOptions) -> anyhow::Result<Report> {
    run_with(opts, &[])
}

/// Runs the set with process faults injected on schedule.
pub fn run_with(opts: &RunOptions, process_faults: &[ProcessFault]) -> anyhow::Result<Report> {
    let cfg = &opts.config;
    let clock = cfg.run.clock;
    let scenario = cfg.scenario();
    let gains = cfg.gains();
    ipc_types::services::validate_namespace(&opts.namespace).map_err(anyhow::Error::msg)?;
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create --out {}", opts.out.display()))?;
    let logs = opts.out.join("logs");
    let _ = std::fs::remove_dir_all(&logs); // logs of an earlier run in the same --out
    std::fs::create_dir_all(&logs)?;
    // Check every binary before starting anything, so a missing one is one clear error.
    spawn::stack_binary("plant")?;
    spawn::stack_binary("controller")?;
    if cfg.fdi.variants.values().any(|v| v.command.is_none()) {
        spawn::stack_binary("fdi")?;
    }
    if opts.bridge.is_some() {
        spawn::stack_binary("bridge")?;
    }
    signals::install_termination_handler();
    let rt = node::rt::apply(cfg.pinning.supervisor, false, 0);
    for w in rt.warnings {
        eprintln!("supervisor: warning: {w}");
    }

    if let Some(t) = residual_thresholds(cfg) {
        std::fs::write(
            opts.out.join("thresholds.json"),
            serde_json::to_string_pretty(&t)?,
        )?;
    }
    let bus = Bus::with_wake(&opts.namespace, "supervisor", opts.config.run.wake)?;
    // A killed earlier run may have left nodes behind in this namespace: clear them now, never
    // inside a tick.
    bus.try_cleanup_dead_nodes();
    let ports = Ports::open(&bus, clock)?;
    let ftc = FtcSupervisor::new(cfg.ftc_config(), scenario.faults.clone());
    // The start-up gains, kept as history for a controller that connects (or reconnects) later.
    let initial = GainsSample {
        header: Header::new(0, 0),
        seq: 0,
        effective_tick: 0,
        kp: gains.kp,
        ki: gains.ki,
        kv: gains.kv,
        comp: [1.0; 2],
        fdi_stamp_ns: 0,
    };
    // Published without a wake-up: no plant runs yet.
    ports.gains.publish(initial).map_err(anyhow::Error::msg)?;

    let launcher = Launcher::new(cfg.clone(), opts.namespace.clone(), clock, logs.clone());
    let mut s = Session::new(opts, clock, &scenario, ftc, launcher, process_faults)?;
    let result = s.start(&bus).and_then(|()| s.run(&bus, &ports));
    s.status.finish();
    s.children.shutdown();
    if let Some(l) = s.live.as_mut() {
        l.terminate(Duration::from_secs(2));
    }
    for r in s.retiring.iter_mut() {
        r.terminate(Duration::from_secs(2));
    }
    drop(ports);
    drop(bus);
    let mut report = s.finish();
    if let Err(e) = &result {
        report.ended_by = format!("error: {e:#}");
    }
    report.namespace = opts.namespace.clone();
    let json = serde_json::to_string_pretty(&report)?;
    std::fs::write(opts.out.join("report.json"), &json)
        .with_context(|| format!("cannot write {}/report.json", opts.out.display()))?;
    if let Some(m) = s.mcap.take() {
        m.finish(&json).context("finishing recording.mcap")?;
    }
    result?;
    Ok(report)
}

/// The supervisor's ports on the bus.
struct Ports {
    state: bus::Sub<StateSample>,
    torque: bus::Sub<TorqueSample>,
    fdi: bus::Sub<FdiSample>,
    /// Gains wake the plant only in lockstep, where they are its per-tick acknowledgement.
    gains: bus::Outlet<GainsSample>,
    faults: bus::Pub<FaultCommand>,
    /// The safety monitor's decisions, for viewers: published without a wake-up, from a slot
    /// loaned in the slack.
    guard: bus::Outlet<GuardEventSample>,
    ctl_req: bus::Sub<ControlRequest>,
    ctl_resp: bus::Outlet<ControlResponse>,
    inbox: bus::Inboxes,
    announcer: bus::PortsAnnouncer,
}

impl Ports {
    fn open(bus: &Bus, clock: Clock) -> anyhow::Result<Self> {
        let ack: &[Inbox] = if clock == Clock::Lockstep {
            &[Inbox::Plant]
        } else {
            &[]
        };
        Ok(Self {
            state: bus.subscriber::<StateSample>(Topic::State)?,
            torque: bus.subscriber::<TorqueSample>(Topic::Torque)?,
            fdi: bus.subscriber::<FdiSample>(Topic::Fdi)?,
            gains: bus.outlet::<GainsSample>(Topic::Gains, ack)?,
            faults: bus.publisher::<FaultCommand>(Topic::Faults)?,
            guard: bus.outlet::<GuardEventSample>(Topic::Guard, &[])?,
            ctl_req: bus.subscriber::<ControlRequest>(Topic::ControlRequest)?,
            ctl_resp: bus.outlet::<ControlResponse>(Topic::ControlResponse, &[Inbox::Control])?,
            inbox: bus.listener(Inbox::Supervisor)?,
            announcer: bus.announcer()?,
        })
    }
}

/// One run of the process set, from start-up to the report.
struct Session<'o> {
    opts: &'o RunOptions,
    clock: Clock,
    /// Ticks to run.
    total: u64,
    ftc: FtcSupervisor,
    launcher: Launcher,
    children: Children,
    /// Processes leaving the set (a swapped-out fdi, a failed candidate), reaped in the loop.
    retiring: Vec<ChildProc>,
    rec: Recorder,
    /// `recording.mcap`, written beside the CSV (None with --no-mcap).
    mcap: Option<McapRecorder>,
    /// Restarts already told on the events channel.
    restarts_recorded: usize,
    /// The safety monitor's decisions so far (the last one's `seq` on `NS/guard`), and those
    /// whose publication failed (told once the run ends).
    guard_decided: u64,
    guard_unpublished: u64,
    /// The live view, when `--live` asked for it.
    live: Option<ChildProc>,
    ticks: Ticks,
    m: Meters,
    proc_meters: ProcMeters,
    report: Report,
    /// The selected fdi's alarm at the previous tick (a rising edge is a detection).
    last_alarm: bool,
    swap: Option<Swap>,
    scheduled_swaps: Vec<SwapSpec>,
    /// Refusals of requested swaps to answer at the next loop.
    pending_responses: Vec<(u64, String)>,
    watch: Watch,
    started: Instant,
    status: StatusLine,
}

impl<'o> Session<'o> {
    fn new(
        opts: &'o RunOptions,
        clock: Clock,
        scenario: &ftc::scenario::Scenario,
        ftc: FtcSupervisor,
        launcher: Launcher,
        process_faults: &[ProcessFault],
    ) -> anyhow::Result<Self> {
        let cfg = &opts.config;
        let total = (scenario.duration / DT).round() as u64;
        let mut swaps = cfg.scenario.swaps.clone();
        swaps.sort_by(|a, b| a.time.total_cmp(&b.time));
        let mut pf = process_faults.to_vec();
        pf.extend_from_slice(&cfg.scenario.process_faults);
        pf.sort_by(|a, b| a.time.total_cmp(&b.time));
        Ok(Self {
            opts,
            clock,
            total,
            m: Meters::new(scenario.first_fault_time()),
            report: Report {
                clock: clock.as_str().into(),
                duration_s: scenario.duration,
                seed: cfg.run.seed,
                ftc: cfg.run.ftc.name().into(),
                rt: cfg.run.rt,
                ended_by: "duration".into(),
                ..Default::default()
            },
            ftc,
            launcher,
            children: Children::default(),
            retiring: vec![],
            rec: Recorder::create(&opts.out.join("recording.csv"))?,
            mcap: if opts.mcap {
                Some(create_mcap(opts)?)
            } else {
                None
            },
            restarts_recorded: 0,
            guard_decided: 0,
            guard_unpublished: 0,
            live: None,
            ticks: Ticks::new(),
            proc_meters: ProcMeters::new(),
            last_alarm: false,
            swap: None,
            scheduled_swaps: swaps,
            pending_responses: vec![],
            watch: Watch::new(pf),
            started: Instant::now(),
            status: StatusLine::new(opts.status_line, total),
        })
    }

    fn fdi_enabled(&self) -> bool {
        self.opts.config.fdi_enabled()
    }

    /// Starts the consumers of the state first, then the plant once they are connected, so
    /// that the first tick has them.
    fn start(&mut self, bus: &Bus) -> anyhow::Result<()> {
        let cfg = &self.opts.config;
        // The bridge subscribes before the first tick, but nothing waits for it.
        if let Some(extra) = &self.opts.bridge {
            self.children.bridge = Some(self.launcher.spawn_bridge(extra)?);
        }
        self.children.controller = Some(self.launcher.spawn_controller()?);
        if cfg.fdi_enabled() {
            self.children.fdi = Some(self.launcher.spawn_fdi(&cfg.fdi.active)?);
        }
        let expected =
            2 + usize::from(cfg.fdi_enabled()) + usize::from(self.children.bridge.is_some());
        wait_connected(bus, expected, &mut self.children)?;
        // After the check above: the live view subscribes to the state too, and must not stand
        // in for a consumer the plant waits for. It may miss the first ticks.
        if let Some(addr) = &self.opts.live {
            self.live = Some(self.launcher.spawn_live(addr)?);
        }
        self.children.plant = Some(self.launcher.spawn_plant(expected, None)?);
        self.watch.expected_subscribers = expected;
        Ok(())
    }

    /// The session loop: wake on a sample (or every 20 ms), take in what arrived, finalize the
    /// ticks that are ready, watch the children.
    fn run(&mut self, bus: &Bus, p: &Ports) -> anyhow::Result<()> {
        let overdue_ns: u64 = match self.clock {
            Clock::Realtime => 50_000_000,
            Clock::Lockstep => 5_000_000_000,
        };
        self.watch.last_seen = crate::role::PerRole::splat(Instant::now());
        while self.ticks.next < self.total {
            if signals::termination_requested() {
                self.report.ended_by =
                    format!("signal {}", signals::termination_signal().unwrap_or(0));
                break;
            }
            let _ = bus::wait(&p.inbox, Duration::from_millis(20));
            self.receive(p);
            self.control_requests(p);
            self.finalize(p, overdue_ns)?;
            if self.ftc.guard().is_some() {
                // In the slack, not in a tick: a viewer that subscribed since is connected now
                // (which maps shared memory), and the next decision's slot is loaned.
                p.guard.update_connections();
                p.guard.loan_ahead();
            }
            self.rec.flush()?;
            self.watch_children(bus, p)?;
            self.sample_processes();
        }
        Ok(())
    }
}

/// `recording.mcap` with the run's facts and the effective config.
fn create_mcap(opts: &RunOptions) -> anyhow::Result<McapRecorder> {
    let cfg = &opts.config;
    let facts: std::collections::BTreeMap<String, String> = [
        ("clock", cfg.run.clock.as_str().to_string()),
        ("seed", cfg.run.seed.to_string()),
        ("ftc", cfg.run.ftc.name().to_string()),
        ("rt", cfg.run.rt.to_string()),
        ("namespace", opts.namespace.clone()),
        ("fdi", cfg.fdi.active.clone()),
        ("layout_version", ipc_types::LAYOUT_VERSION.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let toml = toml::to_string(cfg).unwrap_or_else(|e| format!("# not representable: {e}\n"));
    let info = report::mcap::RunInfo {
        facts,
        config_toml: &toml,
        monotonic_now_ns: node::time::monotonic_ns(),
    };
    let path = opts.out.join("recording.mcap");
    Ok(McapRecorder::create(
        &path,
        &info,
        residual_thresholds(cfg),
    )?)
}

/// Start-up only: waits until the controller and fdi have subscribed to the state service, so
/// that the first tick has its consumers, and watches the children meanwhile.
fn wait_connected(bus: &Bus, expected: usize, children: &mut Children) -> anyhow::Result<()> {
    let waited = startup::poll_until(Duration::from_secs(20), || {
        if bus.subscriber_count::<StateSample>(Topic::State)? >= expected {
            return Ok(true);
        }
        for c in children.all_mut() {
            if let Some(s) = c.poll_exit() {
                bail!(
                    "{} exited during start-up ({}); its log {} ends with:\n{}",
                    c.name,
                    spawn::describe(&s),
                    c.log.display(),
                    c.log_tail(8)
                );
            }
        }
        Ok(false)
    })?;
    match waited {
        Waited::Ready => Ok(()),
        Waited::Interrupted => bail!("interrupted during start-up"),
        Waited::TimedOut => bail!("the process set did not connect within 20 s"),
    }
}

/// The residual bands of the active fdi variant, for the residual plot (None for an external fdi
/// or a model that cannot be read: the fdi process itself reports that).
pub fn residual_thresholds(cfg: &Config) -> Option<fdi::detect::Thresholds> {
    let v = cfg.fdi.variants.get(&cfg.fdi.active)?;
    let method = v.method?;
    let model = fdi::methods::load_model(v.model.as_deref()).ok()?;
    Some(match method {
        fdi::methods::Method::Observer => model.observer.residuals,
        _ => model.manfis.thresholds,
    })
}
