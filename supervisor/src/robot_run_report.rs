//! What `supervisor robot run` reports: report.json's figures from the samples the run kept,
//! and the text summary it prints. Computed once the run is over, from the samples alone, so
//! that a lockstep run and the in-process loop agree on every figure.

use crate::robot_setup::{tracking_table, Setup};
use ipc_types::samples_v3::MAX_JOINTS;
use ipc_types::{FdiSampleV3, StateSampleV3, TorqueSampleV3};
use node::cli::Clock;
use node::signals;
use plant::robot_process::period_ns;
use serde::Serialize;
use sim::robot_loop::{DiagnosisRun, Tracking, TrackingAcc};
use std::fmt::Write as _;

#[derive(Debug, Serialize)]
pub(crate) struct Percentiles {
    pub(crate) p50: f64,
    pub(crate) p99: f64,
    pub(crate) max: f64,
}

pub(crate) fn percentiles_us(v: &mut [u64]) -> Option<Percentiles> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable();
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
    Some(Percentiles {
        p50: at(0.5),
        p99: at(0.99),
        max: at(1.0),
    })
}

#[derive(Debug, Serialize)]
pub(crate) struct JointReport {
    pub(crate) name: String,
    pub(crate) rms_before_rad: f64,
    pub(crate) rms_after_rad: Option<f64>,
    pub(crate) peak_error_rad: f64,
    pub(crate) tau_peak: f64,
    pub(crate) effort_limit: Option<f64>,
}

#[derive(Debug, Serialize)]
pub(crate) struct Report {
    pub(crate) robot: String,
    pub(crate) urdf_crc32: String,
    pub(crate) joints: usize,
    pub(crate) rate_hz: f64,
    pub(crate) clock: &'static str,
    pub(crate) duration_s: f64,
    pub(crate) ticks: u64,
    pub(crate) ticks_seen: u64,
    pub(crate) torques_seen: u64,
    pub(crate) deadline_misses: u64,
    /// Ticks over which the plant held the last torque, and braked, for want of a torque.
    pub(crate) ticks_holding: u64,
    pub(crate) ticks_braking: u64,
    pub(crate) split_s: Option<f64>,
    pub(crate) settle_s: f64,
    pub(crate) per_joint: Vec<JointReport>,
    /// wake − deadline of every tick (µs): realtime only.
    pub(crate) tick_jitter_us: Option<Percentiles>,
    /// Publish of state k → receipt of torque k, as the plant saw it (µs).
    pub(crate) round_trip_us: Option<Percentiles>,
    pub(crate) plant_compute_us: Option<Percentiles>,
    pub(crate) controller_compute_us: Option<Percentiles>,
    /// With an fdi: publish of state k → receipt of the diagnosis of k (µs).
    pub(crate) state_to_fdi_us: Option<Percentiles>,
    pub(crate) fdi_compute_us: Option<Percentiles>,
    pub(crate) diagnosis: Option<DiagnosisReport>,
    /// With `--swap-at`: when the second fdi joined and took over.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) swap: Option<crate::robot_swap::SwapReport>,
    /// With an fdi: ticks with no diagnosis to act on (the fdi dead, starting or warming up
    /// after a restart; the compensation in force held).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) fdi_missing_ticks: Option<u64>,
    /// Every restart of a dead fdi.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub(crate) restarts: Vec<crate::robot_restart::RestartRecord>,
    pub(crate) wall_s: f64,
    /// "duration", or "signal N" when an operator stopped the run.
    pub(crate) ended_by: String,
}

#[derive(Debug, Serialize)]
pub(crate) struct Isolation {
    pub(crate) t_s: f64,
    /// 1-based.
    pub(crate) joint: usize,
    pub(crate) name: String,
    pub(crate) alpha_hat: f64,
    pub(crate) fit_r2: f64,
}

#[derive(Debug, Serialize)]
pub(crate) struct DiagnosisReport {
    pub(crate) fitted_on: String,
    pub(crate) fdi_samples_seen: u64,
    pub(crate) alarms_s: Vec<f64>,
    pub(crate) isolations: Vec<Isolation>,
    pub(crate) payload_changes: Vec<(f64, f64)>,
    pub(crate) comp_peak: Option<Vec<f64>>,
    pub(crate) guard_held_ticks: Option<u64>,
    pub(crate) guard_bounded_joint_ticks: Option<u64>,
    /// With `--guard` and a third party's fdi: ticks an isolation was vetoed by the
    /// supervisor's own observer, and the first veto (s, 1-based joint).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) own_check_vetoed_ticks: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) own_check_first_veto: Option<(f64, usize)>,
}

pub(crate) fn diagnosis_report(
    setup: &Setup,
    d: &DiagnosisRun,
    fitted_on: String,
    fdis: &[FdiSampleV3],
) -> DiagnosisReport {
    let comp = setup.cfg.comp;
    DiagnosisReport {
        fitted_on,
        fdi_samples_seen: fdis.len() as u64,
        alarms_s: d.alarms_s.clone(),
        isolations: d
            .isolations
            .iter()
            .zip(&d.fits)
            .map(|(&(t_s, j, alpha_hat), &(fit_r2, _))| Isolation {
                t_s,
                joint: j + 1,
                name: setup.robot.joints()[j].name.clone(),
                alpha_hat,
                fit_r2,
            })
            .collect(),
        payload_changes: d.payload_changes.clone(),
        comp_peak: comp.map(|_| d.comp_peak.clone()),
        guard_held_ticks: comp.and_then(|c| c.guard).map(|_| d.guard_ticks.0),
        guard_bounded_joint_ticks: comp.and_then(|c| c.guard).map(|_| d.guard_ticks.1),
        own_check_vetoed_ticks: None,
        own_check_first_veto: None,
    }
}

pub(crate) fn figures(
    setup: &Setup,
    clock: Clock,
    ticks: u64,
    states: &[StateSampleV3],
    torques: &[TorqueSampleV3],
    wall_s: f64,
) -> Report {
    let (robot, cfg) = (&setup.robot, &setup.cfg);
    let n = robot.dof();
    let (mut before, mut after) = (TrackingAcc::new(), TrackingAcc::new());
    let mut e = [0.0; MAX_JOINTS];
    for s in states {
        for (j, e) in e[..n].iter_mut().enumerate() {
            *e = cfg.trajectory.eval(j, s.t).0 - s.q[j];
        }
        if s.t >= cfg.settle_s {
            match cfg.split_s {
                Some(sp) if s.t >= sp => after.add(&e[..n]),
                _ => before.add(&e[..n]),
            }
        }
    }
    let (b, af): (Tracking, Tracking) = (before.done(n), after.done(n));
    let mut tau_peak = vec![0.0f64; n];
    for t in torques {
        for (p, tau) in tau_peak.iter_mut().zip(&t.tau[..n]) {
            *p = p.max(tau.abs());
        }
    }
    let realtime = clock == Clock::Realtime;
    let mut jitter: Vec<u64> = states
        .iter()
        .map(|s| s.wake_ns.saturating_sub(s.deadline_ns))
        .collect();
    let mut rtt: Vec<u64> = states
        .iter()
        .skip(1)
        .map(|s| s.rtt_prev_ns)
        .filter(|r| *r > 0)
        .collect();
    let mut plant_c: Vec<u64> = states.iter().skip(1).map(|s| s.compute_ns).collect();
    let mut ctl_c: Vec<u64> = torques.iter().map(|t| t.compute_ns).collect();
    Report {
        robot: robot.name().to_string(),
        urdf_crc32: format!("{:08x}", robot.urdf_crc32()),
        joints: n,
        rate_hz: cfg.plant.rate_hz,
        clock: clock.as_str(),
        duration_s: cfg.duration_s,
        ticks,
        ticks_seen: states.len() as u64,
        torques_seen: torques.len() as u64,
        deadline_misses: states.last().map_or(0, |s| s.deadline_misses),
        ticks_holding: states.iter().filter(|s| s.safety_mode == 1).count() as u64,
        ticks_braking: states.iter().filter(|s| s.safety_mode == 2).count() as u64,
        split_s: cfg.split_s,
        settle_s: cfg.settle_s,
        per_joint: robot
            .joints()
            .iter()
            .enumerate()
            .map(|(j, info)| JointReport {
                name: info.name.clone(),
                rms_before_rad: b.rms[j],
                rms_after_rad: cfg.split_s.map(|_| af.rms[j]),
                peak_error_rad: b.peak[j].max(af.peak.get(j).copied().unwrap_or(0.0)),
                tau_peak: tau_peak[j],
                effort_limit: info.effort_limit,
            })
            .collect(),
        tick_jitter_us: if realtime {
            percentiles_us(&mut jitter)
        } else {
            None
        },
        round_trip_us: percentiles_us(&mut rtt),
        plant_compute_us: percentiles_us(&mut plant_c),
        controller_compute_us: percentiles_us(&mut ctl_c),
        state_to_fdi_us: None,
        fdi_compute_us: None,
        diagnosis: None,
        swap: None,
        fdi_missing_ticks: None,
        restarts: Vec::new(),
        wall_s,
        ended_by: match signals::termination_signal() {
            Some(sig) => format!("signal {sig}"),
            None => "duration".into(),
        },
    }
}

pub(crate) fn render(setup: &Setup, r: &Report) -> String {
    let (robot, cfg) = (&setup.robot, &setup.cfg);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "robot run: {} ({} joints), {} Hz, {} clock, {} of {} ticks seen, {} deadline misses{}, \
         ±{} % uncertainty",
        robot.name(),
        r.joints,
        r.rate_hz,
        r.clock,
        r.ticks_seen,
        r.ticks,
        r.deadline_misses,
        if r.ticks_holding + r.ticks_braking > 0 {
            format!(
                " (last torque held {} ticks, braked {})",
                r.ticks_holding, r.ticks_braking
            )
        } else {
            String::new()
        },
        100.0 * cfg.plant.uncertainty_bound
    );
    let before = Tracking {
        rms: r.per_joint.iter().map(|j| j.rms_before_rad).collect(),
        ..Default::default()
    };
    let after = Tracking {
        rms: r
            .per_joint
            .iter()
            .map(|j| j.rms_after_rad.unwrap_or(0.0))
            .collect(),
        ..Default::default()
    };
    let peak: Vec<f64> = r.per_joint.iter().map(|j| j.tau_peak).collect();
    s += &tracking_table(robot, cfg, &before, &after, &peak);
    let line = |s: &mut String, what: &str, p: &Option<Percentiles>| {
        if let Some(p) = p {
            let _ = writeln!(
                s,
                "  {what:<22} p50 {:>8.1} µs  p99 {:>8.1} µs  max {:>8.1} µs",
                p.p50, p.p99, p.max
            );
        }
    };
    line(&mut s, "tick jitter", &r.tick_jitter_us);
    line(&mut s, "state → torque", &r.round_trip_us);
    line(&mut s, "plant compute", &r.plant_compute_us);
    line(&mut s, "controller compute", &r.controller_compute_us);
    line(&mut s, "state → fdi", &r.state_to_fdi_us);
    line(&mut s, "fdi compute", &r.fdi_compute_us);
    let _ = writeln!(
        s,
        "  {:.2} s of wall time for {} s simulated (period {} µs)",
        r.wall_s,
        r.duration_s,
        period_ns(r.rate_hz) as f64 / 1e3
    );
    for x in &r.restarts {
        let _ = writeln!(
            s,
            "  fdi restarted: {} at tick {}, answering again after {}",
            x.reason,
            x.tick,
            x.recovery_ms
                .map_or("(never)".into(), |ms| format!("{ms:.0} ms")),
        );
    }
    if let Some(m) = r.fdi_missing_ticks.filter(|&m| m > 0) {
        let _ = writeln!(
            s,
            "  {m} ticks without a diagnosis to act on (the compensation in force held)"
        );
    }
    if let Some(sw) = &r.swap {
        let dt = 1.0 / r.rate_hz;
        let _ = match (sw.join_tick, sw.switch_tick) {
            (Some(j), Some(k)) => writeln!(
                s,
                "  fdi swap (requested at {} s): the second fdi joined at {:.3} s (tick {j}), \
                 answered from {:.3} s (tick {k}) after {} warm-up outputs; {} of {} ticks \
                 answered, each by one of the two",
                sw.requested_s,
                j as f64 * dt,
                k as f64 * dt,
                sw.warmup_outputs,
                r.diagnosis.as_ref().map_or(0, |d| d.fdi_samples_seen),
                r.ticks
            ),
            _ => writeln!(
                s,
                "  fdi swap (requested at {} s): never joined",
                sw.requested_s
            ),
        };
    }
    s
}
