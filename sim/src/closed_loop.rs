//! The whole closed loop in one process: the same step functions the processes run, called in
//! the order the lockstep clock imposes on them, with no IPC in between.
//!
//! Tick k: the plant's state k → the controller's torque k (with the gains in force from k) →
//! the fdi's output k (from state k and torque k − 1) → the supervisor's decision (gains for k + 1,
//! fault commands ahead of time) → the plant integrates [t_k, t_{k+1}] with torque k.

use controller::{ControllerCore, Gains};
use fdi::{no_torque, Diagnoser};
use ftc::{FtcConfig, FtcSupervisor, Scenario};
use ipc_types::{FdiSample, GainsSample, StateSample, TorqueSample, DT};
use plant::{PlantConfig, PlantSim};

/// Everything that happened in one tick.
#[derive(Debug, Clone, Copy)]
pub struct TickRecord {
    pub state: StateSample,
    pub torque: TorqueSample,
    pub fdi: Option<FdiSample>,
    pub gains: GainsSample,
}

#[derive(Debug, Clone)]
pub struct LoopConfig {
    pub plant: PlantConfig,
    pub gains: Gains,
    pub ftc: FtcConfig,
    pub scenario: Scenario,
    /// Ticks whose torque sample is lost on its way (a late or dropped sample, not a fault):
    /// the plant holds its last command over the interval, and neither the fdi nor the
    /// supervisor sees the sample.
    pub lost_torques: Vec<u64>,
}

impl LoopConfig {
    /// The paper's default scenario with the given plant seed and rule.
    pub fn paper(seed: u64, ftc: ftc::FtcRule) -> Self {
        let gains = Gains::damped();
        Self {
            plant: PlantConfig {
                uncertainty_seed: seed,
                ..Default::default()
            },
            gains,
            ftc: FtcConfig::new(ftc, gains),
            scenario: Scenario::paper_default(),
            lost_torques: Vec::new(),
        }
    }

    pub fn ticks(&self) -> u64 {
        (self.scenario.duration / DT).round() as u64
    }
}

/// Runs `cfg` for its scenario's duration, calling `on_tick` with each tick's record.
pub fn run(
    cfg: &LoopConfig,
    fdi: Option<&mut dyn Diagnoser>,
    mut on_tick: impl FnMut(&TickRecord),
) {
    run_observed(cfg, fdi, |r, _| on_tick(r))
}

/// As [`run`], with the supervisor's FTC state machine handed to `on_tick` after each tick (its
/// safety monitor's decisions, the isolation it acts on).
pub fn run_observed(
    cfg: &LoopConfig,
    mut fdi: Option<&mut dyn Diagnoser>,
    mut on_tick: impl FnMut(&TickRecord, &mut FtcSupervisor),
) {
    let mut plant = PlantSim::new(cfg.plant);
    let mut ctrl = ControllerCore::new(cfg.plant.arm, cfg.scenario.trajectory, cfg.gains);
    let mut sup = FtcSupervisor::new(cfg.ftc, cfg.scenario.faults.clone());
    let mut prev = no_torque();
    for k in 0..cfg.ticks() {
        let state = plant.state_sample();
        let torque = ctrl.step(&state);
        let out = fdi.as_mut().map(|d| d.step(&state, &prev));
        let lost = cfg.lost_torques.contains(&k);
        let gains = sup.on_tick(&state, (!lost).then_some(&torque), out.as_ref());
        ctrl.offer_gains(&gains);
        // Commands go out after tick k is decided, before the plant integrates [t_k, t_{k+1}]:
        // the order the supervisor process keeps too.
        sup.due_faults(state.t + DT, |c| {
            let _ = plant.schedule_command(&c);
        });
        on_tick(
            &TickRecord {
                state,
                torque,
                fdi: out,
                gains,
            },
            &mut sup,
        );
        plant.advance((!lost).then_some(torque.tau));
        prev = if lost { no_torque() } else { torque };
    }
}

/// RMS of the tracking error over both joints within [t0, t1).
#[derive(Debug, Default, Clone, Copy)]
pub struct RmsWindow {
    pub t0: f64,
    pub t1: f64,
    sum: f64,
    n: u64,
    pub peak: f64,
}

impl RmsWindow {
    pub fn new(t0: f64, t1: f64) -> Self {
        Self {
            t0,
            t1,
            ..Default::default()
        }
    }

    pub fn add(&mut self, r: &TickRecord) {
        let t = r.state.t;
        if t + 1e-9 < self.t0 || t + 1e-9 >= self.t1 {
            return;
        }
        for j in 0..2 {
            let e = r.torque.q_ref[j] - r.state.q[j];
            self.sum += e * e;
            self.peak = self.peak.max(e.abs());
        }
        self.n += 2;
    }

    pub fn rms(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            (self.sum / self.n as f64).sqrt()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ftc::FaultSpec;
    use ftc::FtcRule;

    /// Healthy and faulty RMS of the default scenario under the given gains.
    fn tracking(gains: Gains, faults: Vec<FaultSpec>) -> (f64, f64) {
        let mut cfg = LoopConfig::paper(1, FtcRule::None);
        cfg.gains = gains;
        cfg.ftc.base = gains;
        cfg.scenario.faults = faults;
        let mut healthy = RmsWindow::new(5.0, 24.0);
        let mut after = RmsWindow::new(24.0, 48.0);
        run(&cfg, None, |r| {
            healthy.add(r);
            after.add(r);
        });
        (healthy.rms(), after.rms())
    }

    /// Measured 2.07e-4 rad over 5–24 s of eq. (10) with ±5 % uncertainty and the damped gains
    /// (README, docs/CONTROL.md); the bound is +20 % for other platforms' libm. The literal reading
    /// of the paper's gains (1.2e-1 measured) must stay far worse.
    #[test]
    fn healthy_tracking_of_eq10_with_uncertainty_is_near_perfect() {
        let (healthy, _) = tracking(Gains::damped(), vec![]);
        assert!(healthy < 2.5e-4, "healthy RMS {healthy}");
        // The literal reading of the paper's gains is far worse: the preset stays reproducible.
        let (literal, _) = tracking(Gains::paper_literal(), vec![]);
        assert!(
            literal > 5.0 * healthy,
            "literal {literal} vs damped {healthy}"
        );
    }

    #[test]
    fn f2_without_ftc_makes_the_post_fault_error_measurably_larger() {
        let (_, healthy_after) = tracking(Gains::damped(), vec![]);
        let (_, faulty_after) = tracking(Gains::damped(), Scenario::paper_default().faults);
        assert!(
            faulty_after > 1.5 * healthy_after,
            "after-fault RMS {faulty_after} vs healthy {healthy_after}"
        );
    }

    /// The paper's scenario (f2 at 24 s, compensating FTC) with the ideal plant, pinned as an
    /// FNV-1a hash over every tick's state and torque bits recorded before the plant profiles
    /// existed: the ideal plant and the fault path must stay the paper's, bit for bit.
    #[test]
    fn ideal_paper_run_matches_the_recorded_trajectory() {
        let cfg = LoopConfig::paper(1, FtcRule::Comp);
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        run(&cfg, None, |r| {
            for x in r.state.q.iter().chain(&r.state.qd).chain(&r.torque.tau) {
                h = (h ^ x.to_bits()).wrapping_mul(0x0100_0000_01b3);
            }
        });
        assert_eq!(h, 0xe91f_ec0b_7c38_373c);
    }

    #[test]
    fn every_fault_family_reaches_the_plant_as_specified() {
        let mut cfg = LoopConfig::paper(2, FtcRule::None);
        cfg.scenario.duration = 30.0;
        cfg.scenario.faults = vec![
            FaultSpec::incipient(10.0, 1, 0.3, 4.0),
            FaultSpec::intermittent(20.0, 2, 0.6, 2.0, 0.25),
        ];
        let mut checked = 0;
        run(&cfg, None, |r| {
            let t = r.state.t;
            let a1 = if t < 10.0 {
                0.0
            } else {
                (0.3 * (t - 10.0) / 4.0).min(0.3)
            };
            let a2 = if t + 1e-9 >= 20.0 && (t - 20.0 + 1e-9).rem_euclid(2.0) < 0.5 {
                0.6
            } else {
                0.0
            };
            assert!((r.state.fault_alpha[0] - a1).abs() < 1e-12, "t {t}");
            assert_eq!(r.state.fault_alpha[1], a2, "t {t}");
            checked += 1;
        });
        assert_eq!(checked, 3000);
    }

    /// The realistic plant under the paper's controller: the loop still tracks (the measurements
    /// are what it sees, the nominal model is what it knows), worse than on the ideal plant.
    #[test]
    fn the_realistic_plant_is_tracked_on_measurements_with_a_nominal_model() {
        let rms = |profile: plant::PlantProfile| {
            let mut cfg = LoopConfig::paper(1, FtcRule::None);
            cfg.scenario.faults.clear();
            cfg.plant.profile = profile;
            let mut healthy = RmsWindow::new(5.0, 48.0);
            let mut truth = 0.0;
            let mut n = 0.0;
            run(&cfg, None, |r| {
                healthy.add(r);
                if r.state.t >= 5.0 {
                    for j in 0..2 {
                        truth += (r.torque.q_ref[j] - r.state.q_true[j]).powi(2);
                    }
                    n += 2.0;
                }
            });
            (healthy.rms(), (truth / n).sqrt())
        };
        let (ideal, ideal_true) = rms(plant::PlantProfile::ideal());
        let (real, real_true) = rms(plant::PlantProfile::realistic());
        // Measured: ideal 1.9e-4 rad, realistic 2.3e-3 rad (true error within 0.01 % of it);
        // bound +30 % over the realistic figure.
        assert_eq!(ideal, ideal_true);
        assert!(real < 3.0e-3, "realistic RMS {real}");
        assert!(real > 3.0 * ideal, "realistic {real} vs ideal {ideal}");
        assert!(real_true != real && (real_true / real - 1.0).abs() < 0.05);
    }

    #[test]
    fn closed_loop_is_deterministic() {
        let cfg = LoopConfig::paper(3, FtcRule::None);
        let mut a = vec![];
        let mut b = vec![];
        run(&cfg, None, |r| a.push(r.state.q));
        run(&cfg, None, |r| b.push(r.state.q));
        assert_eq!(a, b);
        assert_eq!(a.len(), 4800);
    }
}
