//! The cusum method in the closed loop on the realistic plant (plant, controller, FTC rule in
//! process), fitted on a small plan of protocol v2's train and calibrate splits and judged on
//! runs of the validate split: the healthy residual model, the thresholds, isolation, α̂, the
//! re-arm after an intermittent fault and the second joint of a two-joint fault.
use fdi::cusum::{CusumDiagnoser, CusumModel};
use fdi_lab::cusum_fit::{fit, CusumFitConfig};
use fdi_lab::protocol_v2::{CaseV2, ProtocolV2, Split, SplitPlan};
use ftc::scenario::FaultSpec;
use ftc::FtcRule;
use ipc_types::{FdiSample, DT};
use std::sync::OnceLock;

const SEED: u64 = 31;

fn fitted() -> &'static CusumModel {
    static M: OnceLock<CusumModel> = OnceLock::new();
    M.get_or_init(|| {
        let cfg = CusumFitConfig {
            train_runs: 8,
            calibrate_runs: 16,
            ..CusumFitConfig::standard(SEED, "realistic")
        };
        let (m, rep) = fit(&cfg).unwrap();
        // The residual model explains most of the healthy residual on joint 1 (friction,
        // mismatch, payload: measured 3.75 → 1.71 N·m RMS on 2 h; bound: a third removed).
        assert!(
            rep.corrected_rms[0] < 0.67 * rep.raw_rms[0],
            "{:?} -> {:?}",
            rep.raw_rms,
            rep.corrected_rms
        );
        m
    })
}

fn validate_runs(n: usize) -> (ProtocolV2, Vec<CaseV2>) {
    let p = ProtocolV2::new(SEED, "realistic").unwrap();
    let plan = SplitPlan {
        healthy_runs: n,
        cases_per_bin: [0; 4],
    };
    let runs = p.healthy(Split::Validate, &plan);
    (p, runs)
}

/// Every output of the diagnoser over `case` with `faults`, without FTC.
fn outputs(p: &ProtocolV2, case: &CaseV2, faults: Vec<FaultSpec>) -> Vec<FdiSample> {
    let mut case = case.clone();
    case.faults = faults;
    let cfg = p.loop_config(&case, FtcRule::None);
    let mut d = CusumDiagnoser::new(*fitted(), 0);
    let mut out = Vec::new();
    sim::run(&cfg, Some(&mut d), |r| out.push(r.fdi.unwrap()));
    out
}

fn rises(out: &[FdiSample]) -> Vec<f64> {
    let mut v = Vec::new();
    for w in out.windows(2) {
        if w[1].alarm == 1 && w[0].alarm == 0 {
            v.push(w[1].header.tick as f64 * DT);
        }
    }
    v
}

#[test]
fn healthy_validate_runs_raise_no_alarm() {
    let (p, runs) = validate_runs(6);
    for c in &runs {
        let out = outputs(&p, c, vec![]);
        assert!(out.iter().all(|f| f.alarm == 0), "case {}", c.index);
        assert!(out.iter().skip(1).all(|f| f.valid == 1));
    }
}

#[test]
fn an_abrupt_loss_is_isolated_fast_with_its_alpha() {
    let (p, runs) = validate_runs(2);
    for (case, joint) in runs.iter().zip([1u32, 2]) {
        let out = outputs(&p, case, vec![FaultSpec::abrupt(12.0, joint, 0.3)]);
        let r = rises(&out);
        assert_eq!(r.len(), 1, "joint {joint}: rises {r:?}");
        // Measured on the validate split: median 0.09 s; bound 0.5 s (the goal).
        assert!(
            r[0] >= 12.0 && r[0] < 12.5,
            "joint {joint}: alarm at {}",
            r[0]
        );
        let at = |t: f64| &out[(t / DT).round() as usize];
        assert_eq!(at(r[0]).isolated_joint, joint);
        let a = at(15.0).alpha_hat[joint as usize - 1];
        assert!((a - 0.3).abs() < 0.08, "joint {joint}: α̂ {a}");
        assert_eq!(at(15.0).alpha_hat[2 - joint as usize], 0.0);
    }
}

#[test]
fn an_intermittent_fault_is_cleared_and_detected_again() {
    let (p, runs) = validate_runs(1);
    // On 2 s of every 6 s from 10 s on: six on-phases before the run ends.
    let out = outputs(
        &p,
        &runs[0],
        vec![FaultSpec::intermittent(10.0, 1, 0.5, 6.0, 1.0 / 3.0)],
    );
    let r = rises(&out);
    for i in 0..6 {
        let on = 10.0 + 6.0 * i as f64;
        // Each on-phase raises the alarm afresh on joint 1 within 0.5 s (measured: 0.04 s):
        // the alarm cleared in the off-phase before, and the clearing re-armed the tests.
        let rise = r.iter().find(|&&t| t >= on && t < on + 0.5);
        let Some(&t) = rise else {
            panic!("on-phase at {on} s not detected afresh; rises {r:?}")
        };
        assert_eq!(out[(t / DT).round() as usize].isolated_joint, 1);
        assert_eq!(
            out[((on - 0.1) / DT).round() as usize].alarm,
            0,
            "{on}: still up"
        );
    }
    // What this small fit (16 calibrate runs) also does: the transient after an on-phase ends
    // can isolate the healthy joint briefly, through the inertia regressors, which use the
    // reference acceleration (docs/FDI.md, "The cusum method"). The benchmark counts it.
}

#[test]
fn the_second_joint_of_a_two_joint_fault_is_isolated_too() {
    let (p, runs) = validate_runs(1);
    let out = outputs(
        &p,
        &runs[0],
        vec![
            FaultSpec::abrupt(10.0, 2, 0.3),
            FaultSpec::abrupt(20.0, 1, 0.3),
        ],
    );
    let at = |t: f64| &out[(t / DT).round() as usize];
    assert_eq!(at(11.0).isolated_joint, 2);
    assert_eq!(at(21.0).isolated_joint, 1);
    let a = at(25.0).alpha_hat;
    assert!(a[0] > 0.2 && a[1] > 0.2, "α̂ {a:?}");
}

/// A torque sample lost on its way (the plant holds its last command over the tick, the fdi
/// never sees the sample) is not a fault. On a healthy run it raises nothing; with an alarm up
/// it drops nothing and moves no estimate. It used to restart the observer and the tests: the
/// alarm fell, and the method was blind for its arming time (3 s).
#[test]
fn a_lost_torque_sample_neither_raises_nor_drops_an_alarm() {
    let (p, runs) = validate_runs(1);
    let run = |faults: Vec<FaultSpec>, lost: Vec<u64>| {
        let mut case = runs[0].clone();
        case.faults = faults;
        let mut cfg = p.loop_config(&case, FtcRule::None);
        cfg.lost_torques = lost;
        let mut d = CusumDiagnoser::new(*fitted(), 0);
        let mut out = Vec::new();
        sim::run(&cfg, Some(&mut d), |r| out.push(r.fdi.unwrap()));
        out
    };
    // Healthy, one sample lost every 5 s from 5 s on (armed at 3 s).
    let lost: Vec<u64> = (1..9).map(|i| i * 500).collect();
    let out = run(vec![], lost.clone());
    assert!(out.iter().all(|f| f.alarm == 0), "a lost sample alarmed");
    assert!(out.iter().skip(1).all(|f| f.valid == 1));
    // A 30 % loss on joint 1 at 12 s, samples lost before and after its detection.
    let fault = || vec![FaultSpec::abrupt(12.0, 1, 0.3)];
    let clean = run(fault(), vec![]);
    let lossy = run(fault(), lost);
    let rise = rises(&clean);
    assert_eq!(rise.len(), 1, "{rise:?}");
    assert_eq!(rises(&lossy), rise, "the lost samples moved the detection");
    let up = (rise[0] / DT).round() as usize;
    for (k, f) in lossy.iter().enumerate().skip(up) {
        assert_eq!(
            (f.alarm, f.isolated_joint),
            (1, 1),
            "tick {k}: the alarm fell"
        );
    }
    // The estimate goes on as if nothing was lost: the plant says what it applied.
    let a = |o: &[FdiSample]| o[(40.0 / DT) as usize].alpha_hat[0];
    assert!(
        (a(&lossy) - a(&clean)).abs() < 0.01,
        "α̂ {} with lost samples, {} without",
        a(&lossy),
        a(&clean)
    );
}
