//! The `[robot]` config: an n-joint (URDF) arm in a `supervisor run --config` file, mapped onto
//! the same [`RunArgs`] that `supervisor run --robot` builds from its options, so that a file
//! and the equivalent command line run the same stack bit for bit.
//!
//! Sections and keys of the paper's two-joint stack that mean nothing to a URDF arm are refused
//! by name rather than ignored: a `[plant] profile = "realistic"` dropped in silence would run
//! another plant than the file describes. Every value the file gives is checked here, against
//! the robot it names, so that a bad one is reported with the file and the key; the command
//! line's own values keep the messages `supervisor run --robot` gives them.

use crate::config::{key_first, GainsPreset};
use crate::robot_run::RunArgs;
use crate::robot_setup::{default_home, LoopArgs};
use anyhow::{bail, Context};
use controller::robot_law::RobotTrajectory;
use ftc::FtcRule;
use node::cli::Clock;
use node::robot_args::{list_arg, ModelArgs};
use plant::robot_plant::{RobotPlant, RobotPlantError, TipPayload, RATE_RANGE_HZ};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A config file for the n-joint stack: `[robot]` and the parts of `[run]`, `[scenario]` and
/// `[plant]` that apply to any arm. Every key is optional but the robot itself.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotFile {
    pub robot: Option<RobotSection>,
    #[serde(default)]
    pub run: RunSection,
    #[serde(default)]
    pub scenario: ScenarioSection,
    #[serde(default)]
    pub plant: PlantSection,
    /// Where the file came from: errors name it, and a relative `urdf` is relative to its
    /// directory (a config that ships beside its URDF runs from any directory).
    #[serde(skip)]
    pub source: PathBuf,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// A shipped robot (`panda`, `ur5`, `paper-2link`).
    pub name: Option<String>,
    /// A URDF file.
    pub urdf: Option<PathBuf>,
    pub tip: Option<String>,
    /// m/s² in the root frame.
    pub gravity: Option<[f64; 3]>,
    /// One value per joint (rad or m).
    pub home: Option<Vec<f64>>,
    /// One `shape:amp:omega[:phase]` or `hold` per joint, as `--traj`.
    pub traj: Option<Vec<String>>,
    pub gains: Option<GainsPreset>,
    /// `"KG@T"` as `--payload`, or `{ kg = KG, time = T }`.
    pub payload: Option<toml::Value>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    pub rate_hz: Option<f64>,
    pub duration: Option<f64>,
    pub clock: Option<Clock>,
    pub seed: Option<u64>,
    pub ftc: Option<FtcRule>,
    pub rt: Option<bool>,
    /// Present, even empty, it turns the guard on (as in the two-joint config).
    pub guard: Option<toml::Table>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSection {
    #[serde(default)]
    pub faults: Vec<FaultEntry>,
}

/// The two-joint config's fault shape; the n-joint plant has abrupt losses only.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultEntry {
    pub time: f64,
    /// 1-based.
    pub joint: i64,
    pub alpha: f64,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    pub uncertainty: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PayloadTable {
    kg: f64,
    time: f64,
}

/// Two-joint settings a `[robot]` file may not carry, with what to write instead. Prefixes
/// match whole sections.
const TWO_JOINT: &[(&str, &str)] = &[
    (
        "run.rt_priority",
        "the n-joint run raises its processes at the default priority",
    ),
    (
        "run.ftc_period",
        "the n-joint comp rule answers every diagnosis",
    ),
    (
        "run.wake",
        "the n-joint processes wake through iceoryx2's events",
    ),
    (
        "scenario.trajectory",
        "give one reference per joint in [robot] traj",
    ),
    (
        "scenario.swaps",
        "the n-joint stack does not swap its fdi yet",
    ),
    (
        "scenario.process_faults",
        "the n-joint stack does not restart processes yet",
    ),
    (
        "plant.q0",
        "the arm starts on its reference: set [robot] home",
    ),
    (
        "plant.substeps",
        "the n-joint plant integrates in 1 ms steps at every rate",
    ),
    (
        "plant.budget_us",
        "the n-joint plant's torque budget is half a tick",
    ),
    (
        "plant.hold_ticks",
        "the n-joint plant holds 50 ms, then brakes",
    ),
    (
        "plant.profile",
        "the n-joint plant is the URDF's, with its damping and friction",
    ),
    ("plant.profile_seed", "the n-joint plant has no profile"),
    (
        "controller",
        "set the preset for every joint with [robot] gains",
    ),
    (
        "pinning",
        "the n-joint run pins plant and controller to core 1, itself and the fdi to 0",
    ),
    (
        "fdi",
        "the n-joint diagnosis is the momentum observer, on with ftc = \"comp\"",
    ),
    (
        "restart",
        "the n-joint stack does not restart processes yet",
    ),
];

impl RobotFile {
    /// The file at `path` as an n-joint config, or None when it has no `[robot]` section and
    /// `--robot` was not given (then it is the two-joint stack's).
    pub fn load_if_robot(path: &Path, cli_robot: bool) -> anyhow::Result<Option<Self>> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("config {}: cannot read", path.display()))?;
        let table: toml::Table = match text.parse() {
            Ok(t) => t,
            // The two-joint loader reports a broken file the same way.
            Err(_) if !cli_robot => return Ok(None),
            Err(e) => bail!("config {}: {}", path.display(), key_first(&e.to_string())),
        };
        if !cli_robot && !table.contains_key("robot") {
            return Ok(None);
        }
        Self::from_table(table, path).map(Some)
    }

    pub fn from_toml_str(text: &str, path: &Path) -> anyhow::Result<Self> {
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| anyhow::anyhow!("config {}: {e}", path.display()))?;
        Self::from_table(table, path)
    }

    fn from_table(table: toml::Table, path: &Path) -> anyhow::Result<Self> {
        let src = path.display();
        for (key, instead) in TWO_JOINT {
            if lookup(&table, key) {
                bail!(
                    "config {src}: {key} is a setting of the paper's two-joint stack, not of a \
                     [robot] run: {instead}"
                );
            }
        }
        // The two-joint fault families (ramps, intermittence) have no n-joint plant yet.
        let faults = table
            .get("scenario")
            .and_then(|s| s.get("faults"))
            .and_then(|f| f.as_array());
        for (i, f) in faults.into_iter().flatten().enumerate() {
            for k in ["family", "ramp_s", "period_s", "duty"] {
                let abrupt = k == "family" && f.get(k).and_then(|v| v.as_str()) == Some("abrupt");
                if f.get(k).is_some() && !abrupt {
                    bail!(
                        "config {src}: scenario.faults[{i}].{k} is a setting of the paper's \
                         two-joint stack: the n-joint plant takes abrupt torque losses only"
                    );
                }
            }
        }
        let mut table = table;
        if let Some(toml::Value::Array(fs)) =
            table.get_mut("scenario").and_then(|s| s.get_mut("faults"))
        {
            for f in fs.iter_mut().filter_map(|f| f.as_table_mut()) {
                f.remove("family");
            }
        }
        let mut file: RobotFile =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| {
                    anyhow::anyhow!("config {src}: {}", key_first(&e.to_string()))
                })?;
        file.source = path.to_path_buf();
        Ok(file)
    }
}

fn lookup(t: &toml::Table, dotted: &str) -> bool {
    let mut parts = dotted.split('.');
    let mut v = parts.next().and_then(|p| t.get(p));
    for p in parts {
        v = v.and_then(|x| x.get(p));
    }
    v.is_some()
}

/// What the command line gave beside (or instead of) the file; each one given wins over the
/// file's value, as `--duration` wins over `[run] duration` for the two-joint stack.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    pub robot: Option<String>,
    pub rate: Option<f64>,
    pub duration: Option<f64>,
    pub clock: Option<Clock>,
    pub seed: Option<u64>,
    pub ftc: Option<FtcRule>,
    pub guard: bool,
    pub rt: bool,
    /// Given, they replace the file's `[scenario] faults` as a whole.
    pub faults: Vec<String>,
    pub namespace: String,
    pub out: PathBuf,
    pub no_plots: bool,
    /// `--live ADDR`: the n-joint view (`live --contract v3`).
    pub live: Option<String>,
    /// `--bridge` with its `--bridge-arg`s: the Zenoh bridge (`bridge serve --contract v3`).
    pub bridge: Option<Vec<String>>,
}

/// The n-joint run of `file` (None: the command line alone) with `cli` over it.
pub fn run_args(file: Option<&RobotFile>, cli: &Overrides) -> anyhow::Result<RunArgs> {
    let empty = RobotFile::default();
    let f = file.unwrap_or(&empty);
    let src = f.source.display();
    let sec = f.robot.clone().unwrap_or_default();
    let model = model_args(f, &sec, cli.robot.as_deref())?;
    // The whole stack by default, as the paper's: plant, controller, fdi and the comp rule.
    let ftc = cli.ftc.or(f.run.ftc).unwrap_or(FtcRule::Comp);
    let (fdi, comp) = match ftc {
        FtcRule::None => (None, false),
        FtcRule::Comp => (Some("observer".to_string()), true),
        r if cli.ftc.is_some() => bail!(
            "--ftc {}: gain scheduling is the paper arm's two-joint rule; with --robot use \
             --ftc comp (the n-joint momentum diagnosis and compensation) or none",
            r.name()
        ),
        r => bail!(
            "config {src}: run.ftc = \"{}\": gain scheduling is the paper arm's two-joint rule; \
             a [robot] run takes \"comp\" (the n-joint momentum diagnosis and compensation) or \
             \"none\"",
            r.name()
        ),
    };
    if let Some(k) = f.run.guard.as_ref().and_then(|g| g.keys().next()) {
        bail!(
            "config {src}: run.guard.{k}: the n-joint guard takes no settings yet (an isolation \
             acts at fit R² ≥ 0.9; compensated commands stay within 90 % of the effort limit); \
             write an empty [run.guard]"
        );
    }
    let guard = cli.guard || f.run.guard.is_some();
    if guard && !comp {
        match cli.guard {
            true => bail!("--guard guards the compensation: add --ftc comp"),
            false => {
                bail!("config {src}: run.guard guards the compensation: set run.ftc = \"comp\"")
            }
        }
    }
    let faults = if cli.faults.is_empty() {
        file_faults(f)?
    } else {
        cli.faults.clone()
    };
    let payload = match &sec.payload {
        None => None,
        Some(v) => Some(payload_arg(v).with_context(|| format!("config {src}: robot.payload"))?),
    };
    let gains = match sec.gains.unwrap_or_default() {
        GainsPreset::Damped => "damped",
        GainsPreset::PaperLiteral => "paper-literal",
    };
    let a = RunArgs {
        lp: LoopArgs {
            model,
            rate: cli.rate.or(f.run.rate_hz).unwrap_or(1000.0),
            duration: cli.duration.or(f.run.duration).unwrap_or(10.0),
            home: sec.home.as_deref().map(list_arg),
            traj: sec.traj.as_ref().map(|t| t.join(",")),
            faults,
            gains: gains.into(),
            uncertainty: f.plant.uncertainty.unwrap_or(0.05),
            seed: cli.seed.or(f.run.seed).unwrap_or(1),
            payload,
        },
        clock: cli.clock.or(f.run.clock).unwrap_or_default(),
        namespace: cli.namespace.clone(),
        out: cli.out.clone(),
        rt: cli.rt || f.run.rt.unwrap_or(false),
        fdi,
        fdi_model: None,
        calibration_runs: 5,
        comp,
        guard,
        payload_max: 0.0,
        // Nuisances and the diagnosis's answers to them are command-line options of `robot
        // run` only: a config describes the arm and its faults.
        nz: Default::default(),
        fdi_command: None,
        no_plots: cli.no_plots,
        live: cli.live.clone(),
        bridge: cli.bridge.is_some(),
        bridge_arg: cli.bridge.clone().unwrap_or_default(),
        swap_at: None,
        swap_model: None,
        swap_command: None,
        swap_warmup: 0.5,
        fdi_restarts: 50,
    };
    if file.is_some() {
        check_against_robot(f, &sec, cli, &a)?;
    }
    Ok(a)
}

/// `--robot` wins over `name`/`urdf`; the rest of `[robot]` stays and must fit it.
fn model_args(f: &RobotFile, sec: &RobotSection, cli: Option<&str>) -> anyhow::Result<ModelArgs> {
    let src = f.source.display();
    let (mut urdf, mut robot) = match (&sec.name, &sec.urdf) {
        (Some(_), Some(_)) => bail!(
            "config {src}: robot.name and robot.urdf are both set: give one, a shipped robot or \
             a URDF file"
        ),
        (None, Some(p)) => {
            let dir = f.source.parent().unwrap_or(Path::new(""));
            (Some(dir.join(p)), None)
        }
        (name, None) => (None, name.clone()),
    };
    if let Some(r) = cli {
        // A path (or a .urdf) is a file; anything else names a shipped robot.
        let file = r.ends_with(".urdf") || r.contains('/');
        urdf = file.then(|| PathBuf::from(r));
        robot = (!file).then(|| r.to_string());
    }
    if urdf.is_none() && robot.is_none() {
        bail!(
            "config {src}: [robot] needs name = \"panda\" (or another shipped robot: ur5, \
             paper-2link) or urdf = \"FILE\"; neither is set"
        );
    }
    Ok(ModelArgs {
        urdf,
        robot,
        tip: sec.tip.clone(),
        gravity: sec.gravity,
    })
}

fn file_faults(f: &RobotFile) -> anyhow::Result<Vec<String>> {
    let src = f.source.display();
    f.scenario
        .faults
        .iter()
        .enumerate()
        .map(|(i, x)| {
            if x.joint < 1 {
                bail!(
                    "config {src}: scenario.faults[{i}].joint = {}: joints count from 1",
                    x.joint
                );
            }
            Ok(format!("{}:{:?}@{:?}", x.joint, x.alpha, x.time))
        })
        .collect()
}

fn payload_arg(v: &toml::Value) -> anyhow::Result<String> {
    let arg = match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Table(_) => {
            let p: PayloadTable = v
                .clone()
                .try_into()
                .map_err(|e: toml::de::Error| anyhow::anyhow!("{}", key_first(&e.to_string())))?;
            format!("{:?}@{:?}", p.kg, p.time)
        }
        other => bail!("{other} is neither \"KG@T\" nor {{ kg = KG, time = T }}"),
    };
    TipPayload::parse(&arg).map_err(anyhow::Error::msg)?;
    Ok(arg)
}

/// Every value the file gave, against the robot: what `robot run` would refuse later, named
/// here by its key. Values from the command line are left to `robot run`'s own messages.
fn check_against_robot(
    f: &RobotFile,
    sec: &RobotSection,
    cli: &Overrides,
    a: &RunArgs,
) -> anyhow::Result<()> {
    let src = f.source.display();
    let key = |k: &str| format!("config {src}: {k}");
    let model_key = match (cli.robot.is_some(), sec.urdf.is_some()) {
        (true, _) => "--robot",
        (false, true) => "robot.urdf",
        (false, false) => "robot.name",
    };
    let robot = a.lp.model.load().with_context(|| key(model_key))?;
    let (n, name) = (robot.dof(), robot.name().to_string());
    let home = match &sec.home {
        Some(h) if h.len() != n => bail!(
            "{}: {} values for the {n}-joint robot '{name}'",
            key("robot.home"),
            h.len()
        ),
        Some(h) if h.iter().any(|x| !x.is_finite()) => {
            bail!("{}: every value must be finite", key("robot.home"))
        }
        Some(h) => h.clone(),
        None => default_home(&robot),
    };
    if let Some(t) = &sec.traj {
        if t.len() != n {
            bail!(
                "{}: {} entries for the {n}-joint robot '{name}'",
                key("robot.traj"),
                t.len()
            );
        }
        if let Some(s) = t.iter().find(|s| s.contains(',')) {
            bail!("{}: '{s}' is more than one entry", key("robot.traj"));
        }
        let specs: Vec<&str> = t.iter().map(String::as_str).collect();
        RobotTrajectory::parse(&home, &specs)
            .map_err(|e| anyhow::anyhow!("{}: {e}", key("robot.traj")))?;
    }
    if f.run.duration.is_some() && cli.duration.is_none() {
        let d = a.lp.duration;
        if !(d.is_finite() && d > 0.0) {
            bail!("{}: {d} s is not a positive time", key("run.duration"));
        }
    }
    let rate_from_file = f.run.rate_hz.is_some() && cli.rate.is_none();
    let (lo, hi) = RATE_RANGE_HZ;
    if rate_from_file && !(a.lp.rate >= lo && a.lp.rate <= hi) {
        bail!(
            "{}: {}",
            key("run.rate_hz"),
            RobotPlantError::Rate(a.lp.rate)
        );
    }
    let setup = a.lp.resolve().with_context(|| format!("config {src}"))?;
    let reference = match (&sec.traj, &sec.home) {
        (Some(_), _) => "robot.traj",
        (None, Some(_)) => "robot.home",
        (None, None) => "the default reference",
    };
    setup
        .cfg
        .trajectory
        .check_limits(&robot)
        .map_err(|e| anyhow::anyhow!("{}: {e}", key(reference)))?;
    let mut pc = setup.cfg.plant.clone();
    (pc.q0, pc.qd0) = (0..n)
        .map(|j| {
            let (q, qd, _) = setup.cfg.trajectory.eval(j, 0.0);
            (q, qd)
        })
        .unzip();
    if let Err(e) = RobotPlant::new(robot, &pc) {
        let at = match &e {
            RobotPlantError::Rate(_) if rate_from_file => Some("run.rate_hz"),
            RobotPlantError::FaultJoint { .. }
            | RobotPlantError::FaultAlpha { .. }
            | RobotPlantError::FaultStart { .. }
                if cli.faults.is_empty() =>
            {
                Some("scenario.faults")
            }
            RobotPlantError::Uncertainty(_) => Some("plant.uncertainty"),
            RobotPlantError::Payload(_) => Some("robot.payload"),
            RobotPlantError::Q0Limit { .. } => Some(reference),
            _ => None,
        };
        match at {
            Some(k) => bail!("{}: {e}", key(k)),
            None => bail!("{e}"),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
