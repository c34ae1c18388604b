//! `supervisor robot run`: any URDF arm as the multiprocess stack (wire contract v3). The
//! supervisor spawns the n-joint plant and controller (`plant robot`, `controller robot`),
//! publishes the gains, watches every state and torque over iceoryx2, and writes the run's
//! tracking, tick jitter and round trip to `report.json` and every tick to `recording.csv`.
//!
//! In lockstep the plant waits for the supervisor's gains for k + 1 before it integrates tick
//! k, so the supervisor sees every tick and the run equals `supervisor robot sim` (the same
//! step functions in one process) bit for bit. The diagnosis and the FTC rule of the n-joint
//! arm run in process only so far (`robot sim --fdi observer --comp`).

use crate::robot_setup::{tracking_table, LoopArgs, Setup};
use anyhow::{bail, Context};
use ipc_types::samples_v3::{header_v3, MAX_JOINTS};
use ipc_types::services::{Inbox, Topic};
use ipc_types::{validate_v3, GainsSampleV3, StateSampleV3, TorqueSampleV3};
use node::bus::{self, Bus};
use node::cli::Clock;
use node::robot_args::list_arg;
use node::signals;
use node::spawn::{self, ChildProc};
use plant::robot_plant::RobotPlant;
use plant::robot_process::period_ns;
use serde::Serialize;
use sim::robot_loop::{Tracking, TrackingAcc};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    pub lp: LoopArgs,
    /// realtime: deadlines at the rate on CLOCK_MONOTONIC; lockstep: deterministic, as fast
    /// as the slowest process.
    #[arg(long, value_enum, default_value_t = Clock::Realtime)]
    pub clock: Clock,
    /// Prefix of the run's iceoryx2 services.
    #[arg(long, default_value = "ftc-robot")]
    pub namespace: String,
    /// Directory for report.json, recording.csv and the processes' logs.
    #[arg(long, default_value = "out/robot-run")]
    pub out: PathBuf,
    /// SCHED_FIFO and mlockall for the plant and the controller (warns where refused).
    #[arg(long)]
    pub rt: bool,
}

/// Idle wake of the supervisor's wait: how soon it notices a child that died.
const IDLE_WAKE: Duration = Duration::from_millis(200);
/// With no new tick for this long, the run is stalled.
const STALL: Duration = Duration::from_secs(10);

#[derive(Debug, Serialize)]
struct Percentiles {
    p50: f64,
    p99: f64,
    max: f64,
}

fn percentiles_us(v: &mut [u64]) -> Option<Percentiles> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable();
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
    Some(Percentiles {
        p50: at(0.5),
        p99: at(0.99),
        max: at(1.0),
    })
}

#[derive(Debug, Serialize)]
struct JointReport {
    name: String,
    rms_before_rad: f64,
    rms_after_rad: Option<f64>,
    peak_error_rad: f64,
    tau_peak: f64,
    effort_limit: Option<f64>,
}

#[derive(Debug, Serialize)]
struct Report {
    robot: String,
    urdf_crc32: String,
    joints: usize,
    rate_hz: f64,
    clock: &'static str,
    duration_s: f64,
    ticks: u64,
    ticks_seen: u64,
    torques_seen: u64,
    deadline_misses: u64,
    split_s: Option<f64>,
    settle_s: f64,
    per_joint: Vec<JointReport>,
    /// wake − deadline of every tick (µs): realtime only.
    tick_jitter_us: Option<Percentiles>,
    /// Publish of state k → receipt of torque k, as the plant saw it (µs).
    round_trip_us: Option<Percentiles>,
    plant_compute_us: Option<Percentiles>,
    controller_compute_us: Option<Percentiles>,
    wall_s: f64,
}

struct Children {
    list: Vec<ChildProc>,
}

impl Drop for Children {
    fn drop(&mut self) {
        for c in &mut self.list {
            c.terminate(Duration::from_secs(2));
        }
    }
}

pub fn run(a: &RunArgs) -> anyhow::Result<()> {
    ipc_types::services::validate_namespace(&a.namespace).map_err(anyhow::Error::msg)?;
    let setup = a.lp.resolve()?;
    let Setup {
        robot, cfg, home, ..
    } = &setup;
    let n = robot.dof();
    // The children would refuse these too, in their logs: refused here, in one line.
    cfg.trajectory
        .check_limits(robot)
        .map_err(|e| anyhow::anyhow!("--traj: {e}"))?;
    let (q0, qd0): (Vec<f64>, Vec<f64>) = (0..n)
        .map(|j| {
            let (q, qd, _) = cfg.trajectory.eval(j, 0.0);
            (q, qd)
        })
        .unzip();
    let mut pc = cfg.plant.clone();
    (pc.q0, pc.qd0) = (q0.clone(), qd0.clone());
    RobotPlant::new(robot.clone(), &pc)?;
    if !(cfg.duration_s.is_finite() && cfg.duration_s > 0.0) {
        bail!("--duration {} s is not a positive time", cfg.duration_s);
    }
    let ticks = (cfg.duration_s * cfg.plant.rate_hz).round() as u64;
    let _ = home;

    signals::install_termination_handler();
    let cores = node::rt::online_cores();
    // As the two-joint stack: plant and controller share core 1, the supervisor has core 0.
    let (sup_core, loop_core) = if cores >= 2 {
        (Some(0), Some(1))
    } else {
        (None, None)
    };
    node::rt::apply(sup_core, false, 0);
    let logs = a.out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;

    let bus = Bus::new(&a.namespace, "supervisor")?;
    bus.try_cleanup_dead_nodes();
    let state_sub = bus.subscriber::<StateSampleV3>(Topic::State)?;
    let torque_sub = bus.subscriber::<TorqueSampleV3>(Topic::Torque)?;
    let lockstep = a.clock == Clock::Lockstep;
    let gains_out =
        bus.outlet::<GainsSampleV3>(Topic::Gains, if lockstep { &[Inbox::Plant] } else { &[] })?;
    let inbox = bus.listener(Inbox::Supervisor)?;
    let mut gains = GainsSampleV3 {
        header: header_v3(0),
        joints: n as u64,
        ..Default::default()
    };
    let g = &cfg.gains;
    gains.kp[..n].copy_from_slice(&g.kp);
    gains.ki[..n].copy_from_slice(&g.ki);
    gains.kv[..n].copy_from_slice(&g.kv);
    gains.comp[..n].fill(1.0);
    validate_v3::gains(&gains, n)?;
    gains_out.send(gains).map_err(anyhow::Error::msg)?;

    let common = |core: Option<usize>| {
        let mut v = vec![
            "robot".to_string(),
            "--namespace".into(),
            a.namespace.clone(),
            "--clock".into(),
            a.clock.as_str().into(),
        ];
        if let Some(c) = core {
            v.extend(["--core".into(), c.to_string()]);
        }
        if a.rt {
            v.push("--rt".into());
        }
        v
    };
    let model = a.lp.model.to_args()?;
    let rate = format!("{:?}", cfg.plant.rate_hz);
    let mut ctl = common(loop_core);
    ctl.extend(model.clone());
    ctl.extend([
        "--rate".into(),
        rate.clone(),
        format!("--home={}", list_arg(home)),
        format!("--traj={}", setup.traj.join(",")),
        "--gains".into(),
        a.lp.gains.clone(),
    ]);
    let mut pl = common(loop_core);
    pl.extend(model);
    pl.extend([
        "--rate".into(),
        rate,
        format!("--q0={}", list_arg(&q0)),
        format!("--qd0={}", list_arg(&qd0)),
        "--uncertainty".into(),
        format!("{:?}", cfg.plant.uncertainty_bound),
        "--seed".into(),
        cfg.plant.uncertainty_seed.to_string(),
        "--max-ticks".into(),
        ticks.to_string(),
        "--wait-subscribers".into(),
        "2".into(),
    ]);
    pl.extend(
        cfg.plant
            .faults
            .iter()
            .map(|f| format!("--fault={}", f.to_arg())),
    );
    if let Some(p) = &cfg.plant.payload {
        pl.push(format!("--payload={}", p.to_arg()));
    }
    if lockstep {
        pl.push("--await-ack".into());
    }
    let mut kids = Children { list: Vec::new() };
    kids.list.push(ChildProc::spawn(
        "controller",
        &spawn::stack_binary("controller")?,
        &ctl,
        &logs.join("controller.log"),
    )?);
    kids.list.push(ChildProc::spawn(
        "plant",
        &spawn::stack_binary("plant")?,
        &pl,
        &logs.join("plant.log"),
    )?);

    // Every sample is kept (allocated up front: the loop below grows nothing) and the figures
    // are computed once the run is over.
    let mut states: Vec<StateSampleV3> = Vec::with_capacity(ticks as usize);
    let mut torques: Vec<TorqueSampleV3> = Vec::with_capacity(ticks as usize);
    let (mut refused, mut first_refusal) = (0u64, None);
    let started = Instant::now();
    let mut last_progress = Instant::now();
    let mut plant_done = false;
    while !signals::termination_requested() {
        let _ = bus::wait(&inbox, IDLE_WAKE);
        let before = states.len() + torques.len();
        while let Ok(Some(s)) = state_sub.receive() {
            match validate_v3::state(&s, n, cfg.plant.rate_hz) {
                Ok(()) if states.len() < states.capacity() => states.push(*s),
                Ok(()) => {}
                Err(e) => {
                    refused += 1;
                    first_refusal.get_or_insert(e);
                }
            }
        }
        while let Ok(Some(t)) = torque_sub.receive() {
            match validate_v3::torque(&t, n) {
                Ok(()) if torques.len() < torques.capacity() => torques.push(*t),
                Ok(()) => {}
                Err(e) => {
                    refused += 1;
                    first_refusal.get_or_insert(e);
                }
            }
        }
        if lockstep {
            if let Some(s) = states.last() {
                let k = s.header.tick;
                if gains.effective_tick <= k {
                    gains.header = header_v3(k);
                    gains.effective_tick = k + 1;
                    gains_out.send(gains).map_err(anyhow::Error::msg)?;
                }
            }
        }
        if states.len() + torques.len() > before {
            last_progress = Instant::now();
        }
        if plant_done {
            break;
        }
        for c in &mut kids.list {
            if let Some(st) = c.poll_exit() {
                if c.name == "plant" && st.success() {
                    // One more pass drains what it published last.
                    plant_done = true;
                } else {
                    bail!(
                        "{} exited ({}) after {} ticks; its log ends:\n{}",
                        c.name,
                        spawn::describe(&st),
                        states.len(),
                        c.log_tail(8)
                    );
                }
            }
        }
        if last_progress.elapsed() > STALL {
            bail!(
                "no tick for {} s after {} ticks: the plant's log ends:\n{}",
                STALL.as_secs(),
                states.len(),
                kids.list[1].log_tail(8)
            );
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    let interrupted = signals::termination_requested();
    drop(kids);
    bus.try_cleanup_dead_nodes();
    if let Some(e) = first_refusal {
        eprintln!("supervisor: refused {refused} samples; the first: {e}");
    }
    let r = figures(&setup, a.clock, ticks, &states, &torques, wall_s);
    std::fs::write(
        a.out.join("report.json"),
        serde_json::to_string_pretty(&r)? + "\n",
    )?;
    write_recording(&a.out.join("recording.csv"), &setup, &states, &torques)?;
    print!("{}", render(&setup, &r));
    println!(
        "report: {}, recording: {}",
        a.out.join("report.json").display(),
        a.out.join("recording.csv").display()
    );
    if interrupted {
        bail!("stopped by a signal after {} ticks", states.len());
    }
    if (states.len() as u64) < ticks {
        bail!("the supervisor saw {} of {ticks} ticks", states.len());
    }
    Ok(())
}

fn figures(
    setup: &Setup,
    clock: Clock,
    ticks: u64,
    states: &[StateSampleV3],
    torques: &[TorqueSampleV3],
    wall_s: f64,
) -> Report {
    let (robot, cfg) = (&setup.robot, &setup.cfg);
    let n = robot.dof();
    let (mut before, mut after) = (TrackingAcc::new(), TrackingAcc::new());
    let mut e = [0.0; MAX_JOINTS];
    for s in states {
        for (j, e) in e[..n].iter_mut().enumerate() {
            *e = cfg.trajectory.eval(j, s.t).0 - s.q[j];
        }
        if s.t >= cfg.settle_s {
            match cfg.split_s {
                Some(sp) if s.t >= sp => after.add(&e[..n]),
                _ => before.add(&e[..n]),
            }
        }
    }
    let (b, af): (Tracking, Tracking) = (before.done(n), after.done(n));
    let mut tau_peak = vec![0.0f64; n];
    for t in torques {
        for (p, tau) in tau_peak.iter_mut().zip(&t.tau[..n]) {
            *p = p.max(tau.abs());
        }
    }
    let realtime = clock == Clock::Realtime;
    let mut jitter: Vec<u64> = states
        .iter()
        .map(|s| s.wake_ns.saturating_sub(s.deadline_ns))
        .collect();
    let mut rtt: Vec<u64> = states
        .iter()
        .skip(1)
        .map(|s| s.rtt_prev_ns)
        .filter(|r| *r > 0)
        .collect();
    let mut plant_c: Vec<u64> = states.iter().skip(1).map(|s| s.compute_ns).collect();
    let mut ctl_c: Vec<u64> = torques.iter().map(|t| t.compute_ns).collect();
    Report {
        robot: robot.name().to_string(),
        urdf_crc32: format!("{:08x}", robot.urdf_crc32()),
        joints: n,
        rate_hz: cfg.plant.rate_hz,
        clock: clock.as_str(),
        duration_s: cfg.duration_s,
        ticks,
        ticks_seen: states.len() as u64,
        torques_seen: torques.len() as u64,
        deadline_misses: states.last().map_or(0, |s| s.deadline_misses),
        split_s: cfg.split_s,
        settle_s: cfg.settle_s,
        per_joint: robot
            .joints()
            .iter()
            .enumerate()
            .map(|(j, info)| JointReport {
                name: info.name.clone(),
                rms_before_rad: b.rms[j],
                rms_after_rad: cfg.split_s.map(|_| af.rms[j]),
                peak_error_rad: b.peak[j].max(af.peak.get(j).copied().unwrap_or(0.0)),
                tau_peak: tau_peak[j],
                effort_limit: info.effort_limit,
            })
            .collect(),
        tick_jitter_us: if realtime {
            percentiles_us(&mut jitter)
        } else {
            None
        },
        round_trip_us: percentiles_us(&mut rtt),
        plant_compute_us: percentiles_us(&mut plant_c),
        controller_compute_us: percentiles_us(&mut ctl_c),
        wall_s,
    }
}

fn render(setup: &Setup, r: &Report) -> String {
    let (robot, cfg) = (&setup.robot, &setup.cfg);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "robot run: {} ({} joints), {} Hz, {} clock, {} of {} ticks seen, {} deadline misses, \
         ±{} % uncertainty",
        robot.name(),
        r.joints,
        r.rate_hz,
        r.clock,
        r.ticks_seen,
        r.ticks,
        r.deadline_misses,
        100.0 * cfg.plant.uncertainty_bound
    );
    let before = Tracking {
        rms: r.per_joint.iter().map(|j| j.rms_before_rad).collect(),
        ..Default::default()
    };
    let after = Tracking {
        rms: r
            .per_joint
            .iter()
            .map(|j| j.rms_after_rad.unwrap_or(0.0))
            .collect(),
        ..Default::default()
    };
    let peak: Vec<f64> = r.per_joint.iter().map(|j| j.tau_peak).collect();
    s += &tracking_table(robot, cfg, &before, &after, &peak);
    let line = |s: &mut String, what: &str, p: &Option<Percentiles>| {
        if let Some(p) = p {
            let _ = writeln!(
                s,
                "  {what:<22} p50 {:>8.1} µs  p99 {:>8.1} µs  max {:>8.1} µs",
                p.p50, p.p99, p.max
            );
        }
    };
    line(&mut s, "tick jitter", &r.tick_jitter_us);
    line(&mut s, "state → torque", &r.round_trip_us);
    line(&mut s, "plant compute", &r.plant_compute_us);
    line(&mut s, "controller compute", &r.controller_compute_us);
    let _ = writeln!(
        s,
        "  {:.2} s of wall time for {} s simulated (period {} µs)",
        r.wall_s,
        r.duration_s,
        period_ns(r.rate_hz) as f64 / 1e3
    );
    s
}

/// One row per tick: time, then per joint the measured q and q̇, the reference, the torque
/// commanded for the tick, what the drives delivered over the tick before, and the fault's α.
fn write_recording(
    path: &Path,
    setup: &Setup,
    states: &[StateSampleV3],
    torques: &[TorqueSampleV3],
) -> anyhow::Result<()> {
    let n = setup.robot.dof();
    let mut s = String::from("tick,t");
    for col in ["q", "qd", "q_ref", "tau", "effort_prev", "alpha"] {
        for j in 1..=n {
            let _ = write!(s, ",{col}{j}");
        }
    }
    s.push('\n');
    let mut ti = torques.iter().peekable();
    for st in states {
        let k = st.header.tick;
        while ti.peek().is_some_and(|t| t.header.tick < k) {
            ti.next();
        }
        let torque = ti.peek().filter(|t| t.header.tick == k);
        let _ = write!(s, "{k},{:?}", st.t);
        let cols: [&[f64]; 2] = [&st.q[..n], &st.qd[..n]];
        for c in cols {
            for v in c {
                let _ = write!(s, ",{v:?}");
            }
        }
        for j in 0..n {
            let _ = write!(s, ",{:?}", setup.cfg.trajectory.eval(j, st.t).0);
        }
        for j in 0..n {
            match torque {
                Some(t) => {
                    let _ = write!(s, ",{:?}", t.tau[j]);
                }
                None => s.push(','),
            }
        }
        for c in [&st.tau_applied_prev[..n], &st.fault_alpha[..n]] {
            for v in c {
                let _ = write!(s, ",{v:?}");
            }
        }
        s.push('\n');
    }
    std::fs::write(path, s).with_context(|| format!("cannot write {}", path.display()))
}
