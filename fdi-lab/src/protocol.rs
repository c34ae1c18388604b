//! The paper's evaluation protocol (docs/FDI.md): 146 seeded trajectories, 48 s each, faults at
//! 24 s; trajectories 0–75 train, 26–105 (healthy) calibrate thresholds, 106–145 test.

use controller::{Gains, Trajectory};
use ftc::scenario::{FaultSpec, Scenario};
use ftc::{FtcConfig, FtcRule};
use plant::PlantConfig;
use serde::{Deserialize, Serialize};
use sim::LoopConfig;
use std::ops::Range;

/// Seed of the default draw of the 146 trajectories.
pub const DEFAULT_SEED: u64 = 2024;
pub const TRAJECTORIES: usize = 146;
pub const TRAIN: Range<usize> = 0..76;
pub const CALIBRATE: Range<usize> = 26..106;
pub const TEST: Range<usize> = 106..146;
pub const FAULT_TIME: f64 = 24.0;
pub const DURATION: f64 = 48.0;
pub const DEFAULT_ALPHAS: [f64; 3] = [0.7, 0.5, 0.3];

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Protocol {
    pub seed: u64,
    pub alphas: Vec<f64>,
    pub trajectories: Vec<Trajectory>,
    pub gains: Gains,
}

/// One run of the protocol: a trajectory and an optional fault (joint 1 or 2, α).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Case {
    pub trajectory: usize,
    pub fault: Option<(u32, f64)>,
}

impl Protocol {
    pub fn new(seed: u64, alphas: &[f64]) -> Self {
        Self::with_min_amplitude(seed, alphas, controller::trajectory::FAMILY_MIN_AMPLITUDE)
    }

    /// The same draw with |A| in [`min_amp`, 1] (0: the paper's "amplitudes between ±1"; see
    /// [`Trajectory::family_with_min_amplitude`]).
    pub fn with_min_amplitude(seed: u64, alphas: &[f64], min_amp: f64) -> Self {
        Self {
            seed,
            alphas: alphas.to_vec(),
            trajectories: Trajectory::family_with_min_amplitude(seed, TRAJECTORIES, min_amp),
            gains: Gains::damped(),
        }
    }

    pub fn default_protocol() -> Self {
        Self::new(DEFAULT_SEED, &DEFAULT_ALPHAS)
    }

    /// f1…f6 for the default alphas: joint 1 then joint 2, each alpha in order.
    pub fn faults(&self) -> Vec<(u32, f64)> {
        [1u32, 2]
            .iter()
            .flat_map(|&j| self.alphas.iter().map(move |&a| (j, a)))
            .collect()
    }

    /// Every faulty case over a range of trajectories.
    pub fn faulty_cases(&self, range: Range<usize>) -> Vec<Case> {
        range
            .flat_map(|t| {
                self.faults().into_iter().map(move |f| Case {
                    trajectory: t,
                    fault: Some(f),
                })
            })
            .collect()
    }

    pub fn healthy_cases(&self, range: Range<usize>) -> Vec<Case> {
        range
            .map(|t| Case {
                trajectory: t,
                fault: None,
            })
            .collect()
    }

    /// The closed-loop configuration of a case. Each trajectory gets its own uncertainty draw,
    /// so calibration and test runs never share a disturbance realization.
    pub fn loop_config(&self, case: &Case, ftc: FtcRule) -> LoopConfig {
        LoopConfig {
            plant: PlantConfig {
                uncertainty_seed: self
                    .seed
                    .wrapping_mul(1_000_003)
                    .wrapping_add(case.trajectory as u64),
                ..Default::default()
            },
            gains: self.gains,
            ftc: FtcConfig::new(ftc, self.gains),
            scenario: Scenario {
                trajectory: self.trajectories[case.trajectory],
                faults: case
                    .fault
                    .map(|(joint, alpha)| vec![FaultSpec::abrupt(FAULT_TIME, joint, alpha)])
                    .unwrap_or_default(),
                duration: DURATION,
            },
            lost_torques: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_and_fault_set_match_the_design() {
        let p = Protocol::default_protocol();
        assert_eq!(p.trajectories.len(), 146);
        assert_eq!(p.faulty_cases(TEST).len(), 240);
        assert_eq!(p.healthy_cases(TEST).len(), 40);
        assert_eq!(
            p.faults(),
            vec![(1, 0.7), (1, 0.5), (1, 0.3), (2, 0.7), (2, 0.5), (2, 0.3)]
        );
        const { assert!(TEST.start >= CALIBRATE.end && TEST.start >= TRAIN.end) };
    }
}
