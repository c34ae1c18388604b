//! Stability questions asked of the linearized error system: is a fault case stable at every
//! pose of a set, and the smallest α on a grid at which it stops being so.

use super::{linearize, FaultCase, LinearizeError, Pose, Remedy, Spectrum, TruePlant};
use arm::ArmParams;
use controller::Gains;

/// Which view a stability question is asked of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    Continuous,
    Sampled,
}

/// True when the `view` of the error system at every pose of `poses` is stable (continuous:
/// every Re λ < 0; sampled: every |λ| < 1).
pub fn stable_at_all(
    nominal: &ArmParams,
    plant: &TruePlant,
    gains: &Gains,
    fault: &FaultCase,
    poses: &[Pose],
    dt: f64,
    view: View,
) -> Result<bool, LinearizeError> {
    for p in poses {
        let s = Spectrum::of(&linearize(nominal, plant, gains, fault, p, dt)?);
        let ok = match view {
            View::Continuous => s.least_stable().re < 0.0,
            View::Sampled => s.spectral_radius() < 1.0,
        };
        if !ok {
            return Ok(false);
        }
    }
    Ok(true)
}

/// The smallest α on a grid of `step` in [0, `max`] at which the error system loses stability
/// at some pose of `poses` (None: stable on the whole grid).
#[allow(clippy::too_many_arguments)]
pub fn alpha_limit(
    nominal: &ArmParams,
    plant: &TruePlant,
    gains: &Gains,
    joint: usize,
    remedy: Remedy,
    poses: &[Pose],
    dt: f64,
    view: View,
    step: f64,
    max: f64,
) -> Result<Option<f64>, LinearizeError> {
    let n = (max / step).floor() as usize;
    for i in 0..=n {
        let alpha = i as f64 * step;
        let fault = FaultCase {
            joint,
            alpha,
            remedy,
        };
        if !stable_at_all(nominal, plant, gains, &fault, poses, dt, view)? {
            return Ok(Some(alpha));
        }
    }
    Ok(None)
}
