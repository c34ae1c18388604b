//! The n-joint stack over Zenoh (wire contract v3): the bridge's v3 keys read by the Python
//! client from the documented offsets and by the remote monitor, and a v3 bridge that forwards
//! no invalid sample.

use super::*;

/// The n-joint stack over Zenoh (wire contract v3): `supervisor robot run --robot panda --bridge`
/// at 1 kHz, read by `scripts/zenoh_state.py --contract v3`, which takes the joint names from the
/// bridge's info key and decodes each 424-byte state from the documented offsets alone; every
/// sample it printed is the recording's row of its tick, all seven positions bit for bit; and by
/// `bridge monitor`, whose line for the robot shows its seven joints ticking at about 1 kHz. The
/// run has no fixed end: it is stopped once the recording holds the newest tick the client read.
#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn a_python_zenoh_client_decodes_the_panda_joints_of_a_v3_run() {
    let Some(py) = zenoh_python() else { return };
    let out = out_dir("zpy-v3");
    let ns = namespace("zpy-v3");
    let ep = endpoint();
    let sup = Running::from(
        Command::new(bin("supervisor"))
            .args(["robot", "run", "--robot", "panda", "--rate", "1000"])
            .args([
                "--duration",
                UNTIL_STOPPED_S,
                "--namespace",
                &ns,
                "--no-plots",
            ])
            .arg("--out")
            .arg(&out)
            .arg("--bridge")
            .arg(format!("--bridge-arg=--listen={ep}"))
            .arg("--bridge-arg=--robot=pyarm")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let script = bin_dir().join("../../scripts/zenoh_state.py");
    let client = Command::new(&py)
        .arg(&script)
        .args(["--contract", "v3", "--connect", &ep, "--robot", "pyarm"])
        .args(["--namespace", &ns, "--count", "300", "--timeout", "60"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let printed = String::from_utf8_lossy(&client.stdout);
    assert!(client.status.success(), "python: {}", text(&client));
    // The bridge's own latency probe on the same run: 1000 states (1 s at 1 kHz), in order.
    let lat = latency(&ep, "pyarm", &ns, 1000);
    eprintln!("FIGURE v3 state → zenoh subscriber on loopback, 1 kHz Panda: {lat}");
    assert_eq!(lat["count"], 1000);
    assert_eq!(lat["gaps"], 0, "state samples lost on the way: {lat}");
    // The remote monitor on the same run. 2.5 s: its loop ends at --duration before the line
    // due then, so 2 s would print a single line, and the first window starts before the
    // subscription reaches the bridge.
    let mon = Command::new(bin("bridge"))
        .args(["monitor", "--connect", &ep, "--robot", "pyarm"])
        .args(["--duration", "2.5"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let mon_text = text(&mon);
    eprintln!("bridge monitor:\n{mon_text}");
    assert!(mon.status.success(), "bridge monitor: {mon_text}");
    let prefix = format!("robot pyarm ns {ns}:");
    let mon_lines: Vec<&str> = mon_text
        .lines()
        .filter(|l| l.starts_with(&prefix))
        .collect();
    let last = *mon_lines.last().unwrap_or_else(|| panic!("{mon_text}"));
    let w: Vec<&str> = last.split_whitespace().collect();
    let at = |k: &str| match w.iter().position(|x| *x == k) {
        Some(i) => w[i + 1],
        None => panic!("no {k}: {last}"),
    };
    assert!(at("tick").parse::<u64>().unwrap() > 0, "{last}");
    assert_eq!(at("joints"), "7", "{last}");
    // 1 kHz on a noisy clock: the bound is loose, a monitor that decoded no v3 state shows none.
    let rate: f64 = at("rate").parse().unwrap();
    assert!((500.0..=1500.0).contains(&rate), "{last}");
    let bridge = wait_until(
        "the bridge among the supervisor's children",
        &out,
        Duration::from_secs(10),
        || {
            children_of(sup.id()).into_iter().find(|&p| {
                std::fs::read(format!("/proc/{p}/cmdline"))
                    .is_ok_and(|c| String::from_utf8_lossy(&c).contains("--contract\0v3"))
            })
        },
    );
    let mut lines = printed.lines();
    let info = lines.next().unwrap_or("");
    eprintln!("the Python client:\n{info}");
    let names: Vec<String> = (1..=7).map(|j| format!("panda_joint{j}")).collect();
    assert_eq!(
        info,
        format!("info contract v3 rate 1000.0 joints {}", names.join(",")),
        "{printed}"
    );
    let samples: Vec<Vec<&str>> = lines
        .map(|l| l.split_whitespace().collect::<Vec<_>>())
        .collect();
    assert_eq!(samples.len(), 300, "{printed}");
    eprintln!(
        "{}\n{}",
        samples[0].join(" "),
        samples[samples.len() - 1].join(" ")
    );
    let ticks: Vec<u64> = samples.iter().map(|w| w[1].parse().unwrap()).collect();
    wait_for_tick_recorded(&out, *ticks.iter().max().unwrap(), Duration::from_secs(30));
    sup.stop(&out);
    // `tick K t T joints 7 misses M safety S q Q1,…,Q7 alpha A1,…,A7`
    let csv = std::fs::read_to_string(out.join("recording.csv")).unwrap();
    let mut rows = csv.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let at = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = rows.map(|l| l.split(',').collect()).collect();
    for w in &samples {
        assert_eq!(
            (w.len(), w[0], w[2], w[4], w[5], w[10], w[12]),
            (14, "tick", "t", "joints", "7", "q", "alpha"),
            "{w:?}"
        );
        let k: usize = w[1].parse().unwrap();
        let row = &rows[k];
        assert_eq!(row[at("tick")], w[1]);
        assert_eq!(row[at("t")].parse::<f64>(), w[3].parse::<f64>(), "{w:?}");
        let q: Vec<f64> = w[11].split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(q.len(), 7, "{w:?}");
        for (j, qj) in q.iter().enumerate() {
            let rec: f64 = row[at(&format!("q{}", j + 1))].parse().unwrap();
            assert_eq!(qj.to_bits(), rec.to_bits(), "tick {k} q{}: {w:?}", j + 1);
        }
    }
    assert!(
        ticks.windows(2).all(|w| w[1] == w[0] + 1),
        "the client missed ticks: {ticks:?}"
    );
    // The bridge was reaped with the run, validated every sample and refused none.
    assert!(!pid_exists(bridge), "bridge pid {bridge} still exists");
    let log = std::fs::read_to_string(out.join("logs/bridge.log")).unwrap();
    eprintln!("bridge.log:\n{log}");
    assert!(log.contains("contract v3, 7 joints"), "{log}");
    assert!(
        log.contains(" refused") && log.contains(", 0 refused"),
        "{log}"
    );
    let cpu = log
        .lines()
        .find_map(|l| l.strip_prefix("bridge: CPU "))
        .and_then(|l| l.split_whitespace().next()?.parse::<f64>().ok())
        .unwrap_or_else(|| panic!("no CPU line: {log}"));
    eprintln!("FIGURE v3 bridge CPU at 1 kHz: {cpu} % of a core");
    assert!(nodes_of(&ns).is_empty(), "left behind: {:?}", nodes_of(&ns));
}

/// `bridge serve --contract v3` beside a peer that publishes bad v3 samples between good ones:
/// a Zenoh subscriber (`bridge latency`) gets the good states only, in order, and the bridge's
/// log counts the others, the first by name. No stack runs: the peer is this test.
#[test]
fn the_v3_bridge_forwards_no_sample_that_fails_validation() {
    use ipc_types::services::{Inbox, Topic};
    use ipc_types::{samples_v3::header_v3, StateSampleV3, TorqueSampleV3};
    let out = out_dir("zbad-v3");
    let ns = namespace("zbad-v3");
    let ep = endpoint();
    let log = out.join("bridge.log");
    let bridge = Reap(
        Command::new(bin("bridge"))
            .args(["serve", "--contract", "v3", "--namespace", &ns])
            .args(["--joint-names=a,b,c", "--rate", "100", "--robot", "bad"])
            .args(["--listen", &ep])
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap(),
    );
    let bus = node::bus::Bus::new(&ns, "badpeer").unwrap();
    let state = bus
        .outlet::<StateSampleV3>(Topic::State, &[Inbox::Supervisor])
        .unwrap();
    let torque = bus
        .outlet::<TorqueSampleV3>(Topic::Torque, &[Inbox::Supervisor])
        .unwrap();
    // The bridge first: a state sent before it subscribes reaches it through the service's
    // history of one, so the first refusal it names would be whichever bad sample came last
    // (a fresh-clone CI run saw the version-2 one named instead of the NaN).
    let t = Duration::from_secs(30);
    node::startup::wait_for_subscribers::<StateSampleV3>(&bus, Topic::State, 1, t, || Ok(()))
        .unwrap();
    node::startup::wait_for_subscribers::<TorqueSampleV3>(&bus, Topic::Torque, 1, t, || Ok(()))
        .unwrap();
    let good = |tick: u64| {
        let mut s = StateSampleV3 {
            header: header_v3(tick),
            joints: 3,
            rate_hz: 100.0,
            t: tick as f64 / 100.0,
            ..Default::default()
        };
        s.q[..3].copy_from_slice(&[0.1, 0.2, 0.3]);
        s
    };
    // Bad ones far from the good ticks: one forwarded would show as a gap in the probe's ticks.
    let bad = |tick: u64| {
        let k = 1_000_000 + tick;
        let mut v = vec![good(k), good(k), good(k), good(k), good(k)];
        v[0].q[1] = f64::NAN;
        v[1].joints = 7;
        v[2].q[5] = 1.0; // beyond the 3 joints in use
        v[3].rate_hz = 1000.0;
        v[4].header.layout_version = 2;
        v
    };
    // The probe subscribes when it is ready; until it has 100 good states in a row the peer
    // publishes a good state and five bad ones every 5 ms, and an infinite torque.
    let probe = std::thread::spawn({
        let (ep, ns) = (ep.clone(), ns.clone());
        move || latency(&ep, "bad", &ns, 100)
    });
    let t0 = std::time::Instant::now();
    let mut k = 0;
    while !probe.is_finished() {
        state.send(good(k)).unwrap();
        for s in bad(k) {
            state.send(s).unwrap();
        }
        let mut t = TorqueSampleV3 {
            header: header_v3(k),
            joints: 3,
            ..Default::default()
        };
        t.tau[0] = f64::INFINITY;
        torque.send(t).unwrap();
        k += 1;
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the probe never finished"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let lat = probe.join().unwrap();
    eprintln!(
        "the probe, beside {k} good and {} bad samples: {lat}",
        6 * k
    );
    assert_eq!(lat["count"], 100);
    assert_eq!(lat["gaps"], 0, "a refused sample was forwarded: {lat}");
    drop(bridge);
    let text = std::fs::read_to_string(&log).unwrap();
    eprintln!("bridge.log:\n{text}");
    assert!(
        text.contains(
            "bridge: refused a state sample (counted, not forwarded): field 'q' of joint 2 is \
             not finite (NaN)"
        ),
        "{text}"
    );
    assert!(
        text.contains("bridge: refused a torque sample (counted, not forwarded)"),
        "{text}"
    );
    let refused: u64 = text
        .lines()
        .find_map(|l| l.strip_suffix(" refused"))
        .and_then(|l| l.rsplit(", ").next()?.parse().ok())
        .unwrap_or_else(|| panic!("no count line: {text}"));
    // The bridge drains the state in order: before the probe's 100th good state it took in the
    // five bad states published after each of the 99 before it, and refused them all.
    assert!(refused >= 5 * 99, "{refused} refused: {text}");
}
