//! `supervisor robot sim`: any URDF arm in the in-process closed loop (the n-joint plant and
//! CT-PID at the chosen rate), with per-joint tracking before and after an injected fault and
//! the loop's cost per tick; with `--fdi observer` the n-joint momentum diagnosis, its bands
//! fitted first on healthy runs of the same arm under other uncertainty seeds, and with `--comp`
//! the compensation acting on its isolation.

use crate::robot_setup::LoopArgs;
use anyhow::bail;
use fdi::robot_observer::RobotObserverModel;
use ftc::robot_comp::RobotCompConfig;
use robot::Robot;
use sim::robot_calibrate::{calibrate_observer, calibrate_observer_on};
use sim::robot_loop::{run_robot, RobotLoopConfig};
use sim::robot_population::draw;
use std::fmt::Write as _;

#[derive(Debug, Clone, clap::Args)]
pub struct SimArgs {
    #[command(flatten)]
    pub lp: LoopArgs,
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
    #[command(flatten)]
    pub nz: crate::robot_setup::NuisanceArgs,
}

/// Band widening of the n-joint calibration: half the healthy band's width on each side, at
/// least 0.05 N·m (a joint that barely moves has a band too thin for model error).
const BAND_MARGIN: f64 = 0.5;
const BAND_FLOOR: f64 = 0.05;
/// The first seed of the train instances the bands are fitted on under --mass-spread.
const TRAIN_INSTANCES: u64 = 100;

pub fn run(a: &SimArgs) -> anyhow::Result<()> {
    let (robot, mut cfg) = a.lp.setup()?;
    let nuisance = a.nz.nuisances(&robot)?;
    let fitted = crate::robot_setup::apply_diagnosis_with(
        &crate::robot_setup::DiagnosisArgs {
            fdi: a.fdi.as_deref(),
            fdi_model: a.fdi_model.as_deref(),
            save_model: a.save_model.as_deref(),
            calibration_runs: a.calibration_runs,
            mass_spread: a.mass_spread,
            payload_max: a.payload_max,
            comp: a.comp,
            guard: a.guard,
        },
        &a.nz,
        &robot,
        &mut cfg,
    )?;
    cfg.plant.nuisance = nuisance;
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
        plot(path, &robot, &cfg, r.diagnosis.as_ref(), trace)?;
    }
    if let (Some(path), Some(trace)) = (&a.record, &r.trace) {
        let names: Vec<String> = robot.joints().iter().map(|j| j.name.clone()).collect();
        // The ground truth goes with it: `fdi eval --recordings` scores a diagnosis on it.
        let truth = report::robot_bag_truth::GroundTruth::of_run(robot.name(), &names, &cfg);
        let n = report::robot_bag::write_robot_bag_with(path, &names, trace, Some(&truth))?;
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

pub(crate) fn plot(
    path: &std::path::Path,
    robot: &Robot,
    cfg: &RobotLoopConfig,
    diagnosis: Option<&sim::robot_loop::DiagnosisRun>,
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
            diagnosis,
            faults,
            payload_s: cfg.plant.payload.map(|p| p.start_s),
            swap_s: cfg
                .swap
                .as_ref()
                .map(|s| s.switch_tick as f64 / cfg.plant.rate_hz),
        },
    )?;
    println!("plot: {}", path.display());
    Ok(())
}

/// The diagnosis's bands from `calibration_runs` healthy runs of the loop `cfg` under the
/// uncertainty seeds after its own (on train instances of the population with `mass_spread`
/// > 0), and a note saying what they were fitted on.
pub(crate) fn fit_bands(
    calibration_runs: u64,
    mass_spread: f64,
    robot: &Robot,
    cfg: &RobotLoopConfig,
) -> anyhow::Result<(RobotObserverModel, String)> {
    fit_bands_with(calibration_runs, mass_spread, robot, cfg, None)
}

/// [`fit_bands`] with the friction adaptation the watched run will have: the bands are those
/// of the residual it leaves.
pub(crate) fn fit_bands_with(
    calibration_runs: u64,
    mass_spread: f64,
    robot: &Robot,
    cfg: &RobotLoopConfig,
    adapt: Option<fdi::robot_friction::FrictionAdaptConfig>,
) -> anyhow::Result<(RobotObserverModel, String)> {
    if calibration_runs == 0 {
        bail!("--calibration-runs must be at least 1: the bands come from healthy runs");
    }
    let seeds: Vec<u64> = (1..=calibration_runs)
        .map(|i| cfg.plant.uncertainty_seed.wrapping_add(i))
        .collect();
    let mut base = RobotObserverModel::uncalibrated(robot, cfg.plant.rate_hz);
    base.friction_adapt = adapt;
    let adapted = if adapt.is_some() {
        ", friction adapted"
    } else {
        ""
    };
    let span = format!("seeds {}–{}", seeds[0], seeds[seeds.len() - 1]);
    if mass_spread > 0.0 {
        let train = (0..calibration_runs)
            .map(|i| draw(robot, TRAIN_INSTANCES + i, mass_spread))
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
            TRAIN_INSTANCES + calibration_runs - 1,
            100.0 * mass_spread,
            c.samples
        );
        return Ok((c.model, note));
    }
    let c = calibrate_observer(robot, robot, cfg, &base, &seeds, BAND_MARGIN, BAND_FLOOR)
        .map_err(anyhow::Error::msg)?;
    let note = format!(
        "bands fitted on {} healthy runs ({span}, {} samples{adapted})",
        seeds.len(),
        c.samples
    );
    Ok((c.model, note))
}

pub(crate) fn render_diagnosis(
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
    for (t, f, end) in &d.contacts {
        let end = end.map_or("still on at the end".to_string(), |e| {
            format!("over at {e:.3} s")
        });
        let norm = f.iter().map(|x| x * x).sum::<f64>().sqrt();
        let _ = writeln!(
            s,
            "  contact recognized at {t:.3} s: F̂ ({:.1}, {:.1}, {:.1}) N, |F̂| {norm:.1} N (no joint isolated), {end}",
            f[0], f[1], f[2]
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
    s += &crate::robot_setup::tracking_table(robot, cfg, &r.before, &r.after, &r.tau_peak);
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
