//! Protocol v2 (docs/FDI.md, "Protocol v2: a benchmark that discriminates"): four splits that are
//! disjoint by construction, hours of healthy operation for the false-alarm rate, and fault
//! cases of four families with α drawn continuously in bins, on the ideal or the realistic plant.
//!
//! Every case draws everything it is made of (trajectory, fault, eq. (8) uncertainty seed, plant
//! profile seed) from its own ChaCha8 stream, seeded by a hash of (protocol seed, split, family,
//! index). Two splits therefore never share a stream, and a test checks that no trajectory
//! parameter or seed is shared either. The paper's protocol (`crate::protocol`) is untouched.
//!
//! Only the test split is run in this issue: the shipped methods are evaluated as shipped (the
//! committed model, trained and calibrated on the paper's protocol on the ideal plant). Train,
//! calibrate and validate exist so that re-training, band calibration and threshold choice can
//! use draws the test split never sees.

use controller::{Gains, Trajectory};
use ftc::scenario::{FaultSpec, Scenario};
use ftc::{FtcConfig, FtcRule};
use ipc_types::DT;
use plant::{PlantConfig, PlantProfile};
use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sim::LoopConfig;

/// Seed of the default v2 draw. Nothing was trained, calibrated or tuned on any split of it:
/// the shipped model comes from the paper's protocol (seed 2024), and this seed was fixed before
/// the first v2 evaluation ran.
pub const DEFAULT_SEED: u64 = 271_828;

/// Length of every run (s), as the paper's.
pub const DURATION: f64 = 48.0;

/// Onset window of a single fault (s): late enough for every method to be armed and settled
/// (M-ANFIS arms at 3 s), early enough that a 10 s ramp ends 8 s before the run does.
pub const ONSET: (f64, f64) = (8.0, 30.0);
/// Two-joint family: the first fault's onset window, and the gap to the second one (s).
pub const TWO_JOINT_ONSET: (f64, f64) = (8.0, 24.0);
pub const TWO_JOINT_GAP: (f64, f64) = (6.0, 12.0);
/// Incipient family: ramp duration (s).
pub const RAMP_S: (f64, f64) = (2.0, 10.0);
/// Intermittent family: period (s) and duty.
pub const PERIOD_S: (f64, f64) = (1.0, 5.0);
pub const DUTY: (f64, f64) = (0.2, 0.8);

/// α bins [lo, hi); the last one is closed. Cases are drawn uniformly inside each bin, so every
/// bin holds the planned number of cases and α still takes continuous values in [0.05, 0.95].
pub const ALPHA_BINS: [(f64, f64); 5] =
    [(0.05, 0.1), (0.1, 0.2), (0.2, 0.3), (0.3, 0.5), (0.5, 0.95)];

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Split {
    Train,
    Calibrate,
    Validate,
    Test,
}

impl Split {
    pub const ALL: [Split; 4] = [Split::Train, Split::Calibrate, Split::Validate, Split::Test];

    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Calibrate => "calibrate",
            Split::Validate => "validate",
            Split::Test => "test",
        }
    }

    fn tag(self) -> u64 {
        match self {
            Split::Train => 0x7472_6169_6e00_0001,
            Split::Calibrate => 0x6361_6c69_6200_0002,
            Split::Validate => 0x7661_6c69_6400_0003,
            Split::Test => 0x7465_7374_0000_0004,
        }
    }

    /// What this split is for, and how much of it a default plan draws.
    pub fn plan(self) -> SplitPlan {
        match self {
            // Healthy runs for the estimators, faulty runs for the approximators.
            Split::Train => SplitPlan {
                healthy_runs: 80,
                cases_per_bin: [16, 8, 8, 8],
            },
            // Healthy runs only: residual bands.
            Split::Calibrate => SplitPlan {
                healthy_runs: 80,
                cases_per_bin: [0; 4],
            },
            // Margins, on-thresholds and guards are chosen here: 5 h and a fault set.
            Split::Validate => SplitPlan {
                healthy_runs: 375,
                cases_per_bin: [16, 8, 8, 8],
            },
            // 750 × 48 s = 10 h of healthy operation; 32 abrupt cases per α bin.
            Split::Test => SplitPlan::test(32, 10.0),
        }
    }
}

/// The fault families of protocol v2. `TwoJoint` is an abrupt fault on one joint followed by an
/// abrupt fault of the same α bin on the other joint 6–12 s later.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Family {
    Abrupt,
    Incipient,
    Intermittent,
    TwoJoint,
}

impl Family {
    pub const ALL: [Family; 4] = [
        Family::Abrupt,
        Family::Incipient,
        Family::Intermittent,
        Family::TwoJoint,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Family::Abrupt => "abrupt",
            Family::Incipient => "incipient",
            Family::Intermittent => "intermittent",
            Family::TwoJoint => "two-joint",
        }
    }

    fn index(self) -> usize {
        self as usize
    }

    fn tag(self) -> u64 {
        0x6661_6d00_0000_0000 + self.index() as u64 + 1
    }
}

/// Tag of the healthy runs' streams (beside the four families').
const HEALTHY_TAG: u64 = 0x6865_616c_7468_7900;

/// How many runs a split draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SplitPlan {
    /// Healthy runs of [`DURATION`] each.
    pub healthy_runs: usize,
    /// Cases per α bin, per family in [`Family::ALL`] order.
    pub cases_per_bin: [usize; 4],
}

impl SplitPlan {
    /// A test plan with `abrupt_per_bin` abrupt cases per α bin (half as many of each other
    /// family, at least one) and at least `hours` of healthy operation.
    pub fn test(abrupt_per_bin: usize, hours: f64) -> Self {
        let half = (abrupt_per_bin / 2).max(1);
        Self {
            healthy_runs: (hours.max(0.0) * 3600.0 / DURATION).ceil() as usize,
            cases_per_bin: [abrupt_per_bin, half, half, half],
        }
    }

    pub fn healthy_hours(&self) -> f64 {
        self.healthy_runs as f64 * DURATION / 3600.0
    }

    pub fn faulty_cases(&self) -> usize {
        self.cases_per_bin.iter().sum::<usize>() * ALPHA_BINS.len()
    }
}

/// One run of protocol v2, with everything it was drawn from (written to cases.json).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseV2 {
    pub split: Split,
    /// None for a healthy run.
    pub family: Option<Family>,
    /// Index within (split, family or healthy).
    pub index: usize,
    /// The α bin of the case (index into [`ALPHA_BINS`]; 0 for a healthy run).
    pub bin: usize,
    pub trajectory: Trajectory,
    pub uncertainty_seed: u64,
    pub profile_seed: u64,
    /// In time order; two for the two-joint family, one otherwise, none when healthy.
    pub faults: Vec<FaultSpec>,
}

impl CaseV2 {
    /// The case's α (of the first fault; 0 when healthy).
    pub fn alpha(&self) -> f64 {
        self.faults.first().map_or(0.0, |f| f.alpha)
    }
}

/// SplitMix64's finalizer: a bijection of u64 with full avalanche, so neighbouring indices
/// and tags give unrelated seeds.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Seed of the stream of case `index` of (`split`, `stream`) under protocol seed `seed`.
pub fn stream_seed(seed: u64, split: Split, stream: u64, index: usize) -> u64 {
    let a = mix64(seed ^ 0x9e37_79b9_7f4a_7c15);
    let b = mix64(a ^ split.tag());
    let c = mix64(b ^ stream);
    mix64(c.wrapping_add(index as u64))
}

fn uniform(rng: &mut ChaCha8Rng, (lo, hi): (f64, f64)) -> f64 {
    rng.random_range(lo..hi)
}

#[derive(Debug, Clone, PartialEq)]
pub struct ProtocolV2 {
    pub seed: u64,
    /// "ideal" or "realistic" (the profile's name, for the report).
    pub profile_name: String,
    /// The profile every run uses; its seed is replaced per run by the case's `profile_seed`.
    pub profile: PlantProfile,
    pub gains: Gains,
    /// The FTC rule's compensation ramp and update period (FtcConfig's `ramp_s`, `period_s`).
    pub ftc_ramp_s: f64,
    pub ftc_period_s: Option<f64>,
}

impl ProtocolV2 {
    pub fn new(seed: u64, profile_name: &str) -> Result<Self, plant::profile::ProfileError> {
        Ok(Self {
            seed,
            profile_name: profile_name.to_string(),
            profile: PlantProfile::named(profile_name)?,
            gains: Gains::damped(),
            ftc_ramp_s: FtcConfig::DEFAULT_RAMP_S,
            ftc_period_s: None,
        })
    }

    /// The healthy runs of `split`.
    pub fn healthy(&self, split: Split, plan: &SplitPlan) -> Vec<CaseV2> {
        (0..plan.healthy_runs)
            .map(|i| {
                let mut rng =
                    ChaCha8Rng::seed_from_u64(stream_seed(self.seed, split, HEALTHY_TAG, i));
                let (trajectory, uncertainty_seed, profile_seed) = Self::draw_run(&mut rng);
                CaseV2 {
                    split,
                    family: None,
                    index: i,
                    bin: 0,
                    trajectory,
                    uncertainty_seed,
                    profile_seed,
                    faults: vec![],
                }
            })
            .collect()
    }

    /// The fault cases of `split`: per family, `plan.cases_per_bin` cases in each α bin.
    pub fn faulty(&self, split: Split, plan: &SplitPlan) -> Vec<CaseV2> {
        let mut out = Vec::with_capacity(plan.faulty_cases());
        for family in Family::ALL {
            let per_bin = plan.cases_per_bin[family.index()];
            for bin in 0..ALPHA_BINS.len() {
                for k in 0..per_bin {
                    out.push(self.fault_case(split, family, bin, bin * per_bin + k));
                }
            }
        }
        out
    }

    /// What every run draws first, in this order: the trajectory, then the two seeds.
    fn draw_run(rng: &mut ChaCha8Rng) -> (Trajectory, u64, u64) {
        let trajectory = Trajectory::family(rng.next_u64(), 1)[0];
        (trajectory, rng.next_u64(), rng.next_u64())
    }

    fn fault_case(&self, split: Split, family: Family, bin: usize, index: usize) -> CaseV2 {
        let mut rng = ChaCha8Rng::seed_from_u64(stream_seed(self.seed, split, family.tag(), index));
        let (trajectory, uncertainty_seed, profile_seed) = Self::draw_run(&mut rng);
        let joint = if rng.random_bool(0.5) { 1 } else { 2 };
        let alpha = uniform(&mut rng, ALPHA_BINS[bin]);
        let faults = match family {
            Family::Abrupt => vec![FaultSpec::abrupt(uniform(&mut rng, ONSET), joint, alpha)],
            Family::Incipient => {
                let t = uniform(&mut rng, ONSET);
                vec![FaultSpec::incipient(
                    t,
                    joint,
                    alpha,
                    uniform(&mut rng, RAMP_S),
                )]
            }
            Family::Intermittent => {
                let t = uniform(&mut rng, ONSET);
                let period = uniform(&mut rng, PERIOD_S);
                vec![FaultSpec::intermittent(
                    t,
                    joint,
                    alpha,
                    period,
                    uniform(&mut rng, DUTY),
                )]
            }
            Family::TwoJoint => {
                let t1 = uniform(&mut rng, TWO_JOINT_ONSET);
                let t2 = t1 + uniform(&mut rng, TWO_JOINT_GAP);
                let alpha2 = uniform(&mut rng, ALPHA_BINS[bin]);
                vec![
                    FaultSpec::abrupt(t1, joint, alpha),
                    FaultSpec::abrupt(t2, 3 - joint, alpha2),
                ]
            }
        };
        CaseV2 {
            split,
            family: Some(family),
            index,
            bin,
            trajectory,
            uncertainty_seed,
            profile_seed,
            faults,
        }
    }

    /// The closed-loop configuration of a case under `rule`. The arm starts on its reference
    /// (as a cell homes the arm to the trajectory's start before running it): the paper's start
    /// at q = (0.1, 0) puts a step of up to 1.1 rad into the loop at t = 0, which under the
    /// realistic profile's 87 N·m limit lost the arm altogether in 34 of the 750 healthy test
    /// runs — a start-up problem of the controller, not a diagnosis case.
    pub fn loop_config(&self, case: &CaseV2, rule: FtcRule) -> LoopConfig {
        let mut profile = self.profile;
        profile.seed = case.profile_seed;
        let start = case.trajectory.at(0.0);
        LoopConfig {
            plant: PlantConfig {
                uncertainty_seed: case.uncertainty_seed,
                profile,
                q0: start.q,
                qd0: start.qd,
                ..Default::default()
            },
            gains: self.gains,
            ftc: FtcConfig {
                ramp_s: self.ftc_ramp_s,
                period_s: self.ftc_period_s,
                ..FtcConfig::new(rule, self.gains)
            },
            scenario: Scenario {
                trajectory: case.trajectory,
                faults: case.faults.clone(),
                duration: DURATION,
            },
            lost_torques: Vec::new(),
        }
    }
}

/// The first tick whose state can show a fault that starts at `time` (t_k ≥ time): an alarm
/// from this tick on counts as a detection, one before it as a false alarm.
pub fn onset_tick(time: f64) -> u64 {
    (time / DT - 1e-9).ceil().max(0.0) as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    fn all_cases(p: &ProtocolV2) -> Vec<CaseV2> {
        Split::ALL
            .iter()
            .flat_map(|&s| {
                let plan = s.plan();
                let mut v = p.healthy(s, &plan);
                v.extend(p.faulty(s, &plan));
                v
            })
            .collect()
    }

    /// Every number a run is made of, as bit patterns.
    fn fingerprints(c: &CaseV2) -> Vec<(&'static str, u64)> {
        let mut v = vec![
            ("uncertainty seed", c.uncertainty_seed),
            ("profile seed", c.profile_seed),
        ];
        for j in &c.trajectory.joints {
            v.push(("amplitude", j.amp.to_bits()));
            v.push(("omega", j.omega.to_bits()));
            v.push(("phase", j.phase.to_bits()));
        }
        v
    }

    #[test]
    fn splits_share_no_trajectory_parameter_and_no_seed() {
        for seed in [DEFAULT_SEED, 0, 1, 2024] {
            let p = ProtocolV2::new(seed, "realistic").unwrap();
            let cases = all_cases(&p);
            assert_eq!(
                cases.len(),
                Split::ALL
                    .iter()
                    .map(|s| s.plan().healthy_runs + s.plan().faulty_cases())
                    .sum::<usize>()
            );
            // Each value belongs to exactly one (split, run): no two runs share a trajectory
            // amplitude, frequency or phase, an uncertainty seed or a profile seed, within a
            // split or across splits.
            let mut owner: std::collections::HashMap<(&str, u64), (Split, Option<Family>, usize)> =
                Default::default();
            for c in &cases {
                for fp in fingerprints(c) {
                    let me = (c.split, c.family, c.index);
                    if let Some(prev) = owner.insert(fp, me) {
                        panic!(
                            "seed {seed}: {} {:#x} shared by {prev:?} and {me:?}",
                            fp.0, fp.1
                        );
                    }
                }
            }
            // Nor with the paper protocol's 146 trajectories, on which the shipped model was
            // trained and calibrated.
            let paper: HashSet<u64> = Trajectory::family(crate::protocol::DEFAULT_SEED, 146)
                .iter()
                .flat_map(|t| t.joints.iter().map(|j| j.phase.to_bits()))
                .collect();
            assert!(cases
                .iter()
                .flat_map(|c| c.trajectory.joints.iter().map(|j| j.phase.to_bits()))
                .all(|b| !paper.contains(&b)));
        }
    }

    #[test]
    fn a_seed_makes_a_fresh_draw_and_the_same_seed_the_same_one() {
        let plan = Split::Test.plan();
        let a = ProtocolV2::new(DEFAULT_SEED, "ideal").unwrap();
        let b = ProtocolV2::new(DEFAULT_SEED + 1, "ideal").unwrap();
        assert_eq!(a.faulty(Split::Test, &plan), a.faulty(Split::Test, &plan));
        let fa = a.faulty(Split::Test, &plan);
        let fb = b.faulty(Split::Test, &plan);
        assert!(fa
            .iter()
            .zip(&fb)
            .all(|(x, y)| x.trajectory != y.trajectory));
        // The profile does not change the draw, only the plant.
        let r = ProtocolV2::new(DEFAULT_SEED, "realistic").unwrap();
        assert_eq!(r.faulty(Split::Test, &plan), fa);
    }

    #[test]
    fn fault_cases_fill_every_bin_with_the_planned_families_and_parameters() {
        let p = ProtocolV2::new(DEFAULT_SEED, "ideal").unwrap();
        let plan = Split::Test.plan();
        let cases = p.faulty(Split::Test, &plan);
        assert_eq!(cases.len(), plan.faulty_cases());
        assert_eq!(plan.healthy_runs, 750);
        assert!((plan.healthy_hours() - 10.0).abs() < 1e-12);
        for family in Family::ALL {
            for (b, &(lo, hi)) in ALPHA_BINS.iter().enumerate() {
                let n = cases
                    .iter()
                    .filter(|c| c.family == Some(family) && c.bin == b)
                    .inspect(|c| {
                        for f in &c.faults {
                            assert!(f.alpha >= lo && f.alpha < hi, "{c:?}");
                            f.shape().unwrap();
                        }
                    })
                    .count();
                assert_eq!(n, plan.cases_per_bin[family as usize]);
            }
        }
        let mut joints = [0usize; 2];
        for c in &cases {
            let f = &c.faults[0];
            joints[f.joint as usize - 1] += 1;
            match c.family.unwrap() {
                Family::TwoJoint => {
                    let g = &c.faults[1];
                    assert_eq!(g.joint, 3 - f.joint);
                    assert!((TWO_JOINT_ONSET.0..TWO_JOINT_ONSET.1).contains(&f.time));
                    let gap = g.time - f.time;
                    assert!((TWO_JOINT_GAP.0..TWO_JOINT_GAP.1).contains(&gap));
                }
                Family::Incipient => {
                    assert!((RAMP_S.0..RAMP_S.1).contains(&f.ramp_s));
                    assert!(f.time + f.ramp_s < DURATION - 7.9);
                }
                Family::Intermittent => {
                    assert!((PERIOD_S.0..PERIOD_S.1).contains(&f.period_s));
                    assert!((DUTY.0..DUTY.1).contains(&f.duty));
                }
                Family::Abrupt => assert!((ONSET.0..ONSET.1).contains(&f.time)),
            }
        }
        // Both joints are faulted, about equally often.
        assert!(joints[0] > 150 && joints[1] > 150, "{joints:?}");
    }

    #[test]
    fn runs_start_on_their_reference_so_the_torque_limit_does_not_lose_the_arm() {
        let p = ProtocolV2::new(DEFAULT_SEED, "realistic").unwrap();
        // Healthy test run 31 starts 1.0 rad away from the paper's q = (0.1, 0).
        let case = &p.healthy(Split::Test, &Split::Test.plan())[31];
        let start = case.trajectory.at(0.0);
        assert!((start.q[0] - 0.1).abs() > 0.9, "{start:?}");
        let rms = |q0: [f64; 2], qd0: [f64; 2]| {
            let mut cfg = p.loop_config(case, FtcRule::None);
            (cfg.plant.q0, cfg.plant.qd0) = (q0, qd0);
            cfg.scenario.duration = 10.0;
            let mut w = sim::RmsWindow::new(5.0, 10.0);
            sim::run(&cfg, None, |r| w.add(r));
            w.rms()
        };
        let cfg = p.loop_config(case, FtcRule::None);
        assert_eq!((cfg.plant.q0, cfg.plant.qd0), (start.q, start.qd));
        assert!(rms(start.q, start.qd) < 0.01);
        // From the paper's start the saturated start-up loses the arm.
        assert!(rms([0.1, 0.0], [0.0; 2]) > 0.1);
    }

    #[test]
    fn onset_tick_is_the_first_tick_at_or_after_the_fault() {
        assert_eq!(onset_tick(24.0), 2400);
        assert_eq!(onset_tick(24.001), 2401);
        assert_eq!(onset_tick(23.999), 2400);
        assert_eq!(onset_tick(0.0), 0);
    }
}
