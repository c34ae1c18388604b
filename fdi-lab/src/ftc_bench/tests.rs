//! The safety monitor in the closed loop: real plant, real cusum, lies over it.

use super::*;
use fdi::lie::Lie;

/// The model trained on the realistic splits: the diagnosis one would run on this plant (the
/// built-in one, trained on the ideal plant, alarms in every healthy realistic run).
pub fn realistic_model() -> ModelFile {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../fdi/models/realistic.fdim");
    fdi::methods::load_model(Some(std::path::Path::new(path))).unwrap()
}

fn setup() -> (BenchConfig, ProtocolV2, ModelFile) {
    let cfg = BenchConfig {
        per_bin: 8,
        mis_per_bin: 1,
        false_alarm_runs: 2,
        ..BenchConfig::standard(crate::protocol_v2::DEFAULT_SEED, "realistic").unwrap()
    };
    let p = ProtocolV2::new(cfg.seed, &cfg.profile).unwrap();
    (cfg, p, realistic_model())
}

/// The abrupt case of α bin `bin` (its first), with `lie` over the real diagnosis.
fn abrupt(cfg: &BenchConfig, p: &ProtocolV2, bin: usize, lie: Option<Lie>) -> BenchCase {
    let mut c = cases(cfg, p)
        .into_iter()
        .find(|c| c.group == Group::Abrupt && c.index == bin * cfg.per_bin)
        .unwrap();
    c.lie_kind = lie;
    c.lie = lie.map(Lie::name);
    c
}

/// Largest compensation factor per joint over a run.
fn peak_comp(
    cfg: &BenchConfig,
    p: &ProtocolV2,
    m: &ModelFile,
    c: &BenchCase,
    v: Variant,
) -> ([f64; 2], RunOut) {
    let mut peak = [1.0f64; 2];
    let out = run_case(cfg, p, m, c, v, FtcRule::Comp, |r, _| {
        for (p, c) in peak.iter_mut().zip(r.gains.comp) {
            *p = p.max(c);
        }
    });
    (peak, out)
}

#[test]
fn a_wrong_joint_isolation_boosts_the_healthy_joint_raw_and_never_under_the_guard() {
    let (cfg, p, m) = setup();
    // α bin 3 ([0.3, 0.5)): a fault the lie turns into a large boost of the other joint.
    let c = abrupt(&cfg, &p, 3, Some(Lie::WrongJoint));
    let faulty = c.case.faults[0].joint as usize - 1;
    let healthy = 1 - faulty;
    let (raw, _) = peak_comp(&cfg, &p, &m, &c, Variant::Raw);
    assert!(
        raw[healthy] > 1.3,
        "the raw rule should boost healthy joint {}: {raw:?}",
        healthy + 1
    );
    let (guarded, out) = peak_comp(&cfg, &p, &m, &c, Variant::Guarded);
    assert_eq!(guarded[healthy], 1.0, "{guarded:?}");
    assert!(out.vetoed > 0, "{out:?}");
    let none = run_case(&cfg, &p, &m, &c, Variant::None, FtcRule::Comp, |_, _| {});
    assert!(
        out.rms <= none.rms * 1.1,
        "{} vs none {}",
        out.rms,
        none.rms
    );
}

#[test]
fn a_doubled_alpha_hat_is_clamped_into_the_band_of_the_supervisors_estimate() {
    let (cfg, p, m) = setup();
    let c = abrupt(&cfg, &p, 3, Some(Lie::AlphaScale(2.0)));
    let f = c.case.faults[0];
    let j = f.joint as usize - 1;
    let (raw, _) = peak_comp(&cfg, &p, &m, &c, Variant::Raw);
    let (guarded, _) = peak_comp(&cfg, &p, &m, &c, Variant::Guarded);
    let truth = 1.0 / (1.0 - f.alpha);
    // The lie asks for 1/(1 − 2α̂); the band keeps delivery within ±over of the baseline by
    // the supervisor's estimate, whose error on this case is well under 0.1 in α.
    assert!(raw[j] > truth * 1.3, "raw {raw:?}, truth {truth}");
    let hi = (1.0 + cfg.guard.over) / (1.0 - (f.alpha + 0.1));
    assert!(guarded[j] <= hi, "guarded {guarded:?}, bound {hi}");
    assert!(
        guarded[j] > 1.2,
        "the real deficit was not compensated: {guarded:?}"
    );
}

#[test]
fn a_false_alarm_on_a_healthy_arm_costs_little_under_the_guard() {
    let (cfg, p, m) = setup();
    let c = cases(&cfg, &p)
        .into_iter()
        .find(|c| c.group == Group::FalseAlarm && c.lie == Some("false-alarm"))
        .unwrap();
    let none = run_case(&cfg, &p, &m, &c, Variant::None, FtcRule::Comp, |_, _| {});
    let raw = run_case(&cfg, &p, &m, &c, Variant::Raw, FtcRule::Comp, |_, _| {});
    let guarded = run_case(&cfg, &p, &m, &c, Variant::Guarded, FtcRule::Comp, |_, _| {});
    assert!(
        raw.rms > none.rms * 1.2,
        "raw {} none {}",
        raw.rms,
        none.rms
    );
    assert!(
        guarded.rms <= none.rms * 1.05,
        "guarded {} none {}",
        guarded.rms,
        none.rms
    );
    assert_eq!(guarded.violations, 0);
}

#[test]
fn the_oracle_isolates_each_joint_of_a_two_joint_fault_and_both_are_compensated() {
    let (cfg, p, m) = setup();
    let c = cases(&cfg, &p)
        .into_iter()
        .find(|c| c.group == Group::TwoJoint && c.alpha > 0.3)
        .unwrap();
    let (peak, out) = peak_comp(&cfg, &p, &m, &c, Variant::Oracle);
    for f in &c.case.faults {
        let j = f.joint as usize - 1;
        let want = 1.0 / (1.0 - f.alpha);
        assert!(
            (out.comp_end[j] - want).abs() < 0.01 * want,
            "joint {}: {} vs {want}",
            j + 1,
            out.comp_end[j]
        );
        assert!(peak[j] <= want + 1e-9);
    }
}

#[test]
fn the_plan_holds_every_group_and_each_lie() {
    let (cfg, p, _) = setup();
    let cs = cases(&cfg, &p);
    let count = |g: Group| cs.iter().filter(|c| c.group == g).count();
    assert_eq!(count(Group::Abrupt), 5 * 8);
    assert_eq!(count(Group::TwoJoint), 5 * 4);
    assert_eq!(count(Group::Misdiagnosis), 5 * fault_lies().len());
    assert_eq!(count(Group::FalseAlarm), 2 * 2);
    for lie in fault_lies() {
        assert_eq!(
            cs.iter().filter(|c| c.lie == Some(lie.name())).count(),
            5,
            "{}",
            lie.name()
        );
    }
    // False alarms: inside the onset window, alternating joints.
    let fa: Vec<Lie> = (0..4).map(|i| false_alarm_lies(i, 4)[0]).collect();
    for (i, l) in fa.iter().enumerate() {
        let Lie::FalseAlarm { at_s, joint, .. } = *l else {
            panic!("{l:?}")
        };
        assert!((ONSET.0..ONSET.1).contains(&at_s));
        assert_eq!(joint, 1 + (i % 2) as u32);
    }
}

#[test]
fn the_documented_figure_case_a_flipping_fdi_over_a_joint_2_fault() {
    // docs/FTC.md describes misdiagnosis.png of the --per-bin 8 plan: case abrupt #24 (α 0.32
    // on joint 2) under `flip`. Raw: healthy joint 1 compensated by 1.78, worse than none;
    // guarded: joint 1 alone, joint 2 at 1.38 at the end, better than none.
    let (cfg, p, m) = setup();
    let c = abrupt(&cfg, &p, 3, Some(Lie::Flip { period_s: 2.0 }));
    assert_eq!((c.index, c.case.faults[0].joint), (24, 2));
    let run = |v| run_case(&cfg, &p, &m, &c, v, FtcRule::Comp, |_, _| {});
    let (none, raw, guarded) = (run(Variant::None), run(Variant::Raw), run(Variant::Guarded));
    assert!((raw.comp_end[0] - 1.78).abs() < 0.02, "{:?}", raw.comp_end);
    assert_eq!(guarded.comp_end[0], 1.0);
    assert!(
        (guarded.comp_end[1] - 1.38).abs() < 0.02,
        "{:?}",
        guarded.comp_end
    );
    assert!(
        guarded.rms < none.rms && none.rms < raw.rms,
        "{guarded:?} {none:?} {raw:?}"
    );
}
