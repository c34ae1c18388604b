//! Slow checks (ignored; `scripts/test` runs them): the protocol-v2 figures the README and
//! docs/FDI.md state, recomputed on the default test split with the committed model. The FTC
//! runs are left out: the diagnosis figures come from the runs without FTC.

use fdi_lab::bench_v2::{evaluate_v2, evaluate_v2_models, EvalV2Config, EvalV2Report};
use fdi_lab::protocol_v2::DEFAULT_SEED;
use std::sync::OnceLock;

fn run(profile: &str) -> EvalV2Report {
    let mut cfg = EvalV2Config::standard(DEFAULT_SEED, profile);
    cfg.rules = vec![];
    let model = fdi::methods::load_model(None).unwrap();
    evaluate_v2(&cfg, &model, "built-in default").unwrap()
}

/// (k of n) isolated for abrupt faults with α ≥ 0.2.
fn iso(r: &EvalV2Report, method: &str) -> (u64, u64) {
    let f = &r.methods[method].families["abrupt"].isolation_alpha_ge_0_2;
    (f.k, f.n)
}

#[test]
#[ignore = "slow: the protocol-v2 figures on the ideal plant (about 1 min on 2 cores)"]
fn v2_ideal_plant_figures_hold() {
    let r = run("ideal");
    assert!(
        (r.healthy_hours - 10.0).abs() < 0.5,
        "{} h",
        r.healthy_hours
    );
    for m in ["manfis", "manfis-paper", "observer", "cusum"] {
        let s = &r.methods[m];
        // Documented: 0 false alarms in 10 h; the count is exact in lockstep simulation.
        assert_eq!(s.false_alarms, 0, "{m}");
        assert_eq!(s.min_detectable_alpha, Some(0.05), "{m}");
    }
    // Documented: manfis 85.4 % (82 of 96), manfis-paper 94.8 % (91), observer and cusum
    // 100 % (96) of abrupt α ≥ 0.2. Lockstep simulation is deterministic, so the counts are
    // pinned exactly: a tolerance of even one case would let "100 %" pass at 95 of 96.
    let n = iso(&r, "observer").1;
    assert_eq!(n, 96);
    for (m, want) in [
        ("manfis", 82),
        ("manfis-paper", 91),
        ("observer", 96),
        ("cusum", 96),
    ] {
        assert_eq!(iso(&r, m), (want, n), "{m}");
    }
    // Documented median isolation delay: observer 0.31 s, M-ANFIS 4.01 s (±10 %).
    let d = |m: &str| r.methods[m].families["abrupt"].isolation_delay_s.p50;
    assert!((d("observer") - 0.31).abs() < 0.031, "{}", d("observer"));
    assert!((d("manfis") - 4.01).abs() < 0.401, "{}", d("manfis"));
    // cusum: 0.08 s, 8 ticks; ±1 tick (±10 % is less than one).
    assert!((d("cusum") - 0.08).abs() < 0.0101, "{}", d("cusum"));
}

/// The realistic plant's test split with the built-in model and with `realistic.fdim`, on one
/// set of runs (without an FTC rule the runs do not depend on the diagnosis; the plant is most
/// of their cost): the two tests below share it, whichever asks first computing it.
fn realistic_with_both_models() -> &'static [EvalV2Report] {
    static BOTH: OnceLock<Vec<EvalV2Report>> = OnceLock::new();
    BOTH.get_or_init(|| {
        let mut cfg = EvalV2Config::standard(DEFAULT_SEED, "realistic");
        cfg.rules = vec![];
        let default = fdi::methods::load_model(None).unwrap();
        let retrained = fdi::model_file::ModelFile::from_bytes(
            include_bytes!("../../fdi/models/realistic.fdim"),
            "realistic.fdim",
        )
        .unwrap();
        evaluate_v2_models(
            &cfg,
            &[
                (&default, "built-in default"),
                (&retrained, "fdi/models/realistic.fdim"),
            ],
        )
        .unwrap()
    })
}

#[test]
#[ignore = "slow: the protocol-v2 figures on the realistic plant (about 2 min on 2 cores, shared with the next test)"]
fn v2_realistic_plant_defeats_every_shipped_method() {
    let r = &realistic_with_both_models()[0];
    for m in ["manfis", "manfis-paper", "observer", "cusum"] {
        let s = &r.methods[m];
        eprintln!(
            "{m}: {} of {} healthy runs alarm, {:.2}/h, isolated {:?}, min α {:?}",
            s.healthy_runs_with_alarm,
            r.healthy_runs,
            s.far_per_hour,
            iso(r, m),
            s.min_detectable_alpha
        );
        // Documented: every healthy run alarms (75 per hour), the cusum's included.
        assert_eq!(s.healthy_runs_with_alarm as usize, r.healthy_runs, "{m}");
        assert!(s.far_per_hour > 70.0, "{m}: {}", s.far_per_hour);
        if m == "cusum" {
            // Measured 2026-12-18: 353.7 alarms/h (it re-arms, so a run alarms again and again),
            // and it still names the faulty joint in 10 of the 96
            // abrupt α ≥ 0.2 cases (exact: lockstep is deterministic).
            assert_eq!(iso(r, m), (10, 96), "{m}");
        } else {
            // Nothing is isolated.
            assert_eq!(iso(r, m).0, 0, "{m}");
            assert_eq!(s.min_detectable_alpha, None, "{m}");
        }
    }
}

/// `fdi eval --protocol v2 --profile realistic --model fdi/models/realistic.fdim`
/// (docs/FDI.md, "Retrained on the realistic plant"; docs/results/eval-v2-realistic-retrained.txt).
#[test]
#[ignore = "slow: the retrained model's protocol-v2 figures on the realistic plant (shared with the test before)"]
fn v2_realistic_plant_with_the_retrained_model() {
    let r = &realistic_with_both_models()[1];
    // (method, false alarms in 10 h, min detectable α, isolated of 96 abrupt α ≥ 0.2, median
    // abrupt isolation delay (s)), as documented. The counts are exact in lockstep simulation and
    // pinned exactly; ±10 % on the delay.
    for (m, fa, min_alpha, isolated, delay) in [
        ("manfis", 2, 0.1, 80, 4.05),
        ("manfis-paper", 2, 0.1, 89, 4.03),
        ("observer", 0, 0.2, 96, 0.37),
        ("cusum", 0, 0.05, 96, 0.09),
    ] {
        let s = &r.methods[m];
        assert_eq!(s.false_alarms, fa, "{m}");
        assert_eq!(s.min_detectable_alpha, Some(min_alpha), "{m}");
        let (k, n) = iso(r, m);
        assert_eq!(n, 96, "{m}");
        assert_eq!(k, isolated, "{m}: {k}/{n}, documented {isolated}");
        let d = s.families["abrupt"].isolation_delay_s.p50;
        // The cusum's 0.09 s is 9 ticks: ±10 % would be less than a tick, so ±1 tick.
        let tol = f64::max(0.1 * delay, 0.0101);
        assert!((d - delay).abs() < tol, "{m}: {d} s, documented {delay} s");
    }
    // The cusum method's incipient and two-joint figures (docs/FDI.md, "The CUSUM method on
    // protocol v2"): 79 of 80 incipient faults detected before α reached 0.2, 76 of 80
    // two-joint cases with both joints isolated (exact).
    let c = &r.methods["cusum"].families;
    let early = c["incipient"].detected_before_alpha_0_2.unwrap();
    assert_eq!((early.k, early.n), (79, 80), "{early:?}");
    let two = &c["two-joint"].isolation;
    assert_eq!((two.k, two.n), (76, 80), "{two:?}");
}

/// `fdi eval --protocol v2 --profile realistic --model fdi/models/realistic.fdim --method cusum
/// --hours 30 --ftc comp,gs --ftc-ramp 0.05 --ftc-period 0.1` (docs/FDI.md, "The CUSUM method on
/// protocol v2", and docs/FTC.md's fast rows; docs/results/eval-v2-realistic-cusum-30h.txt):
/// 1 false alarm in 30 h (0.03/h, upper bound 0.158/h), and with fast compensation 155 of 160
/// abrupt cases better than without FTC, RMS 0.77 × none per case and 0.72 × on the 140 cases
/// none holds, peak 0.94 × on those. Counts are exact in lockstep simulation and pinned
/// exactly, ratios ±0.02.
#[test]
#[ignore = "slow: 30 simulated healthy hours and the FTC runs of the cusum (47 s on 2 cores)"]
fn v2_realistic_cusum_over_30_hours_and_with_fast_compensation() {
    let mut cfg = EvalV2Config::standard(DEFAULT_SEED, "realistic");
    cfg.methods = vec![fdi_lab::eval::Method::Cusum];
    cfg.plan = fdi_lab::protocol_v2::SplitPlan::test(32, 30.0);
    cfg.rules = vec![ftc::FtcRule::Comp, ftc::FtcRule::Gs];
    cfg.ftc_ramp_s = 0.05;
    cfg.ftc_period_s = Some(0.1);
    let model = fdi::model_file::ModelFile::from_bytes(
        include_bytes!("../../fdi/models/realistic.fdim"),
        "realistic.fdim",
    )
    .unwrap();
    let r = evaluate_v2(&cfg, &model, "fdi/models/realistic.fdim").unwrap();
    let s = &r.methods["cusum"];
    assert!(
        (s.healthy_hours - 30.0).abs() < 0.01,
        "{} h",
        s.healthy_hours
    );
    assert_eq!(s.false_alarms, 1);
    assert!(
        (s.far_per_hour_upper95 - 0.158).abs() < 0.005,
        "{}",
        s.far_per_hour_upper95
    );
    let comp = &s.tracking_rms_after_fault_rad["comp"];
    assert_eq!(comp.cases, 160);
    assert_eq!(comp.beats_none, 155);
    assert_eq!(comp.held_cases, 140);
    for (v, want) in [
        (comp.rms_ratio_mean, 0.77),
        (comp.rms_ratio_mean_held, 0.72),
        (comp.peak_ratio_mean_held, 0.94),
    ] {
        assert!((v - want).abs() < 0.02, "{v} vs documented {want}");
    }
}

/// The gain schedule with the cusum in the loop on the realistic plant, with both readings of
/// the paper's gains (docs/FTC.md, "The paper's gain schedule on protocol v2";
/// docs/results/eval-v2-realistic-cusum-damped-gs.txt and …-paper-literal-gs.txt, `fdi eval
/// --protocol v2 --profile realistic --model fdi/models/realistic.fdim --method cusum --ftc
/// none,comp,gs,gs-sudden,gs-iso --gains damped|paper-literal`). Only the abrupt family runs
/// (the FTC table's cases: the same draws as in the full evaluation, whose other families and
/// healthy hours do not enter it). gs-iso is left out: with the cusum, isolation comes at the
/// detecting tick, so it equals gs (the rule's unit test; the documented rows are identical).
/// Counts are exact in lockstep simulation and pinned exactly; ratios ±0.03.
#[test]
#[ignore = "slow: 1 120 closed-loop runs of the realistic plant (31 s of CPU: 21 s on 2 cores, 55 s when shared)"]
fn v2_realistic_gain_schedule_with_either_gain_set() {
    use fdi_lab::protocol_v2::SplitPlan;
    use ftc::FtcRule;
    let model = fdi::model_file::ModelFile::from_bytes(
        include_bytes!("../../fdi/models/realistic.fdim"),
        "realistic.fdim",
    )
    .unwrap();
    let run = |gains, name, rules: Vec<FtcRule>| {
        let mut cfg = EvalV2Config::standard(DEFAULT_SEED, "realistic");
        cfg.methods = vec![fdi_lab::eval::Method::Cusum];
        cfg.plan = SplitPlan {
            healthy_runs: 1,
            cases_per_bin: [32, 0, 0, 0],
        };
        cfg.rules = rules;
        (cfg.gains, cfg.gains_name) = (gains, name);
        evaluate_v2(&cfg, &model, "fdi/models/realistic.fdim").unwrap()
    };
    // Counts are exact in lockstep simulation: pinned exactly.
    let near = |got: i64, want: i64, what: &str| {
        assert_eq!(got, want, "{what}: {got}, documented {want}");
    };

    let r = run(
        controller::Gains::damped(),
        "damped",
        vec![FtcRule::Gs, FtcRule::GsSudden],
    );
    let t = &r.methods["cusum"].tracking_rms_after_fault_rad;
    assert_eq!((t["none"].cases, t["none"].held_cases), (160, 140));
    // (rule, beats none, lost, held cases lost): gs 147 / 21 / 2, gs-sudden 144 / 22 / 3.
    for (rule, beats, lost, lost_held) in [("gs", 147, 21, 2), ("gs-sudden", 144, 22, 3)] {
        let s = &t[rule];
        near(s.beats_none as i64, beats, rule);
        near(s.lost_tracking as i64, lost, rule);
        near(s.lost_of_held as i64, lost_held, rule);
        // At the torque limit: documented 0.9 % / 1.0 % of the post-fault ticks of the cases
        // none holds, against none's 0.0 %: bound 2 % (twice the measured share) and 0.1 %.
        assert!(
            s.saturated_mean_held < 0.02,
            "{rule}: {}",
            s.saturated_mean_held
        );
    }
    assert!(
        t["none"].saturated_mean_held < 0.001,
        "{}",
        t["none"].saturated_mean_held
    );
    // Where gs fails (docs/FTC.md, "Why the gain schedule fails"): below α = 0.54 it is never
    // worse than none and never beyond the torque limit (documented 0 of 135 cases each, bound
    // 1); the held cases it loses have
    // α ≥ 0.54 (0.575 and 0.58), near the linearized limit of 0.505–0.515, and are at the
    // torque limit 37 % and 83 % of their post-fault ticks under gs, 0 % without FTC (bounds:
    // > 25 % and < 1 %).
    let cusum = |c: &&fdi_lab::bench_v2::CaseRecord, key: &str| -> f64 {
        let m = if key == "rms" {
            &c.rms_ftc
        } else {
            &c.saturated_ftc
        };
        m["cusum"]["gs"]
    };
    let below: Vec<_> = r
        .cases
        .iter()
        .filter(|c| c.case.family.is_some() && c.case.faults[0].alpha < 0.54)
        .collect();
    assert_eq!(below.len(), 135);
    let worse = below
        .iter()
        // A diverged (NaN) run counts as worse.
        .filter(|c| cusum(c, "rms").is_nan() || cusum(c, "rms") > c.rms_none)
        .count();
    assert!(
        worse <= 1,
        "gs worse than none in {worse} cases with α < 0.54"
    );
    let saturated = below.iter().filter(|c| cusum(c, "sat") > 0.0).count();
    assert!(
        saturated <= 1,
        "{saturated} cases with α < 0.54 saturate under gs"
    );
    let held_lost: Vec<_> = r
        .cases
        .iter()
        .filter(|c| c.case.family.is_some() && c.rms_none <= fdi_lab::bench_v2::LOST_TRACKING_RAD)
        .filter(|c| {
            let rms = cusum(c, "rms");
            rms.is_nan() || rms > fdi_lab::bench_v2::LOST_TRACKING_RAD
        })
        .collect();
    assert_eq!(held_lost.len(), t["gs"].lost_of_held);
    for c in &held_lost {
        let a = c.case.faults[0].alpha;
        assert!(a >= 0.54, "gs lost a held case at α = {a}");
        assert!(cusum(c, "sat") > 0.25 && c.saturated_none < 0.01, "α = {a}");
    }

    let r = run(
        controller::Gains::paper_literal(),
        "paper-literal",
        vec![FtcRule::Comp, FtcRule::Gs, FtcRule::GsSudden],
    );
    let t = &r.methods["cusum"].tracking_rms_after_fault_rad;
    // Documented: none loses 28 of 160 (holds 132), mean RMS 0.497 rad (±5 %).
    assert_eq!(t["none"].cases, 160);
    near(t["none"].held_cases as i64, 132, "none held");
    assert!(
        (t["none"].rms_mean - 0.4965).abs() < 0.025,
        "{}",
        t["none"].rms_mean
    );
    // (rule, beats none, lost, held cases lost, RMS ratio on the held cases):
    // comp 144 / 20 / 0 / 0.78, gs 125 / 28 / 5 / 1.44, gs-sudden 120 / 27 / 4 / 1.38.
    for (rule, beats, lost, lost_held, ratio) in [
        ("comp", 144, 20, 0, 0.78),
        ("gs", 125, 28, 5, 1.44),
        ("gs-sudden", 120, 27, 4, 1.38),
    ] {
        let s = &t[rule];
        near(s.beats_none as i64, beats, rule);
        near(s.lost_tracking as i64, lost, rule);
        near(s.lost_of_held as i64, lost_held, rule);
        // A held case lost under gs weighs ~20 in the ratio's mean: ±0.03 for comp, ±15 %
        // for the gain schedule.
        let tol = if rule == "comp" { 0.03 } else { 0.15 * ratio };
        assert!(
            (s.rms_ratio_mean_held - ratio).abs() < tol,
            "{rule}: {} vs documented {ratio}",
            s.rms_ratio_mean_held
        );
    }
}
