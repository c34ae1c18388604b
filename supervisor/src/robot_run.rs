//! `supervisor robot run`: any URDF arm as the multiprocess stack (wire contract v3). The
//! supervisor spawns the n-joint plant and controller (`plant robot`, `controller robot`),
//! publishes the gains, watches every state and torque over iceoryx2, and writes the run's
//! tracking, tick jitter and round trip to `report.json` and every tick to `recording.csv`.
//!
//! In lockstep the plant waits for the supervisor's gains for k + 1 before it integrates tick
//! k, so the supervisor sees every tick and the run equals `supervisor robot sim` (the same
//! step functions in one process) bit for bit. With `--fdi observer` the n-joint fdi process
//! (`fdi robot`) diagnoses every tick and the supervisor's `comp` rule answers it with the
//! compensation it sends to the controller with the gains, from the next tick on; in lockstep
//! the supervisor acknowledges tick k once it has the diagnosis of k.

use crate::robot_restart::FdiRestarts;
use crate::robot_run_report::{diagnosis_report, figures, percentiles_us, render};
use crate::robot_setup::{LoopArgs, Setup};
use crate::robot_swap::RobotSwap;
use anyhow::{bail, Context};
use ftc::robot_comp::RobotComp;
use ipc_types::samples_v3::{header_v3, MAX_JOINTS};
use ipc_types::services::{Inbox, Topic};
use ipc_types::{validate_v3, FdiSampleV3, GainsSampleV3, StateSampleV3, TorqueSampleV3};
use node::bus::{self, Bus};
use node::cli::Clock;
use node::robot_args::list_arg;
use node::signals;
use node::spawn::{self, ChildProc};
use plant::robot_plant::RobotPlant;
use sim::diagnosis_log::DiagnosisLog;
use std::path::PathBuf;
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
    /// The fdi process: `observer` (the n-joint momentum diagnosis, `fdi robot`).
    #[arg(long, value_name = "METHOD")]
    pub fdi: Option<String>,
    /// The diagnosis model (from `robot sim --save-model`); without it the bands are fitted
    /// first on --calibration-runs healthy runs in process, as `robot sim` does.
    #[arg(long, value_name = "FILE")]
    pub fdi_model: Option<PathBuf>,
    /// Healthy runs the bands are fitted on (seeds after --seed).
    #[arg(long, default_value_t = 5)]
    pub calibration_runs: u64,
    /// The supervisor's compensation of the isolated joint (τ_j / (1 − α̂_j), ramped), sent
    /// to the controller with the gains; needs --fdi.
    #[arg(long)]
    pub comp: bool,
    /// Guard the compensation (fit R² ≥ 0.9 to act; compensated commands within 90 % of the
    /// effort limit).
    #[arg(long)]
    pub guard: bool,
    /// Let the diagnosis tell a payload change of up to KG from a joint fault (0: off).
    #[arg(long, value_name = "KG", default_value_t = 0.0)]
    pub payload_max: f64,
    /// Your own fdi process instead of `fdi robot`: a program and its arguments, split at
    /// whitespace, speaking wire contract v3 (docs/FDI-CONTRACT.md, "n joints"); the run
    /// appends `--namespace NS --clock C`.
    #[arg(long, value_name = "\"PROGRAM ARGS..\"", conflicts_with_all = ["fdi", "fdi_model"])]
    pub fdi_command: Option<String>,
    /// Do not render OUT/robot.png (tracking error, residual against its band, compensation).
    #[arg(long)]
    pub no_plots: bool,
    /// Serve the run over the Foxglove WebSocket protocol at ADDR (`live --contract v3`).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub live: Option<String>,
    /// Also run the Zenoh bridge (`bridge serve --contract v3`): the v3 state, torque, fdi and
    /// gains on `ftc/<robot>/<namespace>/…` (default: listens on tcp/127.0.0.1:7447, multicast
    /// scouting off).
    #[arg(long)]
    pub bridge: bool,
    /// An argument for the bridge, e.g. --bridge-arg=--robot=arm1 (repeatable; implies
    /// --bridge).
    #[arg(long, allow_hyphen_values = true, value_name = "ARG")]
    pub bridge_arg: Vec<String>,
    /// Swap the fdi at run time: at T s a second `fdi robot` joins the running stack and,
    /// after --swap-warmup, its diagnosis is the one acted on; the first is stopped. Needs
    /// --fdi.
    #[arg(long, value_name = "T")]
    pub swap_at: Option<f64>,
    /// The swapped-in fdi's model (default: the first's): the same robot and rate.
    #[arg(long, value_name = "FILE", requires = "swap_at")]
    pub swap_model: Option<PathBuf>,
    /// Swap in your own fdi process: a program and its arguments, as --fdi-command; the run
    /// appends `--namespace NS --clock C --instance N`.
    #[arg(
        long,
        value_name = "\"PROGRAM ARGS..\"",
        requires = "swap_at",
        conflicts_with = "swap_model"
    )]
    pub swap_command: Option<String>,
    /// How long the swapped-in fdi diagnoses beside the first before it takes over (s); also a
    /// restarted fdi's warm-up, during which the diagnosis in force stays in force.
    #[arg(long, value_name = "S", default_value_t = 0.5)]
    pub swap_warmup: f64,
    /// Restarts of a dead fdi over the run (0: a dead fdi ends the run).
    #[arg(long, value_name = "N", default_value_t = 50)]
    pub fdi_restarts: u32,
    #[command(flatten)]
    pub nz: crate::robot_setup::NuisanceArgs,
}

/// Idle wake of the supervisor's wait: how soon it notices a child that died.
const IDLE_WAKE: Duration = Duration::from_millis(200);
/// With no new tick for this long, the run is stalled.
const STALL: Duration = Duration::from_secs(10);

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
    let mut setup = a.lp.resolve()?;
    let nuisance = a.nz.nuisances(&setup.robot)?;
    let fitted = diagnosis_setup(a, &mut setup)?;
    setup.cfg.plant.nuisance = nuisance;
    let with_fdi = setup.cfg.fdi.is_some() || a.fdi_command.is_some();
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
    let fdi_sub = bus.subscriber::<FdiSampleV3>(Topic::Fdi)?;
    let inbox = bus.listener(Inbox::Supervisor)?;
    let model_path = a.out.join("fdi-model.json");
    if let (Some(m), Some(note)) = (&cfg.fdi, &fitted) {
        fdi::robot_model_file::save(&model_path, m, note).map_err(anyhow::Error::msg)?;
    }
    let mut comp = match cfg.comp {
        Some(c) => {
            let effort: Vec<f64> = robot
                .joints()
                .iter()
                .map(|j| j.effort_limit.unwrap_or(f64::INFINITY))
                .collect();
            Some(RobotComp::new(n, cfg.plant.rate_hz, c, &effort).map_err(anyhow::Error::msg)?)
        }
        None => None,
    };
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
    gains.effort_margin = comp.as_ref().and_then(|c| c.effort_margin()).unwrap_or(0.0);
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
        // The controller, the supervisor, and the fdi: an fdi that joins late would see a gap
        // and restart its observer.
        if with_fdi { "3" } else { "2" }.into(),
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
    pl.extend(crate::robot_setup::nuisance_args(&cfg.plant.nuisance));
    if lockstep {
        pl.push("--await-ack".into());
    }
    // The shipped fdi's command line on a model file, and the swap's (checked before
    // anything starts).
    let shipped_fdi = |model: &std::path::Path| -> anyhow::Result<Vec<String>> {
        let mut f = common(sup_core);
        f.extend(a.lp.model.to_args()?);
        f.extend([
            "--rate".into(),
            format!("{:?}", cfg.plant.rate_hz),
            "--fdi-model".into(),
            std::path::absolute(model)?.display().to_string(),
        ]);
        Ok(f)
    };
    let first_fdi = match (&a.fdi_command, cfg.fdi.is_some()) {
        (None, true) => Some(shipped_fdi(&model_path)?),
        _ => None,
    };
    let mut swap = match a.swap_at {
        Some(_) if !with_fdi => {
            bail!("--swap-at swaps the fdi: it needs --fdi observer or --fdi-command")
        }
        Some(_) => {
            let (program, args) = match (&a.swap_command, &a.swap_model, &first_fdi) {
                (Some(cmd), _, _) => {
                    let (program, mut f) = crate::robot_setup::fdi_command(cmd)?;
                    f.extend(common(None).into_iter().skip(1).take(4));
                    (program, f)
                }
                (None, Some(m), _) => {
                    check_swap_model(m, &setup)?;
                    (spawn::stack_binary("fdi")?, shipped_fdi(m)?)
                }
                (None, None, Some(f)) => (spawn::stack_binary("fdi")?, f.clone()),
                (None, None, None) => bail!(
                    "--swap-at with your own fdi needs --swap-command or --swap-model: the run \
                     has no diagnosis model of its own to start the shipped fdi on"
                ),
            };
            Some(swap_plan(a, &setup, program, args)?)
        }
        None => None,
    };
    let mut kids = Children { list: Vec::new() };
    kids.list.push(ChildProc::spawn(
        "controller",
        &spawn::stack_binary("controller")?,
        &ctl,
        &logs.join("controller.log"),
    )?);
    // The fdi's program and arguments: started now, and again after a death.
    let mut fdi_cmd = match (&a.fdi_command, &first_fdi) {
        (Some(cmd), _) => {
            // A third party's fdi takes the stack's namespace and clock only
            // (docs/FDI-CONTRACT.md).
            let (program, mut f) = crate::robot_setup::fdi_command(cmd)?;
            f.extend(common(None).into_iter().skip(1).take(4));
            Some((program, f))
        }
        (None, Some(f)) => Some((spawn::stack_binary("fdi")?, f.clone())),
        (None, None) => None,
    };
    if let Some((program, f)) = &fdi_cmd {
        kids.list.push(
            ChildProc::spawn("fdi", program, f, &logs.join("fdi.log"))
                .with_context(|| format!("cannot start the fdi {}", program.display()))?,
        );
    }
    let mut restarts = FdiRestarts::new(a.fdi_restarts, a.swap_warmup, cfg.plant.rate_hz);
    // The newest tick answered: by a diagnosis, or on its state while the fdi is down.
    let mut answered: Option<u64> = None;
    let mut cleanup_job: Option<std::thread::JoinHandle<()>> = None;
    // Lockstep: a tick whose acknowledgement waits for the swap's candidate to join.
    let mut held_ack: Option<u64> = None;
    // Outside `kids`: the run does not depend on the view, so its exit is reaped, not watched.
    let mut live = Children { list: Vec::new() };
    if let Some(addr) = &a.live {
        // Every child so far consumes the state, and so does the supervisor.
        let consumers = kids.list.len() + 1;
        let names = robot.joints().iter().map(|j| j.name.as_str());
        let r = cfg.plant.rate_hz;
        let l = crate::robot_live::spawn(&bus, consumers, addr, names, r, sup_core, &logs)?;
        live.list.push(l);
    }
    if a.bridge || !a.bridge_arg.is_empty() {
        // As the view: after the consumers (and the view), before the plant.
        let consumers = kids.list.len() + 1 + live.list.len();
        let names = robot.joints().iter().map(|j| j.name.as_str());
        let (r, extra) = (cfg.plant.rate_hz, &a.bridge_arg);
        let b = crate::robot_live::spawn_bridge(&bus, consumers, names, r, sup_core, extra, &logs)?;
        live.list.push(b);
    }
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
    let mut own = crate::robot_own::own_check(a, &setup)?;
    let mut csv = crate::robot_record::CsvStream::create(&a.out.join("recording.csv"), &setup)?;
    let mut fdis: Vec<FdiSampleV3> = Vec::with_capacity(if with_fdi { ticks as usize } else { 0 });
    let mut log = DiagnosisLog::default();
    let mut comp_peak = [1.0f64; MAX_JOINTS];
    // The factors in force at each tick, for the plot.
    let mut comp_hist: Vec<[f64; MAX_JOINTS]> = Vec::with_capacity(if cfg.comp.is_some() {
        ticks as usize
    } else {
        0
    });
    // The plant's own time base: t_k = k · (1 / rate), bit for bit.
    let dt = 1.0 / cfg.plant.rate_hz;
    let (mut refused, mut first_refusal) = (0u64, None);
    let started = Instant::now();
    let mut last_progress = Instant::now();
    let mut plant_done = false;
    while !signals::termination_requested() {
        let _ = bus::wait(&inbox, IDLE_WAKE);
        let before = states.len() + torques.len();
        while let Ok(Some(s)) = state_sub.receive() {
            match validate_v3::state(&s, n, cfg.plant.rate_hz) {
                Ok(()) if states.len() < states.capacity() => {
                    if let Some(o) = own.as_mut() {
                        o.observe(&s, states.last().map(|p| p.header.tick));
                    }
                    states.push(*s)
                }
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
        while let Ok(Some(f)) = fdi_sub.receive() {
            match validate_v3::fdi(&f, n) {
                Ok(()) if swap.as_mut().is_some_and(|s| !s.acts_on(&f)) => {}
                Ok(()) if !restarts.acts_on(f.header.tick, answered) => {}
                Ok(()) if fdis.len() < fdis.capacity() => {
                    let f = *f;
                    fdis.push(f);
                    let k = f.header.tick;
                    // Not yet answered on its state while the fdi was down (a restarted fdi's
                    // first tick can be one): acknowledged once only.
                    let fresh = answered.is_none_or(|a| k > a);
                    let t = k as f64 * dt;
                    let d = fdi::robot_process::from_sample(&f);
                    log.record(t, &d);
                    // What acts is what the supervisor's own observer finds plausible.
                    let d = match own.as_mut() {
                        Some(o) => o.check.check(t, &d, &o.last),
                        None => d,
                    };
                    if let Some(c) = comp.as_mut() {
                        // The factors in force for τ_k, then the answer to the diagnosis of k,
                        // which the controller applies from k + 1.
                        for (p, &c) in comp_peak.iter_mut().zip(c.comp()) {
                            *p = p.max(c);
                        }
                        if fresh && comp_hist.len() < comp_hist.capacity() {
                            comp_hist.push(gains.comp);
                        }
                        gains.comp[..n].copy_from_slice(c.update(t, &d));
                    }
                    let held = swap.as_ref().is_some_and(|s| s.holds(k));
                    if (comp.is_some() || lockstep) && fresh && !held {
                        gains.header = header_v3(k);
                        gains.seq += 1;
                        gains.effective_tick = k + 1;
                        gains_out.send(gains).map_err(anyhow::Error::msg)?;
                    }
                    if held && fresh {
                        held_ack = Some(k);
                    }
                    if fresh {
                        answered = Some(k);
                    }
                    if let Some(sw) = swap.as_mut().filter(|s| s.retire_due(k)) {
                        // The candidate's diagnosis acts from here: the first fdi goes, and
                        // is reaped at the end (SIGTERM now, no wait inside the loop).
                        if let Some(i) = kids.list.iter().position(|c| c.name == "fdi") {
                            let first = kids.list.remove(i);
                            first.signal(libc::SIGTERM);
                            sw.retired = Some(first);
                        }
                        // From here the candidate is the fdi: restarted, if it dies, as itself.
                        if let Some(c) = kids.list.iter_mut().find(|c| c.name == "fdi-b") {
                            c.name = "fdi".into();
                        }
                        fdi_cmd = Some(sw.command());
                    }
                }
                Ok(()) => {}
                Err(e) => {
                    refused += 1;
                    first_refusal.get_or_insert(e);
                }
            }
        }
        // Without an fdi the acknowledgement of tick k is due once state k is here.
        if lockstep && !with_fdi {
            if let Some(s) = states.last() {
                let k = s.header.tick;
                if gains.effective_tick <= k {
                    gains.header = header_v3(k);
                    gains.effective_tick = k + 1;
                    gains_out.send(gains).map_err(anyhow::Error::msg)?;
                }
            }
        }
        if restarts.down() {
            // No diagnosis to act on: the compensation in force stays, and in lockstep each
            // tick is acknowledged on its state.
            let new = states
                .iter()
                .rev()
                .take_while(|s| answered.is_none_or(|a| s.header.tick > a))
                .count();
            for s in &states[states.len() - new..] {
                let k = s.header.tick;
                restarts.missing_ticks += 1;
                if comp.is_some() && comp_hist.len() < comp_hist.capacity() {
                    comp_hist.push(gains.comp);
                }
                if lockstep {
                    gains.header = header_v3(k);
                    gains.seq += 1;
                    gains.effective_tick = k + 1;
                    gains_out.send(gains).map_err(anyhow::Error::msg)?;
                }
                answered = Some(k);
            }
            if restarts.start_due() {
                // The dead process's node is cleaned before the new one starts, on a thread of
                // its own: the cleanup takes 14–22 ms here, a third of what the subscriber
                // buffers hold at 1 kHz (with buffers of 16 it lost states). The new process is
                // spawned from this thread, whose exit its PR_SET_PDEATHSIG is tied to.
                let ns = a.namespace.clone();
                cleanup_job = Some(std::thread::spawn(move || {
                    if let Ok(b) = Bus::new(&ns, "supervisor-cleanup") {
                        b.try_cleanup_dead_nodes();
                    }
                }));
                restarts.started();
            }
        }
        if cleanup_job.as_ref().is_some_and(|j| j.is_finished()) {
            let _ = cleanup_job.take().map(|j| j.join());
            let (program, f) = fdi_cmd.as_ref().expect("an fdi that died");
            kids.list
                .push(ChildProc::spawn("fdi", program, f, &logs.join("fdi.log"))?);
        }
        if let (Some(k), Some(sw)) = (held_ack, swap.as_ref()) {
            if !sw.holds(k) {
                gains.header = header_v3(k);
                gains.seq += 1;
                gains.effective_tick = k + 1;
                gains_out.send(gains).map_err(anyhow::Error::msg)?;
                held_ack = None;
            }
        }
        if let Some(sw) = swap.as_mut() {
            if sw.holding() {
                // The stack waits for the candidate on purpose (see `never_joined`).
                last_progress = Instant::now();
            }
            if states.last().is_some_and(|s| sw.due(s.t)) {
                if lockstep {
                    sw.hold_from(answered.map_or(0, |a| a + 1));
                }
                let (program, args) = sw.start();
                kids.list.push(
                    ChildProc::spawn("fdi-b", &program, &args, &logs.join("fdi-b.log"))
                        .with_context(|| format!("cannot start the fdi {}", program.display()))?,
                );
            }
            if sw.never_joined() {
                let tail = kids.list.iter().find(|c| c.name == "fdi-b");
                bail!(
                    "the swapped-in fdi diagnosed no tick within {} s of its start; its log \
                     ends:\n{}",
                    crate::robot_swap::JOIN_TIMEOUT.as_secs(),
                    tail.map(|c| c.log_tail(8)).unwrap_or_default()
                );
            }
        }
        if states.len() + torques.len() > before {
            last_progress = Instant::now();
            csv.follow(&setup, &states, &torques, false)?;
        }
        if plant_done {
            break;
        }
        let mut dead_fdi = None;
        for (i, c) in kids.list.iter_mut().enumerate() {
            if let Some(st) = c.poll_exit() {
                let tick = states.last().map_or(0, |s| s.header.tick);
                if c.name == "plant" && st.success() {
                    // One more pass drains what it published last.
                    plant_done = true;
                } else if c.name == "fdi" && restarts.died(tick, spawn::describe(&st)) {
                    eprintln!(
                        "supervisor: the fdi exited ({}) at tick {tick}; restarting it",
                        spawn::describe(&st)
                    );
                    dead_fdi = Some(i);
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
        if let Some(i) = dead_fdi {
            kids.list.remove(i);
        }
        if last_progress.elapsed() > STALL {
            bail!(
                "no tick for {} s after {} ticks: the plant's log ends:\n{}",
                STALL.as_secs(),
                states.len(),
                kids.list
                    .iter()
                    .find(|c| c.name == "plant")
                    .map(|p| p.log_tail(8))
                    .unwrap_or_default()
            );
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    let interrupted = signals::termination_requested();
    drop(kids);
    if let Some(first) = swap.as_mut().and_then(|s| s.retired.as_mut()) {
        first.terminate(Duration::from_secs(2));
    }
    drop(live);
    bus.try_cleanup_dead_nodes();
    if let Some(e) = first_refusal {
        eprintln!("supervisor: refused {refused} samples; the first: {e}");
    }
    let diagnosis = with_fdi.then(|| {
        log.finish(
            comp_peak[..n].to_vec(),
            comp.as_ref().map_or((0, 0), |c| {
                (
                    c.guard_ticks().0,
                    torques.last().map_or(0, |t| t.comp_bounded),
                )
            }),
        )
    });
    let mut r = figures(&setup, a.clock, ticks, &states, &torques, wall_s);
    if let Some(d) = &diagnosis {
        let mut dr = diagnosis_report(&setup, d, fitted.clone().unwrap_or_default(), &fdis);
        if let Some(o) = &own {
            let (ticks, first) = o.check.vetoes();
            dr.own_check_vetoed_ticks = Some(ticks);
            dr.own_check_first_veto = first.map(|(t, j)| (t, j + 1));
        }
        r.diagnosis = Some(dr);
        r.swap = swap.as_ref().map(RobotSwap::report);
        r.fdi_missing_ticks = Some(restarts.missing_ticks);
        r.restarts = restarts.records.clone();
        let mut lat: Vec<u64> = fdis
            .iter()
            .filter(|f| f.state_stamp_ns > 0)
            .map(|f| f.header.stamp_ns.saturating_sub(f.state_stamp_ns))
            .collect();
        r.state_to_fdi_us = percentiles_us(&mut lat);
        let mut c: Vec<u64> = fdis.iter().map(|f| f.compute_ns).collect();
        r.fdi_compute_us = percentiles_us(&mut c);
    }
    std::fs::write(
        a.out.join("report.json"),
        serde_json::to_string_pretty(&r)? + "\n",
    )?;
    csv.follow(&setup, &states, &torques, true)?;
    let names: Vec<String> = setup
        .robot
        .joints()
        .iter()
        .map(|j| j.name.clone())
        .collect();
    report::robot_bag::write_robot_bag_with(
        &a.out.join("recording.mcap"),
        &names,
        &crate::robot_record::trace_of(n, &states, &torques),
        Some(&report::robot_bag_truth::GroundTruth::of_run(
            setup.robot.name(),
            &names,
            &setup.cfg,
        )),
    )?;
    print!("{}", render(&setup, &r));
    if let (Some(d), Some(note), Some(_)) = (&diagnosis, &fitted, &setup.cfg.fdi) {
        print!(
            "{}",
            crate::robot_sim_cli::render_diagnosis(&setup.robot, &setup.cfg, d, note)
        );
    } else if let Some(d) = &diagnosis {
        print!("{}", crate::robot_own::own_fdi_lines(&setup, d));
    }
    if !a.no_plots {
        let png = a.out.join("robot.png");
        let trace = crate::robot_record::plot_trace(&setup, &states, &torques, &fdis, &comp_hist);
        // The swap as it happened, for the plot to mark (the in-process loop's plan).
        let report = swap.as_ref().map(RobotSwap::report);
        if let (Some(join_tick), Some(switch_tick), Some(model)) = (
            report.as_ref().and_then(|r| r.join_tick),
            report.as_ref().and_then(|r| r.switch_tick),
            setup.cfg.fdi.clone(),
        ) {
            setup.cfg.swap = Some(sim::robot_loop::RobotSwapPlan {
                join_tick,
                switch_tick,
                model,
            });
        }
        crate::robot_sim_cli::plot(&png, &setup.robot, &setup.cfg, diagnosis.as_ref(), &trace)?;
    }
    println!(
        "report: {}, recording: {} and {} (a ROS 2 bag)",
        a.out.join("report.json").display(),
        a.out.join("recording.csv").display(),
        a.out.join("recording.mcap").display()
    );
    if interrupted {
        // exit() runs no destructor: the ports and the node go first, or the node is left
        // behind in the namespace (iceoryx2 removes it when its last handle drops).
        drop((state_sub, torque_sub, gains_out, fdi_sub, inbox, bus));
        // As `supervisor run`: an operator's stop is a clean end, told apart by the exit code.
        eprintln!(
            "supervisor: stopped by {} after {} of {ticks} ticks",
            r.ended_by,
            states.len()
        );
        std::process::exit(130);
    }
    if (states.len() as u64) < ticks {
        bail!("the supervisor saw {} of {ticks} ticks", states.len());
    }
    Ok(())
}

/// The diagnosis of `--fdi`, put into the loop's configuration (which the in-process loop
/// would run with). Returns what the bands were fitted on.
fn diagnosis_setup(a: &RunArgs, setup: &mut Setup) -> anyhow::Result<Option<String>> {
    if a.fdi_command.is_some() {
        if a.nz.diagnosis_options() {
            bail!("--contact-max and --friction-adapt set the shipped diagnosis; --fdi-command runs your own");
        }
        setup.cfg.comp = crate::robot_setup::comp_config(a.comp, a.guard)?;
        return Ok(Some("its own (--fdi-command)".into()));
    }
    crate::robot_setup::apply_diagnosis_with(
        &crate::robot_setup::DiagnosisArgs {
            fdi: a.fdi.as_deref(),
            fdi_model: a.fdi_model.as_deref(),
            save_model: None,
            calibration_runs: a.calibration_runs,
            mass_spread: 0.0,
            payload_max: a.payload_max,
            comp: a.comp,
            guard: a.guard,
        },
        &a.nz,
        &setup.robot,
        &mut setup.cfg,
    )
}

/// The swap `--swap-at` asks for, with the candidate's program and arguments.
fn swap_plan(
    a: &RunArgs,
    setup: &Setup,
    program: PathBuf,
    args: Vec<String>,
) -> anyhow::Result<RobotSwap> {
    let at = a.swap_at.expect("a swap");
    let duration = setup.cfg.duration_s;
    if !(at.is_finite() && at > 0.0 && at < duration) {
        bail!("--swap-at {at}: not a time within the run (0 to {duration} s)");
    }
    if !(a.swap_warmup.is_finite() && a.swap_warmup >= 0.0) {
        bail!("--swap-warmup {}: not a duration", a.swap_warmup);
    }
    let rate = setup.cfg.plant.rate_hz;
    Ok(RobotSwap::new(at, a.swap_warmup, rate, program, args))
}

/// `--swap-model`: a robot-observer model of this robot at this rate.
fn check_swap_model(m: &std::path::Path, setup: &Setup) -> anyhow::Result<()> {
    let (model, _) = fdi::robot_model_file::load(m).map_err(anyhow::Error::msg)?;
    model
        .check(&setup.robot, setup.cfg.plant.rate_hz)
        .map_err(|e| anyhow::anyhow!("--swap-model {}: {e}", m.display()))
}
