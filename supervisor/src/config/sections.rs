//! The sections of the config, each with its one `Default` (the values of
//! `supervisor/default.toml`).

use crate::role::Role;
use controller::{Gains, Trajectory};
use fdi::methods::Method;
use ftc::scenario::{FaultSpec, Scenario};
use ftc::FtcRule;
use node::cli::Clock;
use node::wake::WakeBackend;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunCfg {
    pub duration: f64,
    pub clock: Clock,
    pub seed: u64,
    pub ftc: FtcRule,
    pub rt: bool,
    pub rt_priority: i32,
    /// Re-apply the FTC rule with the newest α̂ every this many seconds (absent: once after
    /// isolation, the paper's finding).
    #[serde(default)]
    pub ftc_period: Option<f64>,
    /// How the plant and the controller wake each other (`futex` or `socket`).
    #[serde(default)]
    pub wake: WakeBackend,
    /// The FTC safety monitor (docs/FTC.md): present (even as an empty `[run.guard]` table) it
    /// is on, with the settings given and the defaults for the rest.
    #[serde(default)]
    pub guard: Option<ftc::GuardConfig>,
}

impl Default for RunCfg {
    fn default() -> Self {
        Self {
            duration: Scenario::paper_default().duration,
            clock: Clock::default(),
            seed: plant::PlantConfig::default().uncertainty_seed,
            ftc: FtcRule::default(),
            rt: false,
            rt_priority: node::cli::DEFAULT_RT_PRIORITY,
            ftc_period: None,
            wake: WakeBackend::default(),
            guard: None,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwapSpec {
    pub time: f64,
    pub to: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioCfg {
    /// `shape:amp:omega[:phase]` per joint, comma-separated.
    #[serde(with = "trajectory_arg")]
    pub trajectory: Trajectory,
    pub faults: Vec<FaultSpec>,
    #[serde(default)]
    pub swaps: Vec<SwapSpec>,
    /// Process faults to inject (soak tests).
    #[serde(default)]
    pub process_faults: Vec<ProcessFault>,
}

impl Default for ScenarioCfg {
    fn default() -> Self {
        let s = Scenario::paper_default();
        Self {
            trajectory: s.trajectory,
            faults: s.faults,
            swaps: vec![],
            process_faults: vec![],
        }
    }
}

/// A process fault to inject at a simulated time: from the config's `scenario.process_faults`
/// or a soak's schedule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessFault {
    pub time: f64,
    /// The plant, the controller or the selected fdi.
    pub target: Role,
    pub kind: ProcessFaultKind,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProcessFaultKind {
    /// SIGKILL: a crash.
    Kill,
    /// SIGSTOP: a hang the supervisor must detect.
    Stop,
}

impl ProcessFaultKind {
    pub fn signal(self) -> i32 {
        match self {
            ProcessFaultKind::Kill => libc::SIGKILL,
            ProcessFaultKind::Stop => libc::SIGSTOP,
        }
    }
}

/// The trajectory as its command-line form in TOML (the form the controller also takes).
mod trajectory_arg {
    use controller::Trajectory;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(t: &Trajectory, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&t.to_arg())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Trajectory, D::Error> {
        let s = String::deserialize(d)?;
        Trajectory::parse(&s).map_err(serde::de::Error::custom)
    }
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerCfg {
    pub gains: GainsPreset,
    /// Per-joint overrides of the preset.
    pub kp: Option<[f64; 2]>,
    pub ki: Option<[f64; 2]>,
    pub kv: Option<[f64; 2]>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GainsPreset {
    /// Kp 100, Kv 20, Ki 500.
    #[default]
    Damped,
    /// Kp 20, Kv 100, Ki 500: the paper's gains read literally.
    PaperLiteral,
}

impl GainsPreset {
    pub fn gains(self) -> Gains {
        match self {
            GainsPreset::Damped => Gains::damped(),
            GainsPreset::PaperLiteral => Gains::paper_literal(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantCfg {
    pub uncertainty: f64,
    pub q0: [f64; 2],
    pub substeps: u32,
    pub budget_us: u64,
    pub hold_ticks: u32,
    /// `ideal` (the paper's plant) or `realistic` (docs/PLANT-PROFILES.md).
    pub profile: ProfileName,
    /// Seed of the realistic profile's random elements.
    pub profile_seed: u64,
}

/// The plant profiles a config can name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ProfileName {
    Ideal,
    Realistic,
}

impl ProfileName {
    pub fn as_str(self) -> &'static str {
        match self {
            ProfileName::Ideal => "ideal",
            ProfileName::Realistic => "realistic",
        }
    }

    /// The profile itself, with its random elements seeded by `seed`.
    pub fn profile(self, seed: u64) -> plant::PlantProfile {
        let mut p = match self {
            ProfileName::Ideal => plant::PlantProfile::ideal(),
            ProfileName::Realistic => plant::PlantProfile::realistic(),
        };
        p.seed = seed;
        p
    }
}

impl Default for PlantCfg {
    /// The plant binary's own defaults.
    fn default() -> Self {
        let p = plant::PlantConfig::default();
        Self {
            uncertainty: p.uncertainty_bound,
            q0: p.q0,
            substeps: p.substeps,
            budget_us: plant::process::DEFAULT_BUDGET_US,
            hold_ticks: p.safety.hold_ticks,
            profile: ProfileName::Ideal,
            profile_seed: 1,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pinning {
    pub plant: Option<usize>,
    pub controller: Option<usize>,
    pub fdi: Option<usize>,
    pub supervisor: Option<usize>,
}

impl Default for Pinning {
    /// The communicating pair plant/controller share core 1 (a wake-up on the other vCPU costs
    /// ~50 µs more, docs/PERFORMANCE.md); fdi and supervisor take core 0.
    fn default() -> Self {
        Self {
            plant: Some(1),
            controller: Some(1),
            fdi: Some(0),
            supervisor: Some(0),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FdiCfg {
    /// The variant active at start ("" or "none": run without an fdi).
    pub active: String,
    /// Valid outputs in a row before a swap selects a candidate.
    pub warmup_ticks: u32,
    pub variants: BTreeMap<String, FdiVariant>,
}

impl Default for FdiCfg {
    fn default() -> Self {
        Self {
            active: "manfis".into(),
            warmup_ticks: 20,
            variants: BTreeMap::from([
                ("manfis".into(), FdiVariant::method(Method::Manfis)),
                ("observer".into(), FdiVariant::method(Method::Observer)),
            ]),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FdiVariant {
    /// Method of the shipped fdi binary.
    pub method: Option<Method>,
    /// Model file for the M-ANFIS methods (default: the model built into the fdi binary).
    pub model: Option<PathBuf>,
    /// A whole command line for an external fdi; the supervisor appends
    /// `--namespace NS --instance N` (docs/FDI-CONTRACT.md).
    pub command: Option<Vec<String>>,
    /// Makes the shipped fdi lie in a documented way (`fdi serve --lie KIND`, `fdi::lie`): a
    /// misdiagnosis to test the FTC's safety layer with, e.g. in `supervisor soak`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lie: Option<String>,
    /// Removes the variant (a built-in one, from a user file).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub disabled: bool,
}

impl FdiVariant {
    pub fn method(m: Method) -> Self {
        Self {
            method: Some(m),
            ..Default::default()
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartMode {
    /// A death ends the run.
    Never,
    /// Restart after a death, up to `max` times.
    #[default]
    OnFailure,
}

impl RestartMode {
    pub fn name(self) -> &'static str {
        match self {
            RestartMode::Never => "never",
            RestartMode::OnFailure => "on-failure",
        }
    }
}

/// A key left out takes its default (docs/RELIABILITY.md): `[restart.fdi] policy = "never"`
/// alone is a whole policy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RestartPolicy {
    pub policy: RestartMode,
    /// Restarts allowed over the run.
    pub max: u32,
    /// Wait before the first restart; doubles with each further one (ms).
    pub backoff_ms: u64,
}

impl Default for RestartPolicy {
    fn default() -> Self {
        Self {
            policy: RestartMode::OnFailure,
            max: 50,
            backoff_ms: 20,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestartCfg {
    #[serde(default)]
    pub plant: RestartPolicy,
    #[serde(default)]
    pub controller: RestartPolicy,
    #[serde(default)]
    pub fdi: RestartPolicy,
    /// Ticks without an answer after which a live process counts as hung and is killed.
    #[serde(default = "default_hang_ticks")]
    pub hang_ticks: u64,
}

fn default_hang_ticks() -> u64 {
    50
}

impl Default for RestartCfg {
    fn default() -> Self {
        Self {
            plant: RestartPolicy::default(),
            controller: RestartPolicy::default(),
            fdi: RestartPolicy::default(),
            hang_ticks: default_hang_ticks(),
        }
    }
}

impl RestartCfg {
    pub fn policy(&self, role: Role) -> &RestartPolicy {
        match role {
            Role::Plant => &self.plant,
            Role::Controller => &self.controller,
            Role::Fdi => &self.fdi,
        }
    }
}
