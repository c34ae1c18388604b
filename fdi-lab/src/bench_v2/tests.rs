//! Tests of protocol v2's evaluation: the trace of a method's outputs, the verdict's
//! definitions, the curve and the minimum detectable α, the runs reaching the plant as drawn,
//! riding along equal to the fdi in the loop, and a small evaluation's keys.

use super::evaluate::summarize_method;
use super::runs::{in_loop, ride_along};
use super::*;
use crate::eval::{diagnoser, Method};
use crate::protocol_v2::{CaseV2, Family, ProtocolV2, Split, SplitPlan, ALPHA_BINS, DEFAULT_SEED};
use fdi::model_file::ModelFile;
use fdi::Diagnoser;
use ftc::scenario::FaultSpec;
use ftc::FtcRule;
use ipc_types::{FdiSample, Header, StateSample, TorqueSample, DT};
use sim::{run, TickRecord};

/// A valid output of `method` at tick k.
fn out(method: u32, k: u64, alarm: bool, iso: u32, f_hat: [f64; 2]) -> FdiSample {
    FdiSample {
        header: Header::new(k, 0),
        alarm: alarm as u32,
        isolated_joint: iso,
        f_hat,
        valid: 1,
        method,
        ..Default::default()
    }
}

/// A trace of observer-like outputs: alarm on within the given tick ranges, isolating
/// `iso` from the tick after each range starts + 30.
fn observer_trace(on: &[(u64, u64, u32)], ticks: u64) -> Trace {
    let mut t = Trace::default();
    for k in 0..ticks {
        let (alarm, iso) = on
            .iter()
            .find(|(a, b, _)| (*a..*b).contains(&k))
            .map_or((false, 0), |&(a, _, j)| {
                (true, if k >= a + 30 { j } else { 0 })
            });
        t.add(
            &out(fdi::observer::METHOD_ID, k, alarm, iso, [0.0; 2]),
            k as f64 * DT,
        );
    }
    t
}

#[test]
fn trace_records_rises_isolations_and_skips_invalid_outputs() {
    let t = observer_trace(&[(500, 900, 2), (1500, 4000, 1)], 4000);
    assert_eq!(t.alarm_rises, vec![500, 1500]);
    assert_eq!(t.isolations, vec![(530, 2), (1530, 1)]);
    assert_eq!(t.output_on, [vec![1530], vec![530]]);
    // An invalid output in the middle of an alarm neither ends nor restarts it.
    let mut t = Trace::default();
    for k in 0..10u64 {
        let mut f = out(
            fdi::manfis::METHOD_ID,
            200 + k,
            k >= 2,
            0,
            [0.0, if k >= 6 { 3.0 } else { 0.0 }],
        );
        if k == 4 {
            f.valid = 0;
            f.alarm = 0;
        }
        t.add(&f, 2.0 + k as f64 * DT);
    }
    assert_eq!(t.alarm_rises, vec![202]);
    assert_eq!(t.output_on, [vec![], vec![206]]);
    assert_eq!(t.invalid_ticks, 1);
}

#[test]
fn an_alarm_before_the_onset_is_a_false_alarm_not_a_detection() {
    // Onset at 20.005 s: tick 2001 is the first that can show it.
    let faults = [FaultSpec::abrupt(20.005, 1, 0.3)];
    // A latched alarm from 15 s: a false alarm, and the fault is never detected.
    let latched = observer_trace(&[(1500, 4800, 1)], 4800);
    let o = judge(&faults, &latched);
    assert_eq!((o.false_alarms, o.detected, o.isolated), (1, false, false));
    assert_eq!(o.detection_delay_s, None);
    // An alarm on tick 2000 (t = 20.00 s, before the onset) is early too.
    let o = judge(&faults, &observer_trace(&[(2000, 4800, 1)], 4800));
    assert_eq!((o.false_alarms, o.detected), (1, false));
    // A false alarm that cleared, then a rise on the onset tick: both counted.
    let t = observer_trace(&[(1500, 1700, 2), (2001, 4800, 1)], 4800);
    let o = judge(&faults, &t);
    assert_eq!((o.false_alarms, o.detected, o.isolated), (1, true, true));
    assert!((o.detection_delay_s.unwrap() - 0.005).abs() < 1e-9);
    assert!((o.isolation_delay_s.unwrap() - 0.305).abs() < 1e-9);
    // The isolation of the false alarm (joint 2) does not count for the fault.
    assert_eq!(o.isolated_joint, 1);
    // Wrong joint: detected, not isolated, no isolation delay.
    let o = judge(&faults, &observer_trace(&[(2100, 4800, 2)], 4800));
    assert!(o.detected && !o.isolated && o.isolated_joint == 2);
    assert_eq!(o.isolation_delay_s, None);
    // Healthy: every rise is a false alarm.
    let o = judge(
        &[],
        &observer_trace(&[(300, 700, 1), (1000, 1400, 2)], 4800),
    );
    assert_eq!((o.false_alarms, o.detected), (2, false));
}

#[test]
fn two_joint_isolation_needs_both_joints_in_order() {
    let faults = [
        FaultSpec::abrupt(10.0, 1, 0.3),
        FaultSpec::abrupt(18.0, 2, 0.3),
    ];
    let manfis = |on2: &[u64]| {
        let mut t = Trace::default();
        for k in 0..3000u64 {
            let f1 = if k >= 1400 { 2.0 } else { 0.0 };
            let f2 = if on2.iter().any(|&a| k >= a) {
                2.0
            } else {
                0.0
            };
            t.add(
                &out(
                    fdi::manfis::METHOD_ID,
                    k,
                    k >= 1001,
                    if k >= 1400 { 1 } else { 0 },
                    [f1, f2],
                ),
                k as f64 * DT,
            );
        }
        t
    };
    let o = judge(&faults, &manfis(&[1850]));
    assert!(o.isolated && o.first_fault_isolated);
    // The second joint's output came on before its fault (and stayed on): not an isolation
    // of the second fault.
    let o = judge(&faults, &manfis(&[1500]));
    assert!(!o.isolated && o.first_fault_isolated);
    let o = judge(&faults, &manfis(&[]));
    assert!(!o.isolated && o.first_fault_isolated);
    assert!((o.isolation_delay_s.unwrap() - 4.0).abs() < 1e-9);
}

fn case(family: Family, bin: usize) -> CaseV2 {
    let a = ALPHA_BINS[bin].0;
    CaseV2 {
        split: Split::Test,
        family: Some(family),
        index: 0,
        bin,
        trajectory: controller::Trajectory::eq10(),
        uncertainty_seed: 0,
        profile_seed: 0,
        faults: vec![FaultSpec::abrupt(10.0, 1, a)],
    }
}

fn outcome(detected: bool, isolated: bool) -> Outcome {
    Outcome {
        detected,
        isolated,
        isolated_joint: isolated as u32,
        ..Default::default()
    }
}

#[test]
fn an_incipient_fault_counts_as_early_only_if_detected_below_alpha_0_2() {
    // α at a delay: the ramp's fraction for incipient, the full α otherwise.
    let inc = FaultSpec::incipient(10.0, 1, 0.4, 4.0);
    assert!((alpha_at(&inc, 1.0) - 0.1).abs() < 1e-12);
    assert!((alpha_at(&inc, 6.0) - 0.4).abs() < 1e-12);
    assert_eq!(alpha_at(&FaultSpec::abrupt(10.0, 1, 0.3), 0.0), 0.3);
    let c = |alpha: f64| CaseV2 {
        family: Some(Family::Incipient),
        faults: vec![FaultSpec::incipient(10.0, 1, alpha, 4.0)],
        ..case(Family::Incipient, 1)
    };
    let det = |d: Option<f64>| Outcome {
        detected: d.is_some(),
        detection_delay_s: d,
        ..Default::default()
    };
    let cases = [c(0.4), c(0.4), c(0.15), c(0.4)];
    // α = 0.1 at 1 s (early), 0.3 at 3 s (late), 0.15 ramped fully at 10 s (early: it
    // never reaches 0.2), never detected (not early).
    let outs = [det(Some(1.0)), det(Some(3.0)), det(Some(10.0)), det(None)];
    let rs: Vec<(&CaseV2, &Outcome)> = cases.iter().zip(&outs).collect();
    let early = family_summary(Family::Incipient, &rs)
        .detected_before_alpha_0_2
        .unwrap();
    assert_eq!((early.k, early.n), (2, 4));
    let abrupt: Vec<(&CaseV2, &Outcome)> = vec![(&cases[0], &outs[0])];
    assert!(family_summary(Family::Abrupt, &abrupt)
        .detected_before_alpha_0_2
        .is_none());
}

#[test]
fn saturation_counts_the_ticks_after_t0_with_a_command_beyond_the_limit() {
    let rec = |t: f64, tau: [f64; 2]| TickRecord {
        state: StateSample {
            t,
            ..Default::default()
        },
        torque: TorqueSample {
            tau,
            ..Default::default()
        },
        fdi: None,
        gains: Default::default(),
    };
    let mut a = TrueRms {
        t0: 1.0,
        limit: [87.0, 40.0],
        ..Default::default()
    };
    // Before t0 (not counted), at the limit (not beyond it), joint 2 beyond its own limit,
    // joint 1 beyond on the negative side.
    for (t, tau) in [
        (0.5, [100.0, 0.0]),
        (1.0, [87.0, 40.0]),
        (1.5, [0.0, 41.0]),
        (2.0, [-90.0, 0.0]),
    ] {
        a.add(&rec(t, tau));
    }
    assert!((a.tracked().saturated - 2.0 / 3.0).abs() < 1e-15);
    // Without a limit nothing saturates.
    let mut b = TrueRms {
        t0: 0.0,
        ..Default::default()
    };
    b.add(&rec(0.0, [1e6, 1e6]));
    assert_eq!(b.tracked().saturated, 0.0);
}

#[test]
fn the_gains_option_reaches_the_controller_of_every_run() {
    // The paper's printed gains track worse: measured on this healthy run 1.43e-3 against
    // 5.98e-4 rad (x2.4; not docs/CONTROL.md's x600, because protocol v2 starts the arm on
    // its reference and so never excites their lightly damped pair of poles much). Bound
    // x1.5: with the gains not passed on, the two runs would be identical (x1).
    let model = ModelFile::from_bytes(fdi::methods::DEFAULT_MODEL, "default").unwrap();
    let run = |gains: controller::Gains, name: &'static str| {
        let mut cfg = EvalV2Config::standard(DEFAULT_SEED, "ideal");
        cfg.plan = SplitPlan {
            healthy_runs: 1,
            cases_per_bin: [1, 0, 0, 0],
        };
        cfg.methods = vec![Method::Observer];
        cfg.rules = vec![FtcRule::GsSudden];
        (cfg.gains, cfg.gains_name) = (gains, name);
        evaluate_v2(&cfg, &model, "default").unwrap()
    };
    let damped = run(controller::Gains::damped(), "damped");
    let literal = run(controller::Gains::paper_literal(), "paper-literal");
    assert_eq!(literal.gains, "paper-literal");
    assert!(render_v2(&literal).contains("controller gains paper-literal"));
    assert!(
        literal.healthy_tracking_rms_rad > 1.5 * damped.healthy_tracking_rms_rad,
        "healthy RMS {} (paper-literal) vs {} (damped)",
        literal.healthy_tracking_rms_rad,
        damped.healthy_tracking_rms_rad
    );
    // The FTC runs too: the same rule gives other errors under the other base gains.
    let rms = |r: &EvalV2Report| -> Vec<f64> {
        r.cases
            .iter()
            .filter_map(|c| c.rms_ftc.get("observer").map(|m| m["gs-sudden"]))
            .collect()
    };
    assert_eq!(rms(&literal).len(), 5);
    assert!(
        rms(&literal)
            .iter()
            .zip(rms(&damped))
            .all(|(a, b)| a.to_bits() != b.to_bits()),
        "{:?} vs {:?}",
        rms(&literal),
        rms(&damped)
    );
}

#[test]
fn tracking_takes_the_peak_and_lets_a_diverged_arm_win() {
    let rec = |t: f64, e: f64| TickRecord {
        state: StateSample {
            t,
            q_true: [e, 0.0],
            ..Default::default()
        },
        torque: TorqueSample::default(),
        fdi: None,
        gains: Default::default(),
    };
    let mut a = TrueRms {
        t0: 1.0,
        ..Default::default()
    };
    for (t, e) in [(0.5, 9.0), (1.0, -0.3), (1.5, 0.4)] {
        a.add(&rec(t, e));
    }
    let got = a.tracked();
    // Before t0 nothing counts; 4 values (both joints), 0.09 + 0.16 over 4.
    assert_eq!(got.peak, 0.4);
    assert!((got.rms - (0.25f64 / 4.0).sqrt()).abs() < 1e-15);
    a.add(&rec(2.0, f64::NAN));
    a.add(&rec(2.5, 0.1));
    let got = a.tracked();
    assert!(got.rms.is_nan() && got.peak.is_nan(), "{got:?}");
    assert!(TrueRms::default().tracked().rms.is_nan());
}

#[test]
fn ftc_ratios_are_per_case_and_held_cases_leave_out_what_none_lost() {
    let rec = |rms_none: f64, rms: f64, peak_none: f64, peak: f64| {
        let c = case(Family::Abrupt, 2);
        CaseRecord {
            outcomes: [("m", Outcome::default())].into(),
            traces: [("m", Trace::default())].into(),
            rms_none,
            rms_ftc: [("m", [("comp", rms)].into())].into(),
            peak_none,
            peak_ftc: [("m", [("comp", peak)].into())].into(),
            saturated_none: 0.1,
            saturated_ftc: [("m", [("comp", if rms > 0.1 { 0.5 } else { 0.0 })].into())].into(),
            case: c,
        }
    };
    // A held case halved, and a case none lost (0.5 rad) made worse.
    let records = [rec(0.02, 0.01, 0.1, 0.08), rec(0.5, 0.6, 2.0, 3.0)];
    let m = summarize_method("m", &records, &[FtcRule::Comp], 1.0);
    let comp = &m.tracking_rms_after_fault_rad["comp"];
    assert_eq!((comp.cases, comp.beats_none, comp.held_cases), (2, 1, 1));
    assert!((comp.rms_ratio_mean - (0.5 + 1.2) / 2.0).abs() < 1e-12);
    assert!((comp.peak_ratio_mean - (0.8 + 1.5) / 2.0).abs() < 1e-12);
    assert!((comp.rms_ratio_mean_held - 0.5).abs() < 1e-12);
    assert!((comp.peak_ratio_mean_held - 0.8).abs() < 1e-12);
    assert!((comp.peak_mean - 1.54).abs() < 1e-12);
    // Saturated 0 % of the held case's ticks and 50 % of the lost one's.
    assert!((comp.saturated_mean - 0.25).abs() < 1e-12);
    assert_eq!(comp.saturated_mean_held, 0.0);
    assert_eq!(comp.lost_of_held, 0);
    let none = &m.tracking_rms_after_fault_rad["none"];
    assert_eq!((none.rms_ratio_mean, none.held_cases), (1.0, 1));
    assert!((none.saturated_mean - 0.1).abs() < 1e-12);
    // A case none held and the rule lost counts in lost_of_held.
    let records = [rec(0.02, 0.3, 0.1, 1.0)];
    let m = summarize_method("m", &records, &[FtcRule::Comp], 1.0);
    assert_eq!(m.tracking_rms_after_fault_rad["comp"].lost_of_held, 1);
}

#[test]
fn the_curve_counts_cases_per_family_and_bin_with_wilson_intervals() {
    let rs = [
        (case(Family::Incipient, 2), outcome(true, false)),
        (case(Family::Abrupt, 0), outcome(true, true)),
        (case(Family::Abrupt, 0), outcome(true, false)),
        (case(Family::Abrupt, 0), outcome(false, false)),
        (case(Family::Abrupt, 4), outcome(true, true)),
        (case(Family::Abrupt, 4), outcome(true, true)),
    ];
    let curve = detection_curve(rs.iter().map(|(c, o)| (c, o)));
    let keys: Vec<(Family, f64, u64)> = curve
        .iter()
        .map(|p| (p.family, p.alpha_lo, p.cases))
        .collect();
    assert_eq!(
        keys,
        vec![
            (Family::Abrupt, 0.05, 3),
            (Family::Abrupt, 0.5, 2),
            (Family::Incipient, 0.2, 1)
        ]
    );
    let p = &curve[0];
    assert_eq!((p.detected, p.isolated, p.alpha_hi), (2, 1, 0.1));
    assert!((p.detection_rate - 2.0 / 3.0).abs() < 1e-12);
    assert!((p.isolation_rate - 1.0 / 3.0).abs() < 1e-12);
    assert_eq!(
        p.ci95.detection,
        crate::stats::wilson(2, 3, crate::stats::Z95)
    );
    assert_eq!(
        p.ci95.isolation,
        crate::stats::wilson(1, 3, crate::stats::Z95)
    );
    assert_eq!(curve[1].detection_rate, 1.0);
    assert_eq!(curve[2].isolation_rate, 0.0);
    // The JSON carries the keys the issue lists.
    let v = serde_json::to_value(p).unwrap();
    for k in [
        "family",
        "alpha_lo",
        "alpha_hi",
        "cases",
        "detection_rate",
        "isolation_rate",
    ] {
        assert!(v.get(k).is_some(), "{k}");
    }
    assert_eq!(v["ci95"]["detection"].as_array().unwrap().len(), 2);
    assert_eq!(v["family"], "abrupt");
    // The family summary: α ≥ 0.2 isolation counts bins from [0.2, 0.3) up only.
    let abrupt: Vec<(&CaseV2, &Outcome)> = rs[1..].iter().map(|(c, o)| (c, o)).collect();
    let s = family_summary(Family::Abrupt, &abrupt);
    assert_eq!(
        (s.isolation_alpha_ge_0_2.k, s.isolation_alpha_ge_0_2.n),
        (2, 2)
    );
    assert_eq!((s.detection.k, s.detection.n, s.isolation.k), (4, 5, 3));
    assert_eq!(s.not_isolated, 1);
}

fn point(bin: usize, cases: u64, detected: u64) -> CurvePoint {
    let (lo, hi) = ALPHA_BINS[bin];
    CurvePoint {
        family: Family::Abrupt,
        alpha_lo: lo,
        alpha_hi: hi,
        cases,
        detected,
        isolated: 0,
        detection_rate: detected as f64 / cases as f64,
        isolation_rate: 0.0,
        ci95: Ci95 {
            detection: [0.0, 1.0],
            isolation: [0.0, 1.0],
        },
    }
}

#[test]
fn min_detectable_alpha_is_the_lowest_edge_above_which_every_bin_reaches_95_percent() {
    // 50 %, 97 %, 90 %, 100 %, 100 %: the [0.2, 0.3) bin fails, so 0.3 — not 0.1.
    let c: Vec<CurvePoint> = [(0, 16), (1, 31), (2, 29), (3, 32), (4, 32)]
        .iter()
        .map(|&(b, d)| point(b, 32, d))
        .collect();
    assert_eq!(min_detectable_alpha(&c, Family::Abrupt), Some(0.3));
    // Exactly 95 % passes (19/20); every bin passing gives the lowest edge.
    let c: Vec<CurvePoint> = (0..5).map(|b| point(b, 20, 19)).collect();
    assert_eq!(min_detectable_alpha(&c, Family::Abrupt), Some(0.05));
    // The top bin failing: no minimum detectable α, whatever the lower bins do.
    let mut c = c;
    c[4] = point(4, 20, 18);
    assert_eq!(min_detectable_alpha(&c, Family::Abrupt), None);
    assert_eq!(min_detectable_alpha(&c, Family::Incipient), None);
}

/// α_j(t) of a fault spec, written out from the family definitions (docs/PLANT-PROFILES.md).
fn expected_alpha(f: &FaultSpec, t: f64) -> f64 {
    if t + 1e-9 < f.time {
        return 0.0;
    }
    match f.family {
        plant::FaultFamily::Abrupt => f.alpha,
        plant::FaultFamily::Incipient => f.alpha * ((t - f.time) / f.ramp_s).min(1.0),
        plant::FaultFamily::Intermittent => {
            if (t - f.time + 1e-9).rem_euclid(f.period_s) < f.duty * f.period_s {
                f.alpha
            } else {
                0.0
            }
        }
    }
}

#[test]
fn a_case_of_each_family_reaches_the_plant_and_is_recorded_as_drawn() {
    let p = ProtocolV2::new(DEFAULT_SEED, "realistic").unwrap();
    let cases = p.faulty(Split::Test, &SplitPlan::test(2, 0.0));
    for family in Family::ALL {
        let c = cases.iter().find(|c| c.family == Some(family)).unwrap();
        let json = serde_json::to_value(c).unwrap();
        assert_eq!(json["family"], family.name());
        let specs = json["faults"].as_array().unwrap();
        assert_eq!(specs.len(), if family == Family::TwoJoint { 2 } else { 1 });
        let want_family = if family == Family::TwoJoint {
            "abrupt"
        } else {
            family.name()
        };
        assert_eq!(specs[0]["family"], want_family);
        assert_eq!(specs[0]["alpha"].as_f64().unwrap(), c.faults[0].alpha);
        match family {
            Family::Incipient => assert!(specs[0]["ramp_s"].as_f64().unwrap() >= 2.0),
            Family::Intermittent => assert!(specs[0]["period_s"].as_f64().unwrap() >= 1.0),
            _ => {}
        }
        let mut cfg = p.loop_config(c, FtcRule::None);
        assert_eq!(cfg.plant.profile.seed, c.profile_seed);
        assert_eq!(cfg.plant.uncertainty_seed, c.uncertainty_seed);
        assert!(!cfg.plant.profile.is_ideal());
        let last = c.faults.last().unwrap();
        cfg.scenario.duration = last.time + last.ramp_s + 2.0 * last.period_s.max(1.0);
        let mut seen = [false; 2];
        run(&cfg, None, |r| {
            let t = r.state.t;
            for (j, seen) in seen.iter_mut().enumerate() {
                let want = c
                    .faults
                    .iter()
                    .filter(|f| f.joint as usize == j + 1)
                    .map(|f| expected_alpha(f, t))
                    .sum::<f64>();
                let got = r.state.fault_alpha[j];
                assert!(
                    (got - want).abs() < 1e-12,
                    "{family:?} joint {} t {t}: {got} vs {want}",
                    j + 1
                );
                *seen |= got > 0.0;
            }
        });
        for f in &c.faults {
            assert!(
                seen[f.joint as usize - 1],
                "{family:?}: the fault never showed"
            );
        }
    }
}

#[test]
fn riding_along_equals_the_fdi_in_the_loop_without_ftc() {
    let p = ProtocolV2::new(DEFAULT_SEED, "realistic").unwrap();
    let c = &p.faulty(Split::Test, &SplitPlan::test(1, 0.0))[4];
    let mut cfg = p.loop_config(c, FtcRule::None);
    cfg.scenario.duration = c.faults[0].time + 6.0;
    let model = ModelFile::from_bytes(fdi::methods::DEFAULT_MODEL, "default").unwrap();
    let methods = [Method::Manfis, Method::Observer];
    let mut diags: Vec<Box<dyn Diagnoser + Send>> =
        methods.iter().map(|&m| diagnoser(m, &model, 0)).collect();
    let (shared, rms) = ride_along(&cfg, &mut diags, c.faults[0].time);
    for (m, tr) in methods.iter().zip(&shared) {
        let mut d = diagnoser(*m, &model, 0);
        let (alone, rms_alone) = in_loop(&cfg, d.as_mut(), c.faults[0].time);
        assert_eq!(tr, &alone, "{m:?}");
        assert_eq!(rms, rms_alone);
        assert!(!alone.alarm_rises.is_empty(), "{m:?} saw nothing");
    }
}

#[test]
fn a_small_evaluation_writes_the_listed_keys_for_every_method() {
    let model = ModelFile::from_bytes(fdi::methods::DEFAULT_MODEL, "default").unwrap();
    let mut cfg = EvalV2Config::standard(DEFAULT_SEED, "ideal");
    cfg.plan = SplitPlan {
        healthy_runs: 2,
        cases_per_bin: [1, 0, 0, 1],
    };
    cfg.methods = vec![Method::Observer, Method::Manfis];
    cfg.rules = vec![FtcRule::Comp];
    let r = evaluate_v2(&cfg, &model, "default").unwrap();
    assert_eq!(r.cases.len(), 2 + 10);
    assert_eq!(r.method_order, ["observer", "manfis"]);
    let json = serde_json::to_value(&r).unwrap();
    for k in [
        "far_per_hour",
        "far_per_hour_upper95",
        "detection_curve",
        "min_detectable_alpha",
        "detection_delay_s",
        "isolation_delay_s",
    ] {
        assert!(json.get(k).is_some(), "eval.json lacks {k}");
        for m in ["observer", "manfis"] {
            assert!(json["methods"][m].get(k).is_some(), "{m} lacks {k}");
        }
    }
    assert_eq!(json["method"], "observer");
    for k in ["p50", "p95", "max"] {
        assert!(json["detection_delay_s"][k].is_number(), "{k}");
    }
    // On the ideal plant both methods detect and isolate the mid-sized abrupt faults (an
    // α in the top bin can lose the arm, and M-ANFIS with it); the FTC runs happened for
    // the abrupt cases only.
    for m in ["observer", "manfis"] {
        let mm = &r.methods[m];
        for lo in [0.2, 0.3] {
            let p = mm
                .detection_curve
                .iter()
                .find(|p| p.family == Family::Abrupt && p.alpha_lo == lo)
                .unwrap();
            assert_eq!((p.detected, p.isolated), (1, 1), "{m} {lo}");
        }
        assert_eq!(mm.tracking_rms_after_fault_rad["comp"].cases, 5);
        assert_eq!(mm.tracking_rms_after_fault_rad["none"].cases, 5);
        assert!((mm.healthy_hours - 2.0 * 48.0 / 3600.0).abs() < 1e-12);
    }
    let dir = std::env::temp_dir().join(format!("fdi-v2-plots-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let files = crate::eval_plots::render_v2_plots(&r, &dir).unwrap();
    assert_eq!(files.len(), 2);
    for f in &files {
        assert!(
            std::fs::metadata(f).unwrap().len() > 10_000,
            "{}",
            f.display()
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn several_models_on_one_set_of_runs_report_what_each_reports_alone() {
    // Two model files whose M-ANFIS and cusum differ: a mixed-up trace or FTC run would show.
    let default = ModelFile::from_bytes(fdi::methods::DEFAULT_MODEL, "default").unwrap();
    let realistic = ModelFile::from_bytes(
        include_bytes!("../../../fdi/models/realistic.fdim"),
        "realistic.fdim",
    )
    .unwrap();
    let mut cfg = EvalV2Config::standard(DEFAULT_SEED, "realistic");
    cfg.plan = SplitPlan {
        healthy_runs: 1,
        cases_per_bin: [1, 0, 0, 1],
    };
    cfg.methods = vec![Method::Manfis, Method::Cusum];
    cfg.rules = vec![FtcRule::Comp];
    let json = |r: &EvalV2Report| {
        let mut v = serde_json::to_value(r).unwrap();
        v.as_object_mut().unwrap().remove("wall_time_s");
        v
    };
    let both =
        evaluate_v2_models(&cfg, &[(&default, "default"), (&realistic, "realistic")]).unwrap();
    assert_eq!(both.len(), 2);
    let alone = [
        evaluate_v2(&cfg, &default, "default").unwrap(),
        evaluate_v2(&cfg, &realistic, "realistic").unwrap(),
    ];
    assert_ne!(
        json(&alone[0]),
        json(&alone[1]),
        "the two models must differ"
    );
    for (b, a) in both.iter().zip(&alone) {
        assert_eq!(json(b), json(a), "{}", a.model);
    }
}
