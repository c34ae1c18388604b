//! `supervisor run`: spawns the set, assembles every tick from the samples, applies the FTC
//! rule, records, measures, and shuts the set down cleanly.

use crate::config::Config;
use crate::metrics::{Detection, FaultRecord, Hist, ProcessStats, Report, Tracking};
use crate::procstat::{self, ProcSample};
use crate::record::Recorder;
use crate::spawn::{self, ChildProc};
use anyhow::{bail, Context};
use controller::closed_loop::{RmsWindow, TickRecord};
use controller::ftc::{FtcConfig, FtcSupervisor};
use ipc_types::bus::{self, Bus};
use ipc_types::cli::Clock;
use ipc_types::services::{event, Inbox, Topic};
use ipc_types::time::monotonic_ns;
use ipc_types::{
    signals, validate, FaultCommand, FdiSample, GainsSample, Header, StateSample, TorqueSample,
    DT, NO_TICK,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(Debug, Clone)]
pub struct RunOptions {
    pub config: Config,
    pub out: PathBuf,
    pub namespace: String,
    /// Show the live status line (only drawn when stderr is a terminal).
    pub status_line: bool,
    /// Render the PNG plots into `out` at the end.
    pub plots: bool,
}

/// Samples of one tick as they arrive. Slot 0 of `fdi` is the selected fdi, slot 1 a candidate.
#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    tick: u64,
    state: Option<StateSample>,
    torque: Option<TorqueSample>,
    fdi: [Option<FdiSample>; 2],
}

const RING: usize = 256;

/// One fdi process and the variant it runs.
pub struct FdiProc {
    pub variant: String,
    pub instance: u32,
    pub proc: ChildProc,
}

/// The process set.
pub struct Children {
    pub plant: Option<ChildProc>,
    pub controller: Option<ChildProc>,
    pub fdi: Option<FdiProc>,
    pub candidate: Option<FdiProc>,
}

impl Children {
    fn all_mut(&mut self) -> impl Iterator<Item = &mut ChildProc> {
        self.plant
            .iter_mut()
            .chain(self.controller.iter_mut())
            .chain(self.fdi.iter_mut().map(|f| &mut f.proc))
            .chain(self.candidate.iter_mut().map(|f| &mut f.proc))
    }

    /// SIGTERM to all (plant first, so that ticking stops), then reap each.
    pub fn shutdown(&mut self) {
        for c in self.all_mut() {
            c.signal(libc::SIGCONT);
            c.signal(libc::SIGTERM);
        }
        for c in self.all_mut() {
            c.terminate(Duration::from_secs(3));
        }
    }
}

/// Command lines of the stack's processes, from the config.
pub struct Launcher {
    pub cfg: Config,
    pub namespace: String,
    pub clock: Clock,
    pub logs: PathBuf,
    next_instance: u32,
}

impl Launcher {
    fn common(&self, core: Option<usize>) -> Vec<String> {
        let mut a = vec![
            "--namespace".into(),
            self.namespace.clone(),
            "--clock".into(),
            self.clock.as_str().into(),
        ];
        if let Some(c) = core {
            a.push("--core".into());
            a.push(c.to_string());
        }
        if self.cfg.run.rt {
            a.push("--rt".into());
            a.push("--rt-priority".into());
            a.push(self.cfg.run.rt_priority.to_string());
        }
        a
    }

    pub fn spawn_plant(&self, wait_subscribers: usize) -> anyhow::Result<ChildProc> {
        let p = &self.cfg.plant;
        let mut a = self.common(self.cfg.pinning.plant);
        a.extend([
            "--seed".into(),
            self.cfg.run.seed.to_string(),
            "--uncertainty".into(),
            format!("{:?}", p.uncertainty),
            "--q0".into(),
            format!("{:?},{:?}", p.q0[0], p.q0[1]),
            "--substeps".into(),
            p.substeps.to_string(),
            "--budget-us".into(),
            p.budget_us.to_string(),
            "--hold-ticks".into(),
            p.hold_ticks.to_string(),
            "--wait-subscribers".into(),
            wait_subscribers.to_string(),
        ]);
        if self.clock == Clock::Lockstep {
            a.push("--await-ack".into());
        }
        let exe = spawn::stack_binary("plant")?;
        ChildProc::spawn("plant", &exe, &a, &self.logs.join("plant.log"))
    }

    pub fn spawn_controller(&self) -> anyhow::Result<ChildProc> {
        let g = self.cfg.gains().map_err(anyhow::Error::msg)?;
        let s = self.cfg.scenario().map_err(anyhow::Error::msg)?;
        let mut a = self.common(self.cfg.pinning.controller);
        let pair = |v: [f64; 2]| format!("{:?},{:?}", v[0], v[1]);
        a.extend([
            "--trajectory".into(),
            s.trajectory.to_arg(),
            "--kp".into(),
            pair(g.kp),
            "--ki".into(),
            pair(g.ki),
            "--kv".into(),
            pair(g.kv),
        ]);
        let exe = spawn::stack_binary("controller")?;
        ChildProc::spawn("controller", &exe, &a, &self.logs.join("controller.log"))
    }

    /// Spawns an fdi variant with a fresh instance id.
    pub fn spawn_fdi(&mut self, variant: &str) -> anyhow::Result<FdiProc> {
        let v = self
            .cfg
            .fdi
            .variants
            .get(variant)
            .with_context(|| {
                format!(
                    "unknown fdi variant '{variant}' (configured: {})",
                    self.cfg.variant_names()
                )
            })?
            .clone();
        self.next_instance += 1;
        let instance = self.next_instance;
        let log = self.logs.join(format!("fdi-{variant}-{instance}.log"));
        let mut tail = self.common(self.cfg.pinning.fdi);
        tail.extend(["--instance".into(), instance.to_string()]);
        let proc = match (&v.method, &v.command) {
            (_, Some(cmd)) => {
                let mut args: Vec<String> = cmd[1..].to_vec();
                args.extend(tail);
                ChildProc::spawn(variant, Path::new(&cmd[0]), &args, &log)?
            }
            (Some(method), None) => {
                let mut args = vec!["serve".to_string(), "--method".into(), method.clone()];
                if let Some(m) = &v.model {
                    args.push("--model".into());
                    args.push(m.display().to_string());
                }
                args.extend(tail);
                let exe = spawn::stack_binary("fdi")?;
                ChildProc::spawn(variant, &exe, &args, &log)?
            }
            (None, None) => bail!("fdi variant '{variant}' has neither method nor command"),
        };
        Ok(FdiProc {
            variant: variant.to_string(),
            instance,
            proc,
        })
    }
}

/// Live measurements over the run.
#[derive(Default)]
struct Meters {
    jitter: Hist,
    state_to_torque: Hist,
    state_to_fdi: Hist,
    fdi_to_gains: Hist,
    compute: [Hist; 3],
    lost: u64,
    rejected: u64,
    fdi_missing: u64,
}

struct ProcTrack {
    pid: Vec<u32>,
    first: Option<ProcSample>,
    prev: Option<ProcSample>,
    last: Option<ProcSample>,
    busy_ticks: u64,
    wall_s: f64,
    rss_max: u64,
    samples: Vec<(f64, f64, u64)>,
}

impl ProcTrack {
    fn new() -> Self {
        Self {
            pid: vec![],
            first: None,
            prev: None,
            last: None,
            busy_ticks: 0,
            wall_s: 0.0,
            rss_max: 0,
            samples: vec![],
        }
    }

    fn sample(&mut self, pid: u32, since: Instant) {
        if !self.pid.contains(&pid) {
            self.pid.push(pid);
            self.prev = None;
        }
        let Some(s) = procstat::sample(pid) else {
            return;
        };
        if let Some(p) = self.prev {
            self.busy_ticks += s.cpu_ticks.saturating_sub(p.cpu_ticks);
            self.wall_s += s.at.duration_since(p.at).as_secs_f64();
            self.samples.push((
                s.at.duration_since(since).as_secs_f64(),
                procstat::cpu_pct(&p, &s),
                s.rss_kb,
            ));
        }
        self.first.get_or_insert(s);
        self.prev = Some(s);
        self.last = Some(s);
        self.rss_max = self.rss_max.max(s.rss_kb);
    }

    fn stats(&self, compute: &Hist) -> ProcessStats {
        ProcessStats {
            pid: self.pid.clone(),
            cpu_pct: if self.wall_s > 0.0 {
                self.busy_ticks as f64 / procstat::clock_ticks_per_s() / self.wall_s * 100.0
            } else {
                0.0
            },
            rss_kb_first: self.first.map(|s| s.rss_kb).unwrap_or(0),
            rss_kb_last: self.last.map(|s| s.rss_kb).unwrap_or(0),
            rss_kb_max: self.rss_max,
            compute_us: compute.percentiles(),
            samples: self.samples.clone(),
        }
    }
}

pub fn run(opts: &RunOptions) -> anyhow::Result<Report> {
    let cfg = &opts.config;
    let clock = cfg.clock().map_err(anyhow::Error::msg)?;
    let scenario = cfg.scenario().map_err(anyhow::Error::msg)?;
    let gains = cfg.gains().map_err(anyhow::Error::msg)?;
    let rule = cfg.ftc_rule().map_err(anyhow::Error::msg)?;
    ipc_types::services::validate_namespace(&opts.namespace).map_err(anyhow::Error::msg)?;
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create --out {}", opts.out.display()))?;
    let logs = opts.out.join("logs");
    let _ = std::fs::remove_dir_all(&logs); // logs of an earlier run in the same --out
    std::fs::create_dir_all(&logs)?;
    // Check every binary before starting anything, so a missing one is one clear error.
    spawn::stack_binary("plant")?;
    spawn::stack_binary("controller")?;
    if cfg.fdi_enabled() {
        let v = &cfg.fdi.variants[&cfg.fdi.active];
        if v.command.is_none() {
            spawn::stack_binary("fdi")?;
        }
    }
    signals::install_termination_handler();
    let rt = ipc_types::rt::apply(cfg.pinning.supervisor, false, 0);
    for w in rt.warnings {
        eprintln!("supervisor: warning: {w}");
    }

    let bus = Bus::new(&opts.namespace, "supervisor")?;
    // A killed earlier run may have left nodes behind in this namespace: clear them now, never
    // inside a tick.
    let _ = bus.node.try_cleanup_dead_nodes();
    let state_sub = bus.subscriber::<StateSample>(Topic::State)?;
    let torque_sub = bus.subscriber::<TorqueSample>(Topic::Torque)?;
    let fdi_sub = bus.subscriber::<FdiSample>(Topic::Fdi)?;
    let gains_pub = bus.publisher::<GainsSample>(Topic::Gains)?;
    let fault_pub = bus.publisher::<FaultCommand>(Topic::Faults)?;
    let inbox = bus.listener(Inbox::Supervisor)?;
    let wake_plant = bus.notifier(Inbox::Plant, event::GAINS)?;

    let mut ftc = FtcSupervisor::new(FtcConfig::new(rule, gains), scenario.faults.clone());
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
    bus::publish(&gains_pub, initial).map_err(anyhow::Error::msg)?;

    let mut launcher = Launcher {
        cfg: cfg.clone(),
        namespace: opts.namespace.clone(),
        clock,
        logs: logs.clone(),
        next_instance: 0,
    };
    let mut children = Children {
        plant: None,
        controller: None,
        fdi: None,
        candidate: None,
    };
    let result = (|| -> anyhow::Result<Report> {
        children.controller = Some(launcher.spawn_controller()?);
        if cfg.fdi_enabled() {
            children.fdi = Some(launcher.spawn_fdi(&cfg.fdi.active)?);
        }
        let expected = 2 + usize::from(cfg.fdi_enabled());
        wait_connected(&bus, expected, &mut children)?;
        children.plant = Some(launcher.spawn_plant(expected)?);
        main_loop(
            opts,
            clock,
            &scenario,
            &mut ftc,
            &bus,
            &state_sub,
            &torque_sub,
            &fdi_sub,
            &gains_pub,
            &fault_pub,
            &inbox,
            &wake_plant,
            &mut children,
        )
    })();
    children.shutdown();
    drop(bus);
    let mut report = result?;
    report.namespace = opts.namespace.clone();
    let json = serde_json::to_string_pretty(&report)?;
    std::fs::write(opts.out.join("report.json"), json)
        .with_context(|| format!("cannot write {}/report.json", opts.out.display()))?;
    Ok(report)
}

/// Start-up only: waits until the controller and fdi have subscribed to the state service, so
/// that the first tick has its consumers. Polls every 5 ms and watches the children.
fn wait_connected(bus: &Bus, expected: usize, children: &mut Children) -> anyhow::Result<()> {
    let start = Instant::now();
    loop {
        if bus.subscriber_count::<StateSample>(Topic::State)? >= expected {
            return Ok(());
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
        if signals::termination_requested() {
            bail!("interrupted during start-up");
        }
        if start.elapsed() > Duration::from_secs(20) {
            bail!("the process set did not connect within 20 s");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[allow(clippy::too_many_arguments)]
fn main_loop(
    opts: &RunOptions,
    clock: Clock,
    scenario: &controller::scenario::Scenario,
    ftc: &mut FtcSupervisor,
    _bus: &Bus,
    state_sub: &bus::Sub<StateSample>,
    torque_sub: &bus::Sub<TorqueSample>,
    fdi_sub: &bus::Sub<FdiSample>,
    gains_pub: &bus::Pub<GainsSample>,
    fault_pub: &bus::Pub<FaultCommand>,
    inbox: &bus::Inboxes,
    wake_plant: &bus::Wake,
    children: &mut Children,
) -> anyhow::Result<Report> {
    let cfg = &opts.config;
    let total = (scenario.duration / DT).round() as u64;
    let fdi_enabled = cfg.fdi_enabled();
    let mut rec = Recorder::create(&opts.out.join("recording.csv"))?;
    let mut ring = [Slot::default(); RING];
    let mut next: u64 = 0;
    let mut newest: Option<u64> = None;
    let mut state_order = validate::TickOrder::default();
    let mut m = Meters::default();
    let first_fault = scenario.first_fault_time();
    let mut before = RmsWindow::new(5.0, first_fault.unwrap_or(f64::INFINITY));
    let mut after = RmsWindow::new(first_fault.unwrap_or(f64::INFINITY), f64::INFINITY);
    let mut report = Report {
        clock: clock.as_str().into(),
        duration_s: scenario.duration,
        seed: cfg.run.seed,
        ftc: cfg.run.ftc.clone(),
        rt: cfg.run.rt,
        ..Default::default()
    };
    let mut prev_alpha = [0.0f64; 2];
    let mut last_alarm = false;
    let mut last_misses = 0u64;
    let mut gains_origin = [0u64; 64];
    let mut seen_gains_seq = 0u64;
    let mut fault_pending: Option<(u64, u64)> = None; // (deadline of fault tick, gains seq then)
    let mut procs: BTreeMap<&'static str, ProcTrack> = BTreeMap::new();
    let started = Instant::now();
    let mut last_sample = Instant::now() - Duration::from_secs(2);
    let status = StatusLine::new(opts.status_line, total);
    let overdue_ns: u64 = match clock {
        Clock::Realtime => 50_000_000,
        Clock::Lockstep => 5_000_000_000,
    };

    report.ended_by = "duration".into();
    while next < total {
        if signals::termination_requested() {
            report.ended_by = format!(
                "signal {}",
                signals::termination_signal().unwrap_or(0)
            );
            break;
        }
        let _ = bus::wait(inbox, Duration::from_millis(20));

        while let Ok(Some(s)) = state_sub.receive() {
            let s = *s;
            if validate::state(&s).is_err() || state_order.accept(s.header.tick).is_err() {
                m.rejected += 1;
                continue;
            }
            let k = s.header.tick;
            if k < next || k >= next + RING as u64 {
                continue;
            }
            let slot = &mut ring[k as usize % RING];
            *slot = Slot {
                tick: k,
                state: Some(s),
                ..Default::default()
            };
            newest = Some(newest.map_or(k, |n| n.max(k)));
        }
        while let Ok(Some(t)) = torque_sub.receive() {
            let t = *t;
            if validate::torque(&t).is_err() {
                m.rejected += 1;
                continue;
            }
            let slot = &mut ring[t.header.tick as usize % RING];
            if slot.tick == t.header.tick && slot.state.is_some() {
                slot.torque = Some(t);
            }
        }
        while let Ok(Some(f)) = fdi_sub.receive() {
            let f = *f;
            if validate::fdi(&f).is_err() {
                m.rejected += 1;
                continue;
            }
            let idx = match (&children.fdi, &children.candidate) {
                (Some(a), _) if a.instance == f.header.instance => 0,
                (_, Some(c)) if c.instance == f.header.instance => 1,
                _ => continue,
            };
            let slot = &mut ring[f.header.tick as usize % RING];
            if slot.tick == f.header.tick && slot.state.is_some() {
                slot.fdi[idx] = Some(f);
            }
        }

        // Finalize ticks in order.
        let now = monotonic_ns();
        while next < total {
            let slot = ring[next as usize % RING];
            let Some(state) = slot.state.filter(|_| slot.tick == next) else {
                // State k never arrived but later ones did: it is lost.
                if newest.is_some_and(|n| n >= next + 2) {
                    m.lost += 1;
                    next += 1;
                    continue;
                }
                break;
            };
            let have_fdi = !fdi_enabled || slot.fdi[0].is_some();
            let complete = slot.torque.is_some() && have_fdi;
            let moved_on = match clock {
                Clock::Realtime => newest.is_some_and(|n| n >= next + 2),
                Clock::Lockstep => newest.is_some_and(|n| n > next),
            };
            let stale = now.saturating_sub(state.wake_ns) > overdue_ns;
            if !(complete || moved_on || stale) {
                break;
            }
            if !have_fdi {
                m.fdi_missing += 1;
                m.lost += 1;
            }
            let fdi = slot.fdi[0];
            let gains = ftc.on_tick(&state, fdi.as_ref());
            ftc.due_faults(state.t + DT, |c| {
                let _ = bus::publish(fault_pub, c);
            });
            bus::publish(gains_pub, gains).map_err(anyhow::Error::msg)?;
            if clock == Clock::Lockstep {
                let _ = wake_plant.notify();
            }
            gains_origin[gains.seq as usize % 64] = gains.fdi_stamp_ns;

            // Measurements.
            if clock == Clock::Realtime {
                m.jitter.record_ns(state.wake_ns.saturating_sub(state.deadline_ns));
            }
            if state.rtt_prev_ns > 0 {
                m.state_to_torque.record_ns(state.rtt_prev_ns);
            }
            if next > 0 {
                m.compute[0].record_ns(state.compute_ns);
            }
            if let Some(t) = &slot.torque {
                m.compute[1].record_ns(t.compute_ns);
                if t.gains_seq > seen_gains_seq {
                    let origin = gains_origin[t.gains_seq as usize % 64];
                    if origin > 0 {
                        m.fdi_to_gains
                            .record_ns(t.header.stamp_ns.saturating_sub(origin));
                    }
                    if let Some((fault_deadline, seq0)) = fault_pending {
                        if t.gains_seq > seq0 {
                            report.latency_us.fault_to_gains_ms = Some(
                                t.header.stamp_ns.saturating_sub(fault_deadline) as f64 / 1e6,
                            );
                            fault_pending = None;
                        }
                    }
                    seen_gains_seq = t.gains_seq;
                }
            }
            if let Some(f) = &fdi {
                m.state_to_fdi
                    .record_ns(f.header.stamp_ns.saturating_sub(state.header.stamp_ns));
                m.compute[2].record_ns(f.compute_ns);
            }
            for j in 0..2 {
                if state.fault_alpha[j] != prev_alpha[j] {
                    report.faults.push(FaultRecord {
                        tick: next,
                        joint: j as u32 + 1,
                        alpha: state.fault_alpha[j],
                    });
                    if state.fault_alpha[j] > 0.0 && fault_pending.is_none() {
                        fault_pending = Some((state.deadline_ns, seen_gains_seq));
                    }
                }
            }
            prev_alpha = state.fault_alpha;
            if let (Some(f), Some(active)) = (&fdi, &children.fdi) {
                track_detection(&mut report.detections, &mut last_alarm, f, &active.variant);
            }
            let record = TickRecord {
                state,
                torque: slot.torque.unwrap_or_default(),
                fdi,
                gains,
            };
            if slot.torque.is_some() {
                before.add(&record);
                after.add(&record);
            }
            rec.row(&record, slot.torque.is_some())?;
            last_misses = state.deadline_misses;
            next += 1;
        }
        rec.flush()?;

        for c in children.all_mut() {
            if let Some(s) = c.poll_exit() {
                bail!(
                    "{} died at tick {next} ({}); its log {} ends with:\n{}",
                    c.name,
                    spawn::describe(&s),
                    c.log.display(),
                    c.log_tail(8)
                );
            }
        }

        if last_sample.elapsed() >= Duration::from_secs(1) {
            last_sample = Instant::now();
            let pids = [
                ("plant", children.plant.as_ref().map(|c| c.pid)),
                ("controller", children.controller.as_ref().map(|c| c.pid)),
                ("fdi", children.fdi.as_ref().map(|c| c.proc.pid)),
                ("supervisor", Some(std::process::id())),
            ];
            for (name, pid) in pids {
                if let Some(pid) = pid {
                    procs
                        .entry(name)
                        .or_insert_with(ProcTrack::new)
                        .sample(pid, started);
                }
            }
            status.update(
                next,
                last_misses,
                m.state_to_torque.percentiles().p99,
                report.detections.len(),
            );
        }
    }
    status.finish();

    report.ticks = next;
    report.deadline_misses = last_misses;
    report.lost_samples = m.lost;
    report.rejected_samples = m.rejected;
    report.fdi_missing_ticks = m.fdi_missing;
    report.tick_jitter_us = m.jitter.percentiles();
    report.latency_us.state_to_torque = m.state_to_torque.percentiles();
    report.latency_us.state_to_fdi = m.state_to_fdi.percentiles();
    report.latency_us.fdi_to_gains = m.fdi_to_gains.percentiles();
    report.tracking_rms_rad = Tracking {
        before_fault: Some(before.rms()).filter(|v| v.is_finite()),
        after_fault: Some(after.rms()).filter(|v| v.is_finite()),
        peak_after_fault: Some(after.peak).filter(|_| after.rms().is_finite()),
    };
    for (name, idx) in [("plant", 0usize), ("controller", 1), ("fdi", 2)] {
        if let Some(p) = procs.get(name) {
            report
                .processes
                .insert(name.into(), p.stats(&m.compute[idx]));
        }
    }
    if let Some(p) = procs.get("supervisor") {
        report
            .processes
            .insert("supervisor".into(), p.stats(&Hist::default()));
    }
    report.wall_s = started.elapsed().as_secs_f64();
    Ok(report)
}

fn track_detection(dets: &mut Vec<Detection>, last_alarm: &mut bool, f: &FdiSample, fdi: &str) {
    let alarm = f.alarm == 1;
    if alarm && !*last_alarm {
        dets.push(Detection {
            tick: if f.detection_tick == NO_TICK {
                f.header.tick
            } else {
                f.detection_tick
            },
            joint: 0,
            alpha_hat: 0.0,
            isolation_tick: None,
            fdi: fdi.to_string(),
        });
    }
    if alarm && f.isolated_joint != 0 {
        if let Some(d) = dets.last_mut().filter(|d| d.isolation_tick.is_none()) {
            d.joint = f.isolated_joint;
            d.alpha_hat = f.alpha_hat[f.isolated_joint as usize - 1];
            d.isolation_tick = Some(f.header.tick);
        }
    }
    *last_alarm = alarm;
}

/// The live status line: drawn by indicatif at most a few times a second from the supervisor's
/// own loop; the plant and controller never wait for it.
struct StatusLine(Option<indicatif::ProgressBar>);

impl StatusLine {
    fn new(enabled: bool, total: u64) -> Self {
        use std::io::IsTerminal;
        if !enabled || !std::io::stderr().is_terminal() {
            return Self(None);
        }
        let pb = indicatif::ProgressBar::new(total);
        pb.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} ticks  {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        Self(Some(pb))
    }

    fn update(&self, tick: u64, misses: u64, p99_us: f64, alarms: usize) {
        if let Some(pb) = &self.0 {
            pb.set_position(tick);
            pb.set_message(format!(
                "misses {misses}  state→torque p99 {p99_us:.0} µs  alarms {alarms}"
            ));
        }
    }

    fn finish(&self) {
        if let Some(pb) = &self.0 {
            pb.finish_and_clear();
        }
    }
}

/// The short text summary printed at the end of a run.
pub fn summary(r: &Report, out: &Path) -> String {
    let p = |x: &crate::metrics::Percentiles| {
        format!(
            "p50 {:.0} / p99 {:.0} / p99.9 {:.0} / max {:.0} µs",
            x.p50, x.p99, x.p999, x.max
        )
    };
    let mut s = String::new();
    s += &format!(
        "run: {} ticks ({} clock, ftc {}), {} deadline misses, {} lost samples, ended by {}\n",
        r.ticks, r.clock, r.ftc, r.deadline_misses, r.lost_samples, r.ended_by
    );
    if r.clock == "realtime" {
        s += &format!("tick jitter      {}\n", p(&r.tick_jitter_us));
    }
    s += &format!("state→torque     {}\n", p(&r.latency_us.state_to_torque));
    if r.latency_us.state_to_fdi.count > 0 {
        s += &format!("state→fdi        {}\n", p(&r.latency_us.state_to_fdi));
    }
    for f in &r.faults {
        s += &format!(
            "fault: joint {} alpha {:.2} at t = {:.2} s\n",
            f.joint,
            f.alpha,
            f.tick as f64 * DT
        );
    }
    for d in &r.detections {
        match d.isolation_tick {
            Some(it) => {
                s += &format!(
                    "detected at t = {:.2} s by {}, isolated joint {} at t = {:.2} s, α̂ = {:.3}\n",
                    d.tick as f64 * DT,
                    d.fdi,
                    d.joint,
                    it as f64 * DT,
                    d.alpha_hat
                )
            }
            None => {
                s += &format!(
                    "detected at t = {:.2} s by {}, not isolated\n",
                    d.tick as f64 * DT,
                    d.fdi
                )
            }
        }
    }
    let t = &r.tracking_rms_rad;
    let f = |v: Option<f64>| v.map(|v| format!("{v:.2e} rad")).unwrap_or("-".into());
    s += &format!(
        "tracking RMS: before fault {}, after fault {} (peak {})\n",
        f(t.before_fault),
        f(t.after_fault),
        f(t.peak_after_fault)
    );
    for (name, p) in &r.processes {
        s += &format!(
            "{name:<11} CPU {:.2} % of a core, RSS {} → {} kB, compute p99 {:.1} µs\n",
            p.cpu_pct, p.rss_kb_first, p.rss_kb_last, p.compute_us.p99
        );
    }
    s += &format!("report: {}\n", out.join("report.json").display());
    s
}
