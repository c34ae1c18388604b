//! Slow check (ignored; `scripts/test` runs it): protocol v3's table in docs/FTC.md,
//! `fdi eval --protocol v3 --model fdi/models/realistic.fdim` (realistic profile, cusum, the
//! default plan: 160 abrupt, 80 two-joint, 100 lies over real faults, 40 false alarms). The runs
//! are lockstep simulations, deterministic: counts are pinned exactly, ratios ±1 % of the
//! measured value (±0.005 absolute on a cost near 0).

use fdi_lab::ftc_bench::summary::{self, BenchReport, RuleFigures};
use fdi_lab::ftc_bench::{run_all, BenchConfig};
use fdi_lab::protocol_v2::DEFAULT_SEED;

fn near(got: f64, want: f64, tol: f64, what: &str) {
    assert!(
        (got - want).abs() <= tol,
        "{what}: {got} (documented {want} ± {tol})"
    );
}

fn count(rate: f64, n: f64, want: f64, what: &str) {
    let got = (rate * n).round();
    assert!(got == want, "{what}: {got} of {n} (documented {want})");
}

/// (beats none of 160, vs oracle, two-joint beats of 80, second joint of 80, worst lie, false-alarm cost)
fn row(f: &RuleFigures, name: &str, want: (f64, f64, f64, f64, f64, f64)) {
    count(
        f.beats_none_rate,
        160.0,
        want.0,
        &format!("{name} beats none"),
    );
    near(
        f.rms_improvement_vs_oracle,
        want.1,
        0.01 * want.1.abs(),
        &format!("{name} vs oracle"),
    );
    count(
        f.two_joint_beats_none_rate,
        80.0,
        want.2,
        &format!("{name} two-joint"),
    );
    count(
        f.second_joint_compensated,
        80.0,
        want.3,
        &format!("{name} second joint"),
    );
    near(
        f.misdiagnosis.worst_rms_ratio_vs_none,
        want.4,
        0.01 * want.4,
        &format!("{name} worst lie"),
    );
    near(
        f.false_alarm_rms_cost,
        want.5,
        (0.01 * want.5.abs()).max(0.005),
        &format!("{name} false alarm"),
    );
}

fn limit_ticks_on_held_misdiagnosis(r: &BenchReport, rule: &str) -> u64 {
    r.cases
        .iter()
        .filter(|c| c.case.lie.is_some())
        .filter(|c| c.runs["none"].peak <= summary::LOST_PEAK_RAD)
        .map(|c| c.runs[rule].violations)
        .sum()
}

#[test]
#[ignore = "slow: protocol v3, 380 cases × 3–4 runs, about 65 s on 2 cores"]
fn v3_table_holds_raw_guarded_and_oracle() {
    let cfg = BenchConfig::standard(DEFAULT_SEED, "realistic").unwrap();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../fdi/models/realistic.fdim");
    let model = fdi::methods::load_model(Some(std::path::Path::new(path))).unwrap();
    let r = summary::summarize(&cfg, run_all(&cfg, &model).unwrap());
    for (g, n) in [
        ("abrupt", 160),
        ("two-joint", 80),
        ("misdiagnosis", 100),
        ("false-alarm", 40),
    ] {
        assert_eq!(r.cases_by_group[g], n, "{g}");
    }
    let f = |k: &str| &r.ftc[k];
    row(f("comp"), "comp", (155.0, 0.720, 51.0, 1.0, 6.660, 2.363));
    row(
        f("comp+guard"),
        "comp+guard",
        (140.0, 0.922, 64.0, 62.0, 1.271, 0.019),
    );
    row(f("gs"), "gs", (147.0, 0.548, 69.0, 0.0, 225.4, -0.096));
    row(
        f("gs+guard"),
        "gs+guard",
        (138.0, 0.410, 69.0, 45.0, 4.723, -0.003),
    );
    count(
        f("comp oracle").beats_none_rate,
        160.0,
        157.0,
        "comp oracle beats none",
    );
    count(
        f("gs oracle").beats_none_rate,
        160.0,
        141.0,
        "gs oracle beats none",
    );
    // Per lie, guarded comp's worst ratio (docs/FTC.md lists them with the raw rule's).
    for (lie, want) in [
        ("wrong-joint", 1.172),
        ("alpha-half", 0.998),
        ("alpha-double", 0.996),
        ("late", 1.000),
        ("flip", 0.998),
        ("false-alarm", 1.271),
        ("false-flip", 1.271),
    ] {
        let got = f("comp+guard").misdiagnosis.by_lie[lie].worst_rms_ratio_vs_none;
        near(got, want, 0.01 * want, lie);
    }
    assert_eq!(f("comp+guard").misdiagnosis.lost_by_none, 10);
    // Limit ticks on the misdiagnosis cases none holds: none 170, comp 1878, comp+guard 34 (±5 %).
    for (rule, want) in [("none", 170.0), ("comp", 1878.0), ("comp+guard", 34.0)] {
        let got = limit_ticks_on_held_misdiagnosis(&r, rule) as f64;
        assert!(
            (got - want).abs() <= (0.05 * want).max(2.0),
            "{rule}: {got} limit ticks, documented {want}"
        );
    }
}
