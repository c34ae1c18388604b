//! Distribution of the safety monitor's own α̂ on healthy runs and on faulty ones (scratch).
use fdi_lab::ftc_bench::{self, BenchConfig, Group, Variant};
use fdi_lab::protocol_v2::ProtocolV2;
use ftc::FtcRule;

fn main() {
    let profile = std::env::args().nth(1).unwrap_or("realistic".into());
    let cfg = BenchConfig {
        per_bin: 8,
        false_alarm_runs: 10,
        ..BenchConfig::standard(271_828, &profile).unwrap()
    };
    let p = ProtocolV2::new(cfg.seed, &cfg.profile).unwrap();
    let model = fdi::methods::load_model(None).unwrap();
    let cases = ftc_bench::cases(&cfg, &p);
    let mut healthy = [vec![], vec![]];
    let mut qd_peak = 0.0f64;
    let mut q_peak = 0.0f64;
    let mut tau_peak = 0.0f64;
    for c in cases
        .iter()
        .filter(|c| c.group == Group::FalseAlarm && c.lie == Some("false-alarm"))
    {
        let mut case = c.clone();
        case.lie_kind = None;
        ftc_bench::run_case(
            &cfg,
            &p,
            &model,
            &case,
            Variant::Guarded,
            FtcRule::None,
            |r, s| {
                if r.state.t > 3.0 {
                    for j in 0..2 {
                        if let Some(a) = s.guard().and_then(|g| g.own_alpha(j)) {
                            healthy[j].push(a);
                        }
                        qd_peak = qd_peak.max(r.state.qd_true[j].abs());
                        q_peak = q_peak.max(r.state.q_true[j].abs());
                        tau_peak = tau_peak.max(r.torque.tau[j].abs());
                    }
                }
            },
        );
    }
    for j in 0..2 {
        let v = &mut healthy[j];
        v.sort_by(f64::total_cmp);
        let n = v.len();
        println!(
            "healthy joint {}: n {n} p1 {:.3} p50 {:.3} p99 {:.3} p99.9 {:.3} max {:.3}",
            j + 1,
            v[n / 100],
            v[n / 2],
            v[n * 99 / 100],
            v[n * 999 / 1000],
            v[n - 1]
        );
    }
    println!("healthy peaks: |qd| {qd_peak:.3} |q| {q_peak:.3} |tau| {tau_peak:.2}");
    for c in cases.iter().filter(|c| c.group == Group::Abrupt).step_by(3) {
        let f = c.case.faults[0];
        let j = f.joint as usize - 1;
        let mut at = vec![];
        ftc_bench::run_case(
            &cfg,
            &p,
            &model,
            c,
            Variant::Guarded,
            FtcRule::None,
            |r, s| {
                let dt = r.state.t - f.time;
                if [0.25, 0.5, 1.0, 2.0, 5.0]
                    .iter()
                    .any(|x| (dt - x).abs() < 0.004)
                {
                    at.push((
                        dt,
                        s.guard().and_then(|g| g.own_alpha(j)),
                        s.guard().and_then(|g| g.own_alpha(1 - j)),
                    ));
                }
            },
        );
        println!(
            "α {:.2} joint {}: {}",
            f.alpha,
            f.joint,
            at.iter()
                .map(|(t, a, b)| format!(
                    "{t:.2}s {:.2}/{:.2}",
                    a.unwrap_or(f64::NAN),
                    b.unwrap_or(f64::NAN)
                ))
                .collect::<Vec<_>>()
                .join("  ")
        );
    }
}
