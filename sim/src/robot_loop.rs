//! The closed loop for any arm from its URDF, in one process: the n-joint plant and the n-joint
//! CT-PID called once per tick at the run's rate, with per-joint tracking figures. The step
//! functions are the ones a multiprocess stack for n joints would drive. Optionally the n-joint
//! momentum diagnosis (`fdi::robot_observer`) watches the loop and the `comp` rule
//! (`ftc::robot_comp`) acts on its isolation. Order within tick k, as in the stack's lockstep
//! (`supervisor robot run`): the fdi sees state k and the torque held over tick k − 1, the
//! controller computes τ_k and the compensation in force (the rule's answer to tick k − 1)
//! multiplies it, then the rule takes the diagnosis of tick k.

// The loops index several per-joint arrays by joint number.
#![allow(clippy::needless_range_loop)]

use crate::diagnosis_log::DiagnosisLog;
use controller::robot_law::{RobotCtPid, RobotGains, RobotTrajectory};
use fdi::robot_observer::{RobotDiagnosis, RobotObserver, RobotObserverModel};
use ftc::robot_comp::{RobotComp, RobotCompConfig};
use plant::robot_plant::{RobotPlant, RobotPlantConfig};
use robot::{Robot, MAX_JOINTS};

#[derive(Debug, Clone)]
pub struct RobotLoopConfig {
    pub plant: RobotPlantConfig,
    pub trajectory: RobotTrajectory,
    pub gains: RobotGains,
    pub duration_s: f64,
    /// Tracking figures are split at this time (s), e.g. a fault's onset (None: one window).
    pub split_s: Option<f64>,
    /// The start transient left out of the figures (s).
    pub settle_s: f64,
    /// The diagnosis watching the loop (None: none).
    pub fdi: Option<RobotObserverModel>,
    /// The compensation acting on the diagnosis (needs `fdi`).
    pub comp: Option<RobotCompConfig>,
    /// Keep every tick's tracking error, residual and compensation ([`RobotTrace`]), for plots.
    pub trace: bool,
    /// A second diagnosis swapped in at run time (needs `fdi`): what `supervisor robot run
    /// --swap-at` does with two processes.
    pub swap: Option<RobotSwapPlan>,
}

/// A runtime swap of the diagnosis, by the ticks it happened at: the candidate starts on the
/// state of `join_tick` (with no torque before it: its observer starts there, as a process
/// joining a running stack does), and from `switch_tick` on its diagnosis is the one the loop
/// records and the rule acts on; the first diagnosis stops there.
#[derive(Debug, Clone)]
pub struct RobotSwapPlan {
    pub join_tick: u64,
    pub switch_tick: u64,
    pub model: RobotObserverModel,
}

/// Per tick, joint-major rows of n values: what the plots of a run draw.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RobotTrace {
    pub t: Vec<f64>,
    /// q_d − q (rad or m).
    pub e: Vec<Vec<f64>>,
    /// The diagnosis's momentum residual (N·m or N; empty without a diagnosis).
    pub r: Vec<Vec<f64>>,
    /// The compensation factor in force (empty without `comp`).
    pub comp: Vec<Vec<f64>>,
    /// The measured state at the tick (rad or m, rad/s or m/s).
    pub q: Vec<Vec<f64>>,
    pub qd: Vec<Vec<f64>>,
    /// The command sent for the tick, after any compensation (N·m or N).
    pub tau: Vec<Vec<f64>>,
    /// The torque the drives delivered over the tick (after the limit and the faults).
    pub effort: Vec<Vec<f64>>,
}

/// What the diagnosis did over a run.
#[derive(Debug, Clone, PartialEq)]
pub struct DiagnosisRun {
    /// Every alarm's time (s): one per fault episode on a good diagnosis.
    pub alarms_s: Vec<f64>,
    /// Every isolation: (time s, 0-based joint, α̂ at the end of that isolation or of the run).
    pub isolations: Vec<(f64, usize, f64)>,
    /// Per isolation: the fit's R² at its end, and its lowest from 0.5 s after the isolation.
    pub fits: Vec<(f64, f64)>,
    /// The comp guard's (ticks an isolation was held back, ticks a command was bounded).
    pub guard_ticks: (u64, u64),
    /// Largest compensation factor per joint (1 without `comp`).
    pub comp_peak: Vec<f64>,
    /// Every payload change the diagnosis recognized: (time s, payload it then believed, kg).
    pub payload_changes: Vec<(f64, f64)>,
    /// Every contact the diagnosis recognized: (time s, fitted tip force N, when it ended).
    pub contacts: Vec<(f64, [f64; 3], Option<f64>)>,
}

/// RMS and peak of |q_d − q| per joint over a window (rad or m).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tracking {
    pub rms: Vec<f64>,
    pub peak: Vec<f64>,
    pub ticks: u64,
}

#[derive(Debug, Clone)]
pub struct RobotRun {
    pub ticks: u64,
    pub before: Tracking,
    /// From `split_s` on (empty without a split).
    pub after: Tracking,
    /// Mean wall time of one tick's plant + controller (ns): a figure, not a bound.
    pub step_ns: f64,
    /// Largest |τ| the controller commanded, per joint.
    pub tau_peak: Vec<f64>,
    pub diagnosis: Option<DiagnosisRun>,
    pub trace: Option<RobotTrace>,
}

/// RMS and peak of the tracking error as ticks come: one accumulation for the in-process loop
/// and the multiprocess run (`supervisor robot run`), so their figures agree to the bit.
pub struct TrackingAcc {
    sq: [f64; MAX_JOINTS],
    peak: [f64; MAX_JOINTS],
    ticks: u64,
}

impl Default for TrackingAcc {
    fn default() -> Self {
        Self::new()
    }
}

impl TrackingAcc {
    pub fn new() -> Self {
        Self {
            sq: [0.0; MAX_JOINTS],
            peak: [0.0; MAX_JOINTS],
            ticks: 0,
        }
    }
    pub fn add(&mut self, e: &[f64]) {
        for (j, e) in e.iter().enumerate() {
            self.sq[j] += e * e;
            self.peak[j] = self.peak[j].max(e.abs());
        }
        self.ticks += 1;
    }
    pub fn done(&self, n: usize) -> Tracking {
        let k = self.ticks.max(1) as f64;
        Tracking {
            rms: (0..n).map(|j| (self.sq[j] / k).sqrt()).collect(),
            peak: self.peak[..n].to_vec(),
            ticks: self.ticks,
        }
    }
}

/// Runs the loop: `truth` is the arm the plant integrates, `nominal` the model the controller
/// is given (the same robot, or one with other masses). The arm starts on its reference
/// (q_d(0), q̇_d(0)), so the figures measure tracking, not the decay of a start error.
pub fn run_robot(truth: Robot, nominal: Robot, cfg: &RobotLoopConfig) -> Result<RobotRun, String> {
    run_robot_probed(truth, nominal, cfg, |_, _| {})
}

/// [`run_robot`], calling `probe(t, diagnosis)` on every tick the diagnosis runs (calibration
/// collects the healthy residual this way).
pub fn run_robot_probed(
    truth: Robot,
    nominal: Robot,
    cfg: &RobotLoopConfig,
    mut probe: impl FnMut(f64, &RobotDiagnosis),
) -> Result<RobotRun, String> {
    if truth.dof() != nominal.dof() {
        return Err(format!(
            "the plant's robot has {} joints, the controller's {}",
            truth.dof(),
            nominal.dof()
        ));
    }
    if !(cfg.duration_s.is_finite() && cfg.duration_s > 0.0) {
        return Err(format!(
            "duration {} s is not a positive time",
            cfg.duration_s
        ));
    }
    let n = truth.dof();
    let mut fdi = match &cfg.fdi {
        Some(m) => Some(RobotObserver::new(
            nominal.clone(),
            m.clone(),
            cfg.plant.rate_hz,
        )?),
        None => None,
    };
    let mut candidate = match (&cfg.swap, &fdi) {
        (Some(p), Some(_)) if p.switch_tick >= p.join_tick => Some(RobotObserver::new(
            nominal.clone(),
            p.model.clone(),
            cfg.plant.rate_hz,
        )?),
        (Some(p), Some(_)) => {
            return Err(format!(
                "a swap cannot switch (tick {}) before its candidate joins (tick {})",
                p.switch_tick, p.join_tick
            ))
        }
        (Some(_), None) => return Err("a swap needs a diagnosis (fdi) to swap out".into()),
        (None, _) => None,
    };
    let mut comp = match (cfg.comp, &fdi) {
        (Some(c), Some(_)) => {
            let effort: Vec<f64> = nominal
                .joints()
                .iter()
                .map(|j| j.effort_limit.unwrap_or(f64::INFINITY))
                .collect();
            Some(RobotComp::new(n, cfg.plant.rate_hz, c, &effort)?)
        }
        (Some(_), None) => return Err("the comp rule needs a diagnosis (fdi) to act on".into()),
        (None, _) => None,
    };
    let mut ctl = RobotCtPid::new(
        nominal,
        cfg.plant.rate_hz,
        cfg.trajectory.clone(),
        &cfg.gains,
    )?;
    let mut pc = cfg.plant.clone();
    if cfg.trajectory.home.len() == n {
        (pc.q0, pc.qd0) = (0..n)
            .map(|j| {
                let (q, qd, _) = cfg.trajectory.eval(j, 0.0);
                (q, qd)
            })
            .unzip();
    }
    let mut plant = RobotPlant::new(truth, &pc).map_err(|e| e.to_string())?;
    let ticks = (cfg.duration_s * cfg.plant.rate_hz).round() as u64;
    let (mut before, mut after) = (TrackingAcc::new(), TrackingAcc::new());
    let (mut tau, mut q_ref, mut e) = ([0.0; MAX_JOINTS], [0.0; MAX_JOINTS], [0.0; MAX_JOINTS]);
    let mut tau_peak = [0.0f64; MAX_JOINTS];
    let mut comp_peak = [1.0f64; MAX_JOINTS];
    let mut log = DiagnosisLog::default();
    // Allocated up front: a traced run grows no vector inside the loop.
    let cap = if cfg.trace { ticks as usize } else { 0 };
    let mut trace = RobotTrace {
        t: Vec::with_capacity(cap),
        e: (0..n).map(|_| Vec::with_capacity(cap)).collect(),
        r: (0..n).map(|_| Vec::with_capacity(cap)).collect(),
        comp: (0..n).map(|_| Vec::with_capacity(cap)).collect(),
        q: (0..n).map(|_| Vec::with_capacity(cap)).collect(),
        qd: (0..n).map(|_| Vec::with_capacity(cap)).collect(),
        tau: (0..n).map(|_| Vec::with_capacity(cap)).collect(),
        effort: (0..n).map(|_| Vec::with_capacity(cap)).collect(),
    };
    let start = std::time::Instant::now();
    for k in 0..ticks {
        let t = plant.time();
        let tau_prev = (k > 0).then_some(&tau[..n]);
        let swapped = cfg.swap.as_ref().is_some_and(|p| k >= p.switch_tick);
        let mut acted = match fdi.as_mut() {
            Some(f) if !swapped => Some(f.step(t, plant.q_measured(), plant.qd(), tau_prev)),
            _ => None,
        };
        if let (Some(c), Some(p)) = (candidate.as_mut(), &cfg.swap) {
            if k >= p.join_tick {
                let tau_prev = tau_prev.filter(|_| k > p.join_tick);
                let d = c.step(t, plant.q_measured(), plant.qd(), tau_prev);
                if swapped {
                    acted = Some(d);
                }
            }
        }
        if let Some(d) = acted {
            probe(t, &d);
            log.record(t, &d);
        }
        ctl.step(
            t,
            plant.q_measured(),
            plant.qd(),
            &mut tau[..n],
            &mut q_ref[..n],
        );
        if let Some(c) = comp.as_mut() {
            c.apply(&mut tau[..n]);
            for (j, &f) in c.comp().iter().enumerate() {
                comp_peak[j] = comp_peak[j].max(f);
                if cfg.trace {
                    trace.comp[j].push(f);
                }
            }
            // The rule's answer to the diagnosis of tick k acts from tick k + 1: in the stack
            // the controller answers state k while the fdi and the supervisor are still at it.
            c.update(t, log.last());
        }
        for j in 0..n {
            e[j] = q_ref[j] - plant.q_measured()[j];
            tau_peak[j] = tau_peak[j].max(tau[j].abs());
        }
        if cfg.trace {
            trace.t.push(t);
            for j in 0..n {
                trace.e[j].push(e[j]);
                trace.q[j].push(plant.q_measured()[j]);
                trace.qd[j].push(plant.qd()[j]);
                trace.tau[j].push(tau[j]);
                // What the drives delivered over the tick that ended here (0 before the first),
                // as a joint state reports its effort.
                trace.effort[j].push(plant.tau_applied()[j]);
                if fdi.is_some() {
                    trace.r[j].push(log.last().r[j]);
                }
            }
        }
        if t >= cfg.settle_s {
            match cfg.split_s {
                Some(s) if t >= s => after.add(&e[..n]),
                _ => before.add(&e[..n]),
            }
        }
        plant.advance(&tau[..n]);
    }
    let step_ns = start.elapsed().as_nanos() as f64 / ticks.max(1) as f64;
    Ok(RobotRun {
        ticks,
        before: before.done(n),
        after: after.done(n),
        step_ns,
        tau_peak: tau_peak[..n].to_vec(),
        diagnosis: fdi.map(|_| {
            log.finish(
                comp_peak[..n].to_vec(),
                comp.as_ref().map_or((0, 0), |c| c.guard_ticks()),
            )
        }),
        trace: cfg.trace.then(|| {
            trace.r.retain(|r| !r.is_empty());
            trace.comp.retain(|c| !c.is_empty());
            trace
        }),
    })
}
