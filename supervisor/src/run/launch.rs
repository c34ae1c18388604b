//! The process set: each child's command line built from the config, spawning, and shutdown.

use crate::config::{Config, FdiVariant};
use crate::role::Role;
use anyhow::{bail, Context};
use ipc_types::StateSample;
use node::cli::Clock;
use node::spawn::{self, ChildProc};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// One fdi process and the variant it runs.
pub(crate) struct FdiProc {
    pub variant: String,
    pub instance: u32,
    pub proc: ChildProc,
}

/// The process set.
#[derive(Default)]
pub(crate) struct Children {
    pub plant: Option<ChildProc>,
    pub controller: Option<ChildProc>,
    /// The selected fdi.
    pub fdi: Option<FdiProc>,
    /// The fdi warming up during a swap.
    pub candidate: Option<FdiProc>,
    /// The Zenoh bridge (`--bridge`): outside the loop, never restarted.
    pub bridge: Option<ChildProc>,
}

impl Children {
    pub fn get(&self, role: Role) -> Option<&ChildProc> {
        match role {
            Role::Plant => self.plant.as_ref(),
            Role::Controller => self.controller.as_ref(),
            Role::Fdi => self.fdi.as_ref().map(|f| &f.proc),
        }
    }

    pub fn get_mut(&mut self, role: Role) -> Option<&mut ChildProc> {
        match role {
            Role::Plant => self.plant.as_mut(),
            Role::Controller => self.controller.as_mut(),
            Role::Fdi => self.fdi.as_mut().map(|f| &mut f.proc),
        }
    }

    pub fn all_mut(&mut self) -> impl Iterator<Item = &mut ChildProc> {
        self.plant
            .iter_mut()
            .chain(self.controller.iter_mut())
            .chain(self.fdi.iter_mut().map(|f| &mut f.proc))
            .chain(self.candidate.iter_mut().map(|f| &mut f.proc))
            .chain(self.bridge.iter_mut())
    }

    /// SIGTERM to all (plant first, so that ticking stops), then reap each.
    pub fn shutdown(&mut self) {
        for c in self.all_mut() {
            c.signal(libc::SIGCONT);
            c.signal(libc::SIGTERM);
        }
        for c in self.all_mut() {
            c.terminate(Duration::from_secs(3));
        }
    }
}

/// Starts the stack's processes with command lines from the config.
pub(crate) struct Launcher {
    pub cfg: Config,
    pub namespace: String,
    pub clock: Clock,
    pub logs: PathBuf,
    next_instance: u32,
}

impl Launcher {
    pub fn new(cfg: Config, namespace: String, clock: Clock, logs: PathBuf) -> Self {
        Self {
            cfg,
            namespace,
            clock,
            logs,
            next_instance: 0,
        }
    }

    /// Spawns the plant; `resume` continues a dead plant's simulation from its last state.
    pub fn spawn_plant(
        &self,
        wait_subscribers: usize,
        resume: Option<&StateSample>,
    ) -> anyhow::Result<ChildProc> {
        let a = plant_args(&self.cfg, self.common(), wait_subscribers, resume);
        let exe = spawn::stack_binary("plant")?;
        ChildProc::spawn("plant", &exe, &a, &self.logs.join("plant.log"))
    }

    pub fn spawn_controller(&self) -> anyhow::Result<ChildProc> {
        let a = controller_args(&self.cfg, self.common());
        let exe = spawn::stack_binary("controller")?;
        ChildProc::spawn("controller", &exe, &a, &self.logs.join("controller.log"))
    }

    /// The live view (crate `live`): never real-time, on the supervisor's core when it has
    /// one, so that it shares no core with the plant and the controller.
    pub fn spawn_live(&self, addr: &str) -> anyhow::Result<ChildProc> {
        let exe = spawn::stack_binary("live")?;
        let mut a = vec![
            "--namespace".to_string(),
            self.namespace.clone(),
            "--addr".into(),
            addr.to_string(),
        ];
        if let Some(c) = self.cfg.pinning.supervisor {
            a.extend(["--core".into(), c.to_string()]);
        }
        let thr = self.logs.with_file_name("thresholds.json");
        if thr.is_file() {
            a.extend(["--thresholds".into(), thr.display().to_string()]);
        }
        ChildProc::spawn("live", &exe, &a, &self.logs.join("live.log"))
    }

    /// Spawns an fdi variant with a fresh instance id.
    pub fn spawn_fdi(&mut self, variant: &str) -> anyhow::Result<FdiProc> {
        let v = self.cfg.fdi.variants.get(variant).with_context(|| {
            format!(
                "unknown fdi variant '{variant}' (configured: {})",
                self.cfg.variant_names()
            )
        })?;
        self.next_instance += 1;
        let instance = self.next_instance;
        let (program, args) = fdi_args(&self.cfg, self.common(), variant, v, instance)?;
        let log = self.logs.join(format!("fdi-{variant}-{instance}.log"));
        Ok(FdiProc {
            variant: variant.to_string(),
            instance,
            proc: ChildProc::spawn(variant, &program, &args, &log)?,
        })
    }

    /// Spawns `bridge serve` on this namespace with the extra arguments given.
    pub fn spawn_bridge(&self, extra: &[String]) -> anyhow::Result<ChildProc> {
        let mut a: Vec<String> = vec!["serve".into(), "--namespace".into(), self.namespace.clone()];
        a.extend(extra.iter().cloned());
        let exe = spawn::stack_binary("bridge")?;
        ChildProc::spawn("bridge", &exe, &a, &self.logs.join("bridge.log"))
    }

    fn common(&self) -> Common<'_> {
        Common {
            namespace: &self.namespace,
            clock: self.clock,
        }
    }
}

/// What every child's command line carries.
#[derive(Clone, Copy)]
struct Common<'a> {
    namespace: &'a str,
    clock: Clock,
}

/// The options every stack process takes (node::cli::CommonArgs), for a process pinned to `core`.
fn common_args(cfg: &Config, c: Common, core: Option<usize>) -> Vec<String> {
    let mut a = vec![
        "--namespace".into(),
        c.namespace.to_string(),
        "--clock".into(),
        c.clock.as_str().into(),
    ];
    if let Some(c) = core {
        a.push("--core".into());
        a.push(c.to_string());
    }
    if cfg.run.rt {
        a.push("--rt".into());
        a.push("--rt-priority".into());
        a.push(cfg.run.rt_priority.to_string());
    }
    a
}

/// `--wake`, for the stack's own binaries only: a third-party fdi's command line stays what
/// docs/FDI-CONTRACT.md promises (it needs no wake backend: it listens on the fdi's inbox,
/// which is always a socket, and its optional announcements are only a courtesy).
fn wake_args(cfg: &Config) -> [String; 2] {
    ["--wake".into(), cfg.run.wake.as_str().into()]
}

/// The plant's command line (plant/src/main.rs).
fn plant_args(
    cfg: &Config,
    c: Common,
    wait_subscribers: usize,
    resume: Option<&StateSample>,
) -> Vec<String> {
    let p = &cfg.plant;
    let mut a = common_args(cfg, c, cfg.pinning.plant);
    a.extend(wake_args(cfg));
    if let Some(s) = resume {
        a.extend([
            "--start-tick".into(),
            (s.header.tick + 1).to_string(),
            format!("--qd0={:?},{:?}", s.qd[0], s.qd[1]),
        ]);
        for j in 0..2 {
            if s.fault_alpha[j] > 0.0 {
                a.push(format!("--fault={}:{:?}:0", j + 1, s.fault_alpha[j]));
            }
        }
    }
    let q0 = resume.map(|s| s.q).unwrap_or(p.q0);
    a.extend([
        "--seed".into(),
        cfg.run.seed.to_string(),
        "--uncertainty".into(),
        format!("{:?}", p.uncertainty),
        format!("--q0={:?},{:?}", q0[0], q0[1]),
        "--substeps".into(),
        p.substeps.to_string(),
        "--budget-us".into(),
        p.budget_us.to_string(),
        "--hold-ticks".into(),
        p.hold_ticks.to_string(),
        "--profile".into(),
        p.profile.as_str().into(),
        "--profile-seed".into(),
        p.profile_seed.to_string(),
        "--wait-subscribers".into(),
        wait_subscribers.to_string(),
    ]);
    if c.clock == Clock::Lockstep {
        a.push("--await-ack".into());
    }
    a
}

/// The controller's command line (controller/src/main.rs).
fn controller_args(cfg: &Config, c: Common) -> Vec<String> {
    let g = cfg.gains();
    let mut a = common_args(cfg, c, cfg.pinning.controller);
    a.extend(wake_args(cfg));
    let pair = |v: [f64; 2]| format!("{:?},{:?}", v[0], v[1]);
    // `--key=value`: values may start with '-', which clap would take for an option.
    a.extend([
        format!("--trajectory={}", cfg.scenario.trajectory.to_arg()),
        format!("--kp={}", pair(g.kp)),
        format!("--ki={}", pair(g.ki)),
        format!("--kv={}", pair(g.kv)),
    ]);
    a
}

/// The program and command line of an fdi variant: the shipped `fdi serve` with its method, or
/// the variant's own command (docs/FDI-CONTRACT.md), each followed by the common options.
fn fdi_args(
    cfg: &Config,
    c: Common,
    variant: &str,
    v: &FdiVariant,
    instance: u32,
) -> anyhow::Result<(PathBuf, Vec<String>)> {
    let mut tail = common_args(cfg, c, cfg.pinning.fdi);
    tail.extend(["--instance".into(), instance.to_string()]);
    match (&v.method, &v.command) {
        (_, Some(cmd)) => {
            let mut args: Vec<String> = cmd[1..].to_vec();
            args.extend(tail);
            Ok((Path::new(&cmd[0]).to_path_buf(), args))
        }
        (Some(method), None) => {
            let mut args = vec!["serve".into(), "--method".into(), method.name().into()];
            args.extend(wake_args(cfg));
            if let Some(m) = &v.model {
                args.push("--model".into());
                args.push(m.display().to_string());
            }
            if let Some(lie) = &v.lie {
                args.extend(["--lie".into(), lie.clone()]);
            }
            args.extend(tail);
            Ok((spawn::stack_binary("fdi")?, args))
        }
        (None, None) => bail!("fdi variant '{variant}' has neither method nor command"),
    }
}
