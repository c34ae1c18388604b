//! `supervisor robot replay BAG.mcap`: an n-joint arm's ROS 2 bag (`sensor_msgs/msg/JointState`
//! and the commanded efforts) fed through the real `fdi robot` process, over the same v3
//! services and contract as a live run, and the supervisor's compensation rule in open loop:
//! the recorded arm does not react. A `supervisor robot run`'s recording.mcap replays as it was
//! recorded; another arm's log replays if its joint names are the URDF's and it holds one sample
//! per period.
//!
//! Per tick k, as the plant would: state k (the recorded position and velocity, and the command
//! of k − 1, which is what the momentum observer integrates) is published and wakes the fdi;
//! the replay waits for the diagnosis of k before it publishes k + 1, so no tick is skipped at
//! any speed.

use crate::robot_run_report::{diagnosis_report, percentiles_us, DiagnosisReport, Percentiles};
use crate::robot_setup::{DiagnosisArgs, LoopArgs};
use anyhow::{bail, Context};
use ftc::robot_comp::RobotComp;
use ipc_types::samples_v3::{header_v3, MAX_JOINTS};
use ipc_types::services::{Inbox, Topic};
use ipc_types::{validate_v3, FdiSampleV3, StateSampleV3};
use node::bus::{self, Bus};
use node::robot_args::ModelArgs;
use node::signals;
use node::spawn::{self, ChildProc};
use report::ros2;
use serde::Serialize;
use sim::diagnosis_log::DiagnosisLog;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The ROS 2 bag (MCAP): a `supervisor robot run`'s recording.mcap or another arm's log.
    pub file: PathBuf,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Topic of the sensor_msgs/msg/JointState stream (matched to the URDF's joints by name).
    #[arg(long, default_value = ros2::JOINT_STATES)]
    pub joint_states: String,
    /// Topic of the std_msgs/msg/Float64MultiArray command, one value per joint in the URDF's
    /// chain order.
    #[arg(long, default_value = ros2::EFFORT_COMMAND)]
    pub effort_command: String,
    /// The diagnosis model (`supervisor robot run` leaves its own as OUT/fdi-model.json);
    /// without it the bands are fitted on --calibration-runs healthy in-process runs of the
    /// robot at the bag's rate.
    #[arg(long, value_name = "FILE")]
    pub fdi_model: Option<PathBuf>,
    #[arg(long, default_value_t = 5)]
    pub calibration_runs: u64,
    /// Your own fdi instead of `fdi robot`: a program and its arguments, split at whitespace
    /// (docs/FDI-CONTRACT.md, "n joints"); the replay appends `--namespace NS --clock lockstep`.
    /// Without the shipped diagnosis in process to check it against, no output is compared.
    #[arg(long, value_name = "\"PROGRAM ARGS..\"", conflicts_with = "fdi_model")]
    pub fdi_command: Option<String>,
    /// Run the compensation rule on the diagnosis (open loop: the factors are reported, the
    /// recorded arm never sees them).
    #[arg(long)]
    pub comp: bool,
    /// Guard the compensation, as `robot run --guard`.
    #[arg(long)]
    pub guard: bool,
    /// Times real time (1: the bag's own pace, each state sent at its period on the monotonic
    /// clock), or max: as fast as the fdi answers.
    #[arg(long, default_value = "max")]
    pub speed: String,
    /// Prefix of the replay's iceoryx2 services.
    #[arg(long, default_value = "ftc-replay")]
    pub namespace: String,
    /// Directory for report.json and the fdi's log.
    #[arg(long, default_value = "out/robot-replay")]
    pub out: PathBuf,
}

pub use report::robot_bag_read::Bag;

/// How long the fdi may take over one tick before the replay calls it dead.
const FDI_TIMEOUT: Duration = Duration::from_secs(10);

/// Reads `path`'s joint states and commands for the joints `names` (the URDF's chain) and
/// derives the rate from the stamps (`report::robot_bag_read::to_bag`, which `fdi eval
/// --recordings` shares). A torn file is refused here: a replay's report has no place to say so.
pub fn read_bag(
    path: &Path,
    js_topic: &str,
    ec_topic: &str,
    names: &[String],
) -> anyhow::Result<Bag> {
    let (stamps, states, commands) = report::robot_bag::read_topics(path, js_topic, ec_topic)?;
    report::robot_bag_read::to_bag(path, js_topic, ec_topic, names, stamps, &states, &commands)
}

/// State k of the bag as the plant would have published it.
fn state_of(bag: &Bag, n: usize, k: usize) -> StateSampleV3 {
    let mut s = StateSampleV3 {
        header: header_v3(k as u64),
        joints: n as u64,
        rate_hz: bag.rate_hz,
        t: bag.t(k),
        q: bag.q[k],
        qd: bag.qd[k],
        torque_tick_prev: u64::MAX,
        ..Default::default()
    };
    if k > 0 {
        s.tau_cmd_prev = bag.tau[k - 1];
        s.torque_tick_prev = k as u64 - 1;
    }
    s
}

#[derive(Debug, Serialize)]
struct ReplayBlock {
    source: String,
    ticks: u64,
    /// The fdi process's outputs checked against the same diagnosis run in process over the
    /// same samples, and how many were identical bit for bit.
    fdi_outputs_compared: u64,
    fdi_outputs_identical: u64,
    first_difference_tick: Option<u64>,
    wall_s: f64,
    speed_x: f64,
}

#[derive(Debug, Serialize)]
struct ReplayReport {
    robot: String,
    joints: usize,
    rate_hz: f64,
    duration_s: f64,
    diagnosis: DiagnosisReport,
    /// Publish of state k → receipt of the diagnosis of k (µs).
    state_to_fdi_us: Option<Percentiles>,
    fdi_compute_us: Option<Percentiles>,
    replay: ReplayBlock,
    ended_by: String,
}

/// Bit for bit, not `==`: 0.0 and −0.0 compare equal.
fn same_bits(a: &FdiSampleV3, b: &FdiSampleV3) -> bool {
    let arr = |x: &[f64; MAX_JOINTS], y: &[f64; MAX_JOINTS]| {
        x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits())
    };
    let f = |x: f64, y: f64| x.to_bits() == y.to_bits();
    a.header == b.header
        && a.joints == b.joints
        && arr(&a.r, &b.r)
        && arr(&a.alpha_hat, &b.alpha_hat)
        && arr(&a.alpha_fit, &b.alpha_fit)
        && f(a.payload_kg, b.payload_kg)
        && a.alarm == b.alarm
        && a.isolated_joint == b.isolated_joint
        && f(a.alarm_s, b.alarm_s)
        && f(a.payload_change_s, b.payload_change_s)
}

struct Child(Option<ChildProc>);

impl Drop for Child {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            c.terminate(Duration::from_secs(2));
        }
    }
}

pub fn run(a: &ReplayArgs) -> anyhow::Result<()> {
    ipc_types::services::validate_namespace(&a.namespace).map_err(anyhow::Error::msg)?;
    let speed = crate::replay::parse_speed(&a.speed).map_err(anyhow::Error::msg)?;
    let robot = a.model.load()?;
    let n = robot.dof();
    let names: Vec<String> = robot.joints().iter().map(|j| j.name.clone()).collect();
    let bag = read_bag(&a.file, &a.joint_states, &a.effort_command, &names)?;
    let ticks = bag.q.len();
    let lp = LoopArgs {
        model: a.model.clone(),
        rate: bag.rate_hz,
        duration: ticks as f64 / bag.rate_hz,
        home: None,
        traj: None,
        faults: vec![],
        gains: "damped".into(),
        uncertainty: 0.05,
        seed: 1,
        payload: None,
    };
    // The robot's own loop at the bag's rate: it checks the rate (50–1000 Hz, a whole number
    // of integration steps) and, without --fdi-model, is what the bands are fitted on.
    let mut setup = lp.resolve().with_context(|| {
        format!(
            "{}: the joint states come at {} Hz (resample the log to a rate the stack runs)",
            a.file.display(),
            bag.rate_hz
        )
    })?;
    // The shipped diagnosis needs its bands (and is then checked against itself in process);
    // a third party's brings its own.
    let own = a
        .fdi_command
        .as_deref()
        .map(crate::robot_setup::fdi_command)
        .transpose()?;
    let fitted = if own.is_some() {
        setup.cfg.comp = crate::robot_setup::comp_config(a.comp, a.guard)?;
        "its own (--fdi-command)".to_string()
    } else {
        crate::robot_setup::apply_diagnosis(
            &DiagnosisArgs {
                fdi: Some("observer"),
                fdi_model: a.fdi_model.as_deref(),
                save_model: None,
                calibration_runs: a.calibration_runs,
                mass_spread: 0.0,
                payload_max: 0.0,
                comp: a.comp,
                guard: a.guard,
            },
            &robot,
            &mut setup.cfg,
        )?
        .unwrap_or_default()
    };

    signals::install_termination_handler();
    let logs = a.out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    let model_path = a.out.join("fdi-model.json");
    if let Some(m) = &setup.cfg.fdi {
        fdi::robot_model_file::save(&model_path, m, &fitted).map_err(anyhow::Error::msg)?;
    }

    let bus = Bus::new(&a.namespace, "supervisor")?;
    bus.try_cleanup_dead_nodes();
    let state_out = bus.outlet::<StateSampleV3>(Topic::State, &[Inbox::Fdi])?;
    let fdi_sub = bus.subscriber::<FdiSampleV3>(Topic::Fdi)?;
    let inbox = bus.listener(Inbox::Supervisor)?;
    let common = [
        "--namespace".to_string(),
        a.namespace.clone(),
        "--clock".into(),
        "lockstep".into(),
    ];
    let (program, args) = match &own {
        Some((program, args)) => {
            let mut args = args.clone();
            args.extend(common);
            (program.clone(), args)
        }
        None => {
            let mut args = vec!["robot".to_string()];
            args.extend(common);
            args.extend(a.model.to_args()?);
            args.extend([
                "--rate".into(),
                format!("{:?}", bag.rate_hz),
                "--fdi-model".into(),
                std::path::absolute(&model_path)?.display().to_string(),
            ]);
            (spawn::stack_binary("fdi")?, args)
        }
    };
    let mut child = Child(Some(
        ChildProc::spawn("fdi", &program, &args, &logs.join("fdi.log"))
            .with_context(|| format!("cannot start the fdi {}", program.display()))?,
    ));
    // State 0 must find the fdi subscribed: a sample sent before it would be lost, and the
    // observer would start on a gap.
    node::startup::wait_for_subscribers::<StateSampleV3>(
        &bus,
        Topic::State,
        1,
        FDI_TIMEOUT,
        || match child.0.as_mut().and_then(|c| c.poll_exit()) {
            Some(st) => bail!(
                "the fdi process exited ({}) before it subscribed; its log ends:\n{}",
                spawn::describe(&st),
                child.0.as_ref().map(|c| c.log_tail(8)).unwrap_or_default()
            ),
            None => Ok(()),
        },
    )
    .context("the fdi process")?;
    state_out.update_connections();

    let mut comp = match setup.cfg.comp {
        Some(c) => {
            let effort: Vec<f64> = robot
                .joints()
                .iter()
                .map(|j| j.effort_limit.unwrap_or(f64::INFINITY))
                .collect();
            Some(RobotComp::new(n, bag.rate_hz, c, &effort).map_err(anyhow::Error::msg)?)
        }
        None => None,
    };
    let mut fdis: Vec<FdiSampleV3> = Vec::with_capacity(ticks);
    let mut log = DiagnosisLog::default();
    let mut comp_peak = [1.0f64; MAX_JOINTS];
    let dt = 1.0 / bag.rate_hz;
    let started = Instant::now();
    'ticks: for k in 0..ticks {
        if signals::termination_requested() {
            break;
        }
        if let crate::replay::Speed::Times(x) = speed {
            // An absolute deadline per state: a late answer shortens the next wait instead of
            // delaying every later state.
            let due = started + Duration::from_secs_f64(k as f64 * dt / x);
            if let Some(d) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(d);
            }
        }
        state_out
            .send(state_of(&bag, n, k))
            .map_err(anyhow::Error::msg)?;
        let asked = Instant::now();
        loop {
            let _ = bus::wait(&inbox, Duration::from_millis(200));
            while let Ok(Some(f)) = fdi_sub.receive() {
                let f = *f;
                validate_v3::fdi(&f, n)
                    .map_err(|e| anyhow::anyhow!("the fdi's output for tick {k}: {e}"))?;
                if f.header.tick != k as u64 {
                    continue;
                }
                fdis.push(f);
                let t = k as f64 * dt;
                let d = fdi::robot_process::from_sample(&f);
                log.record(t, &d);
                if let Some(c) = comp.as_mut() {
                    for (p, &c) in comp_peak.iter_mut().zip(c.comp()) {
                        *p = p.max(c);
                    }
                    c.update(t, &d);
                }
                continue 'ticks;
            }
            if signals::termination_requested() {
                break 'ticks;
            }
            if let Some(st) = child.0.as_mut().and_then(|c| c.poll_exit()) {
                bail!(
                    "the fdi process exited ({}) at tick {k}; its log ends:\n{}",
                    spawn::describe(&st),
                    child.0.as_ref().map(|c| c.log_tail(8)).unwrap_or_default()
                );
            }
            if asked.elapsed() > FDI_TIMEOUT {
                bail!(
                    "the fdi gave no diagnosis of tick {k} within {} s (see {})",
                    FDI_TIMEOUT.as_secs(),
                    logs.join("fdi.log").display()
                );
            }
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    let interrupted = signals::termination_requested();
    drop(child);
    bus.try_cleanup_dead_nodes();

    // The same diagnosis in process over the same samples: what the process must have said.
    let (mut identical, mut first_difference, mut compared) = (0u64, None, 0u64);
    if let Some(model) = setup.cfg.fdi.clone() {
        let mut obs = fdi::robot_observer::RobotObserver::new(robot.clone(), model, bag.rate_hz)
            .map_err(anyhow::Error::msg)?;
        compared = fdis.len() as u64;
        for f in &fdis {
            let k = f.header.tick as usize;
            let s = state_of(&bag, n, k);
            let d = obs.step(
                s.t,
                &s.q[..n],
                &s.qd[..n],
                (k > 0).then_some(&s.tau_cmd_prev[..n]),
            );
            let mut want = fdi::robot_process::to_sample(k as u64, n, &d);
            (want.header, want.state_stamp_ns, want.compute_ns) =
                (f.header, f.state_stamp_ns, f.compute_ns);
            if same_bits(&want, f) {
                identical += 1;
            } else {
                first_difference.get_or_insert(k as u64);
            }
        }
    }
    let run = log.finish(
        comp_peak[..n].to_vec(),
        (comp.as_ref().map_or(0, |c| c.guard_ticks().0), 0),
    );
    let mut lat: Vec<u64> = fdis
        .iter()
        .map(|f| f.header.stamp_ns.saturating_sub(f.state_stamp_ns))
        .collect();
    let mut compute: Vec<u64> = fdis.iter().map(|f| f.compute_ns).collect();
    let duration_s = ticks as f64 / bag.rate_hz;
    let r = ReplayReport {
        robot: robot.name().to_string(),
        joints: n,
        rate_hz: bag.rate_hz,
        duration_s,
        diagnosis: diagnosis_report(&setup, &run, fitted, &fdis),
        state_to_fdi_us: percentiles_us(&mut lat),
        fdi_compute_us: percentiles_us(&mut compute),
        replay: ReplayBlock {
            source: a.file.display().to_string(),
            ticks: fdis.len() as u64,
            fdi_outputs_compared: compared,
            fdi_outputs_identical: identical,
            first_difference_tick: first_difference,
            wall_s,
            speed_x: fdis.len() as f64 / bag.rate_hz / wall_s.max(1e-9),
        },
        ended_by: if interrupted {
            "signal"
        } else {
            "end of the bag"
        }
        .into(),
    };
    std::fs::write(
        a.out.join("report.json"),
        serde_json::to_string_pretty(&r)? + "\n",
    )?;
    print!("{}", render(&r));
    println!("report: {}", a.out.join("report.json").display());
    if interrupted {
        std::process::exit(130);
    }
    Ok(())
}

fn render(r: &ReplayReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let b = &r.replay;
    let _ = writeln!(
        s,
        "replayed {} ({} joints, {} Hz, {:.3} s) through the fdi process: {} ticks in {:.2} s \
         ({:.1}× real time); {} of {} outputs compared identical to the in-process diagnosis",
        b.source,
        r.joints,
        r.rate_hz,
        r.duration_s,
        b.ticks,
        b.wall_s,
        b.speed_x,
        b.fdi_outputs_identical,
        b.fdi_outputs_compared
    );
    let d = &r.diagnosis;
    if d.alarms_s.is_empty() {
        let _ = writeln!(s, "no alarm");
    }
    for t in &d.alarms_s {
        let _ = writeln!(s, "alarm at {t:.3} s");
    }
    for i in &d.isolations {
        let _ = writeln!(
            s,
            "isolated joint {} ({}) at {:.3} s, α̂ {:.3} (fit R² {:.3})",
            i.joint, i.name, i.t_s, i.alpha_hat, i.fit_r2
        );
    }
    if let Some(c) = &d.comp_peak {
        let _ = writeln!(s, "compensation peak per joint: {c:.3?}");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim::robot_loop::RobotTrace;

    /// A bag in its own temporary directory, removed with it (also when the test fails).
    struct TempBag(PathBuf);

    impl std::ops::Deref for TempBag {
        type Target = Path;
        fn deref(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for TempBag {
        fn drop(&mut self) {
            if let Some(d) = self.0.parent() {
                let _ = std::fs::remove_dir_all(d);
            }
        }
    }

    /// A bag of `n` joints named `names`, at stamps `t` (s), with q_j = j + k/1000.
    fn bag_at(dir: &str, names: &[&str], t: &[f64]) -> TempBag {
        let n = names.len();
        let per_joint = |f: &dyn Fn(usize, usize) -> f64| -> Vec<Vec<f64>> {
            (0..n)
                .map(|j| (0..t.len()).map(|k| f(j, k)).collect())
                .collect()
        };
        let trace = RobotTrace {
            t: t.to_vec(),
            q: per_joint(&|j, k| j as f64 + k as f64 / 1000.0),
            qd: per_joint(&|j, _| -(j as f64)),
            tau: per_joint(&|j, k| 10.0 * j as f64 + k as f64),
            effort: per_joint(&|_, _| 0.0),
            ..Default::default()
        };
        let d = std::env::temp_dir().join(format!("ftc-replay-{dir}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("bag.mcap");
        let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
        report::robot_bag::write_robot_bag(&p, &names, &trace).unwrap();
        TempBag(p)
    }

    fn read(p: &Path, names: &[&str]) -> anyhow::Result<Bag> {
        let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
        read_bag(p, ros2::JOINT_STATES, ros2::EFFORT_COMMAND, &names)
    }

    #[test]
    fn a_jittered_500_hz_log_in_another_joint_order_reads_in_the_urdf_order_at_500_hz() {
        // ±40 µs of jitter on a 2 ms period, as a driver's stamps have.
        let t: Vec<f64> = (0..1000)
            .map(|k| k as f64 / 500.0 + [0.0, 40e-6, -40e-6, 0.0][k % 4])
            .collect();
        let p = bag_at("jitter", &["b", "a", "c"], &t);
        let bag = read(&p, &["a", "b", "c"]).unwrap();
        assert_eq!(bag.rate_hz, 500.0);
        assert_eq!(bag.q.len(), 1000);
        // URDF joint "a" was the bag's second column (j = 1 there), "b" its first.
        assert_eq!(bag.q[7][..3], [1.007, 0.007, 2.007]);
        assert_eq!(bag.qd[7][..3], [-1.0, 0.0, -2.0]);
        assert_eq!(
            bag.tau[7][..3],
            [7.0, 17.0, 27.0],
            "commands keep the chain order"
        );
        // State k carries the command of k − 1, and none at k = 0.
        let s = state_of(&bag, 3, 8);
        assert_eq!(
            (s.tau_cmd_prev[..3].to_vec(), s.torque_tick_prev),
            (bag.tau[7][..3].to_vec(), 7)
        );
        assert_eq!(state_of(&bag, 3, 0).torque_tick_prev, u64::MAX);
        assert_eq!(validate_v3::state(&s, 3, 500.0), Ok(()));
    }

    #[test]
    fn a_log_with_a_dropped_sample_or_a_missing_joint_is_refused_by_name() {
        let mut t: Vec<f64> = (0..500).map(|k| k as f64 / 1000.0).collect();
        t.remove(250);
        let p = bag_at("gap", &["a", "b"], &t);
        let e = read(&p, &["a", "b"]).err().unwrap().to_string();
        assert!(
            e.contains("message 250 (at 0.2510 s) comes 2.000 ms after the one before")
                && e.contains("1000 Hz"),
            "{e}"
        );
        let e = read(&p, &["a", "x"]).err().unwrap().to_string();
        assert!(e.contains("has no joint named 'x' (it has: a, b)"), "{e}");
        let e = read_bag(&p, "/arm/joint_states", ros2::EFFORT_COMMAND, &["a".into()])
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("no /arm/joint_states messages"), "{e}");
        // Another joint count on the command topic.
        let p3 = bag_at("three", &["a", "b", "c"], &t[..10]);
        let e = read(&p3, &["a", "b"]).err().unwrap().to_string();
        assert!(
            e.contains("/effort_command message 0 has 3 values for the 2 joints a, b"),
            "{e}"
        );
    }
}
