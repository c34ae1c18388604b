//! What a closed loop of a URDF arm is made of, from the options `supervisor robot sim` and
//! `supervisor robot run` share: the robot, the rate, the reference per joint around a home
//! pose, the gains, eq. (8)'s uncertainty, the faults and a payload. One resolution for both, so
//! that the multiprocess run and the in-process loop start from the same configuration.

use crate::robot_cli::ModelArgs;
use anyhow::{bail, Context};
use controller::robot_law::{RobotGains, RobotTrajectory};
use fdi::robot_friction::FrictionAdaptConfig;
use ftc::robot_comp::{RobotCompConfig, RobotGuardConfig};
use plant::robot_nuisance::{EncoderSpike, FrictionDrift, Nuisances, TipContact};
use plant::robot_plant::{JointFault, RobotPlantConfig, TipPayload};
use robot::{JointKind, Robot};
use sim::robot_loop::{RobotLoopConfig, Tracking};
use std::fmt::Write as _;
use std::path::Path;

#[derive(Debug, Clone, clap::Args)]
pub struct LoopArgs {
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
    /// The arm picks up a point mass of KG at its tip at time T (s): no fault, other dynamics.
    #[arg(long, value_name = "KG@T", allow_hyphen_values = true)]
    pub payload: Option<String>,
}

/// Events that are not actuator faults (issue 25) on the plant, and the diagnosis's answers to
/// them: the options `robot sim` and `robot run` share beside [`LoopArgs`].
#[derive(Debug, Clone, Default, clap::Args)]
pub struct NuisanceArgs {
    /// One sample of a joint's encoder off by MRAD at T s (joint 1-based), repeatable.
    #[arg(
        long = "encoder-spike",
        value_name = "J:MRAD@T",
        allow_hyphen_values = true
    )]
    pub encoder_spikes: Vec<String>,
    /// A force at the tip (N, root frame) from T s for DUR_S s, repeatable.
    #[arg(
        long = "contact",
        value_name = "FX,FY,FZ@T:DUR_S",
        allow_hyphen_values = true
    )]
    pub contacts: Vec<String>,
    /// The URDF's friction changes smoothly by CHANGE (−0.3: 30 % less) over OVER_S s.
    #[arg(long, value_name = "CHANGE@OVER_S", allow_hyphen_values = true)]
    pub friction_drift: Option<String>,
    /// Let the diagnosis tell a contact at the tip of up to N newtons from a joint fault (0:
    /// off).
    #[arg(
        long,
        value_name = "N",
        default_value_t = 0.0,
        allow_hyphen_values = true
    )]
    pub contact_max: f64,
    /// Adapt each joint's Coulomb and viscous friction online, frozen from an alarm on: `on`
    /// or TAU_S,MAX_CHANGE,MAX_RATE_PER_S (default 2,0.5,0.1). The bands are fitted with it.
    #[arg(long, value_name = "on|TAU_S,MAX,RATE")]
    pub friction_adapt: Option<String>,
}

/// Every value of a repeatable option through its parser, a refusal naming the option.
fn parse_all<T>(
    opt: &str,
    v: &[String],
    p: fn(&str) -> Result<T, String>,
) -> anyhow::Result<Vec<T>> {
    v.iter()
        .map(|s| p(s).map_err(|e| anyhow::anyhow!("--{opt}: {e}")))
        .collect()
}

impl NuisanceArgs {
    /// The plant's events, parsed and checked against the robot; each refusal names its option.
    pub fn nuisances(&self, robot: &Robot) -> anyhow::Result<Nuisances> {
        let nz = Nuisances {
            spikes: parse_all("encoder-spike", &self.encoder_spikes, EncoderSpike::parse)?,
            contacts: parse_all("contact", &self.contacts, TipContact::parse)?,
            friction_drift: self
                .friction_drift
                .as_deref()
                .map(|s| {
                    FrictionDrift::parse(s).map_err(|e| anyhow::anyhow!("--friction-drift: {e}"))
                })
                .transpose()?,
        };
        nz.check(robot.dof(), robot.name()).map_err(|e| {
            let opt = if e.starts_with("encoder") {
                "encoder-spike"
            } else if e.starts_with("contact") {
                "contact"
            } else {
                "friction-drift"
            };
            anyhow::anyhow!("--{opt}: {e}")
        })?;
        Ok(nz)
    }

    fn adapt(&self) -> anyhow::Result<Option<FrictionAdaptConfig>> {
        self.friction_adapt
            .as_deref()
            .map(|s| {
                FrictionAdaptConfig::parse(s).map_err(|e| anyhow::anyhow!("--friction-adapt: {e}"))
            })
            .transpose()
    }

    /// Whether any diagnosis option is given (they need the shipped diagnosis).
    pub fn diagnosis_options(&self) -> bool {
        self.contact_max != 0.0 || self.friction_adapt.is_some()
    }
}

/// The plant process's options for `n`'s events (`plant robot --help`).
pub fn nuisance_args(n: &Nuisances) -> Vec<String> {
    let mut v: Vec<String> = n
        .spikes
        .iter()
        .map(|s| format!("--encoder-spike={}", s.to_arg()))
        .collect();
    v.extend(
        n.contacts
            .iter()
            .map(|c| format!("--contact={}", c.to_arg())),
    );
    v.extend(
        n.friction_drift
            .map(|d| format!("--friction-drift={}", d.to_arg())),
    );
    v
}

/// The resolved loop with the pieces a process needs as text.
pub struct Setup {
    pub robot: Robot,
    pub cfg: RobotLoopConfig,
    pub home: Vec<f64>,
    pub traj: Vec<String>,
}

impl LoopArgs {
    pub fn setup(&self) -> anyhow::Result<(Robot, RobotLoopConfig)> {
        let s = self.resolve()?;
        Ok((s.robot, s.cfg))
    }

    pub fn resolve(&self) -> anyhow::Result<Setup> {
        let robot = self.model.load()?;
        let n = robot.dof();
        let home = match &self.home {
            Some(s) => {
                node::robot_args::parse_list(s).map_err(|e| anyhow::anyhow!("--home '{s}': {e}"))?
            }
            None => default_home(&robot),
        };
        if home.len() != n {
            bail!(
                "--home has {} values for the {n}-joint robot '{}'",
                home.len(),
                robot.name()
            );
        }
        let traj: Vec<String> = match &self.traj {
            Some(s) => s.split(',').map(|x| x.trim().to_string()).collect(),
            None => default_traj(&robot),
        };
        let specs: Vec<&str> = traj.iter().map(|s| s.as_str()).collect();
        let trajectory =
            RobotTrajectory::parse(&home, &specs).map_err(|e| anyhow::anyhow!("--traj: {e}"))?;
        let preset = controller::Gains::preset(&self.gains)
            .with_context(|| format!("--gains '{}': damped or paper-literal", self.gains))?;
        let faults = self
            .faults
            .iter()
            .map(|s| JointFault::parse(s).map_err(|e| anyhow::anyhow!("--{e}")))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let payload = self
            .payload
            .as_deref()
            .map(|s| TipPayload::parse(s).map_err(|e| anyhow::anyhow!("--{e}")))
            .transpose()?;
        let split_s = faults
            .iter()
            .map(|f| f.start_s)
            .chain(payload.map(|p| p.start_s))
            .reduce(f64::min);
        let mut plant = RobotPlantConfig::at(self.rate, &home);
        plant.uncertainty_bound = self.uncertainty;
        plant.uncertainty_seed = self.seed;
        plant.faults = faults;
        plant.payload = payload;
        let cfg = RobotLoopConfig {
            plant,
            trajectory,
            gains: RobotGains::uniform(n, &preset),
            duration_s: self.duration,
            split_s,
            settle_s: 1.0f64.min(0.25 * self.duration),
            fdi: None,
            comp: None,
            trace: false,
            swap: None,
        };
        Ok(Setup {
            robot,
            cfg,
            home,
            traj,
        })
    }
}

pub(crate) fn default_home(r: &Robot) -> Vec<f64> {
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

/// Per joint: the RMS tracking error before and after the split (a fault's or payload's onset)
/// and the peak torque against the effort limit.
pub fn tracking_table(
    robot: &Robot,
    cfg: &RobotLoopConfig,
    before: &Tracking,
    after: &Tracking,
    tau_peak: &[f64],
) -> String {
    let mut s = String::new();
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
            format!("  {:>18.3e}", after.rms[j])
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "  {:>5}  {:<20}  {:>18.3e}{aft}  {:>8.2} / {lim}",
            j + 1,
            info.name,
            before.rms[j],
            tau_peak[j]
        );
    }
    s
}

/// The diagnosis options `robot sim` and `robot run` share.
pub struct DiagnosisArgs<'a> {
    pub fdi: Option<&'a str>,
    pub fdi_model: Option<&'a Path>,
    /// `robot sim` only: where to write the fitted bands.
    pub save_model: Option<&'a Path>,
    pub calibration_runs: u64,
    pub mass_spread: f64,
    pub payload_max: f64,
    pub comp: bool,
    pub guard: bool,
}

/// The compensation `--comp [--guard]` asks for.
pub fn comp_config(comp: bool, guard: bool) -> anyhow::Result<Option<RobotCompConfig>> {
    if guard && !comp {
        bail!("--guard guards the compensation: add --comp");
    }
    Ok(comp.then(|| RobotCompConfig {
        guard: guard.then(RobotGuardConfig::default),
        ..Default::default()
    }))
}

/// A third party's fdi process (`--fdi-command "PROGRAM ARGS"`) as its program and arguments.
pub fn fdi_command(cmd: &str) -> anyhow::Result<(std::path::PathBuf, Vec<String>)> {
    let mut w = cmd.split_whitespace().map(String::from);
    let Some(program) = w.next() else {
        bail!("--fdi-command is empty: give the program and its arguments");
    };
    Ok((program.into(), w.collect()))
}

/// Puts the diagnosis and the compensation the options ask for into `cfg`: the model from
/// `--fdi-model`, or bands fitted in process (and saved with `--save-model`). Returns what the
/// bands came from, or None without a diagnosis.
pub fn apply_diagnosis(
    d: &DiagnosisArgs,
    robot: &Robot,
    cfg: &mut RobotLoopConfig,
) -> anyhow::Result<Option<String>> {
    apply_diagnosis_with(d, &NuisanceArgs::default(), robot, cfg)
}

/// [`apply_diagnosis`] with the contact hypothesis and the friction adaptation of `nz` (its
/// events are the plant's, put in by the caller).
pub fn apply_diagnosis_with(
    d: &DiagnosisArgs,
    nz: &NuisanceArgs,
    robot: &Robot,
    cfg: &mut RobotLoopConfig,
) -> anyhow::Result<Option<String>> {
    let rate = cfg.plant.rate_hz;
    let adapt = nz.adapt()?;
    if d.fdi.is_none() && nz.diagnosis_options() {
        bail!("--contact-max and --friction-adapt belong to a diagnosis: add --fdi observer");
    }
    if d.fdi_model.is_some() && adapt.is_some() {
        bail!(
            "--friction-adapt changes the residual the bands are fitted on: with --fdi-model the \
             model file's own setting holds (fit one with --friction-adapt and --save-model)"
        );
    }
    match d.fdi {
        None if d.comp => bail!("--comp acts on a diagnosis: add --fdi observer"),
        None if d.fdi_model.is_some() || d.save_model.is_some() || d.payload_max != 0.0 => {
            bail!(
                "--fdi-model, --save-model and --payload-max belong to a diagnosis: add --fdi \
                 observer"
            )
        }
        None => Ok(None),
        Some("observer") => {
            if d.guard && !d.comp {
                bail!("--guard guards the compensation: add --comp");
            }
            let (mut m, note) = match d.fdi_model {
                Some(path) => {
                    if d.save_model.is_some() {
                        bail!("--save-model writes fitted bands; with --fdi-model none are fitted");
                    }
                    let (m, note) =
                        fdi::robot_model_file::load(path).map_err(anyhow::Error::msg)?;
                    m.check(robot, rate)
                        .map_err(|e| anyhow::anyhow!("--fdi-model {}: {e}", path.display()))?;
                    (m, format!("from {} ({note})", path.display()))
                }
                None => {
                    let (m, note) = crate::robot_sim_cli::fit_bands_with(
                        d.calibration_runs,
                        d.mass_spread,
                        robot,
                        cfg,
                        adapt,
                    )?;
                    if let Some(path) = d.save_model {
                        fdi::robot_model_file::save(path, &m, &note).map_err(anyhow::Error::msg)?;
                    }
                    (m, note)
                }
            };
            m.payload_max_kg = d.payload_max;
            m.check(robot, rate)
                .map_err(|e| anyhow::anyhow!("--payload-max: {e}"))?;
            m.contact_max_n = nz.contact_max;
            m.check(robot, rate)
                .map_err(|e| anyhow::anyhow!("--contact-max: {e}"))?;
            cfg.fdi = Some(m);
            cfg.comp = comp_config(d.comp, d.guard)?;
            Ok(Some(note))
        }
        Some(m @ ("manfis" | "cusum")) => bail!(
            "--fdi {m}: a two-joint method of the paper's arm; on an n-joint robot use \
             --fdi observer"
        ),
        Some(m) => bail!("--fdi '{m}': unknown; the n-joint method is 'observer'"),
    }
}
