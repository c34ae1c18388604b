//! `supervisor`: runs the fault-tolerant control stack and reports on it.

use anyhow::Context;
use clap::{Parser, Subcommand};
use ftc::FtcRule;
use node::cli::Clock;
use std::path::{Path, PathBuf};
use supervisor::config::Config;
use supervisor::robot_config::{self, RobotFile};
use supervisor::run::{self, RunOptions};

#[derive(Debug, Parser)]
#[command(
    name = "supervisor",
    about = "Fault-tolerant control of a two-link arm (CT-PID, M-ANFIS fdi, gain scheduling) as iceoryx2 processes"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, clap::Args, Clone)]
struct RunArgs {
    /// TOML config over the embedded default (`supervisor config` prints it); with a [robot]
    /// section, the n-joint stack of that arm (docs/ROBOTS.md, "From a config file").
    #[arg(long)]
    config: Option<PathBuf>,
    /// Run length in seconds (overrides run.duration).
    #[arg(long, allow_negative_numbers = true)]
    duration: Option<f64>,
    /// realtime: hard 100 Hz; lockstep: deterministic, as fast as the processes answer.
    #[arg(long, value_enum)]
    clock: Option<Clock>,
    /// Prefix of every iceoryx2 service.
    #[arg(long, default_value = ipc_types::services::DEFAULT_NAMESPACE)]
    namespace: String,
    /// Output directory: report.json, recording.csv, plots, logs/.
    #[arg(long, default_value = "out/run")]
    out: PathBuf,
    /// Seed of the plant's uncertainty (overrides run.seed).
    #[arg(long)]
    seed: Option<u64>,
    /// FTC rule: none, gs-sudden, gs (eq. 5 with the eq. 9 ramp from detection), gs-iso (the
    /// same ramp from isolation), comp (overrides run.ftc).
    #[arg(long, value_parser = FtcRule::parse)]
    ftc: Option<FtcRule>,
    /// Put the FTC safety monitor between the fdi and the gains (docs/FTC.md, "The safety
    /// layer"), with run.guard's settings or the defaults.
    #[arg(long)]
    guard: bool,
    /// Plant profile: ideal (the paper's plant) or realistic (overrides plant.profile).
    #[arg(long, value_enum)]
    profile: Option<supervisor::config::ProfileName>,
    /// SCHED_FIFO + mlockall for the children (warns and goes on where refused).
    #[arg(long)]
    rt: bool,
    /// How the plant and the controller wake each other: futex or socket (overrides run.wake).
    #[arg(long, value_enum)]
    wake: Option<node::wake::WakeBackend>,
    /// Do not render the PNG plots.
    #[arg(long)]
    no_plots: bool,
    /// Do not draw the live status line.
    #[arg(long)]
    quiet: bool,
    /// Do not write recording.mcap (the CSV is always written).
    #[arg(long)]
    no_mcap: bool,
    /// Serve the run live over the Foxglove WebSocket protocol (the `live` process) at ADDR.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    live: Option<String>,
    /// Also run `bridge serve`: the stack's services over Zenoh (default: listens on
    /// tcp/127.0.0.1:7447, multicast scouting off).
    #[arg(long)]
    bridge: bool,
    /// An argument for the bridge, e.g. --bridge-arg=--robot=arm1 (repeatable; implies --bridge).
    #[arg(long, allow_hyphen_values = true)]
    bridge_arg: Vec<String>,
    /// Drive a URDF arm instead of the paper's: a shipped robot (panda, ur5, paper-2link) or a
    /// URDF file, as `supervisor robot run` does with this run's options (docs/ROBOTS.md);
    /// beside --config it replaces the file's [robot] name or urdf.
    #[arg(long, value_name = "NAME|FILE")]
    robot: Option<String>,
    /// Tick rate (Hz), 50 to 1000, with --robot or a [robot] config (default 1000; the paper's
    /// two-joint stack runs at 100 Hz).
    #[arg(long)]
    rate: Option<f64>,
    /// A torque loss `JOINT:ALPHA@T` on the URDF arm, with --robot or a [robot] config
    /// (repeatable; replaces the file's faults; the paper's scenario takes its faults from the
    /// config).
    #[arg(long = "fault", value_name = "J:ALPHA@T")]
    faults: Vec<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Source {
    Auto,
    Csv,
    Mcap,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Spawn the process set and run the scenario (default: the paper's, fault f2 at 24 s).
    Run(RunArgs),
    /// Render plots and the text summary from a recorded run directory.
    Report {
        /// A directory written by `supervisor run` (recording.csv or recording.mcap, report.json).
        dir: PathBuf,
        /// Which recording to read: auto (the CSV, else the MCAP), csv or mcap.
        #[arg(long, value_enum, default_value = "auto")]
        from: Source,
    },
    /// Feed a recording (a stack's recording.mcap or a ROS 2 bag) through an fdi and the FTC
    /// rule in open loop, and compare the new fdi's outputs with the recorded ones.
    Replay(supervisor::replay::ReplayArgs),
    /// Print the embedded default config.
    Config,
    /// A long run with seeded random joint faults, fdi swaps and process kills.
    Soak {
        #[command(flatten)]
        run: RunArgs,
        /// Mean seconds between joint-fault episodes.
        #[arg(long, default_value_t = 6.0)]
        fault_every: f64,
        /// Mean seconds between fdi swaps.
        #[arg(long, default_value_t = 40.0)]
        swap_every: f64,
        /// Mean seconds between process faults (kill or stop).
        #[arg(long, default_value_t = 60.0)]
        kill_every: f64,
        /// Mean seconds between lie episodes: a lying fdi variant swapped in for 4–8 s (0: none).
        #[arg(long, default_value_t = 30.0)]
        lie_every: f64,
        /// Soak without the FTC safety layer that the default soak turns on: what the lies do
        /// to an unguarded rule (the over-actuation bar then fails).
        #[arg(long)]
        unguarded: bool,
    },
    /// A live status line per robot from Zenoh (runs `bridge monitor` beside this binary).
    Monitor {
        /// The Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (a robot's bridge).
        #[arg(long)]
        zenoh: String,
        /// Only this robot (default: every robot seen).
        #[arg(long)]
        robot: Option<String>,
        /// Stop after this many seconds (default: until interrupted).
        #[arg(long)]
        duration: Option<f64>,
    },
    /// A robot model from its URDF: the chain, inverse and forward dynamics, mass matrix.
    Robot {
        #[command(subcommand)]
        cmd: supervisor::robot_cli::RobotCmd,
    },
    /// Talk to a running supervisor.
    Ctl {
        #[command(subcommand)]
        cmd: CtlCmd,
    },
}

#[derive(Debug, Subcommand)]
enum CtlCmd {
    /// Swap the fdi process at runtime (spawn, warm up, switch at a tick boundary, retire).
    SwapFdi {
        /// The fdi variant to swap to (a name under [fdi.variants] of the running config).
        #[arg(long)]
        to: String,
        #[arg(long, default_value = ipc_types::services::DEFAULT_NAMESPACE)]
        namespace: String,
        /// Seconds to wait for the outcome.
        #[arg(long, default_value_t = 30.0)]
        timeout: f64,
    },
}

fn build_config(a: &RunArgs) -> anyhow::Result<Config> {
    let mut cfg = match &a.config {
        Some(p) => Config::load(p)?,
        None => Config::embedded(),
    };
    if let Some(d) = a.duration {
        cfg.run.duration = d;
    }
    if let Some(c) = a.clock {
        cfg.run.clock = c;
    }
    if let Some(s) = a.seed {
        cfg.run.seed = s;
    }
    if let Some(f) = a.ftc {
        cfg.run.ftc = f;
    }
    if a.guard && cfg.run.guard.is_none() {
        cfg.run.guard = Some(ftc::GuardConfig::default());
    }
    if let Some(p) = a.profile {
        cfg.plant.profile = p;
    }
    if a.rt {
        cfg.run.rt = true;
    }
    if let Some(w) = a.wake {
        cfg.run.wake = w;
    }
    cfg.validate()
        .map_err(|e| anyhow::anyhow!("invalid option: {e}"))?;
    Ok(cfg)
}

fn main() {
    if let Err(e) = real_main() {
        eprintln!("supervisor: error: {e:#}");
        std::process::exit(1);
    }
}

fn real_main() -> anyhow::Result<()> {
    match Cli::parse().cmd {
        Cmd::Run(a) => run_cmd(&a),
        Cmd::Report { dir, from } => report_cmd(&dir, from),
        Cmd::Replay(a) => supervisor::replay::cli(&a),
        Cmd::Soak {
            run: a,
            fault_every,
            swap_every,
            kill_every,
            lie_every,
            unguarded,
        } => soak_cmd(
            a,
            supervisor::soak::SoakPlan {
                fault_every_s: fault_every,
                swap_every_s: swap_every,
                kill_every_s: kill_every,
                lie_every_s: lie_every,
            },
            unguarded,
        ),
        Cmd::Monitor {
            zenoh,
            robot,
            duration,
        } => monitor_cmd(&zenoh, robot, duration),
        Cmd::Robot { cmd } => supervisor::robot_cli::run(&cmd),
        Cmd::Config => {
            print!("{}", supervisor::config::DEFAULT_TOML);
            Ok(())
        }
        Cmd::Ctl {
            cmd:
                CtlCmd::SwapFdi {
                    to,
                    namespace,
                    timeout,
                },
        } => {
            let o = supervisor::ctl::swap_fdi(
                &namespace,
                &to,
                std::time::Duration::from_secs_f64(timeout.max(0.1)),
            )?;
            if !o.accepted {
                anyhow::bail!("swap refused: {}", o.message);
            }
            println!("{}", o.message);
            Ok(())
        }
    }
}

fn run_cmd(a: &RunArgs) -> anyhow::Result<()> {
    let file = match &a.config {
        Some(p) => RobotFile::load_if_robot(p, a.robot.is_some())?,
        None => None,
    };
    if a.robot.is_some() || file.is_some() {
        return supervisor::robot_run::run(&robot_run_args(a, file.as_ref())?);
    }
    if a.rate.is_some() || !a.faults.is_empty() {
        anyhow::bail!(
            "--rate and --fault belong to --robot or a [robot] config: the paper's two-joint \
             stack runs at 100 Hz and takes its faults from the config ([scenario] faults)"
        );
    }
    let cfg = build_config(a)?;
    let opts = RunOptions {
        config: cfg,
        out: a.out.clone(),
        namespace: a.namespace.clone(),
        status_line: !a.quiet,
        plots: !a.no_plots,
        mcap: !a.no_mcap,
        live: a.live.clone(),
        bridge: (a.bridge || !a.bridge_arg.is_empty()).then(|| a.bridge_arg.clone()),
    };
    let report = run::run(&opts)?;
    print!("{}", run::summary(&report, &a.out));
    if opts.plots {
        let rec = report::record::Recording::read(&a.out.join("recording.csv"))?;
        let thr = run::residual_thresholds(&opts.config);
        let set = report::plots::render_with(&rec, Some(&report), thr.as_ref(), &a.out)
            .context("rendering plots")?;
        println!(
            "plots: {} PNG files in {}",
            set.files.len(),
            a.out.display()
        );
    }
    if report.ended_by.starts_with("signal") {
        std::process::exit(130);
    }
    Ok(())
}

/// Execs `bridge monitor`: the supervisor itself does not link Zenoh.
fn monitor_cmd(endpoint: &str, robot: Option<String>, duration: Option<f64>) -> anyhow::Result<()> {
    use std::os::unix::process::CommandExt;
    let exe = node::spawn::stack_binary("bridge")?;
    let mut cmd = std::process::Command::new(&exe);
    cmd.args(["monitor", "--connect", endpoint]);
    if let Some(r) = robot {
        cmd.args(["--robot", &r]);
    }
    if let Some(d) = duration {
        cmd.arg(format!("--duration={d}"));
    }
    let err = cmd.exec();
    Err(anyhow::anyhow!("cannot run {}: {err}", exe.display()))
}

/// The recording of a run directory, from the CSV or the MCAP (the same table either way).
fn read_recording(dir: &Path, from: Source) -> anyhow::Result<report::record::Recording> {
    let csv = dir.join("recording.csv");
    let mcap = dir.join("recording.mcap");
    let use_mcap = match from {
        Source::Csv => false,
        Source::Mcap => true,
        Source::Auto => !csv.is_file() && mcap.is_file(),
    };
    if !use_mcap {
        return Ok(report::record::Recording::read(&csv)?);
    }
    let (rec, info) = report::mcap::read(&mcap)?;
    eprintln!(
        "read {} ticks from {}{}",
        rec.len(),
        mcap.display(),
        if info.complete {
            ""
        } else {
            " (no footer: the writer was killed; read up to its last complete chunk)"
        }
    );
    Ok(rec)
}

fn report_cmd(dir: &Path, from: Source) -> anyhow::Result<()> {
    let rec = read_recording(dir, from)?;
    let report: Option<report::metrics::Report> =
        match std::fs::read_to_string(dir.join("report.json")) {
            Ok(t) => Some(
                serde_json::from_str(&t)
                    .with_context(|| format!("{}/report.json is not a report", dir.display()))?,
            ),
            Err(_) => None,
        };
    let thr: Option<report::plots::Thresholds> =
        std::fs::read_to_string(dir.join("thresholds.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
    let set = report::plots::render_with(&rec, report.as_ref(), thr.as_ref(), dir)?;
    if let Some(r) = &report {
        print!("{}", run::summary(r, dir));
    }
    for f in set.files {
        println!("{}", f.display());
    }
    Ok(())
}

/// `supervisor run --robot` or a `[robot]` config: the n-joint stack (`supervisor robot run`)
/// with this run's options over the file's; the two-joint stack's own options are refused by
/// name.
fn robot_run_args(
    a: &RunArgs,
    file: Option<&RobotFile>,
) -> anyhow::Result<supervisor::robot_run::RunArgs> {
    for (given, opt) in [
        (a.profile.is_some(), "--profile"),
        (a.wake.is_some(), "--wake"),
        (a.no_mcap, "--no-mcap"),
    ] {
        if given {
            anyhow::bail!(
                "{opt} is an option of the paper's two-joint stack, not yet of --robot \
                 (supervisor robot run --help lists what an n-joint run takes)"
            );
        }
    }
    robot_config::run_args(
        file,
        &robot_config::Overrides {
            robot: a.robot.clone(),
            rate: a.rate,
            duration: a.duration,
            clock: a.clock,
            seed: a.seed,
            ftc: a.ftc,
            guard: a.guard,
            rt: a.rt,
            faults: a.faults.clone(),
            namespace: a.namespace.clone(),
            out: a.out.clone(),
            no_plots: a.no_plots,
            live: a.live.clone(),
            // The n-joint bridge (`bridge serve --contract v3`), as `robot run --bridge`.
            bridge: (a.bridge || !a.bridge_arg.is_empty()).then(|| a.bridge_arg.clone()),
        },
    )
}

fn soak_cmd(
    mut a: RunArgs,
    plan: supervisor::soak::SoakPlan,
    unguarded: bool,
) -> anyhow::Result<()> {
    if a.robot.is_some() || a.rate.is_some() || !a.faults.is_empty() {
        anyhow::bail!("soak drives the paper's two-joint stack: --robot, --rate and --fault are not yet soak options");
    }
    if a.out == Path::new("out/run") {
        a.out = PathBuf::from("out/soak");
    }
    let mut cfg = build_config(&a)?;
    if a.config.is_none() {
        // The paper's M-ANFIS latches its alarm (a partial fault is taken as permanent): a soak
        // of faults that come and go runs on an fdi that clears and re-arms.
        supervisor::soak::default_fdi(&mut cfg);
    }
    if unguarded {
        cfg.run.guard = None;
    }
    let duration = a.duration.unwrap_or(600.0);
    let s = supervisor::soak::soak(
        &cfg,
        duration,
        cfg.run.seed,
        &plan,
        &a.out,
        &a.namespace,
        !a.quiet,
    )?;
    print!("{}", supervisor::soak::summary_text(&s));
    println!("report: {}", a.out.join("soak.json").display());
    if !s.invariants_ok {
        std::process::exit(3);
    }
    Ok(())
}

node::no_clashing_arguments!(Cli);
