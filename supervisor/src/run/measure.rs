//! What a run measures: latency and compute histograms, sample counters, tracking RMS, per-process
//! CPU and memory, the live status line, and the report and text summary at the end.

use super::Session;
use crate::role::{PerRole, Role};
use ipc_types::DT;
use node::procstat::{self, ProcSample};
use report::metrics::{Hist, ProcessStats, Report, Tracking};
use sim::RmsWindow;
use std::path::Path;
use std::time::{Duration, Instant};

/// Live measurements over the run.
pub(super) struct Meters {
    pub jitter: Hist,
    pub state_to_torque: Hist,
    pub state_to_fdi: Hist,
    pub fdi_to_gains: Hist,
    /// Per-tick compute as each process reports it in its samples.
    pub compute: PerRole<Hist>,
    /// The supervisor's own per-tick work (finalizing a tick).
    pub supervisor_compute: Hist,
    pub lost: u64,
    pub rejected: u64,
    pub fdi_missing: u64,
    /// The fdi stamp behind each gains sequence number (mod 64), for fdi→gains.
    pub gains_origin: [u64; 64],
    /// Newest gains sequence number the controller has acknowledged in a torque sample.
    pub seen_gains_seq: u64,
    /// (deadline of the tick a fault began in, gains seq then), until the controller applies
    /// gains computed after it: fault→gains.
    pub fault_pending: Option<(u64, u64)>,
    /// The plant's fault factors at the previous tick, to record each change once.
    pub prev_alpha: [f64; 2],
    /// Tracking RMS before the first fault (from 5 s on) and after it.
    pub before: RmsWindow,
    pub after: RmsWindow,
    /// Deadline misses so far: the current plant's count plus `misses_base`, those of the
    /// plants that died before it.
    pub last_misses: u64,
    pub misses_base: u64,
    pub swap_windows: WindowMeters,
}

/// Tick jitter and state→torque split by whether the tick is in an fdi swap window.
#[derive(Default)]
pub(super) struct WindowMeters {
    /// Whether any swap began (the report says nothing of windows otherwise).
    pub any: bool,
    /// Last tick of the window that follows the newest switch or refusal.
    pub until: u64,
    pub jitter: [Hist; 2],
    pub state_to_torque: [Hist; 2],
}

impl WindowMeters {
    /// Ticks after a switch or a refusal that still count as the swap's: the retired fdi gets
    /// SIGTERM at the switch and exits within this.
    pub const AFTER_TICKS: u64 = 100;
    /// Start-up ticks, in neither set.
    const FROM_TICK: u64 = 100;

    /// The swap under way or just ended ends its window `AFTER_TICKS` after `tick`.
    pub fn ended(&mut self, tick: u64) {
        self.until = tick + Self::AFTER_TICKS;
    }

    /// Index 0 inside a window, 1 outside; None in the first second.
    pub fn side(&self, tick: u64, swap_under_way: bool) -> Option<usize> {
        (tick >= Self::FROM_TICK).then_some(usize::from(!(swap_under_way || tick <= self.until)))
    }

    pub fn report(&self) -> Option<report::metrics::SwapWindows> {
        use report::metrics::{InsideOutside, SwapWindows};
        let split = |h: &[Hist; 2]| InsideOutside {
            inside: h[0].percentiles(),
            outside: h[1].percentiles(),
        };
        self.any.then(|| SwapWindows {
            after_s: Self::AFTER_TICKS as f64 * DT,
            tick_jitter_us: split(&self.jitter),
            state_to_torque_us: split(&self.state_to_torque),
        })
    }
}

impl Meters {
    pub fn new(first_fault: Option<f64>) -> Self {
        let first_fault = first_fault.unwrap_or(f64::INFINITY);
        Self {
            jitter: Hist::default(),
            state_to_torque: Hist::default(),
            state_to_fdi: Hist::default(),
            fdi_to_gains: Hist::default(),
            compute: PerRole::default(),
            supervisor_compute: Hist::default(),
            lost: 0,
            rejected: 0,
            fdi_missing: 0,
            gains_origin: [0; 64],
            seen_gains_seq: 0,
            fault_pending: None,
            prev_alpha: [0.0; 2],
            before: RmsWindow::new(5.0, first_fault),
            after: RmsWindow::new(first_fault, f64::INFINITY),
            last_misses: 0,
            misses_base: 0,
            swap_windows: WindowMeters::default(),
        }
    }
}

/// CPU and RSS of one process over the run (its pid changes when it is restarted).
pub(super) struct ProcTrack {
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

/// /proc samples of every process, once a second from the supervisor's loop.
pub(super) struct ProcMeters {
    /// None until the process has been sampled once.
    pub procs: PerRole<Option<ProcTrack>>,
    pub supervisor: Option<ProcTrack>,
    /// The Zenoh bridge of `--bridge`.
    pub bridge: Option<ProcTrack>,
    pub last_sample: Instant,
}

impl ProcMeters {
    pub fn new() -> Self {
        Self {
            procs: PerRole::default(),
            supervisor: None,
            bridge: None,
            // The first loop iteration samples at once.
            last_sample: Instant::now() - Duration::from_secs(2),
        }
    }
}

impl Session<'_> {
    pub(super) fn sample_processes(&mut self) {
        let pm = &mut self.proc_meters;
        if pm.last_sample.elapsed() < Duration::from_secs(1) {
            return;
        }
        pm.last_sample = Instant::now();
        for role in Role::ALL {
            if let Some(pid) = self.children.get(role).map(|c| c.pid) {
                pm.procs[role]
                    .get_or_insert_with(ProcTrack::new)
                    .sample(pid, self.started);
            }
        }
        pm.supervisor
            .get_or_insert_with(ProcTrack::new)
            .sample(std::process::id(), self.started);
        if let Some(pid) = self.children.bridge.as_ref().map(|c| c.pid) {
            pm.bridge
                .get_or_insert_with(ProcTrack::new)
                .sample(pid, self.started);
        }
        self.status.update(
            self.ticks.next,
            self.m.last_misses,
            self.m.state_to_torque.percentiles().p99,
            self.report.detections.len(),
        );
    }

    pub(super) fn finish(&mut self) -> Report {
        let mut report = std::mem::take(&mut self.report);
        if self.guard_unpublished > 0 {
            eprintln!(
                "supervisor: warning: {} of the safety monitor's {} decisions could not be \
                 published on {} (report.json and the recording have them all)",
                self.guard_unpublished,
                self.guard_decided,
                ipc_types::services::Topic::Guard.service_name(&self.opts.namespace)
            );
        }
        let m = &self.m;
        report.ticks = self.ticks.next;
        report.deadline_misses = m.last_misses;
        report.lost_samples = m.lost;
        report.rejected_samples = m.rejected;
        report.fdi_missing_ticks = m.fdi_missing;
        report.tick_jitter_us = m.jitter.percentiles();
        report.latency_us.state_to_torque = m.state_to_torque.percentiles();
        report.latency_us.state_to_fdi = m.state_to_fdi.percentiles();
        report.latency_us.fdi_to_gains = m.fdi_to_gains.percentiles();
        report.swap_windows = m.swap_windows.report();
        report.tracking_rms_rad = Tracking {
            before_fault: Some(m.before.rms()).filter(|v| v.is_finite()),
            after_fault: Some(m.after.rms()).filter(|v| v.is_finite()),
            peak_after_fault: Some(m.after.peak).filter(|_| m.after.rms().is_finite()),
        };
        let pm = &self.proc_meters;
        for role in Role::ALL {
            if let Some(p) = &pm.procs[role] {
                report
                    .processes
                    .insert(role.name().into(), p.stats(&m.compute[role]));
            }
        }
        if let Some(p) = &pm.supervisor {
            report
                .processes
                .insert("supervisor".into(), p.stats(&m.supervisor_compute));
        }
        if let Some(p) = &pm.bridge {
            // The bridge has no per-tick compute of its own to report.
            report
                .processes
                .insert("bridge".into(), p.stats(&Default::default()));
        }
        report.wall_s = self.started.elapsed().as_secs_f64();
        report
    }
}

/// The live status line: drawn by indicatif at most a few times a second from the supervisor's
/// own loop; the plant and controller never wait for it.
pub(super) struct StatusLine(Option<indicatif::ProgressBar>);

impl StatusLine {
    pub fn new(enabled: bool, total: u64) -> Self {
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

    pub fn finish(&self) {
        if let Some(pb) = &self.0 {
            pb.finish_and_clear();
        }
    }
}

/// The short text summary printed at the end of a run.
pub fn summary(r: &Report, out: &Path) -> String {
    let p = |x: &report::metrics::Percentiles| {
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
    if let Some(w) = &r.swap_windows {
        let io = |x: &report::metrics::InsideOutside| {
            format!(
                "p99 {:.1} µs inside ({} ticks) / {:.1} µs outside",
                x.inside.p99, x.inside.count, x.outside.p99
            )
        };
        if r.clock == "realtime" {
            s += &format!("  swap windows: tick jitter {}\n", io(&w.tick_jitter_us));
        }
        s += &format!(
            "  swap windows: state→torque {}\n",
            io(&w.state_to_torque_us)
        );
    }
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
        s += &match d.isolation_tick {
            Some(it) => format!(
                "detected at t = {:.2} s by {}, isolated joint {} at t = {:.2} s, α̂ = {:.3}\n",
                d.tick as f64 * DT,
                d.fdi,
                d.joint,
                it as f64 * DT,
                d.alpha_hat
            ),
            None => format!(
                "detected at t = {:.2} s by {}, not isolated\n",
                d.tick as f64 * DT,
                d.fdi
            ),
        };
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
