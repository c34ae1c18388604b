//! The comp guard for n joints (`ftc::robot_comp::RobotGuardConfig`): what it costs on real
//! losses and what it saves on wrong isolations.

use fdi::robot_observer::RobotObserverModel;
use ftc::robot_comp::{RobotCompConfig, RobotGuardConfig};
use plant::robot_plant::TipPayload;
use sim::robot_loop::{run_robot, RobotRun};

use crate::common;
use common::{loop_config, robot, Arm, PANDA, UR5};

/// rule: None = no comp; Some(false) raw comp; Some(true) guarded.
fn run(
    arm: &Arm,
    m: &RobotObserverModel,
    fault: Option<(usize, f64)>,
    payload: bool,
    rule: Option<bool>,
) -> RobotRun {
    let mut cfg = loop_config(arm, 1, 12.0, Some(5.0));
    cfg.plant.faults = common::faults(fault, 5.0);
    cfg.plant.payload = payload.then_some(TipPayload {
        mass_kg: 0.2 * arm.rated_kg,
        com: [0.0; 3],
        start_s: 5.0,
    });
    cfg.fdi = Some(m.clone());
    cfg.comp = rule.map(|g| RobotCompConfig {
        guard: g.then(RobotGuardConfig::default),
        ..Default::default()
    });
    let r = robot(arm);
    run_robot(r.clone(), r, &cfg).unwrap()
}

fn total(r: &RobotRun) -> f64 {
    r.after.rms.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Every real loss of the tables in tests/robot_diagnosis.rs (α = 0.2 and 0.5 on every joint):
/// the guard changes the RMS with comp by less than 5e-4 of none's (it holds the first tick of
/// each isolation, whose fit is not yet computed). Then the payload at 5 s with no fault and no
/// payload hypothesis, which isolates a healthy joint: `expected` = (raw RMS / none, raw comp
/// peak, guarded RMS / none, guarded comp peak, ticks held), measured, ±5e-4.
fn guard_costs_nothing_on_real_losses(arm: &Arm, expected: (f64, f64, f64, f64, u64)) {
    let m = common::nominal_bands(arm);
    for j in 0..arm.home.len() {
        for alpha in [0.2, 0.5] {
            let none = total(&run(arm, &m, Some((j, alpha)), false, None));
            let raw = total(&run(arm, &m, Some((j, alpha)), false, Some(false)));
            let g = total(&run(arm, &m, Some((j, alpha)), false, Some(true)));
            assert!(
                (g - raw).abs() < 5e-4 * none,
                "{} joint {} α {alpha}: raw {} guarded {} (none {none})",
                arm.name,
                j + 1,
                raw / none,
                g / none
            );
        }
    }
    let (raw_ratio, raw_peak, g_ratio, g_peak, held) = expected;
    let none = run(arm, &m, None, true, None);
    let raw = run(arm, &m, None, true, Some(false));
    let g = run(arm, &m, None, true, Some(true));
    let peak = |r: &RobotRun| {
        r.diagnosis
            .as_ref()
            .unwrap()
            .comp_peak
            .iter()
            .cloned()
            .fold(1.0, f64::max)
    };
    let got = (
        total(&raw) / total(&none),
        peak(&raw),
        total(&g) / total(&none),
        peak(&g),
        g.diagnosis.as_ref().unwrap().guard_ticks.0,
    );
    eprintln!("{} payload, wrong isolation: {got:?}", arm.name);
    assert!((got.0 - raw_ratio).abs() < 5e-4, "{got:?}");
    assert!((got.1 - raw_peak).abs() < 5e-4, "{got:?}");
    assert!((got.2 - g_ratio).abs() < 5e-4, "{got:?}");
    assert!((got.3 - g_peak).abs() < 5e-4, "{got:?}");
    assert_eq!(got.4, held, "{got:?}");
}

/// The Panda's wrong isolation (joint 5, by the payload's weight) fits badly: the guard holds it
/// back for 3.66 s, the boost peaks at 1.37 instead of 1.97, and the tracking is that of no
/// compensation (0.997×) — here the raw boost happened to help (0.762×), which a guard cannot know.
#[test]
fn panda_guard_costs_nothing_on_real_losses_and_holds_back_a_wrong_isolation() {
    guard_costs_nothing_on_real_losses(&PANDA, (0.7624, 1.9695, 0.9971, 1.3695, 3658));
}

/// The UR5's wrong isolation (joint 4, whose command is mostly gravity, as the payload's weight
/// is) fits as well as a real loss: the guard does not see it, and comp peaks at 9.06 on a
/// healthy joint, 1.155× the RMS of none. The payload hypothesis is what catches this one.
#[test]
fn ur5_guard_costs_nothing_on_real_losses_and_misses_its_wrong_isolation() {
    guard_costs_nothing_on_real_losses(&UR5, (1.1546, 9.0633, 1.1546, 9.0633, 1));
}
