//! The readable tables `fdi eval` prints.

use super::report::EvalReport;
use ftc::FtcRule;

/// The readable tables `fdi eval` prints.
pub fn render(r: &EvalReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "fdi eval: seed {}, alphas {:?}, test trajectories {}, model {} (trained on seed {})",
        r.seed, r.alphas, r.test_trajectories, r.model, r.model_seed
    );
    if r.min_amplitude != controller::trajectory::FAMILY_MIN_AMPLITUDE {
        let _ = writeln!(
            s,
            "trajectory amplitudes |A| in [{}, 1] rad",
            r.min_amplitude
        );
    }
    let _ = writeln!(s, "\nestimators (healthy test runs, t >= 1 s): RMSE");
    let _ = writeln!(
        s,
        "  {:<6} {:>12} {:>12} {:>12}",
        "", "ANFIS", "Euler", "nominal"
    );
    for (k, e) in &r.estimator_rmse {
        let _ = writeln!(
            s,
            "  {:<6} {:>12.3e} {:>12.3e} {:>12.3e}",
            k, e.anfis, e.euler, e.nominal
        );
    }
    let _ = writeln!(
        s,
        "\n{:<14} {:>10} {:>9} {:>9} {:>8} {:>15} {:>13} {:>7} {:>8}",
        "method",
        "isolation",
        "wrong j.",
        "no iso.",
        "detect",
        "delay mean/max",
        "iso. delay",
        "false",
        "|a^-a|"
    );
    for m in &r.methods {
        let _ = writeln!(
            s,
            "{:<14} {:>6.2} % {:>9} {:>9} {:>7.1}% {:>7.3}/{:<7.3} {:>11.2} s {:>4}/{:<2} {:>8.3}",
            m.method,
            m.isolation_pct,
            m.wrong_joint_cases,
            m.unisolated_cases,
            100.0 * m.detection_rate,
            m.detection_delay_s.mean,
            m.detection_delay_s.max,
            m.isolation_delay_s.mean,
            m.false_alarms,
            m.healthy_runs,
            m.alpha_abs_err_mean
        );
    }
    for m in &r.methods {
        let _ = writeln!(s, "\n{} per fault:", m.method);
        for f in &m.by_fault {
            let _ = writeln!(
                s,
                "  joint {} alpha {:.2}: isolated {:>2}/{:<2} detected {:>2}/{:<2} delay {:.3} s  |a^-a| {:.3}",
                f.joint, f.alpha, f.isolated, f.cases, f.detected, f.cases, f.detection_delay_s_mean, f.alpha_abs_err_mean
            );
        }
        let _ = writeln!(
            s,
            "  tracking after the fault (mean over {} cases; healthy runs: RMS {:.2e} rad):",
            m.cases, r.healthy_tracking_rms_rad
        );
        let _ = writeln!(
            s,
            "    {:<10} {:>10} {:>10} {:>10} {:>17} {:>17} {:>10}",
            "rule",
            "RMS mean",
            "RMS med.",
            "peak mean",
            "rec. band (s/no)",
            "rec. 0.01 (s/no)",
            "beats none"
        );
        for rule in FtcRule::ALL {
            let Some(t) = m.tracking_rms_after_fault_rad.get(rule.name()) else {
                continue;
            };
            let secs = |v: f64| {
                if v.is_finite() {
                    format!("{v:.2}")
                } else {
                    "-".into()
                }
            };
            let _ = writeln!(
                s,
                "    {:<10} {:>10.3e} {:>10.3e} {:>10.3e} {:>10}/{:<6} {:>10}/{:<6} {:>6}/{:<3}",
                rule.name(),
                t.rms_mean,
                t.rms_median,
                t.peak_mean,
                secs(t.recovery_s_mean),
                t.not_recovered,
                secs(t.recovery_fixed_s_mean),
                t.not_recovered_fixed,
                t.beats_none,
                t.cases
            );
        }
        let _ = writeln!(s, "  default scenario (eq. 10, f2 at 24 s, plant seed 1):");
        for d in &m.default_scenario {
            let opt = |v: Option<f64>| v.map(|v| format!("{v:.2}")).unwrap_or_else(|| "-".into());
            let _ = writeln!(
                s,
                "    {:<10} alarm {:>6} s, joint {}, isolated {:>6} s, a^ {:.3} (end {:.3}), RMS {:.3e} rad, peak {:.3e}",
                d.rule,
                opt(d.detection_t_s),
                d.isolated_joint,
                opt(d.isolation_t_s),
                d.alpha_hat_at_isolation,
                d.alpha_hat_end,
                d.rms_after_fault_rad,
                d.peak_after_fault_rad
            );
        }
    }
    let _ = writeln!(s, "\nwall time {:.1} s", r.wall_time_s);
    s
}
