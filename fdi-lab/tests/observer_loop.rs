//! The observer method in the closed loop (plant, controller and FTC rule in process).
use fdi::detect::*;
use fdi::observer::*;
use ftc::scenario::{FaultSpec, Scenario};
use ftc::FtcRule;
use ipc_types::*;
use sim::{run, LoopConfig};

fn calibrated() -> ObserverModel {
    let mut cal = ObserverCalibration::default();
    for seed in 0..4u64 {
        let cfg = LoopConfig::paper(100 + seed, FtcRule::None);
        let mut cfg = cfg;
        cfg.scenario.faults.clear();
        let mut obs = Observer::new(ObserverModel::uncalibrated(), 0);
        run(&cfg, Some(&mut obs), |r| {
            if r.state.t >= ARM_AFTER_S {
                if let Some(f) = &r.fdi {
                    cal.add(f);
                }
            }
        });
    }
    cal.model(0.5)
}

#[test]
fn the_momentum_residual_tracks_the_lost_torque() {
    let mut cfg = LoopConfig::paper(7, FtcRule::None);
    cfg.plant.uncertainty_bound = 0.0;
    let mut obs = Observer::new(ObserverModel::uncalibrated(), 0);
    let mut worst_healthy: f64 = 0.0;
    let mut err_faulty: f64 = 0.0;
    run(&cfg, Some(&mut obs), |r| {
        let f = r.fdi.unwrap();
        let t = r.state.t;
        if (2.0..23.9).contains(&t) {
            worst_healthy = worst_healthy.max(f.f_hat[0].abs()).max(f.f_hat[1].abs());
        }
        if t > 25.0 {
            // Lost torque of the previous interval: α·τ_cmd.
            let lost = 0.5 * r.state.tau_cmd_prev[0];
            err_faulty = err_faulty.max((f.f_hat[0] - lost).abs() / lost.abs().max(1.0));
        }
    });
    assert!(worst_healthy < 0.5, "healthy |f̂| up to {worst_healthy} N·m");
    assert!(err_faulty < 0.2, "relative error {err_faulty}");
}

#[test]
fn detects_and_isolates_f2_and_estimates_alpha() {
    let model = calibrated();
    let cfg = LoopConfig::paper(42, FtcRule::None);
    let mut obs = Observer::new(model, 0);
    let mut last = FdiSample::default();
    let mut first_alarm = None;
    run(&cfg, Some(&mut obs), |r| {
        let f = r.fdi.unwrap();
        if f.alarm == 1 && first_alarm.is_none() {
            first_alarm = Some(r.state.t);
        }
        last = f;
    });
    let t = first_alarm.expect("no alarm");
    assert!((24.0..25.0).contains(&t), "alarm at {t}");
    assert_eq!(last.isolated_joint, 1);
    assert!(
        (last.alpha_hat[0] - 0.5).abs() < 0.1,
        "α̂ {}",
        last.alpha_hat[0]
    );
}

#[test]
fn no_false_alarm_on_a_healthy_run_and_joint2_faults_isolate_to_2() {
    let model = calibrated();
    let mut cfg = LoopConfig::paper(77, FtcRule::None);
    cfg.scenario.faults.clear();
    let mut obs = Observer::new(model, 0);
    let mut alarms = 0;
    run(&cfg, Some(&mut obs), |r| alarms += r.fdi.unwrap().alarm);
    assert_eq!(alarms, 0);
    cfg.scenario.faults = vec![FaultSpec::abrupt(24.0, 2, 0.3)];
    let mut obs = Observer::new(model, 0);
    let mut last = FdiSample::default();
    run(&cfg, Some(&mut obs), |r| last = r.fdi.unwrap());
    assert_eq!(last.isolated_joint, 2);
}

/// A torque sample lost on its way (the plant holds its last command, the fdi never sees it):
/// no alarm on a healthy run, and an alarm that is up stays up with its isolation and α̂. It used
/// to restart the observer, which dropped the alarm for that tick and zeroed the residual.
#[test]
fn a_lost_torque_sample_neither_raises_nor_drops_an_alarm() {
    let model = calibrated();
    let lost: Vec<u64> = (1..10).map(|i| i * 500).collect();
    let run_with = |faults: Vec<FaultSpec>, lost: &[u64]| {
        let mut cfg = LoopConfig::paper(42, FtcRule::None);
        cfg.scenario.faults = faults;
        cfg.lost_torques = lost.to_vec();
        let mut obs = Observer::new(model, 0);
        let mut out = Vec::new();
        run(&cfg, Some(&mut obs), |r| out.push(r.fdi.unwrap()));
        out
    };
    assert!(run_with(vec![], &lost).iter().all(|f| f.alarm == 0));
    let clean = run_with(Scenario::paper_default().faults, &[]);
    let lossy = run_with(Scenario::paper_default().faults, &lost);
    let up = clean.iter().position(|f| f.alarm == 1).expect("no alarm");
    assert_eq!(lossy.iter().position(|f| f.alarm == 1), Some(up));
    assert!(lossy[up..].iter().all(|f| f.alarm == 1), "the alarm fell");
    let last = (lossy.last().unwrap(), clean.last().unwrap());
    assert_eq!(last.0.isolated_joint, 1);
    assert!((last.0.alpha_hat[0] - last.1.alpha_hat[0]).abs() < 0.01);
}
