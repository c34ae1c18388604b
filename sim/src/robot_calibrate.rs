//! Fits the n-joint diagnosis's healthy bands for one robot, rate and trajectory: the loop run
//! healthy under other eq. (8) uncertainty seeds than the run it will watch, the momentum
//! residual's extremes after `arm_after_s` widened by a margin. The runs carry no fault and no
//! payload: the bands are the unloaded arm's.
//!
//! The calibration runs see the same robot, friction and trajectory as the watched run, only
//! other uncertainty draws: bands that hold here are not yet shown to hold on another instance
//! of the robot or another motion.

use crate::robot_loop::{run_robot_probed, RobotLoopConfig};
use fdi::robot_observer::{RobotCalibration, RobotObserverModel};
use robot::Robot;

#[derive(Debug, Clone, PartialEq)]
pub struct Calibrated {
    pub model: RobotObserverModel,
    /// Residual samples the bands were taken from.
    pub samples: u64,
}

/// `base` gives every setting but the bands; `seeds` the uncertainty draws to run healthy on
/// `truth`.
pub fn calibrate_observer(
    truth: &Robot,
    nominal: &Robot,
    cfg: &RobotLoopConfig,
    base: &RobotObserverModel,
    seeds: &[u64],
    margin: f64,
    floor: f64,
) -> Result<Calibrated, String> {
    let runs: Vec<(&Robot, u64)> = seeds.iter().map(|&s| (truth, s)).collect();
    calibrate_observer_on(&runs, nominal, cfg, base, margin, floor)
}

/// [`calibrate_observer`] over runs of several arms: (the robot the plant integrates, its
/// uncertainty seed) per healthy run, e.g. instances of a population.
pub fn calibrate_observer_on(
    runs: &[(&Robot, u64)],
    nominal: &Robot,
    cfg: &RobotLoopConfig,
    base: &RobotObserverModel,
    margin: f64,
    floor: f64,
) -> Result<Calibrated, String> {
    if runs.is_empty() {
        return Err("calibration needs at least one healthy run (no seeds given)".into());
    }
    if let Some((_, s)) = runs.iter().find(|(_, s)| *s == cfg.plant.uncertainty_seed) {
        return Err(format!(
            "calibration seed {s} is the watched run's own uncertainty seed"
        ));
    }
    let mut uncal = base.clone();
    uncal.bands = vec![(f64::NEG_INFINITY, f64::INFINITY); nominal.dof()];
    let mut cal = RobotCalibration::default();
    for &(truth, seed) in runs {
        let mut c = cfg.clone();
        c.plant.faults.clear();
        c.plant.payload = None;
        // Nor any nuisance: the bands are the healthy arm's, as it was identified.
        c.plant.nuisance = Default::default();
        c.plant.uncertainty_seed = seed;
        c.fdi = Some(uncal.clone());
        c.comp = None;
        let n = nominal.dof();
        run_robot_probed(truth.clone(), nominal.clone(), &c, |t, d| {
            if t + 1e-9 >= base.arm_after_s {
                cal.add(&d.r[..n]);
            }
        })?;
    }
    Ok(Calibrated {
        model: cal.model(base, margin, floor),
        samples: cal.samples(),
    })
}
