use super::*;

fn state(k: u64) -> StateSample {
    StateSample {
        header: Header::new(k, 0),
        t: k as f64 * DT,
        ..Default::default()
    }
}

fn fdi(k: u64, alarm: bool, joint: u32, alpha: f64, det: u64) -> FdiSample {
    FdiSample {
        header: Header::new(k, 0),
        alarm: alarm as u32,
        isolated_joint: joint,
        alpha_hat: if joint == 1 {
            [alpha, 0.0]
        } else {
            [0.0, alpha]
        },
        detection_tick: if alarm { det } else { ipc_types::NO_TICK },
        valid: 1,
        ..Default::default()
    }
}

fn run(rule: FtcRule) -> Vec<GainsSample> {
    let mut s = FtcSupervisor::new(FtcConfig::new(rule, Gains::damped()), vec![]);
    (0..1200u64)
        .map(|k| {
            let f = match k {
                0..=99 => fdi(k, false, 0, 0.0, 0),
                100..=499 => fdi(k, true, 0, 0.0, 100),
                _ => fdi(k, true, 1, 0.5, 100),
            };
            s.on_tick(&state(k), None, Some(&f))
        })
        .collect()
}

#[test]
fn none_never_changes_gains() {
    let g = run(FtcRule::None);
    assert!(g
        .iter()
        .all(|g| g.seq == 0 && g.kp == [100.0; 2] && g.comp == [1.0; 2]));
}

#[test]
fn gs_sudden_applies_eq5_at_isolation_to_the_isolated_joint_only() {
    let g = run(FtcRule::GsSudden);
    assert_eq!(g[499].kp, [100.0; 2]);
    assert_eq!(g[500].kp, [150.0, 100.0]);
    assert_eq!(g[500].ki, [750.0, 500.0]);
    assert_eq!(g[500].kv, [30.0, 20.0]);
    assert_eq!(g[500].effective_tick, 501);
    // One update: seq moves once.
    assert_eq!(g[1199].seq, 1);
}

#[test]
fn gs_follows_eq9_from_the_detection_time() {
    let g = run(FtcRule::Gs);
    let t = 600.0 * DT;
    let expect = 100.0 * (1.0 + 0.5 * (1.0 - (-(t - 1.0f64)).exp()));
    assert!((g[600].kp[0] - expect).abs() < 1e-9);
    assert!(g[1199].kp[0] <= 150.0 && g[1199].kp[0] > 149.0);
    assert_eq!(g[1199].kp[1], 100.0);
}

#[test]
fn gs_iso_follows_eq9_from_the_isolation_time() {
    // Detection at tick 100 (1 s), isolation at tick 500 (5 s): at tick 500 the ramp from
    // detection is at 1 − e^−4 = 98 % of its way, the ramp from isolation at 0.
    let g = run(FtcRule::GsIso);
    let gs = run(FtcRule::Gs);
    assert_eq!(g[499].kp, [100.0; 2]);
    assert_eq!(
        g[500].kp[0], 100.0,
        "a ramp from isolation starts at the base gain"
    );
    assert!(gs[500].kp[0] > 149.0);
    for k in [550u64, 600, 900] {
        let t = k as f64 * DT;
        let ramp = 1.0 + 0.5 * (1.0 - (-(t - 5.0f64)).exp());
        for (got, base) in [(g[k as usize].kp[0], 100.0), (g[k as usize].ki[0], 500.0)] {
            assert!((got - base * ramp).abs() < 1e-9, "tick {k}: {got}");
        }
        assert!((g[k as usize].kv[0] - 20.0 * ramp).abs() < 1e-9);
    }
    assert_eq!(g[1199].kp[1], 100.0);
    assert!(g[1199].kp[0] <= 150.0 && g[1199].kp[0] > 149.0);
}

#[test]
fn gs_iso_is_gs_when_isolation_comes_with_detection() {
    // The cusum names the joint at the detecting tick: both ramps start there.
    let rule = |rule| {
        let mut s = FtcSupervisor::new(FtcConfig::new(rule, Gains::damped()), vec![]);
        (0..1200u64)
            .map(|k| {
                let f = if k < 300 {
                    fdi(k, false, 0, 0.0, 0)
                } else {
                    fdi(k, true, 2, 0.4, 300)
                };
                s.on_tick(&state(k), None, Some(&f))
            })
            .collect::<Vec<_>>()
    };
    let (iso, det) = (rule(FtcRule::GsIso), rule(FtcRule::Gs));
    assert_eq!(iso, det);
    assert!(iso[1199].kp[1] > 139.0, "{}", iso[1199].kp[1]);
}

#[test]
fn comp_ramps_in_without_a_step() {
    let g = run(FtcRule::Comp);
    assert_eq!(g[499].comp, [1.0; 2]);
    // First step after isolation is a small fraction of the full change (2 → 1).
    assert!(g[500].comp[0] > 1.0 && g[500].comp[0] < 1.02);
    let steps: f64 = g
        .windows(2)
        .map(|w| (w[1].comp[0] - w[0].comp[0]).abs())
        .fold(0.0, f64::max);
    assert!(steps < 0.011, "largest per-tick step {steps}");
    assert!((g[1199].comp[0] - 2.0).abs() < 0.01);
    assert_eq!(g[1199].kp, [100.0; 2]);
}

#[test]
fn cleared_alarm_returns_to_base() {
    let mut s = FtcSupervisor::new(FtcConfig::new(FtcRule::Comp, Gains::damped()), vec![]);
    let mut last = s.on_tick(&state(0), None, Some(&fdi(0, true, 2, 0.3, 0)));
    for k in 1..800 {
        last = s.on_tick(&state(k), None, Some(&fdi(k, true, 2, 0.3, 0)));
    }
    // The compensation rose first (8 ramp time constants: within 1e-3 of 1/(1 − 0.3)), on
    // the isolated joint only; otherwise "back to base" below would hold trivially.
    assert!(
        (last.comp[1] - 1.0 / 0.7).abs() < 1e-3,
        "comp2 {} before the clear",
        last.comp[1]
    );
    assert_eq!(last.comp[0], 1.0);
    assert_eq!(s.isolation(), Some((2, 0.3)));
    let raised_seq = last.seq;
    for k in 800..3000 {
        last = s.on_tick(&state(k), None, Some(&fdi(k, false, 0, 0.0, 0)));
    }
    assert_eq!(last.comp, [1.0; 2]);
    assert_eq!(s.isolation(), None);
    assert!(last.seq > raised_seq, "the return was never published");
}

/// α̂ of joint 1 drifting up after isolation at tick 500: 0.3, then +0.05 per second (below
/// the rule's clip at 0.9 throughout).
fn drifting(k: u64) -> FdiSample {
    match k {
        0..=99 => fdi(k, false, 0, 0.0, 0),
        100..=499 => fdi(k, true, 0, 0.0, 100),
        _ => fdi(k, true, 1, 0.3 + 0.0005 * (k - 500) as f64, 100),
    }
}

/// The ticks at which the published gains changed (seq moved), with Kp of joint 1 then.
fn updates(period_s: Option<f64>) -> (Vec<(u64, f64)>, FtcSupervisor) {
    let mut cfg = FtcConfig::new(FtcRule::GsSudden, Gains::damped());
    cfg.period_s = period_s;
    let mut s = FtcSupervisor::new(cfg, vec![]);
    let mut seq = 0;
    let mut out = vec![];
    for k in 0..1200u64 {
        let g = s.on_tick(&state(k), None, Some(&drifting(k)));
        if g.seq != seq {
            assert_eq!(g.seq, seq + 1, "seq jumps at tick {k}");
            seq = g.seq;
            out.push((k, g.kp[0]));
        }
    }
    (out, s)
}

#[test]
fn ftc_period_reapplies_the_rule_with_the_newest_alpha_hat() {
    // gs-sudden steps the gains at each application, so each one is exactly one seq step.
    let alpha = |k: u64| drifting(k).alpha_hat[0];
    let kp = |k: u64| 100.0 * (1.0 + alpha(k));
    let (with, s) = updates(Some(2.0));
    // At isolation (5 s), then every 2 s with the α̂ of that tick.
    assert_eq!(
        with,
        vec![
            (500, kp(500)),
            (700, kp(700)),
            (900, kp(900)),
            (1100, kp(1100))
        ]
    );
    assert_eq!(s.isolation(), Some((1, alpha(1100))));
    // Without a period: one update at isolation, with the α̂ of that tick, whatever α̂ does
    // afterwards (the paper's finding).
    let (once, s) = updates(None);
    assert_eq!(once, vec![(500, kp(500))]);
    assert_eq!(s.isolation(), Some((1, alpha(500))));
}

#[test]
fn faults_are_emitted_once_ahead_of_their_start() {
    let mut s = FtcSupervisor::new(
        FtcConfig::new(FtcRule::None, Gains::damped()),
        vec![FaultSpec::abrupt(24.0, 1, 0.5)],
    );
    let mut sent = vec![];
    for k in 0..3000u64 {
        s.due_faults(k as f64 * DT, |c| sent.push((k, c)));
    }
    assert_eq!(sent.len(), 1);
    let (k, c) = sent[0];
    assert!(k as f64 * DT <= 24.0 && k as f64 * DT >= 24.0 - FAULT_LEAD_S - 1e-9);
    assert_eq!((c.joint, c.alpha, c.start_time), (1, 0.5, 24.0));
}

#[test]
fn compensation_survives_an_fdi_swap() {
    let mut s = FtcSupervisor::new(FtcConfig::new(FtcRule::Comp, Gains::damped()), vec![]);
    for k in 0..800 {
        s.on_tick(&state(k), None, Some(&fdi(k, true, 1, 0.5, 0)));
    }
    let before = s
        .on_tick(&state(800), None, Some(&fdi(800, true, 1, 0.5, 0)))
        .comp[0];
    s.fdi_swapped();
    // The new fdi has not seen the fault yet: its silence is not a clear.
    let mut g = before;
    for k in 801..1500 {
        g = s
            .on_tick(&state(k), None, Some(&fdi(k, false, 0, 0.0, 0)))
            .comp[0];
    }
    assert!(
        (g - before).abs() < 0.02,
        "comp {before} → {g} across the swap"
    );
    // Once it alarms and later clears, the clear counts again.
    s.on_tick(&state(1500), None, Some(&fdi(1500, true, 1, 0.5, 1500)));
    for k in 1501..3000 {
        g = s
            .on_tick(&state(k), None, Some(&fdi(k, false, 0, 0.0, 0)))
            .comp[0];
    }
    assert!((g - 1.0).abs() < 1e-5, "comp {g} after the clear");
}

#[test]
fn rule_names_parse() {
    for r in FtcRule::ALL {
        assert_eq!(FtcRule::parse(r.name()).unwrap(), r);
    }
    assert!(FtcRule::parse("magic").unwrap_err().contains("magic"));
}

/// gs-sudden or gs isolated at tick 500 (α̂ 0.5 on joint 1), the alarm cleared at tick 800.
fn cleared_at_800(rule: FtcRule) -> Vec<GainsSample> {
    let mut s = FtcSupervisor::new(FtcConfig::new(rule, Gains::damped()), vec![]);
    (0..4000u64)
        .map(|k| {
            let f = match k {
                0..=99 | 800.. => fdi(k, false, 0, 0.0, 0),
                100..=499 => fdi(k, true, 0, 0.0, 100),
                _ => fdi(k, true, 1, 0.5, 100),
            };
            s.on_tick(&state(k), None, Some(&f))
        })
        .collect()
}

#[test]
fn raised_gains_ramp_back_to_base_after_a_clear_and_settle_exactly() {
    for rule in [FtcRule::GsSudden, FtcRule::Gs] {
        let g = cleared_at_800(rule);
        let raised = g[799].kp[0];
        assert!(raised > 149.0, "{rule:?}: Kp1 {raised} before the clear");
        // The way back is the first-order ramp (τ = ramp_s = 1 s), not a step.
        let a = 1.0 - (-DT).exp();
        let first = 100.0 + (raised - 100.0) * (1.0 - a);
        assert!(
            (g[800].kp[0] - first).abs() < 1e-9,
            "{rule:?}: {} vs {first}",
            g[800].kp[0]
        );
        let after_1s = 100.0 + (raised - 100.0) * (-1.0f64).exp();
        assert!((g[899].kp[0] - after_1s).abs() < 1e-6, "{rule:?}");
        // Then exactly the base gains, and the published sequence stops moving.
        let last = g[3999];
        assert_eq!((last.kp, last.ki, last.kv), (g[0].kp, g[0].ki, g[0].kv));
        assert_eq!(g[3000].seq, last.seq, "{rule:?}: seq still moving");
        assert!(last.seq > g[799].seq);
    }
}

#[test]
fn the_compensation_ramp_has_the_configured_time_constant() {
    for ramp_s in [0.5, 2.0] {
        let mut cfg = FtcConfig::new(FtcRule::Comp, Gains::damped());
        cfg.ramp_s = ramp_s;
        let mut s = FtcSupervisor::new(cfg, vec![]);
        let mut comp = vec![];
        for k in 0..1000u64 {
            let f = if k < 500 {
                fdi(k, false, 0, 0.0, 0)
            } else {
                fdi(k, true, 1, 0.5, 500)
            };
            comp.push(s.on_tick(&state(k), None, Some(&f)).comp[0]);
        }
        // Target 1/(1 − 0.5) = 2, reached as 2 − e^(−n·DT/ramp_s) after n steps.
        let n = (ramp_s / DT).round() as usize;
        let expect = 2.0 - (-1.0f64).exp();
        assert!(
            (comp[499 + n] - expect).abs() < 1e-9,
            "ramp_s {ramp_s}: {} vs {expect}",
            comp[499 + n]
        );
    }
}

#[test]
fn a_change_of_any_single_gain_is_published() {
    // Bases with only one non-zero gain: the other two stay 0 under eq. (5), and the
    // change must still reach the controller (a new seq).
    for base in [
        Gains::uniform(100.0, 0.0, 0.0),
        Gains::uniform(0.0, 500.0, 0.0),
        Gains::uniform(0.0, 0.0, 20.0),
    ] {
        let mut s = FtcSupervisor::new(FtcConfig::new(FtcRule::GsSudden, base), vec![]);
        s.on_tick(&state(0), None, Some(&fdi(0, false, 0, 0.0, 0)));
        let g = s.on_tick(&state(1), None, Some(&fdi(1, true, 2, 0.5, 1)));
        assert_eq!(g.seq, 1, "{base:?}");
        assert_eq!(g.kp[1], base.kp[1] * 1.5);
        assert_eq!(g.ki[1], base.ki[1] * 1.5);
        assert_eq!(g.kv[1], base.kv[1] * 1.5);
    }
}

#[test]
fn gs_counts_from_the_fdi_detection_tick_or_from_the_first_alarm_seen() {
    let t_of = |k: u64| k as f64 * DT;
    let kp = |t: f64, t_det: f64| 100.0 * (1.0 + 0.5 * (1.0 - (-(t - t_det)).exp()));
    // The first alarm this supervisor sees (tick 150) says detection was at tick 100.
    let mut s = FtcSupervisor::new(FtcConfig::new(FtcRule::Gs, Gains::damped()), vec![]);
    let mut g = s.on_tick(&state(0), None, None);
    for k in 150..300 {
        g = s.on_tick(&state(k), None, Some(&fdi(k, true, 1, 0.5, 100)));
    }
    assert!((g.kp[0] - kp(t_of(299), 1.0)).abs() < 1e-9, "{}", g.kp[0]);
    // An alarm without a detection tick counts from when it was first seen.
    let mut s = FtcSupervisor::new(FtcConfig::new(FtcRule::Gs, Gains::damped()), vec![]);
    for k in 150..300 {
        let mut f = fdi(k, true, 1, 0.5, 0);
        f.detection_tick = ipc_types::NO_TICK;
        g = s.on_tick(&state(k), None, Some(&f));
    }
    assert!((g.kp[0] - kp(t_of(299), 1.5)).abs() < 1e-9, "{}", g.kp[0]);
}

#[test]
fn invalid_fdi_outputs_are_ignored() {
    let mut s = FtcSupervisor::new(FtcConfig::new(FtcRule::GsSudden, Gains::damped()), vec![]);
    let mut f = fdi(1, true, 1, 0.5, 1);
    f.valid = 0;
    let g = s.on_tick(&state(1), None, Some(&f));
    assert_eq!((g.seq, g.kp), (0, [100.0; 2]));
    assert_eq!(s.isolation(), None);
}

#[test]
fn each_fault_is_sent_exactly_fault_lead_ahead_in_time_order_with_its_own_seq() {
    let mut s = FtcSupervisor::new(
        FtcConfig::new(FtcRule::None, Gains::damped()),
        vec![
            FaultSpec::abrupt(24.0, 2, 0.3),
            FaultSpec::abrupt(0.34, 1, 0.5),
        ],
    );
    let mut sent = vec![];
    for k in 0..3000u64 {
        s.due_faults(k as f64 * DT, |c| sent.push((k, c)));
    }
    assert_eq!(sent.len(), 2);
    // 0.34 − 0.1 is tick 24, though 24·DT + 0.1 rounds just below 0.34.
    let ticks: Vec<u64> = sent.iter().map(|(k, _)| *k).collect();
    assert_eq!(ticks, [24, 2390]);
    for (i, (k, c)) in sent.iter().enumerate() {
        assert_eq!(c.header.tick, *k);
        assert_eq!(c.seq, i as u64 + 1);
    }
    assert_eq!((sent[0].1.joint, sent[0].1.start_time), (1, 0.34));
    assert_eq!((sent[1].1.joint, sent[1].1.alpha), (2, 0.3));
}
