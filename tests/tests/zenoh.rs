//! The stack over Zenoh (docs/INTERFACES.md, "Over Zenoh"): a live run's bridge and other Zenoh
//! peers on loopback — the latency probe, the remote monitor, a Python client that decodes the
//! state key from the documented layout alone, and a remote fdi swapped in through the bridge.
//!
//! Every peer here connects to an explicit 127.0.0.1 endpoint; multicast scouting is off in all
//! of them.

use stack_tests::*;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

#[path = "zenoh/v3.rs"]
mod v3;

/// A loopback TCP port that was free a moment ago.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("bind 127.0.0.1:0")
        .port()
}

fn endpoint() -> String {
    format!("tcp/127.0.0.1:{}", free_port())
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `bridge latency`'s JSON line.
fn latency(ep: &str, robot: &str, ns: &str, count: usize) -> serde_json::Value {
    let o = Command::new(bin("bridge"))
        .args([
            "latency",
            "--connect",
            ep,
            "--robot",
            robot,
            "--namespace",
            ns,
        ])
        .args(["--count", &count.to_string(), "--timeout", "20"])
        .output()
        .unwrap();
    assert!(o.status.success(), "bridge latency: {}", text(&o));
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&o)))
}

const FAULT_CFG: &str = "[scenario]\nfaults = [{ time = 3.0, joint = 1, alpha = 0.5 }]\n";

/// `supervisor monitor --zenoh EP --robot ROBOT` with no end of its own: read until `lines`
/// status lines of `prefix` came (or `timeout`), then stopped with SIGTERM, as an operator ends
/// it. Returns everything it printed and whether it exited cleanly.
fn monitor_until(ep: &str, robot: &str, prefix: &str, lines: usize) -> (String, bool) {
    use std::io::BufRead;
    let mut mon = Command::new(bin("supervisor"))
        .args(["monitor", "--zenoh", ep, "--robot", robot])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = mon.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        for l in std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
        {
            let _ = tx.send(l);
        }
    });
    let mut printed = vec![];
    let timeout = Duration::from_secs(60);
    let t0 = std::time::Instant::now();
    while printed
        .iter()
        .filter(|l: &&String| l.starts_with(prefix))
        .count()
        < lines
    {
        let left = timeout.saturating_sub(t0.elapsed());
        match rx.recv_timeout(left) {
            Ok(l) => printed.push(l),
            Err(_) => break, // timed out or ended: the caller's assertions say what was missing
        }
    }
    // SAFETY: signalling a child this test spawned and has not reaped yet.
    unsafe { libc::kill(mon.id() as i32, libc::SIGTERM) };
    let o = mon.wait_with_output().unwrap();
    reader.join().unwrap();
    printed.extend(rx.try_iter());
    let text = format!(
        "{}\n{}",
        printed.join("\n"),
        String::from_utf8_lossy(&o.stderr)
    );
    (text, o.status.success())
}

/// The first tick the recording shows an isolation at (the fdi's alarm with a joint named),
/// once the run writing into `out` has recorded one.
fn isolation_recorded(out: &std::path::Path) -> Option<u64> {
    let (alarm, joint, tick) = (
        recorded_column(out, "alarm"),
        recorded_column(out, "isolated_joint"),
        recorded_column(out, "tick"),
    );
    let n = alarm.len().min(joint.len()).min(tick.len());
    (0..n)
        .find(|&i| alarm[i] == 1.0 && joint[i] != 0.0)
        .map(|i| tick[i] as u64)
}

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn a_live_stack_reaches_zenoh_peers_on_loopback() {
    let out = out_dir("zbridge");
    let ns = namespace("zbridge");
    let ep = endpoint();
    let cfg = config(&out, FAULT_CFG);
    let listen = format!("--bridge-arg=--listen={ep}");
    // No fixed end: the stack runs until every peer below had what it needs and the fault at
    // 3 s is isolated, then the test stops it.
    let sup = spawn_until_stopped(
        &ns,
        &out,
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--bridge",
            &listen,
            "--bridge-arg=--robot=r1",
            // The state→torque bound below is about the bridge staying off the tick's path;
            // without SCHED_FIFO a CPU-bound neighbour preempts the tick itself (4.3 ms p99
            // beside two busy loops), which says nothing about the bridge.
            "--rt",
        ],
    );
    wait_for_ticks(&out, 20, Duration::from_secs(60));

    // Peer 2: every state sample of 3 s, in order, from publication to receipt.
    let lat = latency(&ep, "r1", &ns, 300);
    eprintln!("state → zenoh subscriber on loopback: {lat}");
    assert_eq!(lat["count"], 300);
    assert_eq!(lat["gaps"], 0, "state samples lost on the way: {lat}");
    // Measured p50 ≈ 0.4 ms, p99 3–7 ms while other builds loaded this 2-core machine
    // (docs/PERFORMANCE.md). The bound is on the p50, half a tick: a bridge that held samples
    // back fails it. The p99 is printed, not asserted: its few samples are the host's tail
    // (75 ms across the namespaces on one loaded CI run), a benchmark figure, not a test bound.
    assert!(lat["p50_us"].as_f64().unwrap() < 5_000.0, "{lat}");

    // Peer 3: the remote monitor, through the supervisor's own command, until it printed three
    // status lines (a partial window, then two whole ones).
    let prefix = format!("robot r1 ns {ns}:");
    let (mon_text, mon_ok) = monitor_until(&ep, "r1", &prefix, 3);
    eprintln!("supervisor monitor:\n{mon_text}");
    assert!(
        mon_ok,
        "the monitor did not end cleanly on SIGTERM: {mon_text}"
    );
    let lines: Vec<&str> = mon_text
        .lines()
        .filter(|l| l.starts_with(&prefix))
        .collect();
    assert!(lines.len() >= 2, "{mon_text}");
    let rate = |l: &str| -> f64 {
        let w: Vec<&str> = l.split_whitespace().collect();
        let i = w.iter().position(|x| *x == "rate").unwrap();
        w[i + 1].parse().unwrap()
    };
    // After the first line (a partial window), a 100 Hz stack shows about 100 Hz.
    for l in &lines[1..] {
        assert!((80.0..=120.0).contains(&rate(l)), "{l}");
        assert!(l.contains(" misses ") && l.contains(" alpha_hat "), "{l}");
    }

    let iso = wait_until(
        "the fault at 3 s isolated",
        &out,
        Duration::from_secs(60),
        || isolation_recorded(&out),
    );
    eprintln!("isolation recorded at tick {iso}");
    sup.stop(&out);
    let r = report(&out);
    // The monitor saw what the supervisor recorded: each line's alarm and isolation are those
    // of the fdi output it names.
    let d = &r["detections"][0];
    eprintln!("detections: {}", r["detections"]);
    assert_eq!(d["joint"], 1, "the fault at 3 s on joint 1: {d}");
    let (det, iso) = (
        d["tick"].as_u64().unwrap(),
        d["isolation_tick"].as_u64().unwrap(),
    );
    for l in &lines {
        let w: Vec<&str> = l.split_whitespace().collect();
        let at = |k: &str| w[w.iter().position(|x| *x == k).unwrap() + 1];
        let k: u64 = at("fdi_tick").parse().unwrap();
        assert_eq!(at("alarm"), if k >= det { "1" } else { "0" }, "{l}");
        assert_eq!(at("isolated"), if k >= iso { "1" } else { "-" }, "{l}");
    }
    let bridge = &r["processes"]["bridge"];
    eprintln!(
        "bridge cpu {} %, rss {} kB; state→torque p99 {} µs",
        bridge["cpu_pct"], bridge["rss_kb_max"], r["latency_us"]["state_to_torque"]["p99"]
    );
    // Measured 1.1–1.6 % of one core at 100 Hz with five services mirrored (docs/PERFORMANCE.md);
    // ten times that is a bridge that polls or copies far more than it should.
    let cpu = bridge["cpu_pct"].as_f64().unwrap();
    assert!(cpu > 0.0 && cpu < 12.0, "bridge cpu {cpu} %");
    // The tick does not wait for the bridge: state→torque p99 measured 141–197 µs with it and
    // 217 µs without it in the same pair of runs; 2 ms is far above both and far below the
    // plant's 5 ms budget.
    // That needs the tick at SCHED_FIFO (`--rt`): where it is refused, the run warns and the
    // bound holds only on an idle machine, as the message says.
    let p99 = r["latency_us"]["state_to_torque"]["p99"].as_f64().unwrap();
    assert!(
        p99 < 2000.0,
        "state→torque p99 {p99} µs with the bridge on (this bound needs SCHED_FIFO for the \
         plant and controller: rt {}, logs/plant.log says if it was refused); {}",
        r["rt"],
        host_context(&out)
    );
    for pid in bridge["pid"].as_array().unwrap() {
        let pid = pid.as_u64().unwrap() as u32;
        assert!(!pid_exists(pid), "bridge pid {pid} still exists");
    }
    let log = std::fs::read_to_string(out.join("logs/bridge.log")).unwrap();
    assert!(
        log.contains("samples mirrored out"),
        "the bridge did not end cleanly: {log}"
    );
    assert!(nodes_of(&ns).is_empty(), "left behind: {:?}", nodes_of(&ns));
}

/// The Python with eclipse-zenoh 1.10.2 (FTC_PYTHON); None (the test skips) where it is missing,
/// except under CI=true, where a missing package fails the test.
fn zenoh_python() -> Option<String> {
    let py = python();
    let v = Command::new(&py)
        .args([
            "-c",
            "import importlib.metadata, zenoh; print(importlib.metadata.version('eclipse-zenoh'))",
        ])
        .output();
    match v {
        Ok(o) if o.status.success() => {
            let v = String::from_utf8_lossy(&o.stdout).trim().to_string();
            eprintln!("{py}: eclipse-zenoh {v}");
            assert_eq!(v, "1.10.2", "docs/INTERFACES.md pins eclipse-zenoh==1.10.2");
        }
        other => {
            let why = other.map(|o| text(&o)).unwrap_or_else(|e| e.to_string());
            let msg = format!(
                "the eclipse-zenoh Python package is not importable by {py} ({}); install it \
                 (pip install eclipse-zenoh==1.10.2, .ci/run does so into a venv) and set \
                 FTC_PYTHON",
                why.lines().last().unwrap_or("")
            );
            assert!(
                !in_ci(),
                "CI=true: the Zenoh client test must run, but {msg}"
            );
            eprintln!("SKIPPED: {msg}");
            return None;
        }
    }
    Some(py)
}

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn a_python_zenoh_client_decodes_the_state_key() {
    let Some(py) = zenoh_python() else { return };
    let out = out_dir("zpy");
    let ns = namespace("zpy");
    let ep = endpoint();
    let cfg = config(
        &out,
        "[fdi]\nactive = \"none\"\n[scenario]\nfaults = [{ time = 0.5, joint = 2, alpha = 0.5 }]\n",
    );
    let listen = format!("--bridge-arg=--listen={ep}");
    // The stack runs until the client has its samples and the recording has their ticks: the
    // interpreter's start and the Zenoh session's opening take what the machine gives them.
    let sup = spawn_until_stopped(
        &ns,
        &out,
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--bridge",
            &listen,
            "--bridge-arg=--robot=pyarm",
        ],
    );
    let script = bin_dir().join("../../scripts/zenoh_state.py");
    let client = Command::new(&py)
        .arg(&script)
        .args(["--connect", &ep, "--robot", "pyarm", "--namespace", &ns])
        .args(["--count", "150", "--timeout", "60"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let printed = String::from_utf8_lossy(&client.stdout);
    assert!(client.status.success(), "python: {}", text(&client));
    let lines: Vec<Vec<&str>> = printed
        .lines()
        .map(|l| l.split_whitespace().collect::<Vec<_>>())
        .collect();
    eprintln!(
        "the Python client's first and last samples:\n{}\n{}",
        printed.lines().next().unwrap_or(""),
        printed.lines().last().unwrap_or("")
    );
    assert_eq!(lines.len(), 150, "{printed}");
    let newest = lines
        .iter()
        .filter_map(|w| w.get(1).and_then(|k| k.parse::<u64>().ok()))
        .max()
        .expect("ticks in the client's lines");
    wait_for_tick_recorded(&out, newest, Duration::from_secs(30));
    sup.stop(&out);
    let rec = report::record::Recording::read(&out.join("recording.csv")).unwrap();
    let col = |name| rec.col(name).unwrap();
    let (tick, q1, q2, a2) = (col("tick"), col("q1"), col("q2"), col("alpha2_true"));
    let mut ticks = vec![];
    let mut faulted = 0;
    for w in &lines {
        // `tick N  t T s  q1 Q1  q2 Q2 rad  alpha A1,A2`
        assert_eq!(
            (w.len(), w[0], w[5], w[10]),
            (12, "tick", "q1", "alpha"),
            "{w:?}"
        );
        let k: u64 = w[1].parse().unwrap();
        let t: f64 = w[3].parse().unwrap();
        assert!(
            (t - k as f64 * ipc_types::DT).abs() <= 0.005 + 1e-9,
            "{w:?}"
        );
        let row = tick
            .iter()
            .position(|&x| x == k as f64)
            .expect("tick recorded");
        let (p1, p2): (f64, f64) = (w[6].parse().unwrap(), w[8].parse().unwrap());
        assert!(
            (p1 - q1[row]).abs() <= 5e-6 && (p2 - q2[row]).abs() <= 5e-6,
            "{w:?}"
        );
        let alpha2: f64 = w[11].split(',').nth(1).unwrap().parse().unwrap();
        assert!((alpha2 - a2[row]).abs() <= 0.005, "{w:?}");
        faulted += usize::from(alpha2 > 0.0);
        ticks.push(k);
    }
    assert!(ticks.windows(2).all(|w| w[1] == w[0] + 1), "{ticks:?}");
    assert!(
        faulted > 0,
        "the fault on joint 2 from 0.5 s is not in the samples read"
    );
}

/// Two network namespaces joined by a veth pair, removed again on drop: "robot" holds the
/// stack and its bridge, "remote" the remote diagnosis. Addresses exist only inside them.
struct NetPair {
    robot: String,
    remote: String,
    veth_robot: String,
}

const ROBOT_ADDR: &str = "198.18.0.1";
const REMOTE_ADDR: &str = "198.18.0.2";

fn ip(args: &[&str]) -> Result<(), String> {
    let o = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("cannot run ip: {e}"))?;
    if o.status.success() {
        Ok(())
    } else {
        Err(format!("ip {}: {}", args.join(" "), text(&o).trim()))
    }
}

impl NetPair {
    fn create(tag: &str) -> Result<Self, String> {
        let id = std::process::id() % 100_000;
        let n = Self {
            robot: format!("ftc{tag}r{id}"),
            remote: format!("ftc{tag}f{id}"),
            veth_robot: format!("vr{id}"),
        };
        let veth_remote = format!("vf{id}");
        ip(&["netns", "add", &n.robot])?;
        ip(&["netns", "add", &n.remote])?;
        let (r, f) = (n.robot.as_str(), n.remote.as_str());
        let steps: [&[&str]; 9] = [
            &[
                "link",
                "add",
                &n.veth_robot,
                "type",
                "veth",
                "peer",
                "name",
                &veth_remote,
            ],
            &["link", "set", &n.veth_robot, "netns", r],
            &["link", "set", &veth_remote, "netns", f],
            &[
                "-n",
                r,
                "addr",
                "add",
                &format!("{ROBOT_ADDR}/30"),
                "dev",
                &n.veth_robot,
            ],
            &[
                "-n",
                f,
                "addr",
                "add",
                &format!("{REMOTE_ADDR}/30"),
                "dev",
                &veth_remote,
            ],
            &["-n", r, "link", "set", "lo", "up"],
            &["-n", f, "link", "set", "lo", "up"],
            &["-n", r, "link", "set", &n.veth_robot, "up"],
            &["-n", f, "link", "set", &veth_remote, "up"],
        ];
        for s in steps {
            ip(s)?;
        }
        Ok(n)
    }

    /// Cuts (false) or restores (true) the link, from the robot's side.
    fn link(&self, up: bool) {
        let state = if up { "up" } else { "down" };
        ip(&["-n", &self.robot, "link", "set", &self.veth_robot, state]).unwrap();
    }

    /// `program args…` inside namespace `netns`.
    fn exec(netns: &str, program: &std::path::Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", netns]).arg(program);
        c
    }
}

impl Drop for NetPair {
    fn drop(&mut self) {
        // Deleting a namespace deletes the veth end inside it, and so the pair.
        let _ = ip(&["netns", "del", &self.robot]);
        let _ = ip(&["netns", "del", &self.remote]);
    }
}

/// Kills a child it owns on drop (the test's own background processes).
struct Reap(std::process::Child);

impl Drop for Reap {
    fn drop(&mut self) {
        // SAFETY: signalling a child this test spawned and has not reaped yet.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
        let t0 = std::time::Instant::now();
        while t0.elapsed() < Duration::from_secs(3) {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn a_remote_fdi_across_network_namespaces_survives_a_cut_link() {
    let net = match NetPair::create("z") {
        Ok(n) => n,
        Err(why) => {
            let msg = format!("network namespaces are refused here ({why})");
            assert!(
                !in_ci(),
                "CI=true: the network-namespace test must run, but {msg}"
            );
            eprintln!("SKIPPED: {msg}");
            return;
        }
    };
    let out = out_dir("znet");
    let ns = namespace("znet");
    let remote_ns = namespace("znetf");
    let robot_ep = format!("tcp/{ROBOT_ADDR}:7447");
    // The remote host: its own iceoryx2 namespace, fed only through Zenoh.
    let fdi = Reap(
        NetPair::exec(&net.remote, &bin("fdi"))
            .args(["serve", "--method", "manfis", "--instance", "7"])
            .args(["--namespace", &remote_ns])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let remote_bridge = Reap(
        NetPair::exec(&net.remote, &bin("bridge"))
            .args([
                "remote-fdi",
                "--namespace",
                &remote_ns,
                "--stack-namespace",
                &ns,
            ])
            .args(["--robot", "r1", "--connect", &robot_ep])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    // The robot: the stack with its bridge; the remote fdi is the variant "remote", a relay
    // that connects to the bridge; swapped in at 2 s, the fault at 4 s (isolated about 4 s
    // later). The link is cut once the isolation is recorded and 12 s have run, and stays cut
    // until the supervisor has killed the silent relay, 3 s at least; the run has no fixed
    // end: the test stops it 7 s after the link is back.
    let cfg = config(
        &out,
        &format!(
            "[fdi]\nactive = \"observer\"\n\
             [fdi.variants.remote]\ncommand = [\"{}\", \"fdi-relay\", \"--robot\", \"r1\", \
             \"--connect\", \"{robot_ep}\"]\n\
             [scenario]\nfaults = [{{ time = 4.0, joint = 1, alpha = 0.5 }}]\n\
             swaps = [{{ time = 2.0, to = \"remote\" }}]\n",
            bin("bridge").display()
        ),
    );
    // `ip netns exec` execs the supervisor: the child's pid is the supervisor's.
    let sup = Running::from(
        NetPair::exec(&net.robot, &bin("supervisor"))
            .args(["run", "--namespace", &ns, "--out"])
            .arg(&out)
            .args(["--no-plots", "--quiet", "--config", cfg.to_str().unwrap()])
            .args(["--duration", UNTIL_STOPPED_S])
            .args(["--bridge", &format!("--bridge-arg=--listen={robot_ep}")])
            .arg("--bridge-arg=--robot=r1")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    wait_for_ticks(&out, 300, Duration::from_secs(60));
    // Across the veth pair, from the remote namespace: the state's publication → receipt.
    let lat = {
        let o = NetPair::exec(&net.remote, &bin("bridge"))
            .args([
                "latency",
                "--connect",
                &robot_ep,
                "--robot",
                "r1",
                "--namespace",
                &ns,
            ])
            .args(["--count", "200", "--timeout", "10"])
            .output()
            .unwrap();
        assert!(o.status.success(), "bridge latency: {}", text(&o));
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()
    };
    eprintln!("state → zenoh subscriber across the namespaces: {lat}");
    assert_eq!(lat["gaps"], 0, "{lat}");
    // Measured p50 0.36–0.46 ms, p99 0.6–4.4 ms (docs/PERFORMANCE.md); the p50 bound as on
    // loopback. The p99 of 200 samples is two samples: on a clean-clone CI run a loaded host
    // put 75 ms there (max 87 ms) with the p50 at 0.66 ms, so the tail is printed, not asserted
    // (latency is a benchmark figure, not a test bound).
    assert!(lat["p50_us"].as_f64().unwrap() < 5_000.0, "{lat}");
    wait_for_ticks(&out, 1200, Duration::from_secs(60));
    let iso_seen = wait_until(
        "the remote fdi's isolation",
        &out,
        Duration::from_secs(60),
        || isolation_recorded(&out),
    );
    let relay = wait_until(
        "the relay among the supervisor's children",
        &out,
        Duration::from_secs(10),
        || {
            children_of(sup.id()).into_iter().find(|&p| {
                std::fs::read(format!("/proc/{p}/cmdline"))
                    .is_ok_and(|c| String::from_utf8_lossy(&c).contains("fdi-relay"))
            })
        },
    );
    let cut_tick = *recorded_column(&out, "tick").last().unwrap() as u64;
    net.link(false);
    let cut_at = std::time::Instant::now();
    // Cut until the supervisor noticed the silence and killed the relay (hang_ticks of no
    // answer while the states kept coming), and for 3 s at least, so that the restarted relay
    // meets the cut link too.
    wait_until(
        "the silent relay killed",
        &out,
        Duration::from_secs(60),
        || (!pid_exists(relay)).then_some(()),
    );
    std::thread::sleep(Duration::from_secs(3).saturating_sub(cut_at.elapsed()));
    net.link(true);
    let back_tick = *recorded_column(&out, "tick").last().unwrap() as u64;
    eprintln!(
        "isolation recorded at tick {iso_seen}; link cut at tick {cut_tick}, relay {relay} \
         killed, link back at tick {back_tick}"
    );
    wait_for_tick_recorded(&out, back_tick + 700, Duration::from_secs(60));
    let run = sup.stop(&out);
    drop(remote_bridge);
    drop(fdi);
    let run_err = stderr(&run);
    eprintln!("supervisor stderr:\n{run_err}");
    let r = report(&out);
    eprintln!(
        "swaps {} refusals {} detections {} restarts {} lost {}",
        r["fdi_swaps"], r["fdi_swap_refusals"], r["detections"], r["restarts"], r["lost_samples"]
    );
    // The remote fdi was swapped in, and it detected and isolated the fault on joint 1.
    assert_eq!(r["fdi_swaps"][0]["to"], "remote", "{}", r["fdi_swaps"]);
    let d = &r["detections"][0];
    assert_eq!(d["fdi"], "remote", "{d}");
    assert_eq!(d["joint"], 1, "{d}");
    // The cut: the silent relay was killed as hung and restarted, and the run went on to its
    // stop with every tick recorded.
    let restarts = r["restarts"].as_array().unwrap();
    assert!(
        restarts
            .iter()
            .any(|x| x["reason"].as_str().unwrap_or("").contains("hung")),
        "{restarts:?}"
    );
    let rec = report::record::Recording::read(&out.join("recording.csv")).unwrap();
    let (tick, comp1) = (rec.col("tick").unwrap(), rec.col("comp1").unwrap());
    assert_eq!(r["ticks"], tick.len(), "every tick recorded");
    assert!(
        tick.iter().enumerate().all(|(i, &k)| k == i as f64),
        "the recording's ticks are not 0, 1, 2, …"
    );
    assert!(
        tick.len() as u64 > back_tick + 700,
        "{} ticks: the run did not go on after the link was back",
        tick.len()
    );
    // The fallback: through the silence and the relay's restarts the compensation that the
    // remote fdi's isolation put in force stays (a silent fdi is no cleared fault).
    let cut = tick.iter().position(|&k| k == cut_tick as f64).unwrap();
    let iso = d["isolation_tick"].as_u64().unwrap();
    assert!(
        iso + 50 < cut_tick,
        "isolated at tick {iso}, too late to see the fallback at the cut (tick {cut_tick})"
    );
    let held = comp1[cut..].iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        held > 1.0,
        "the compensation was dropped after the cut: min comp1 {held}"
    );
    assert!(nodes_of(&ns).is_empty(), "left behind: {:?}", nodes_of(&ns));
}
