//! Per-joint targeting, used under the safety monitor: every joint the fdi isolates while its
//! alarm is up is a target with its own α̂, t_iso and update time. A later isolation of another
//! joint adds that joint (a second fault, or a first isolation that was wrong: the monitor's
//! independent check then refuses the wrong one), an α̂ that moves by more than
//! [`ALPHA_STEP`] is taken up, and a cleared alarm releases every joint. Nothing is locked in.
//!
//! The paper's rule (`crate::rule` without a guard) keeps its single-joint, once-only update.

use crate::rule::FtcRule;
use ipc_types::{FdiSample, DT, NO_TICK};

/// A change of a target joint's α̂ smaller than this is not re-applied (fdi noise).
pub const ALPHA_STEP: f64 = 0.05;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Target {
    alpha: f64,
    t_iso: f64,
    t_update: f64,
}

#[derive(Debug, Clone, Default)]
pub struct MultiTarget {
    t_det: Option<f64>,
    joints: [Option<Target>; 2],
    /// As in the single-joint rule: right after an fdi swap, the new fdi's "no alarm" is not a
    /// clear until it has alarmed itself.
    distrust_clear: bool,
}

impl MultiTarget {
    pub fn fdi_swapped(&mut self) {
        self.distrust_clear = self.joints.iter().any(Option::is_some);
    }

    /// The first target joint (1-based) and its α̂, for the report.
    pub fn isolation(&self) -> Option<(u32, f64)> {
        (0..2).find_map(|j| self.joints[j].map(|x| (j as u32 + 1, x.alpha)))
    }

    pub fn update(
        &mut self,
        t: f64,
        fdi: Option<&FdiSample>,
        period_s: Option<f64>,
        alpha_max: f64,
    ) {
        let Some(f) = fdi.filter(|f| f.valid == 1) else {
            return;
        };
        if f.alarm == 0 {
            if !self.distrust_clear {
                *self = Self::default();
            }
            return;
        }
        self.distrust_clear = false;
        let t_det = if f.detection_tick == NO_TICK {
            t
        } else {
            f.detection_tick as f64 * DT
        };
        self.t_det.get_or_insert(t_det);
        let Some(j) = (f.isolated_joint as usize)
            .checked_sub(1)
            .filter(|j| *j < 2)
        else {
            return;
        };
        let a = f.alpha_hat[j];
        if !a.is_finite() {
            return;
        }
        let a = a.clamp(0.0, alpha_max);
        match &mut self.joints[j] {
            None => {
                self.joints[j] = Some(Target {
                    alpha: a,
                    t_iso: t,
                    t_update: t,
                })
            }
            Some(x) => {
                let due = period_s.is_some_and(|p| t - x.t_update >= p - 1e-9);
                if due || (a - x.alpha).abs() > ALPHA_STEP {
                    x.alpha = a;
                    x.t_update = t;
                }
            }
        }
    }

    /// Gain and compensation targets per joint at time t under `rule` (1: baseline).
    pub fn targets(&self, rule: FtcRule, t: f64) -> ([f64; 2], [f64; 2]) {
        let mut k = [1.0; 2];
        let mut comp = [1.0; 2];
        for j in 0..2 {
            let Some(x) = self.joints[j] else { continue };
            let t_det = self.t_det.unwrap_or(x.t_iso);
            match rule {
                FtcRule::None => {}
                FtcRule::GsSudden => k[j] = 1.0 + x.alpha,
                FtcRule::Gs | FtcRule::GsIso => {
                    let t0 = if rule == FtcRule::Gs { t_det } else { x.t_iso };
                    k[j] = (1.0 + x.alpha * (1.0 - (-(t - t0)).exp())).min(1.0 + x.alpha);
                }
                FtcRule::Comp => comp[j] = 1.0 / (1.0 - x.alpha),
            }
        }
        (k, comp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Header;

    fn fdi(k: u64, alarm: bool, joint: u32, alpha: [f64; 2]) -> FdiSample {
        FdiSample {
            header: Header::new(k, 0),
            alarm: alarm as u32,
            isolated_joint: joint,
            alpha_hat: alpha,
            detection_tick: if alarm { k } else { NO_TICK },
            valid: 1,
            ..Default::default()
        }
    }

    #[test]
    fn a_second_isolated_joint_is_added_and_a_clear_releases_both() {
        let mut m = MultiTarget::default();
        m.update(1.0, Some(&fdi(100, true, 1, [0.5, 0.0])), None, 0.9);
        assert_eq!(m.targets(FtcRule::Comp, 1.0).1, [2.0, 1.0]);
        m.update(5.0, Some(&fdi(500, true, 2, [0.5, 0.2])), None, 0.9);
        let c = m.targets(FtcRule::Comp, 5.0).1;
        assert_eq!(c[0], 2.0);
        assert!((c[1] - 1.25).abs() < 1e-12);
        m.update(9.0, Some(&fdi(900, false, 0, [0.0; 2])), None, 0.9);
        assert_eq!(m.targets(FtcRule::Comp, 9.0), ([1.0; 2], [1.0; 2]));
    }

    #[test]
    fn an_alpha_hat_that_moves_is_taken_up_and_fdi_noise_is_not() {
        let mut m = MultiTarget::default();
        m.update(1.0, Some(&fdi(100, true, 1, [0.30, 0.0])), None, 0.9);
        m.update(1.5, Some(&fdi(150, true, 1, [0.34, 0.0])), None, 0.9);
        assert_eq!(m.isolation(), Some((1, 0.30)));
        m.update(2.0, Some(&fdi(200, true, 1, [0.60, 0.0])), None, 0.9);
        assert_eq!(m.isolation(), Some((1, 0.60)));
        // Clipped at alpha_max; a NaN is ignored.
        m.update(2.5, Some(&fdi(250, true, 1, [f64::NAN, 0.0])), None, 0.9);
        m.update(3.0, Some(&fdi(300, true, 1, [2.0, 0.0])), None, 0.9);
        assert_eq!(m.isolation(), Some((1, 0.9)));
    }

    #[test]
    fn after_a_swap_silence_is_not_a_clear_until_the_new_fdi_alarms() {
        let mut m = MultiTarget::default();
        m.update(1.0, Some(&fdi(100, true, 2, [0.0, 0.4])), None, 0.9);
        m.fdi_swapped();
        m.update(2.0, Some(&fdi(200, false, 0, [0.0; 2])), None, 0.9);
        assert_eq!(m.isolation(), Some((2, 0.4)));
        m.update(3.0, Some(&fdi(300, true, 0, [0.0; 2])), None, 0.9);
        m.update(4.0, Some(&fdi(400, false, 0, [0.0; 2])), None, 0.9);
        assert_eq!(m.isolation(), None);
    }
}
