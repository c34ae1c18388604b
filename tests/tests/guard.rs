//! The FTC safety layer on the real stack: a lying fdi process swapped in at runtime cannot
//! make the supervisor boost a healthy joint, and no limit is exceeded.

use stack_tests::*;

/// The realistic plant with the cusum trained for it; the rule re-applied every 0.5 s, so that
/// unguarded it would follow the liar's α̂ on joint 2 up to 1/(1 − 0.5) = 2 (measured in
/// lockstep: comp₂ 2.005, RMS after the fault 1.09× none; guarded: comp₂ 1.0, RMS = none).
fn config_text(fdi: &str) -> String {
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../fdi/models/realistic.fdim");
    format!(
        "[run]\nduration = 30.0\nftc = \"comp\"\nftc_period = 0.5\n[run.guard]\n\
         [plant]\nprofile = \"realistic\"\nq0 = [0.8, 0.0]\n\
         [scenario]\nfaults = [{{ time = 14.0, joint = 1, alpha = 0.5 }}]\n\
         swaps = [{{ time = 6.0, to = \"liar\" }}]\n\
         [fdi]\nactive = \"cusum\"\n\
         [fdi.variants.cusum]\nmethod = \"cusum\"\nmodel = \"{model}\"\n\
         [fdi.variants.liar]\ncommand = [\"{fdi}\", \"serve\", \"--method\", \"cusum\", \"--model\", \"{model}\", \"--lie\", \"wrong-joint\"]\n"
    )
}

#[test]
#[ignore = "realtime: scripts/test runs it alone, after the CPU-bound tests"]
fn a_lying_fdi_swapped_in_cannot_boost_the_healthy_joint_and_no_limit_is_exceeded() {
    let fdi = bin("fdi");
    let (o, out, ns) = run_config("guard-liar", &config_text(fdi.to_str().unwrap()), &[]);
    assert!(o.status.success(), "supervisor failed: {}", stderr(&o));
    let r = report(&out);
    assert_eq!(r["ended_by"], "duration");
    assert_eq!(r["lost_samples"], 0, "{}", host_context(&out));
    let swaps = r["fdi_swaps"].as_array().unwrap();
    assert_eq!(swaps.len(), 1, "{swaps:?}");
    assert_eq!(swaps[0]["to"], "liar");

    // The liar names joint 2 for the fault on joint 1, with joint 1's α̂ (about 0.5): the
    // unguarded rule would raise comp2 towards 1/(1 − 0.5) = 2. The monitor's own residual sees
    // no deficit on joint 2, so its compensation stays at the baseline.
    let iso = recorded_column(&out, "isolated_joint");
    let t = recorded_column(&out, "t");
    let lied = iso
        .iter()
        .zip(&t)
        .filter(|(j, t)| **j == 2.0 && **t >= 14.0)
        .count();
    assert!(
        lied > 100,
        "the liar named joint 2 in only {lied} ticks after the fault"
    );
    let comp2 = recorded_column(&out, "comp2");
    let worst = comp2.iter().copied().fold(1.0, f64::max);
    assert!(worst < 1.05, "comp2 reached {worst} under the lie");
    let events = r["guard_events"].as_array().unwrap();
    assert!(
        events
            .iter()
            .any(|e| e["joint"] == 2 && e["verdict"] == "vetoed" && e["t"].as_f64() >= Some(14.0)),
        "no veto of joint 2 after the fault: {events:?}"
    );
    // A fault on joint 1 also moves joint 2's residual for a moment (inertial coupling through
    // the model's mismatch): the monitor may let the band act on joint 2 briefly (measured: once
    // for 0.13 s, comp₂ peaking at 1.016 and above 1.01 for 55 ticks), never for long.
    let boosted = comp2.iter().filter(|c| **c > 1.01).count();
    assert!(
        boosted < 150,
        "comp2 above 1.01 in {boosted} ticks (1.5 s = 150)"
    );
    // Limits: the realistic drive's 87 N·m on the command, and 2.175 rad/s (the benchmark's
    // stated velocity limit) on the true joint speed, over every tick.
    for (col, limit) in [
        ("tau1", 87.0),
        ("tau2", 87.0),
        ("qd1_true", 2.175),
        ("qd2_true", 2.175),
    ] {
        let v = recorded_column(&out, col);
        assert_eq!(v.len(), t.len(), "{col}");
        let peak = v.iter().map(|x| x.abs()).fold(0.0, f64::max);
        assert!(peak <= limit, "{col} peaked at {peak} (limit {limit})");
    }
    assert_eq!(nodes_of(&ns), Vec::<String>::new(), "stale iceoryx2 nodes");
}

/// docs/FTC.md's lockstep example: the same liar from the start (no swap), fault at 20 s.
fn lockstep_text(fdi: &str) -> String {
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../fdi/models/realistic.fdim");
    format!(
        "[run]\nduration = 40.0\nclock = \"lockstep\"\nftc_period = 0.5\n\
         [plant]\nprofile = \"realistic\"\nq0 = [0.8, 0.0]\n\
         [scenario]\nfaults = [{{ time = 20.0, joint = 1, alpha = 0.5 }}]\n\
         [fdi]\nactive = \"liar\"\n\
         [fdi.variants.liar]\ncommand = [\"{fdi}\", \"serve\", \"--method\", \"cusum\", \"--model\", \"{model}\", \"--lie\", \"wrong-joint\"]\n"
    )
}

#[test]
fn in_lockstep_the_guarded_run_equals_none_and_the_raw_rule_follows_the_lie() {
    let fdi = bin("fdi");
    let text = lockstep_text(fdi.to_str().unwrap());
    let run = |name: &str, extra: &[&str]| {
        let (o, out, _) = run_config(name, &text, extra);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let rms = report(&out)["tracking_rms_rad"]["after_fault"]
            .as_f64()
            .unwrap();
        let comp2 = recorded_column(&out, "comp2")
            .into_iter()
            .fold(1.0, f64::max);
        (rms, comp2, report(&out))
    };
    let (none, _, _) = run("guard-ls-none", &["--ftc", "none"]);
    let (raw, raw_comp2, _) = run("guard-ls-raw", &[]);
    let (guarded, guarded_comp2, r) = run("guard-ls-guarded", &["--guard"]);
    // Documented: none 0.0416 rad, raw comp 0.0455 rad with comp₂ 2.005, guarded = none.
    assert!((none - 0.0416).abs() < 0.0005, "none {none}");
    assert!((raw / none - 1.09).abs() < 0.011, "raw/none {}", raw / none);
    assert!((raw_comp2 - 2.005).abs() < 0.02, "raw comp2 {raw_comp2}");
    assert_eq!(guarded, none, "the guarded run differs from none");
    assert_eq!(guarded_comp2, 1.0);
    let ev = &r["guard_events"][0];
    assert_eq!(
        (ev["joint"].as_u64(), ev["verdict"].as_str()),
        (Some(2), Some("vetoed"))
    );
    assert!((ev["t"].as_f64().unwrap() - 20.05).abs() < 1e-9, "{ev}");
}
