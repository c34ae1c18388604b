//! `supervisor replay FILE.mcap`: the recorded state and torque streams, fed through the real
//! fdi process (any variant, a third party's included: the same services and contract as a live
//! run) and the supervisor's FTC rule, in open loop: the recorded arm does not react to the
//! gains. Writes what a run writes (report.json, recording.csv/.mcap, plots) plus the
//! comparison of the new fdi's outputs with the recorded ones.
//!
//! Per tick k, as the plant and the controller would: state k is published and wakes the fdi,
//! the replay waits for the fdi's output k (lockstep: every tick is answered), applies the FTC
//! rule, records, then publishes torque k, which the fdi uses with state k + 1.

pub mod compare;
pub mod source;

use crate::config::Config;
use crate::run::finalize::track_detection;
use crate::run::launch::Launcher;
use anyhow::{bail, Context};
use compare::Comparison;
use ftc::{FtcRule, FtcSupervisor};
use ipc_types::services::{Inbox, Topic};
use ipc_types::{validate, FdiSample, StateSample, TorqueSample, DT};
use node::bus::{self, Bus};
use node::cli::Clock;
use node::signals;
use node::time::monotonic_ns;
use report::mcap::{McapRecorder, Seen};
use report::metrics::{FaultRecord, Hist, ProcessStats, Report};
use report::record::Recorder;
use serde::Serialize;
use sim::TickRecord;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The recording: a stack's recording.mcap or a ROS 2 bag (MCAP) of another robot.
    pub file: PathBuf,
    /// The fdi variant to run (a name under [fdi.variants]; default: the config's active one).
    #[arg(long)]
    pub fdi: Option<String>,
    /// FTC rule applied to the new fdi's outputs: none, gs-sudden, gs, gs-iso, comp.
    #[arg(long, value_parser = FtcRule::parse)]
    pub ftc: Option<FtcRule>,
    /// TOML config over the embedded default (the fdi variants, the FTC settings).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "out/replay")]
    pub out: PathBuf,
    /// Times real time (1: the recording's own pace), or max: as fast as the fdi answers.
    #[arg(long, default_value = "max")]
    pub speed: String,
    /// Which streams to replay: auto (the stack's channels if the file has them), stack, ros2.
    #[arg(long, value_enum, default_value = "auto")]
    pub from: source::From,
    /// ROS 2 topic of the sensor_msgs/msg/JointState stream.
    #[arg(long, default_value = report::ros2::JOINT_STATES)]
    pub joint_states: String,
    /// ROS 2 topic of the std_msgs/msg/Float64MultiArray torque command.
    #[arg(long, default_value = report::ros2::EFFORT_COMMAND)]
    pub effort_command: String,
    /// The bag's names of the stack's joints 1 and 2, comma-separated; the command's data are
    /// taken in this order.
    #[arg(long, default_value = "joint1,joint2", value_delimiter = ',')]
    pub joints: Vec<String>,
    /// Prefix of the replay's iceoryx2 services (concurrent replays need different ones).
    #[arg(long, default_value = "ftc-replay")]
    pub namespace: String,
    /// Do not render the PNG plots.
    #[arg(long)]
    pub no_plots: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    Max,
    Times(f64),
}

pub fn parse_speed(s: &str) -> Result<Speed, String> {
    if s == "max" {
        return Ok(Speed::Max);
    }
    match s.parse::<f64>() {
        Ok(x) if x > 0.0 && x.is_finite() => Ok(Speed::Times(x)),
        _ => Err(format!(
            "--speed '{s}' is neither max nor a positive factor"
        )),
    }
}

/// The `replay` key of report.json.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayInfo {
    pub source: String,
    /// Which streams were replayed: "stack" or "ros2".
    pub streams: String,
    /// The file had its footer (false: replayed up to its last complete chunk).
    pub complete: bool,
    pub fdi: String,
    pub recorded_fdi: Option<String>,
    pub ticks: u64,
    pub fdi_outputs_compared: u64,
    pub fdi_outputs_identical: u64,
    pub wall_s: f64,
    /// Replayed seconds of recording per second of wall time.
    pub speed_x: f64,
    pub comparison: Comparison,
}

pub fn cli(a: &ReplayArgs) -> anyhow::Result<()> {
    let mut cfg = match &a.config {
        Some(p) => Config::load(p)?,
        None => Config::embedded(),
    };
    if let Some(f) = &a.fdi {
        // A method of the shipped fdi binary is a variant even when the config does not list it
        // (the default config lists manfis and observer only).
        if !cfg.fdi.variants.contains_key(f) {
            if let Ok(m) = fdi::methods::Method::parse(f) {
                cfg.fdi
                    .variants
                    .insert(f.clone(), crate::config::FdiVariant::method(m));
            }
        }
        cfg.fdi.active = f.clone();
    }
    if let Some(r) = a.ftc {
        cfg.run.ftc = r;
    }
    cfg.run.clock = Clock::Lockstep;
    cfg.validate()
        .map_err(|e| anyhow::anyhow!("invalid option: {e}"))?;
    let topics = source::Ros2Topics {
        joint_states: a.joint_states.clone(),
        effort_command: a.effort_command.clone(),
        joints: a.joints.clone(),
    };
    // Parsed here rather than by clap, whose errors take three lines.
    let speed = parse_speed(&a.speed).map_err(anyhow::Error::msg)?;
    let rec = source::read(&a.file, a.from, &topics)?;
    let report = replay(&cfg, &rec, a, speed)?;
    let info = serde_json::to_value(&report)?;
    print!("{}", summary(&info["replay"]));
    if !a.no_plots {
        let table = report::record::Recording::read(&a.out.join("recording.csv"))?;
        let thr = crate::run::residual_thresholds(&cfg);
        let set = report::plots::render_with(&table, Some(&report.run), thr.as_ref(), &a.out)
            .context("rendering plots")?;
        println!(
            "plots: {} PNG files in {}",
            set.files.len(),
            a.out.display()
        );
    }
    println!("report: {}", a.out.join("report.json").display());
    Ok(())
}

/// report.json of a replay: a run's report with the `replay` key.
#[derive(Debug, Serialize)]
pub struct ReplayReport {
    #[serde(flatten)]
    pub run: Report,
    pub replay: ReplayInfo,
}

fn replay(
    cfg: &Config,
    rec: &source::Recorded,
    a: &ReplayArgs,
    speed: Speed,
) -> anyhow::Result<ReplayReport> {
    let out = &a.out;
    ipc_types::services::validate_namespace(&a.namespace).map_err(anyhow::Error::msg)?;
    std::fs::create_dir_all(out)
        .with_context(|| format!("cannot create --out {}", out.display()))?;
    let logs = out.join("logs");
    let _ = std::fs::remove_dir_all(&logs);
    std::fs::create_dir_all(&logs)?;
    if let Some(t) = crate::run::residual_thresholds(cfg) {
        std::fs::write(
            out.join("thresholds.json"),
            serde_json::to_string_pretty(&t)?,
        )?;
    }
    signals::install_termination_handler();
    let bus = Bus::with_wake(&a.namespace, "replay", cfg.run.wake)?;
    bus.try_cleanup_dead_nodes();
    let state_out = bus.outlet::<StateSample>(Topic::State, &[Inbox::Fdi])?;
    let torque_out = bus.publisher::<TorqueSample>(Topic::Torque)?;
    let fdi_in = bus.subscriber::<FdiSample>(Topic::Fdi)?;
    let inbox = bus.listener(Inbox::Supervisor)?;
    let mut launcher = Launcher::new(
        cfg.clone(),
        a.namespace.clone(),
        Clock::Lockstep,
        logs.clone(),
    );
    let mut fdi = launcher.spawn_fdi(&cfg.fdi.active)?;
    // The fdi subscribes to the state, then the torque; both before the first tick.
    let t0 = Instant::now();
    while bus.subscriber_count::<StateSample>(Topic::State)? < 1
        || bus.subscriber_count::<TorqueSample>(Topic::Torque)? < 1
    {
        if let Some(s) = fdi.proc.poll_exit() {
            bail!(
                "the fdi '{}' exited during start-up ({}); its log {} ends with:\n{}",
                fdi.variant,
                node::spawn::describe(&s),
                fdi.proc.log.display(),
                fdi.proc.log_tail(8)
            );
        }
        if t0.elapsed() > Duration::from_secs(20) || signals::termination_requested() {
            bail!("the fdi '{}' did not subscribe within 20 s", fdi.variant);
        }
        std::thread::sleep(Duration::from_millis(5));
    }

    let mut csv = Recorder::create(&out.join("recording.csv"))?;
    let mut mcap = create_mcap(cfg, a, rec)?;
    let mut ftc = FtcSupervisor::new(cfg.ftc_config(), vec![]);
    let mut run = Report {
        clock: "replay".into(),
        duration_s: rec.ticks.len() as f64 * DT,
        ftc: cfg.run.ftc.name().into(),
        ended_by: "end of recording".into(),
        namespace: a.namespace.clone(),
        ..Default::default()
    };
    let mut cmp = compare::Comparer::default();
    let mut sup_hist = Hist::default();
    let mut fdi_hist = Hist::default();
    let mut last_alarm = false;
    let mut alpha_true = [0.0f64; 2];
    let started = Instant::now();
    let result = (|| -> anyhow::Result<()> {
        for (i, tick) in rec.ticks.iter().enumerate() {
            if signals::termination_requested() {
                run.ended_by = "signal".into();
                break;
            }
            if let Speed::Times(x) = speed {
                let due = started + Duration::from_secs_f64(i as f64 * DT / x);
                if let Some(d) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(d);
                }
            }
            let k = tick.state.header.tick;
            // The fdi would drop a state it refuses and never answer: say why here instead.
            validate::state(&tick.state)
                .map_err(|e| anyhow::anyhow!("{}: tick {k}: {e}", a.file.display()))?;
            let seen_state = monotonic_ns();
            state_out.send(tick.state).map_err(anyhow::Error::msg)?;
            let f = await_output(&fdi_in, &inbox, &mut fdi, k)?;
            let seen_fdi = monotonic_ns();
            let c0 = monotonic_ns();
            fdi_hist.record_ns(f.compute_ns);
            let gains = ftc.on_tick(&tick.state, tick.torque.as_ref(), Some(&f));
            track_detection(&mut run.detections, &mut last_alarm, &f, &fdi.variant);
            for (j, (&now, &before)) in tick.state.fault_alpha.iter().zip(&alpha_true).enumerate() {
                if now != before {
                    run.faults.push(FaultRecord {
                        tick: k,
                        joint: j as u32 + 1,
                        alpha: now,
                    });
                }
            }
            alpha_true = tick.state.fault_alpha;
            cmp.add(&tick.state, tick.fdi.as_ref(), &f);
            let record = TickRecord {
                state: tick.state,
                torque: tick.torque.unwrap_or_default(),
                fdi: Some(f),
                gains,
            };
            csv.row(&record, tick.torque.is_some())?;
            let seen = Seen {
                state_ns: seen_state,
                torque_ns: seen_state,
                fdi_ns: seen_fdi,
            };
            mcap.tick(&record, tick.torque.is_some(), seen)?;
            sup_hist.record_ns(monotonic_ns() - c0);
            if let Some(t) = tick.torque {
                bus::publish(&torque_out, t).map_err(anyhow::Error::msg)?;
            }
            run.ticks += 1;
        }
        Ok(())
    })();
    let wall_s = started.elapsed().as_secs_f64();
    fdi.proc.terminate(Duration::from_secs(2));
    drop((state_out, torque_out, fdi_in, inbox));
    csv.flush()?;
    if let Err(e) = &result {
        run.ended_by = format!("error: {e:#}");
    }
    run.wall_s = wall_s;
    for (name, h) in [("supervisor", &sup_hist), ("fdi", &fdi_hist)] {
        run.processes.insert(
            name.into(),
            ProcessStats {
                compute_us: h.percentiles(),
                ..Default::default()
            },
        );
    }
    let comparison = cmp.finish(rec.facts.get("fdi").cloned(), &fdi.variant);
    let replayed_s = run.ticks as f64 * DT;
    let report = ReplayReport {
        replay: ReplayInfo {
            source: a.file.display().to_string(),
            streams: rec.streams.into(),
            complete: rec.complete,
            fdi: fdi.variant.clone(),
            recorded_fdi: rec.facts.get("fdi").cloned(),
            ticks: run.ticks,
            fdi_outputs_compared: comparison.compared,
            fdi_outputs_identical: comparison.identical,
            wall_s,
            speed_x: if wall_s > 0.0 {
                replayed_s / wall_s
            } else {
                0.0
            },
            comparison,
        },
        run,
    };
    let json = serde_json::to_string_pretty(&report)?;
    std::fs::write(out.join("report.json"), &json)
        .with_context(|| format!("cannot write {}/report.json", out.display()))?;
    mcap.finish(&json).context("finishing recording.mcap")?;
    result?;
    Ok(report)
}

/// Waits for the fdi's output of tick k (older ones, a restarted count's leftovers, are
/// dropped); an fdi that dies or says nothing for 5 s ends the replay with its log's tail.
fn await_output(
    fdi_in: &bus::Sub<FdiSample>,
    inbox: &bus::Inboxes,
    fdi: &mut crate::run::launch::FdiProc,
    k: u64,
) -> anyhow::Result<FdiSample> {
    let t0 = Instant::now();
    loop {
        while let Ok(Some(f)) = fdi_in.receive() {
            let f = *f;
            if f.header.tick != k {
                continue;
            }
            validate::fdi(&f).map_err(|e| {
                anyhow::anyhow!(
                    "the fdi '{}' published an invalid sample at tick {k}: {e}",
                    fdi.variant
                )
            })?;
            return Ok(f);
        }
        if let Some(s) = fdi.proc.poll_exit() {
            bail!(
                "the fdi '{}' exited at tick {k} ({}); its log {} ends with:\n{}",
                fdi.variant,
                node::spawn::describe(&s),
                fdi.proc.log.display(),
                fdi.proc.log_tail(8)
            );
        }
        if t0.elapsed() > Duration::from_secs(5) {
            bail!(
                "the fdi '{}' gave no output for tick {k} within 5 s",
                fdi.variant
            );
        }
        if signals::termination_requested() {
            bail!("interrupted at tick {k}");
        }
        let _ = bus::wait(inbox, Duration::from_millis(20));
    }
}

fn create_mcap(
    cfg: &Config,
    a: &ReplayArgs,
    rec: &source::Recorded,
) -> anyhow::Result<McapRecorder> {
    let facts = [
        ("clock", "replay".to_string()),
        ("replay_of", a.file.display().to_string()),
        ("streams", rec.streams.to_string()),
        ("ftc", cfg.run.ftc.name().to_string()),
        ("namespace", a.namespace.clone()),
        ("fdi", cfg.fdi.active.clone()),
        ("layout_version", ipc_types::LAYOUT_VERSION.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let toml = toml::to_string(cfg).unwrap_or_else(|e| format!("# not representable: {e}\n"));
    let info = report::mcap::RunInfo {
        facts,
        config_toml: &toml,
        monotonic_now_ns: monotonic_ns(),
    };
    Ok(McapRecorder::create(
        &a.out.join("recording.mcap"),
        &info,
        crate::run::residual_thresholds(cfg),
    )?)
}

/// The replay's summary, from report.json's `replay` key.
pub fn summary(r: &serde_json::Value) -> String {
    let mut s = format!(
        "replay: {} ticks of {} ({} streams{}) through {}: {:.1} s wall, {:.1}x real time\n",
        r["ticks"],
        r["source"].as_str().unwrap_or("?"),
        r["streams"].as_str().unwrap_or("?"),
        if r["complete"] == true {
            ""
        } else {
            ", torn: read up to its last complete chunk"
        },
        r["fdi"].as_str().unwrap_or("?"),
        r["wall_s"].as_f64().unwrap_or(0.0),
        r["speed_x"].as_f64().unwrap_or(0.0),
    );
    s += &format!(
        "fdi outputs: {} compared with the recorded ones, {} identical\n",
        r["fdi_outputs_compared"], r["fdi_outputs_identical"]
    );
    s += &compare::table(&r["comparison"]);
    s
}
