//! The figures README.md ("Results in brief", the FTC table), docs/CONTROL.md, docs/FDI.md and
//! docs/FTC.md state, each recomputed here in the in-process loop and held to a bound derived from
//! the documented value with the margin stated beside it. The full protocol's figures (240 + 40
//! test runs per method) are the slow check `the_full_protocol_meets_the_bars` in model_file.rs.
//!
//! Every run is a pure function of its seed, so on this platform each value below is reproduced
//! exactly; the margins are for another libm (sin/cos/exp may differ in the last bit, which the
//! closed loop carries into later digits) and say how far a figure may move before the
//! documentation is wrong.

use controller::Gains;
use fdi::manfis::TickSignals;
use fdi::model_file::ModelFile;
use fdi::observer::Observer;
use fdi_lab::dataset::{par_map, Row};
use fdi_lab::eval::{run_case, CaseResult, Method};
use fdi_lab::protocol::{Case, Protocol, TEST};
use ftc::FtcRule;
use ipc_types::DT;
use sim::{run, LoopConfig, RmsWindow, TickRecord};

fn committed() -> ModelFile {
    ModelFile::from_bytes(fdi::methods::DEFAULT_MODEL, "default.fdim")
        .expect("the committed model decodes")
}

/// `measured` within ±`rel` of `documented` (relative).
fn near(what: &str, measured: f64, documented: f64, rel: f64) {
    assert!(
        (measured - documented).abs() <= rel * documented.abs(),
        "{what}: measured {measured:.4e}, documented {documented:.4e} (bound ±{:.1} %)",
        rel * 100.0
    );
}

/// docs/CONTROL.md's gains table (`cargo run -p sim --example gains_study`): eq. (10), seed 1,
/// no FTC. README: "RMS 2.1e-4 rad (damped gains); the paper's literal gains 1.2e-1".
#[test]
fn tracking_figures_of_the_gains_study() {
    let study = |g: Gains| {
        let mut cfg = LoopConfig::paper(1, FtcRule::None);
        cfg.gains = g;
        cfg.ftc.base = g;
        cfg.scenario.faults.clear();
        let mut healthy = RmsWindow::new(5.0, 24.0);
        run(&cfg, None, |r| healthy.add(r));
        let mut cfg = LoopConfig::paper(1, FtcRule::None);
        cfg.gains = g;
        cfg.ftc.base = g;
        let (mut after, mut late) = (RmsWindow::new(24.0, 48.0), RmsWindow::new(28.0, 48.0));
        run(&cfg, None, |r| {
            after.add(r);
            late.add(r);
        });
        (healthy.rms(), after.rms(), after.peak, late.rms())
    };
    let (healthy, after, peak, late) = study(Gains::damped());
    // Documented 2.07e-4 rad; ±10 %: the healthy error is the ±5 % uncertainty's residue, which
    // moves only with the loop's arithmetic. (The old bound, 1e-2, was 48× the figure.)
    near("damped healthy RMS 5–24 s", healthy, 2.07e-4, 0.10);
    // Documented 3.77e-2 / 3.43e-1 / 8.01e-3 (f2 at 24 s, no FTC); ±5 %: the fault's error is
    // 180× the healthy one, so a libm's last bits move it far less than the healthy figure.
    near("damped RMS 24–48 s", after, 3.77e-2, 0.05);
    near("damped peak 24–48 s", peak, 3.43e-1, 0.05);
    near("damped RMS 28–48 s", late, 8.01e-3, 0.05);
    let (healthy, after, peak, late) = study(Gains::paper_literal());
    // Documented 1.23e-1 / 8.38e-2 / 2.17e-1 / 7.27e-2; ±5 %: a lightly damped oscillation (ζ ≈
    // 0.03), insensitive to the last bits for the same reason.
    near("paper-literal healthy RMS", healthy, 1.23e-1, 0.05);
    near("paper-literal RMS 24–48 s", after, 8.38e-2, 0.05);
    near("paper-literal peak 24–48 s", peak, 2.17e-1, 0.05);
    near("paper-literal RMS 28–48 s", late, 7.27e-2, 0.05);
}

/// docs/FDI.md's estimator table and README's "2.4–2.9× lower RMSE, all four": the committed
/// model's four estimators recomputed on the 40 healthy test runs (ticks from 1 s on), against the
/// Euler predictor computed here from the samples (q(t−1) + dt·q̇(t−1), q̇(t−1)) and against the
/// nominal model (the observer's one-step RK4 prediction). Nothing is read from the metadata the
/// trainer wrote.
#[test]
fn the_estimators_beat_the_euler_predictor_on_the_healthy_test_runs() {
    let model = committed();
    let p = Protocol::default_protocol();
    let cases = p.healthy_cases(TEST);
    // Per run: sums of squared errors of [ANFIS, Euler, nominal] × [q1, q2, q̇1, q̇2], and n.
    let sums = par_map(
        &cases,
        2,
        |_, case| {
            let mut obs = Observer::new(model.observer, 0);
            let mut s = [[0.0f64; 4]; 3];
            let mut n = 0u64;
            let mut prev: Option<TickRecord> = None;
            run(&p.loop_config(case, FtcRule::None), Some(&mut obs), |r| {
                if let Some(pr) = prev.filter(|_| r.state.t + 1e-9 >= 1.0) {
                    let sig = TickSignals::from(&Row::from_records(case.trajectory, case, &pr, r));
                    let (q_hat, qd_hat) = model.manfis.estimate(&sig);
                    let truth = [sig.q[0], sig.q[1], sig.qd[0], sig.qd[1]];
                    let anfis = [q_hat[0], q_hat[1], qd_hat[0], qd_hat[1]];
                    let euler = [
                        sig.q_prev[0] + DT * sig.qd_prev[0],
                        sig.q_prev[1] + DT * sig.qd_prev[1],
                        sig.qd_prev[0],
                        sig.qd_prev[1],
                    ];
                    let f = r.fdi.expect("observer in the loop");
                    let nominal_residual = [f.r_q[0], f.r_q[1], f.r_qd[0], f.r_qd[1]];
                    for i in 0..4 {
                        s[0][i] += (truth[i] - anfis[i]).powi(2);
                        s[1][i] += (truth[i] - euler[i]).powi(2);
                        s[2][i] += nominal_residual[i].powi(2);
                    }
                    n += 1;
                }
                prev = Some(*r);
            });
            (s, n)
        },
        || {},
    );
    let n: u64 = sums.iter().map(|(_, n)| n).sum();
    // 40 runs × 4 700 ticks (1 s … 48 s): every tick of every healthy test run took part.
    assert_eq!(n, 40 * 4700);
    let rmse =
        |a: usize, i: usize| (sums.iter().map(|(s, _)| s[a][i]).sum::<f64>() / n as f64).sqrt();
    // Documented (docs/FDI.md, docs/results/eval-seed2024.txt): ANFIS, Euler RMSE and their ratio.
    let documented = [
        ("q1", 4.975e-6, 1.404e-5),
        ("q2", 6.013e-6, 1.434e-5),
        ("qd1", 9.949e-4, 2.808e-3),
        ("qd2", 1.203e-3, 2.868e-3),
    ];
    for (i, (name, anfis_doc, euler_doc)) in documented.into_iter().enumerate() {
        let (anfis, euler, nominal) = (rmse(0, i), rmse(1, i), rmse(2, i));
        // The Euler RMSE pins the data (the same 40 runs as the documented table): ±5 %.
        near(&format!("{name} Euler RMSE"), euler, euler_doc, 0.05);
        // ANFIS RMSE ±10 %: a model's error over fixed data, only the arithmetic can move it.
        near(&format!("{name} ANFIS RMSE"), anfis, anfis_doc, 0.10);
        // The headline: documented ratios 2.82, 2.38, 2.82, 2.38 (README "2.4–2.9×"); bound
        // 0.85 × the documented ratio (−15 %), i.e. ≥ 2.0× for the weakest, still far from the
        // 1.67× the old metadata check allowed.
        let ratio_doc = euler_doc / anfis_doc;
        assert!(
            euler / anfis >= 0.85 * ratio_doc,
            "{name}: ANFIS {anfis:.3e} is only {:.2}× better than Euler {euler:.3e} (documented {ratio_doc:.2}×)",
            euler / anfis
        );
        // docs/FDI.md: "and the nominal physics model too" (documented 1.6–1.9× better).
        assert!(
            anfis < nominal,
            "{name}: ANFIS {anfis:.3e} vs nominal {nominal:.3e}"
        );
    }
}

/// The protocol's cases of a few test trajectories spread over the test range, all six faults.
fn subset() -> Vec<Case> {
    let p = Protocol::default_protocol();
    [TEST.start, TEST.start + 13, TEST.start + 26, TEST.end - 1]
        .into_iter()
        .flat_map(|t| p.faulty_cases(t..t + 1))
        .collect()
}

fn run_all(cases: &[Case], method: Method, rule: FtcRule) -> Vec<CaseResult> {
    let p = Protocol::default_protocol();
    let model = committed();
    par_map(
        cases,
        2,
        |_, c| run_case(&p, &model, method, c, rule),
        || {},
    )
}

/// README's FTC table and docs/FTC.md: comp beats none on post-fault RMS in every case (240/240)
/// and on average (5.73e-2 vs 9.84e-2 = 0.58 × none over 240 cases): the reason comp is the
/// default. Here on 24 cases (4 test trajectories × f1…f6) with manfis in the loop, which also
/// detects and isolates each of them.
#[test]
fn comp_beats_none_in_every_case_of_a_small_evaluation() {
    let cases = subset();
    let none = run_all(&cases, Method::Manfis, FtcRule::None);
    let comp = run_all(&cases, Method::Manfis, FtcRule::Comp);
    for (n, c) in none.iter().zip(&comp) {
        let what = format!("trajectory {} fault {:?}", n.trajectory, n.fault);
        assert_eq!((n.trajectory, n.fault), (c.trajectory, c.fault));
        // Measured on these 24 cases: comp / none from 0.118 to 0.864 per case; bound 0.95
        // (+10 % over the worst case): comp must be clearly better in each, not merely equal.
        assert!(
            c.tracking.rms <= 0.95 * n.tracking.rms,
            "{what}: comp {:.4e} vs none {:.4e}",
            c.tracking.rms,
            n.tracking.rms
        );
        assert!(
            n.isolated(),
            "manfis: {what} not isolated: {:?}",
            n.diagnosis
        );
        assert_eq!(
            n.diagnosis.alarm_tick.map(|a| a - n.fault_tick()),
            Some(1),
            "manfis: {what} not detected on the fault's first tick"
        );
    }
    let mean = |v: &[CaseResult]| v.iter().map(|c| c.tracking.rms).sum::<f64>() / v.len() as f64;
    let (mean_none, mean_comp) = (mean(&none), mean(&comp));
    // Measured on these 24 cases: none 9.859e-2, comp 5.152e-2, ratio 0.523 (0.58 over all
    // 240). Bound 0.60: +15 % over the subset's ratio, and still below the 240 cases' figure.
    // The means themselves ±3 % (as the 240 cases' in the slow check), so that a weaker
    // compensation that still beats none shows too.
    near("subset: none RMS mean", mean_none, 9.859e-2, 0.03);
    near("subset: comp RMS mean", mean_comp, 5.152e-2, 0.03);
    assert!(
        mean_comp <= 0.60 * mean_none,
        "mean comp {mean_comp:.4e} vs none {mean_none:.4e}: ratio {:.3}",
        mean_comp / mean_none
    );
}

/// docs/FDI.md: the observer isolates every fault (100 %, isolation delay 0.32 s mean) and detects
/// each on its first tick, with no false alarm; here on the subset plus its healthy runs. The
/// full 240 + 40 is in the slow check.
#[test]
fn the_observer_detects_in_one_tick_and_isolates_every_fault_of_a_small_evaluation() {
    let cases = subset();
    let res = run_all(&cases, Method::Observer, FtcRule::None);
    let mut delays = vec![];
    for r in &res {
        let what = format!("trajectory {} fault {:?}", r.trajectory, r.fault);
        assert!(
            r.isolated(),
            "observer: {what} not isolated: {:?}",
            r.diagnosis
        );
        // Documented 0.010 / 0.010 s (mean / max) over 240 cases: exactly one tick each.
        let det = r.diagnosis.alarm_tick.expect("detected") - r.fault_tick();
        assert_eq!(det, 1, "observer: {what} detected after {det} ticks");
        delays.push((r.diagnosis.isolation_tick.expect("isolated") - r.fault_tick()) as f64 * DT);
    }
    let mean = delays.iter().sum::<f64>() / delays.len() as f64;
    let max = delays.iter().cloned().fold(0.0, f64::max);
    // Measured on these 24 cases: mean 0.335 s, max 0.61 s (documented mean over 240: 0.32 s).
    // Bounds +10 % on the mean (0.37 s) and +15 % on the max (0.70 s).
    assert!(mean <= 0.37, "observer isolation delay mean {mean:.3} s");
    assert!(max <= 0.70, "observer isolation delay max {max:.3} s");
    let p = Protocol::default_protocol();
    let healthy: Vec<Case> = cases
        .iter()
        .map(|c| c.trajectory)
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .flat_map(|t| p.healthy_cases(t..t + 1))
        .collect();
    assert_eq!(healthy.len(), 4);
    for r in run_all(&healthy, Method::Observer, FtcRule::None) {
        assert!(
            !r.false_alarm(),
            "observer: false alarm on healthy trajectory {}",
            r.trajectory
        );
    }
}

/// README's FTC table, last column, and docs/FTC.md's default-scenario table: eq. (10), f2 at
/// 24 s, plant seed 1, RMS 24–48 s and peak after the fault per rule and fdi; and docs/FDI.md's
/// "alarm at 24.01 s, joint 1 isolated at 28.01 s, α̂ = 0.504".
#[test]
fn default_scenario_figures_per_rule_and_fdi() {
    let model = committed();
    // (method, rule, documented RMS 24–48 s, documented peak)
    let documented = [
        (Method::Manfis, FtcRule::None, 3.769e-2, 0.343),
        (Method::Manfis, FtcRule::GsSudden, 3.764e-2, 0.343),
        (Method::Manfis, FtcRule::Gs, 3.764e-2, 0.343),
        (Method::Manfis, FtcRule::Comp, 3.699e-2, 0.343),
        (Method::Observer, FtcRule::None, 3.769e-2, 0.343),
        (Method::Observer, FtcRule::GsSudden, 3.280e-2, 0.343),
        (Method::Observer, FtcRule::Gs, 3.454e-2, 0.343),
        (Method::Observer, FtcRule::Comp, 3.345e-2, 0.343),
    ];
    let measured = par_map(
        &documented,
        2,
        |_, &(method, rule, _, _)| {
            let mut d = fdi_lab::eval::diagnoser(method, &model, 0);
            let mut w = RmsWindow::new(24.0, 48.0);
            let (mut alarm, mut iso) = (None, None);
            run(&LoopConfig::paper(1, rule), Some(d.as_mut()), |r| {
                w.add(r);
                let f = r.fdi.expect("fdi in the loop");
                if f.alarm == 1 && alarm.is_none() {
                    alarm = Some(r.state.t);
                }
                if f.isolated_joint != 0 && iso.is_none() {
                    iso = Some((r.state.t, f.isolated_joint, f.alpha_hat[0]));
                }
            });
            (w.rms(), w.peak, alarm, iso)
        },
        || {},
    );
    for (&(method, rule, rms_doc, peak_doc), &(rms, peak, alarm, iso)) in
        documented.iter().zip(&measured)
    {
        let what = format!("{} / {}", method.name(), rule.name());
        // To its documented digits (half a unit of the fourth, 0.5e-5 rad, 0.013 %): the
        // smallest documented difference between rules, gs against none with manfis, is 0.13 %
        // (5e-5 rad), so a gs that did nothing fails here.
        assert!(
            (rms - rms_doc).abs() <= 0.5e-5 + 1e-12,
            "{what} RMS 24–48 s: {rms:.5e}, documented {rms_doc:.3e}"
        );
        // The peak comes in the first second after the fault, before any fdi acts: the same for
        // every rule. Documented to 3 digits (0.343): half a unit of the third.
        assert!(
            (peak - peak_doc).abs() <= 0.5e-3 + 1e-12,
            "{what} peak: {peak:.5}, documented {peak_doc}"
        );
        // Detection on the fault's first tick; isolation as documented (manfis 28.01 s: the
        // paper's 3.2 s + the 0.8 s continuity filter; observer 24.31 s), to the tick.
        let alarm = alarm.expect("an alarm");
        assert!((alarm - 24.01).abs() < 1e-6, "{what}: alarm at {alarm}");
        let (t_iso, joint, alpha) = iso.expect("isolated");
        assert_eq!(joint, 1, "{what}");
        let (t_doc, alpha_doc) = match method {
            Method::Observer => (24.31, 0.491),
            _ => (28.01, 0.504),
        };
        assert!((t_iso - t_doc).abs() < 1e-6, "{what}: isolated at {t_iso}");
        // α̂ at isolation documented to 3 digits: ±0.002.
        assert!(
            (alpha - alpha_doc).abs() < 0.002,
            "{what}: α̂ {alpha} at isolation, documented {alpha_doc}"
        );
    }
    // The ordering the README's choice rests on: comp below none with manfis in the loop.
    assert!(measured[3].0 < measured[0].0);
}
