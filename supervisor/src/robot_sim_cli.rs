//! `supervisor robot sim`: any URDF arm in the in-process closed loop (the n-joint plant and
//! CT-PID at the chosen rate), with per-joint tracking before and after an injected fault and
//! the loop's cost per tick; with `--fdi observer` the n-joint momentum diagnosis, its bands
//! fitted first on healthy runs of the same arm under other uncertainty seeds, and with `--comp`
//! the compensation acting on its isolation.

use crate::robot_cli::{load, ModelArgs};
use anyhow::{bail, Context};
use controller::robot_law::{RobotGains, RobotTrajectory};
use fdi::robot_observer::RobotObserverModel;
use ftc::robot_comp::{RobotCompConfig, RobotGuardConfig};
use plant::robot_plant::{JointFault, RobotPlantConfig, TipPayload};
use robot::{JointKind, Robot};
use sim::robot_calibrate::{calibrate_observer, calibrate_observer_on};
use sim::robot_loop::{run_robot, RobotLoopConfig};
use sim::robot_population::draw;
use std::fmt::Write as _;

#[derive(Debug, Clone, clap::Args)]
pub struct SimArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Tick rate (Hz), 50 to 1000.
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Simulated time (s).
    #[arg(long, default_value_t = 10.0)]
    pub duration: f64,
    /// Home pose, one value per joint, comma-separated (default: the middle of each joint's
    /// limits, 0 for a continuous joint).
    #[arg(long, value_name = "Q1,..,QN", allow_hyphen_values = true)]
    pub home: Option<String>,
    /// Reference per joint around home, comma-separated `shape:amp:omega[:phase]` or `hold`
    /// (default: sin with a quarter of each joint's half range, at most 0.3 rad, ω 0.5 + 0.1·j).
    #[arg(long, value_name = "SPEC,..", allow_hyphen_values = true)]
    pub traj: Option<String>,
    /// A torque loss `JOINT:ALPHA@T` (joint 1-based), repeatable.
    #[arg(long = "fault", value_name = "J:ALPHA@T")]
    pub faults: Vec<String>,
    /// Gain preset for every joint: damped or paper-literal.
    #[arg(long, default_value = "damped")]
    pub gains: String,
    /// Eq. (8)'s uncertainty bound (0: the plant is the nominal model).
    #[arg(long, default_value_t = 0.05)]
    pub uncertainty: f64,
    /// Seed of eq. (8)'s uncertainty draw for this run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Diagnosis watching the loop: `observer` (the generalized-momentum residual, the n-joint
    /// method). M-ANFIS and cusum are two-joint methods of the paper's arm.
    #[arg(long, value_name = "METHOD")]
    pub fdi: Option<String>,
    /// Healthy runs the diagnosis's bands are fitted on (seeds after --seed).
    #[arg(long, default_value_t = 5)]
    pub calibration_runs: u64,
    /// Compensate the isolated joint's torque loss (τ_j / (1 − α̂_j), ramped); needs --fdi.
    #[arg(long)]
    pub comp: bool,
    /// Guard the compensation: an isolation acts only while f̂ = α̂·τ fits its missing torque
    /// (R² ≥ 0.9), and a compensated command stops at 90 % of the effort limit.
    #[arg(long)]
    pub guard: bool,
    /// Use the diagnosis model in FILE (written by --save-model) instead of fitting bands; it
    /// must name this robot, URDF and rate.
    #[arg(long, value_name = "FILE")]
    pub fdi_model: Option<std::path::PathBuf>,
    /// Write the fitted diagnosis model to FILE (JSON: robot, URDF CRC-32, rate, bands).
    #[arg(long, value_name = "FILE")]
    pub save_model: Option<std::path::PathBuf>,
    /// The arm picks up a point mass of KG at its tip at time T (s): no fault, other dynamics.
    #[arg(long, value_name = "KG@T", allow_hyphen_values = true)]
    pub payload: Option<String>,
    /// Instances of the arm: every body's mass and inertia scaled by its own factor in
    /// [1 − S, 1 + S]. With S > 0 the bands are fitted on --calibration-runs train instances
    /// (seeds 100, 101, …) instead of the URDF's arm.
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    pub mass_spread: f64,
    /// Drive instance SEED of that population instead of the URDF's arm (the controller and
    /// the diagnosis keep the URDF's model).
    #[arg(long, value_name = "SEED")]
    pub instance: Option<u64>,
    /// Write the run as a ROS 2 bag (MCAP): /joint_states and /effort_command with the URDF's
    /// joint names, stamped in simulated time.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<std::path::PathBuf>,
    /// Write a PNG of the run (tracking error, residual against its band, compensation, with the
    /// events) to FILE.
    #[arg(long, value_name = "FILE.png")]
    pub plot: Option<std::path::PathBuf>,
    /// Let the diagnosis tell a payload change of up to KG from a joint fault (0: off).
    #[arg(
        long,
        value_name = "KG",
        default_value_t = 0.0,
        allow_hyphen_values = true
    )]
    pub payload_max: f64,
}

fn parse_payload(s: &str) -> anyhow::Result<TipPayload> {
    let bad = || format!("--payload '{s}' is not KG@T (e.g. 0.6@5)");
    let (m, t) = s.split_once('@').with_context(bad)?;
    Ok(TipPayload {
        mass_kg: m.parse().ok().with_context(bad)?,
        com: [0.0; 3],
        start_s: t.parse().ok().with_context(bad)?,
    })
}

/// Band widening of the n-joint calibration: half the healthy band's width on each side, at
/// least 0.05 N·m (a joint that barely moves has a band too thin for model error).
const BAND_MARGIN: f64 = 0.5;
const BAND_FLOOR: f64 = 0.05;
/// The first seed of the train instances the bands are fitted on under --mass-spread.
const TRAIN_INSTANCES: u64 = 100;

fn parse_fault(s: &str) -> anyhow::Result<JointFault> {
    let bad = || format!("--fault '{s}' is not JOINT:ALPHA@T (e.g. 4:0.5@3)");
    let (ja, t) = s.split_once('@').with_context(bad)?;
    let (j, a) = ja.split_once(':').with_context(bad)?;
    let joint: usize = j.parse().ok().filter(|j| *j >= 1).with_context(bad)?;
    Ok(JointFault {
        joint: joint - 1,
        alpha: a.parse().ok().with_context(bad)?,
        start_s: t.parse().ok().with_context(bad)?,
    })
}

fn default_home(r: &Robot) -> Vec<f64> {
    r.joints()
        .iter()
        .map(|j| match j.kind {
            JointKind::Continuous => 0.0,
            _ => 0.5 * (j.lower + j.upper),
        })
        .collect()
}

fn default_traj(r: &Robot) -> Vec<String> {
    r.joints()
        .iter()
        .enumerate()
        .map(|(i, j)| {
            let half = match j.kind {
                JointKind::Continuous => f64::INFINITY,
                _ => 0.5 * (j.upper - j.lower),
            };
            format!("sin:{}:{}", (0.25 * half).min(0.3), 0.5 + 0.1 * i as f64)
        })
        .collect()
}

pub fn run(a: &SimArgs) -> anyhow::Result<()> {
    let robot = load(&a.model)?;
    let n = robot.dof();
    let home = match &a.home {
        Some(s) => s
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| anyhow::anyhow!("--home '{s}': {e}"))?,
        None => default_home(&robot),
    };
    if home.len() != n {
        bail!(
            "--home has {} values for the {n}-joint robot '{}'",
            home.len(),
            robot.name()
        );
    }
    let specs: Vec<String> = match &a.traj {
        Some(s) => s.split(',').map(|x| x.trim().to_string()).collect(),
        None => default_traj(&robot),
    };
    let specs: Vec<&str> = specs.iter().map(|s| s.as_str()).collect();
    let trajectory =
        RobotTrajectory::parse(&home, &specs).map_err(|e| anyhow::anyhow!("--traj: {e}"))?;
    let preset = controller::Gains::preset(&a.gains)
        .with_context(|| format!("--gains '{}': damped or paper-literal", a.gains))?;
    let faults = a
        .faults
        .iter()
        .map(|s| parse_fault(s))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let payload = a.payload.as_deref().map(parse_payload).transpose()?;
    let split_s = faults
        .iter()
        .map(|f| f.start_s)
        .chain(payload.map(|p| p.start_s))
        .reduce(f64::min);
    let mut plant = RobotPlantConfig::at(a.rate, &home);
    plant.uncertainty_bound = a.uncertainty;
    plant.uncertainty_seed = a.seed;
    plant.faults = faults;
    plant.payload = payload;
    let mut cfg = RobotLoopConfig {
        plant,
        trajectory,
        gains: RobotGains::uniform(n, &preset),
        duration_s: a.duration,
        split_s,
        settle_s: 1.0f64.min(0.25 * a.duration),
        fdi: None,
        comp: None,
        trace: false,
    };
    let mut fitted = None;
    match a.fdi.as_deref() {
        None if a.comp => bail!("--comp acts on a diagnosis: add --fdi observer"),
        None if a.fdi_model.is_some() || a.save_model.is_some() || a.payload_max != 0.0 => {
            bail!(
                "--fdi-model, --save-model and --payload-max belong to a diagnosis: add --fdi \
                 observer"
            )
        }
        None => {}
        Some("observer") => {
            let model = match &a.fdi_model {
                Some(path) => {
                    if a.save_model.is_some() {
                        bail!("--save-model writes fitted bands; with --fdi-model none are fitted");
                    }
                    let (m, note) =
                        fdi::robot_model_file::load(path).map_err(anyhow::Error::msg)?;
                    m.check(&robot, a.rate)
                        .map_err(|e| anyhow::anyhow!("--fdi-model {}: {e}", path.display()))?;
                    fitted = Some(format!("from {} ({note})", path.display()));
                    m
                }
                None => {
                    let (m, note) = fit(a, &robot, &cfg)?;
                    if let Some(path) = &a.save_model {
                        fdi::robot_model_file::save(path, &m, &note).map_err(anyhow::Error::msg)?;
                    }
                    fitted = Some(note);
                    m
                }
            };
            let mut model = model;
            model.payload_max_kg = a.payload_max;
            model
                .check(&robot, a.rate)
                .map_err(|e| anyhow::anyhow!("--payload-max: {e}"))?;
            cfg.fdi = Some(model);
            if a.guard && !a.comp {
                bail!("--guard guards the compensation: add --comp");
            }
            cfg.comp = a.comp.then(|| RobotCompConfig {
                guard: a.guard.then(RobotGuardConfig::default),
                ..Default::default()
            });
        }
        Some(m @ ("manfis" | "cusum")) => bail!(
            "--fdi {m}: a two-joint method of the paper's arm; on an n-joint robot use \
             --fdi observer"
        ),
        Some(m) => bail!("--fdi '{m}': unknown; the n-joint method is 'observer'"),
    }
    cfg.trace = a.plot.is_some() || a.record.is_some();
    if !(0.0..1.0).contains(&a.mass_spread) {
        bail!("--mass-spread {} is outside [0, 1)", a.mass_spread);
    }
    let truth = match a.instance {
        Some(seed) => {
            if a.mass_spread <= 0.0 {
                bail!("--instance {seed} needs a population: add --mass-spread S (e.g. 0.1)");
            }
            let train = TRAIN_INSTANCES..TRAIN_INSTANCES + a.calibration_runs;
            if a.fdi.is_some() && train.contains(&seed) {
                bail!(
                    "--instance {seed} is one the bands are fitted on (train instances {}–{}): \
                     choose another",
                    train.start,
                    train.end - 1
                );
            }
            let i = draw(&robot, seed, a.mass_spread).map_err(anyhow::Error::msg)?;
            let scales: Vec<String> = i.scales.iter().map(|s| format!("{s:.3}")).collect();
            println!("instance {seed}: body scales {}", scales.join(" "));
            i.robot
        }
        None => robot.clone(),
    };
    let r = run_robot(truth, robot.clone(), &cfg).map_err(|e| anyhow::anyhow!(e))?;
    print!("{}", render(&robot, &cfg, &r));
    if let (Some(path), Some(trace)) = (&a.plot, &r.trace) {
        plot(path, &robot, &cfg, &r, trace)?;
    }
    if let (Some(path), Some(trace)) = (&a.record, &r.trace) {
        let names: Vec<String> = robot.joints().iter().map(|j| j.name.clone()).collect();
        let n = report::robot_bag::write_robot_bag(path, &names, trace)?;
        println!(
            "recording: {} ({n} joint states, a ROS 2 bag)",
            path.display()
        );
    }
    if let (Some(note), Some(d)) = (fitted, &r.diagnosis) {
        print!("{}", render_diagnosis(&robot, &cfg, d, &note));
    }
    Ok(())
}

fn plot(
    path: &std::path::Path,
    robot: &Robot,
    cfg: &RobotLoopConfig,
    r: &sim::robot_loop::RobotRun,
    trace: &sim::robot_loop::RobotTrace,
) -> anyhow::Result<()> {
    let faults: Vec<(f64, usize, f64)> = cfg
        .plant
        .faults
        .iter()
        .map(|f| (f.start_s, f.joint, f.alpha))
        .collect();
    let what = match (faults.first(), cfg.plant.payload) {
        (Some((t, j, a)), _) => {
            format!("{:.0} % torque loss on joint {} at {t} s", 100.0 * a, j + 1)
        }
        (None, Some(p)) => format!("{} kg payload at {} s, no fault", p.mass_kg, p.start_s),
        (None, None) => "healthy".into(),
    };
    let title = format!(
        "{} ({} joints), {} Hz, {what}{}{}",
        robot.name(),
        robot.dof(),
        cfg.plant.rate_hz,
        if cfg.fdi.is_some() {
            ", momentum diagnosis"
        } else {
            ""
        },
        if cfg.comp.is_some() { " + comp" } else { "" },
    );
    report::robot_plot::render_robot_run(
        path,
        &report::robot_plot::RobotPlotInput {
            title: &title,
            joint_names: robot.joints().iter().map(|j| j.name.clone()).collect(),
            trace,
            bands: cfg.fdi.as_ref().map(|m| m.bands.as_slice()),
            diagnosis: r.diagnosis.as_ref(),
            faults,
            payload_s: cfg.plant.payload.map(|p| p.start_s),
        },
    )?;
    println!("plot: {}", path.display());
    Ok(())
}

/// Fits the bands on `--calibration-runs` healthy runs of this arm and motion; returns the model
/// and a note of how.
fn fit(
    a: &SimArgs,
    robot: &Robot,
    cfg: &RobotLoopConfig,
) -> anyhow::Result<(RobotObserverModel, String)> {
    if a.calibration_runs == 0 {
        bail!("--calibration-runs must be at least 1: the bands come from healthy runs");
    }
    let seeds: Vec<u64> = (1..=a.calibration_runs)
        .map(|i| a.seed.wrapping_add(i))
        .collect();
    let base = RobotObserverModel::uncalibrated(robot, a.rate);
    let span = format!("seeds {}–{}", seeds[0], seeds[seeds.len() - 1]);
    if a.mass_spread > 0.0 {
        let train = (0..a.calibration_runs)
            .map(|i| draw(robot, TRAIN_INSTANCES + i, a.mass_spread))
            .collect::<Result<Vec<_>, _>>()
            .map_err(anyhow::Error::msg)?;
        let runs: Vec<(&Robot, u64)> = train.iter().map(|i| &i.robot).zip(seeds).collect();
        let c = calibrate_observer_on(&runs, robot, cfg, &base, BAND_MARGIN, BAND_FLOOR)
            .map_err(anyhow::Error::msg)?;
        let note = format!(
            "bands fitted on {} healthy runs of train instances {}–{} (body masses ±{} %; {span}, \
             {} samples)",
            runs.len(),
            TRAIN_INSTANCES,
            TRAIN_INSTANCES + a.calibration_runs - 1,
            100.0 * a.mass_spread,
            c.samples
        );
        return Ok((c.model, note));
    }
    let c = calibrate_observer(robot, robot, cfg, &base, &seeds, BAND_MARGIN, BAND_FLOOR)
        .map_err(anyhow::Error::msg)?;
    let note = format!(
        "bands fitted on {} healthy runs ({span}, {} samples)",
        seeds.len(),
        c.samples
    );
    Ok((c.model, note))
}

fn render_diagnosis(
    robot: &Robot,
    cfg: &RobotLoopConfig,
    d: &sim::robot_loop::DiagnosisRun,
    fitted: &str,
) -> String {
    let mut s = String::new();
    let m = cfg.fdi.as_ref().expect("a diagnosis run has a model");
    let _ = writeln!(
        s,
        "diagnosis: momentum observer (K_O {} 1/s), {fitted}:",
        m.k_o
    );
    let bands: Vec<String> = m
        .bands
        .iter()
        .map(|(lo, hi)| format!("[{lo:.3}, {hi:.3}]"))
        .collect();
    let _ = writeln!(s, "  bands (N·m or N): {}", bands.join(" "));
    if d.alarms_s.is_empty() {
        let _ = writeln!(s, "  no alarm");
    }
    for t in &d.alarms_s {
        let _ = writeln!(s, "  alarm at {t:.3} s");
    }
    for ((t, j, a), (fit, _)) in d.isolations.iter().zip(&d.fits) {
        let _ = writeln!(
            s,
            "  joint {} ({}) isolated at {t:.3} s, α̂ {a:.3} (fit R² {fit:.3})",
            j + 1,
            robot.joints()[*j].name
        );
    }
    for (t, kg) in &d.payload_changes {
        let _ = writeln!(
            s,
            "  payload change recognized at {t:.3} s: the arm now carries {kg:.3} kg (no joint isolated)"
        );
    }
    if let Some(RobotCompConfig { guard: Some(_), .. }) = cfg.comp {
        let _ = writeln!(
            s,
            "  guard: isolations held back {} ticks (fit R² < 0.9), commands bounded {} ticks",
            d.guard_ticks.0, d.guard_ticks.1
        );
    }
    if cfg.comp.is_some() {
        let peak: Vec<String> = d.comp_peak.iter().map(|c| format!("{c:.3}")).collect();
        let _ = writeln!(s, "  comp peak per joint: {}", peak.join(" "));
    }
    s
}

fn render(robot: &Robot, cfg: &RobotLoopConfig, r: &sim::robot_loop::RobotRun) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "robot sim: {} ({} joints), {} Hz, {} ticks, {} RK4 sub-step(s) per tick, ±{} % uncertainty",
        robot.name(),
        robot.dof(),
        cfg.plant.rate_hz,
        r.ticks,
        cfg.plant.substeps,
        100.0 * cfg.plant.uncertainty_bound
    );
    let end = cfg.duration_s;
    let windows = match cfg.split_s {
        Some(t) => format!(
            "{:>18}  {:>18}",
            format!("RMS {}–{t} s (rad)", cfg.settle_s),
            format!("RMS {t}–{end} s (rad)")
        ),
        None => format!("{:>18}", format!("RMS {}–{end} s (rad)", cfg.settle_s)),
    };
    let _ = writeln!(
        s,
        "  joint  name                  {windows}  peak |τ| / limit (N·m)"
    );
    for (j, info) in robot.joints().iter().enumerate() {
        let lim = info
            .effort_limit
            .map(|e| format!("{e}"))
            .unwrap_or("none".into());
        let aft = if cfg.split_s.is_some() {
            format!("  {:>18.3e}", r.after.rms[j])
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "  {:>5}  {:<20}  {:>18.3e}{aft}  {:>8.2} / {lim}",
            j + 1,
            info.name,
            r.before.rms[j],
            r.tau_peak[j]
        );
    }
    let period_ns = 1e9 / cfg.plant.rate_hz;
    let _ = writeln!(
        s,
        "  plant + controller: {:.1} µs per tick in this process ({:.1} % of the {:.0} µs period)",
        r.step_ns / 1e3,
        100.0 * r.step_ns / period_ns,
        period_ns / 1e3
    );
    s
}
