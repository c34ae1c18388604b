use super::*;
use crate::cli::Cli;
use clap::Parser;

fn opts(args: &[&str]) -> crate::cli::BenchOpts {
    let mut v = vec!["bench", "--scale"];
    v.extend_from_slice(args);
    Cli::try_parse_from(v).expect("parses").opts
}

#[test]
fn defaults_plan_every_section_of_the_issue_with_rt() {
    let p = plan(&opts(&[])).unwrap();
    assert!(p.rt);
    assert_eq!(p.subscribers, Some(vec![0, 1, 4, 16]));
    assert_eq!(p.payload, Some(vec![64, 4096, 65536, 1 << 20, 4 << 20]));
    assert_eq!(p.stacks, Some(vec![1, 2, 4, 8]));
}

#[test]
fn sections_and_lists_are_selectable() {
    let p = plan(&opts(&[
        "--scale-sections",
        "payload",
        "--scale-payloads",
        "1K,2M",
        "--sched",
        "default",
    ]))
    .unwrap();
    assert!(!p.rt);
    assert_eq!(p.subscribers, None);
    assert_eq!(p.payload, Some(vec![1024, 2 << 20]));
    assert_eq!(p.stacks, None);
}

#[test]
fn bad_scale_options_get_clear_errors() {
    let e = |a: &[&str]| plan(&opts(a)).unwrap_err().to_string();
    assert!(e(&["--scale-sections", "cameras"]).contains("subscribers, payload, stacks"));
    assert!(e(&["--scale-viewers", "0,40"]).contains("at most 23"));
    assert!(e(&["--scale-stacks", "0"]).contains("1 to 32"));
    assert!(e(&["--scale-repeats", "0"]).contains("at least 1"));
    assert!(e(&["--scale-duration", "0.5"]).contains("at least 1 s"));
    assert!(e(&["--sched", "fast"]).contains("'fast'"));
    // A size is refused by the parser itself, with the rule.
    let err = Cli::try_parse_from(["bench", "--scale", "--scale-payloads", "3"]).unwrap_err();
    assert!(err.to_string().contains("multiple of 8"), "{err}");
}

fn pct(p50: f64, p99: f64) -> Percentiles {
    Percentiles {
        p50,
        p99,
        p999: p99,
        max: p99,
        count: 100,
    }
}

fn sub(viewers: usize, transport: &str, p99: f64) -> SubPoint {
    SubPoint {
        viewers,
        transport: transport.into(),
        round_trip_us: pct(p99 / 2.0, p99),
        delivery_last_us: pct(p99, p99 * 2.0),
        round_trip_p99_runs: vec![p99],
        lost_deliveries: 0,
        misses: 0,
        p99_vs_bare: None,
    }
}

fn pl(bytes: usize, transport: &str, p50: f64) -> PayloadPoint {
    PayloadPoint {
        bytes,
        transport: transport.into(),
        one_way_us: pct(p50, p50 * 2.0),
        end_to_end_us: pct(p50, p50),
        write_us: pct(1.0, 1.0),
        read_us: pct(1.0, 1.0),
        cpu_us_per_sample_sender: 1.0,
        cpu_us_per_sample_receiver: 1.0,
        cpu_us_per_sample: 2.0,
        sent: 100,
        lost: 0,
        corrupt: 0,
        memcpy_us: 0.1,
        memcpy_gb_per_s: 10.0,
        one_way_p50_vs_memcpy: None,
    }
}

fn scale() -> Scale {
    Scale {
        date_utc: "d".into(),
        command: "bench --scale".into(),
        sched: "SCHED_FIFO 80 + mlockall".into(),
        duration_s: 2.0,
        repeats: 3,
        stack_duration_s: 10.0,
        load_before: [0.0; 3],
        load_after: [0.0; 3],
        subscribers: Some(Subscribers {
            viewers: vec![0, 16],
            points: vec![
                sub(0, "iceoryx2", 100.0),
                sub(16, "iceoryx2", 140.0),
                sub(0, "unix_socket", 50.0),
                sub(16, "unix_socket", 55.0),
            ],
        }),
        payload: Some(Payloads {
            sizes: vec![64, 4 << 20],
            socket: "stream".into(),
            points: vec![
                pl(64, "iceoryx2", 10.0),
                pl(4 << 20, "iceoryx2", 15.0),
                pl(64, "unix_socket", 8.0),
                pl(4 << 20, "unix_socket", 1000.0),
            ],
        }),
        stacks: None,
        goals: vec![],
        plots: vec![],
    }
}

#[test]
fn goals_are_judged_from_the_points() {
    let g = goals(&scale());
    let find = |w: &str| g.iter().find(|x| x.goal.contains(w)).expect(w);
    // 140 / 100 = 1.4 > 1.3.
    let v = find("16 viewers");
    assert!(!v.met);
    assert!(v.measured.contains("1.40"), "{}", v.measured);
    // p50 15/1000, p99 30/2000: both ≤ 0.2.
    assert!(find("4 MiB ≤ 0.2").met);
    // 15 / 10 = 1.5 ≤ 2.
    assert!(find("flat within 2").met);
    // No stacks section, no stacks goal.
    assert!(!g.iter().any(|x| x.goal.contains("stacks")));
}

#[test]
fn the_json_has_the_sections_and_their_fields() {
    let mut s = scale();
    s.goals = goals(&s);
    let v = serde_json::to_value(&s).unwrap();
    for k in [
        "date_utc",
        "sched",
        "duration_s",
        "repeats",
        "subscribers",
        "payload",
        "goals",
    ] {
        assert!(v.get(k).is_some(), "scale.{k} missing");
    }
    assert!(v.get("stacks").is_none(), "a section not run is left out");
    let p = &v["subscribers"]["points"][0];
    for k in [
        "viewers",
        "transport",
        "round_trip_us",
        "delivery_last_us",
        "lost_deliveries",
    ] {
        assert!(p.get(k).is_some(), "subscribers point has no {k}");
    }
    assert_eq!(p["round_trip_us"]["p99"], 100.0);
    let q = &v["payload"]["points"][3];
    for k in [
        "bytes",
        "one_way_us",
        "cpu_us_per_sample",
        "memcpy_us",
        "lost",
        "corrupt",
    ] {
        assert!(q.get(k).is_some(), "payload point has no {k}");
    }
    assert_eq!(q["bytes"], 4 << 20);
}

#[test]
fn the_scale_key_joins_an_earlier_bench_json() {
    let dir = std::env::temp_dir().join(format!("bench-scale-json-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("bench.json");
    std::fs::write(&p, r#"{"date_utc": "earlier", "scale": {"old": 1}}"#).unwrap();
    write_merged(&p, &scale()).unwrap();
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(v["date_utc"], "earlier");
    assert_eq!(v["scale"]["repeats"], 3);
    assert!(v["scale"].get("old").is_none());
}

#[test]
fn plots_render_for_the_sections_present() {
    let dir = std::env::temp_dir().join(format!("bench-scale-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let files = plot::render(&scale(), &dir).unwrap();
    let names: Vec<String> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    let sizes: Vec<u64> = files.iter().map(|f| f.metadata().unwrap().len()).collect();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(names, vec!["scale_subscribers.png", "scale_payload.png"]);
    assert!(sizes.iter().all(|&s| s > 10_000), "{sizes:?}");
}
