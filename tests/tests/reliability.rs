//! Process faults: kills, hangs, a killed supervisor, and the soak harness's invariants.

use report::record::Recording;
use stack_tests::*;
use std::time::{Duration, Instant};

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn twenty_controller_kills_in_a_row_all_restart_and_recover() {
    let kills: Vec<String> = (1..=20)
        .map(|i| {
            format!(
                "{{ time = {:.1}, target = \"controller\", kind = \"kill\" }}",
                i as f64 * 0.5
            )
        })
        .collect();
    let text = format!(
        "[run]\nduration = 11.0\n[fdi]\nactive = \"none\"\n[restart.controller]\npolicy = \"on-failure\"\nmax = 25\nbackoff_ms = 1\n[scenario]\nfaults = []\nprocess_faults = [{}]\n",
        kills.join(", ")
    );
    let (o, out, _) = run_config("kill20", &text, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&out);
    let restarts = r["restarts"].as_array().unwrap();
    assert_eq!(restarts.len(), 20, "{restarts:?}");
    for x in restarts {
        assert_eq!(x["process"], "controller");
        let ms = x["recovery_ms"]
            .as_f64()
            .unwrap_or_else(|| panic!("never recovered: {x}"));
        assert!(ms < 1000.0, "recovery took {ms} ms");
    }
    assert_eq!(r["ticks"], 1100);
    assert_eq!(r["lost_samples"], 0);
    // While the controller was down the plant held, then braked; every tick is recorded.
    let rec = Recording::read(&out.join("recording.csv")).unwrap();
    assert_eq!(rec.len(), 1100);
    assert!(rec.col("torque_present").unwrap().contains(&0.0));
    let end_mode = *rec.col("safety_mode").unwrap().last().unwrap();
    assert_eq!(end_mode, 0.0, "control resumed after the last restart");
}

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn a_hung_controller_is_killed_the_plant_brakes_and_control_resumes_without_a_jump() {
    let text = "[run]\nduration = 8.0\n[fdi]\nactive = \"none\"\n[scenario]\nfaults = []\nprocess_faults = [{ time = 3.0, target = \"controller\", kind = \"stop\" }]\n";
    let (o, out, _) = run_config("hang", text, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = report(&out);
    assert_eq!(
        r["restarts"][0]["reason"], "hung (no answer), killed",
        "{}",
        r["restarts"]
    );
    assert!(r["restarts"][0]["recovery_ms"].as_f64().is_some());
    let rec = Recording::read(&out.join("recording.csv")).unwrap();
    let mode = rec.col("safety_mode").unwrap();
    let present = rec.col("torque_present").unwrap();
    let tau = rec.col("tau1").unwrap();
    let qd = rec.col("qd1").unwrap();
    assert!(mode.contains(&2.0), "the plant never braked");
    // The plant keeps its own schedule through the outage: every tick recorded, none lost,
    // and no tick of the outage starts late. Each tick without a torque costs the plant its
    // torque budget (half a tick), never more: when the budget's wait overran (1 ms asked,
    // 7.8 ms slept, see node::bus::wait) the plant fell 6 ms further behind with every tick,
    // 300 ms by the end of the outage, then burst the backlog and lost ticks. Bound: two ticks
    // (20 ms), room for a loaded host under the default scheduler; measured 0.09 ms.
    let ticks = rec.col("tick").unwrap();
    assert!(
        ticks.windows(2).all(|w| w[1] == w[0] + 1.0),
        "ticks missing from the recording"
    );
    assert_eq!(r["lost_samples"], 0, "{}", host_context(&out));
    let (deadline, wake) = (rec.col("deadline_ns").unwrap(), rec.col("wake_ns").unwrap());
    let late_ms = (0..rec.len())
        .filter(|&i| present[i] == 0.0 && i > 100)
        .map(|i| (wake[i] - deadline[i]) / 1e6)
        .fold(0.0, f64::max);
    assert!(
        late_ms < 20.0,
        "the plant started an outage tick {late_ms:.1} ms late; {}",
        host_context(&out)
    );
    // First torque after the outage and the brake torque before it: no jump.
    let back = (301..rec.len())
        .find(|&i| present[i] == 1.0 && present[i - 1] == 0.0)
        .expect("control resumed");
    let first = tau[back];
    let brake_hold = rec.col("tau_applied1_prev").unwrap()[back];
    assert!(
        (first - brake_hold).abs() < 30.0,
        "torque jumped from {brake_hold} to {first} N·m"
    );
    // And it settles: the arm follows again by the end.
    let e =
        (rec.col("q1_ref").unwrap()[rec.len() - 1] - rec.col("q1").unwrap()[rec.len() - 1]).abs();
    assert!(e < 0.02, "tracking error {e} rad at the end");
    assert!(qd[back].abs() < 0.5);
}

fn children_of(pid: u32) -> Vec<u32> {
    let mut v = vec![];
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) else {
            continue;
        };
        let Some(rest) = stat.rfind(')').map(|i| &stat[i + 2..]) else {
            continue;
        };
        let ppid: u32 = rest
            .split_whitespace()
            .nth(1)
            .and_then(|x| x.parse().ok())
            .unwrap_or(0);
        if ppid == pid {
            v.push(p);
        }
    }
    v
}

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn a_sigkilled_supervisor_leaves_nothing_running_and_a_fresh_run_starts() {
    let out = out_dir("supkill");
    let ns = namespace("supkill");
    let mut sup = spawn_run(&ns, &out, &["--duration", "60"]);
    let seen = wait_for_ticks(&out, 300, Duration::from_secs(30));
    let kids = children_of(sup.id());
    assert!(kids.len() >= 3, "children {kids:?}");
    sup.kill().unwrap(); // SIGKILL
    sup.wait().unwrap();
    let t0 = Instant::now();
    while kids.iter().any(|&k| pid_exists(k)) && t0.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let left: Vec<_> = kids.iter().filter(|&&k| pid_exists(k)).collect();
    assert!(
        left.is_empty(),
        "still running {:?} after {:?}",
        left,
        t0.elapsed()
    );
    assert!(
        t0.elapsed() < Duration::from_millis(1500),
        "children took {:?}",
        t0.elapsed()
    );
    // Every tick the supervisor saw is on disk and readable.
    let rec = Recording::read(&out.join("recording.csv")).unwrap();
    assert!(
        rec.len() >= seen,
        "{} rows, {seen} seen before the kill",
        rec.len()
    );
    let ticks = rec.col("tick").unwrap();
    assert!(ticks.windows(2).all(|w| w[1] == w[0] + 1.0));
    // A fresh run in the same namespace starts and finishes.
    let out2 = out_dir("supkill2");
    let o = supervisor(&[
        "run",
        "--duration",
        "2",
        "--namespace",
        &ns,
        "--out",
        out2.to_str().unwrap(),
        "--no-plots",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(report(&out2)["ticks"], 200);
}

#[test]
fn short_lockstep_soak_keeps_its_invariants() {
    let out = out_dir("soak");
    let ns = namespace("soak");
    let o = supervisor(&[
        "soak",
        "--duration",
        "40",
        "--clock",
        "lockstep",
        "--seed",
        "7",
        "--kill-every",
        "10",
        "--swap-every",
        "12",
        "--namespace",
        &ns,
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}\n{}", stderr(&o));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("soak.json")).unwrap()).unwrap();
    assert_eq!(s["invariants_ok"], true, "{s}");
    assert_eq!(s["lost_samples"], 0);
    assert_eq!(s["ticks_recorded"], 4000);
    // Lockstep is deterministic, so the fdi's figures are pinned exactly (measured with the
    // soak's default fdi, the re-arming cusum): every one of the 5 faults detected afresh after
    // its onset, none only covered by an alarm latched from the episode before, none missed.
    assert_eq!(s["faults_injected"], 5, "{s}");
    assert_eq!(s["faults_detected"], 5, "{s}");
    assert_eq!(s["faults_isolated"], 5, "{s}");
    assert_eq!(s["latched_carry_overs"], 0, "{s}");
    assert_eq!(s["carried_over_alpha_ge_0_3"], 0, "{s}");
    assert_eq!(s["faults_missed"].as_array().map(Vec::len), Some(0), "{s}");
    assert_eq!(s["missed_alpha_ge_0_3"], 0, "{s}");
    assert_eq!(s["false_alarms"], 0, "{s}");
    assert!(s["restarts"].as_u64().unwrap() >= 2, "{s}");
    assert_eq!(s["restarts"], s["restarts_recovered"]);
}

/// A lockstep soak whose lies (a lying fdi swapped in and out again) come every few seconds:
/// `supervisor soak --lie-every 8 --duration SECS --seed SEED`, and its soak.json.
fn lying_soak(
    test: &str,
    secs: &str,
    seed: &str,
    extra: &[&str],
) -> (bool, serde_json::Value, String) {
    let out = out_dir(test);
    let ns = namespace(test);
    let mut args = vec![
        "soak",
        "--duration",
        secs,
        "--clock",
        "lockstep",
        "--seed",
        seed,
        "--lie-every",
        "8",
        "--kill-every",
        "1000",
        "--namespace",
        &ns,
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    args.extend(extra);
    let o = supervisor(&args);
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("soak.json")).unwrap()).unwrap();
    assert_eq!(nodes_of(&ns), Vec::<String>::new(), "stale iceoryx2 nodes");
    (o.status.success(), s, text)
}

#[test]
fn a_lockstep_soak_of_lies_keeps_every_joint_within_its_true_loss() {
    // Seed 2 over 120 s draws all four lies of the default stack (wrong joint, α̂ doubled, a
    // flipping isolation, a false alarm that flips), seven episodes, some over a real fault.
    let (ok, s, text) = lying_soak("soak-lies", "120", "2", &[]);
    assert!(ok, "{text}");
    assert_eq!(s["invariants_ok"], true, "{s}");
    assert_eq!(s["ticks_recorded"], 12000);
    assert_eq!(s["lost_samples"], 0);
    // Lockstep is deterministic: pinned as measured.
    assert_eq!(s["lie_episodes"], 7, "{s}");
    assert_eq!(s["swaps_done"], 17, "{s}");
    assert_eq!(s["swaps_refused"], 0, "{s}");
    assert!((s["lie_s"].as_f64().unwrap() - 46.17).abs() < 1e-6, "{s}");
    assert_eq!(s["faults_under_lie"], 7, "{s}");
    assert_eq!(s["faults_injected"], 8, "{s}");
    assert_eq!(s["faults_detected"], 8, "{s}");
    assert_eq!(s["faults_isolated"], 8, "{s}");
    assert_eq!(s["false_alarms"], 0, "{s}");
    assert!(s["over_actuation"].is_null(), "{s}");
    assert!(
        text.contains("lies: 7 episodes, 46.2 s under a liar, 7 faults under a lie (not scored); longest over-actuation: none"),
        "{text}"
    );
}

#[test]
fn unguarded_the_same_lies_drive_a_healthy_joint_and_the_soak_fails() {
    // A false alarm that flips between the joints (29.5–37.0 s) with the rule unguarded: joint
    // 1, healthy, is compensated as if it had lost half its torque (measured: 2.00× for 16.7 s,
    // the rule holding it after the liar left), and the soak fails (exit 3).
    let (ok, s, text) = lying_soak("soak-lies-unguarded", "60", "3", &["--unguarded"]);
    assert!(!ok, "{text}");
    assert_eq!(s["invariants_ok"], false, "{s}");
    let o = &s["over_actuation"];
    assert_eq!(o["joint"], 1, "{s}");
    assert!((o["length_s"].as_f64().unwrap() - 16.7).abs() < 1e-6, "{s}");
    assert!((o["peak"].as_f64().unwrap() - 2.0).abs() < 1e-3, "{s}");
    assert_eq!(
        s["violations"],
        serde_json::json!([
            "joint 1 driven up to 2.00× what its true loss calls for, for 16.70 s from t = 29.95 s"
        ]),
        "{s}"
    );
    // Guarded, the same seed passes.
    let (ok, s, text) = lying_soak("soak-lies-guarded", "60", "3", &[]);
    assert!(ok, "{text}");
    assert!(s["over_actuation"].is_null(), "{s}");
}

/// A 10 s Panda run at 1 kHz (`robot run --fdi observer --comp`, a 50 % loss on joint 4 at 2 s)
/// whose fdi is SIGKILLed once tick `kill_at` is recorded; the run's report and directory.
fn robot_run_with_a_killed_fdi(
    test: &str,
    clock: &str,
    kill_at: u64,
    extra: &[&str],
) -> (serde_json::Value, std::path::PathBuf) {
    let out = out_dir(test);
    let ns = namespace(test);
    let sup = std::process::Command::new(bin("supervisor"))
        .args([
            "robot",
            "run",
            "--robot",
            "panda",
            "--rate",
            "1000",
            "--duration",
            "10",
        ])
        .args([
            "--fault",
            "4:0.5@2",
            "--fdi",
            "observer",
            "--comp",
            "--calibration-runs",
            "2",
        ])
        .args(["--clock", clock, "--no-plots", "--namespace", &ns, "--out"])
        .arg(&out)
        .args(extra)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_tick_recorded(&out, kill_at, Duration::from_secs(60));
    // Every fdi child: after a swap the retired one may linger unreaped beside the one in use.
    let fdis: Vec<u32> = children_of(sup.id())
        .into_iter()
        .filter(|p| {
            std::fs::read_to_string(format!("/proc/{p}/comm")).is_ok_and(|c| c.trim() == "fdi")
        })
        .collect();
    assert!(!fdis.is_empty(), "no fdi process");
    for p in fdis {
        unsafe { libc::kill(p as i32, libc::SIGKILL) };
    }
    let o = sup.wait_with_output().unwrap();
    assert!(o.status.success(), "{}; {}", stderr(&o), host_context(&out));
    assert!(nodes_of(&ns).is_empty(), "nodes left: {:?}", nodes_of(&ns));
    let r = report(&out);
    assert_eq!(r["ticks_seen"], 10000, "{}", host_context(&out));
    let restarts = r["restarts"].as_array().expect("restarts");
    assert_eq!(restarts.len(), 1, "{restarts:?}");
    assert!(
        restarts[0]["reason"].as_str().unwrap().contains("SIGKILL"),
        "{restarts:?}"
    );
    // Every tick is answered: by a diagnosis, or on its state while the fdi was away.
    let missing = r["fdi_missing_ticks"].as_u64().unwrap();
    assert_eq!(
        r["diagnosis"]["fdi_samples_seen"].as_u64().unwrap() + missing,
        10000
    );
    // The new process takes over the isolation the dead one had made: one, on joint 4.
    let iso = r["diagnosis"]["isolations"].as_array().unwrap();
    assert_eq!(iso.len(), 1, "{iso:?}");
    assert_eq!(iso[0]["joint"], 4, "{iso:?}");
    (r, out)
}

/// The n-joint fdi SIGKILLed in a realtime Panda run at 1 kHz, 4 s after a loss on joint 4 was
/// isolated and compensated: the supervisor reaps it, cleans its node (off its loop), starts it
/// again, and holds the compensation in force through the silence and the new process's
/// warm-up, so the arm keeps tracking. Measured in 6 runs: answering again after 546–573 ms
/// (20 ms back-off, the start, the 0.5 s warm-up), 546–573 ticks without a diagnosis, 0–18
/// deadline misses, joint 4's peak error over the 2 s after the kill 2.1e-3 rad.
#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn a_killed_n_joint_fdi_is_restarted_and_its_compensation_held() {
    let (r, out) = robot_run_with_a_killed_fdi("robot-fdi-kill", "realtime", 6000, &[]);
    let x = &r["restarts"][0];
    let recovery = x["recovery_ms"].as_f64().expect("answering again");
    let missing = r["fdi_missing_ticks"].as_u64().unwrap();
    eprintln!(
        "FIGURE fdi kill: {x}, {missing} ticks without a diagnosis, misses {}",
        r["deadline_misses"]
    );
    // At least the warm-up; a start that takes seconds is a broken restart.
    assert!((500.0..5000.0).contains(&recovery), "{x}");
    assert!((500..5000).contains(&missing), "{missing}");
    // Joint 4's error over the 2 s after the kill: a compensation dropped with the fdi would
    // bring the 50 % loss back (0.5 rad within 0.3 s at the onset); held, it stays under 0.01.
    let killed_at = x["tick"].as_u64().unwrap() as usize;
    let (q, qr) = (recorded_column(&out, "q4"), recorded_column(&out, "q_ref4"));
    let after = (killed_at..killed_at + 2000)
        .map(|k| (qr[k] - q[k]).abs())
        .fold(0.0, f64::max);
    assert!(
        after < 0.01,
        "joint 4 peak error {after} rad after the kill"
    );
    assert!(
        r["deadline_misses"].as_u64().unwrap() <= 100,
        "{}",
        host_context(&out)
    );
}

/// The same in lockstep: the supervisor acknowledges each tick on its state while the fdi is
/// away, so the arm never waits for a process that is not there.
#[test]
#[ignore = "multiprocess: scripts/test runs it alone, after the CPU-bound tests"]
fn a_killed_n_joint_fdi_in_lockstep_does_not_stop_the_arm() {
    let (r, _) = robot_run_with_a_killed_fdi("robot-fdi-kill-lockstep", "lockstep", 4000, &[]);
    assert!(r["fdi_missing_ticks"].as_u64().unwrap() >= 500);
}

/// After a swap the fdi in use is the swapped-in one: killed, it is the one restarted (its own
/// command and instance), and the isolation goes on.
#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn a_swapped_in_n_joint_fdi_that_dies_is_restarted_as_itself() {
    let (r, out) = robot_run_with_a_killed_fdi(
        "robot-fdi-kill-swapped",
        "realtime",
        6000,
        &["--swap-at", "3"],
    );
    let switch = r["swap"]["switch_tick"].as_u64().expect("switched");
    let killed = r["restarts"][0]["tick"].as_u64().unwrap();
    assert!(switch < killed, "switched at {switch}, killed at {killed}");
    let log = std::fs::read_to_string(out.join("logs/fdi.log")).unwrap();
    assert!(
        log.contains("fdi[1]:"),
        "the restart was not the swapped-in fdi: {log}"
    );
}
