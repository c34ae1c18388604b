//! The supervisor's own evidence against the fdi's word, for any serial arm: whatever publishes
//! on `NS/fdi` may be a third party's process, or wrong. The supervisor runs its own momentum
//! observer on the states it already receives (the shipped one, on the nominal model), and an
//! isolation of joint j may act only while that observer sees a deficit on j: its residual r_j
//! left the healthy band within the last `hold_s`, and it has not isolated another joint itself.
//! A real loss keeps r_j ≈ −α·τ_j outside the band except where τ_j passes through zero (hence
//! the hold); a wrong joint's residual stays inside it.
//!
//! Pure and allocation-free: one call per tick, in process or in a supervisor.

use fdi::robot_observer::RobotDiagnosis;
use robot::MAX_JOINTS;

#[derive(Debug, Clone)]
pub struct OwnCheck {
    n: usize,
    bands: [(f64, f64); MAX_JOINTS],
    hold_s: f64,
    /// When each joint's own residual was last outside its band (s).
    outside_at: [Option<f64>; MAX_JOINTS],
    vetoed_ticks: u64,
    first_veto: Option<(f64, usize)>,
}

impl OwnCheck {
    /// `bands`: the own observer's healthy band per joint (low, high), as it was fitted.
    pub fn new(bands: &[(f64, f64)], hold_s: f64) -> Result<Self, String> {
        let n = bands.len();
        if n == 0 || n > MAX_JOINTS {
            return Err(format!("{n} bands: 1 to {MAX_JOINTS} joints"));
        }
        if !(hold_s.is_finite() && hold_s >= 0.0) {
            return Err(format!("hold {hold_s} s is not a time"));
        }
        let mut b = [(0.0, 0.0); MAX_JOINTS];
        b[..n].copy_from_slice(bands);
        Ok(Self {
            n,
            bands: b,
            hold_s,
            outside_at: [None; MAX_JOINTS],
            vetoed_ticks: 0,
            first_veto: None,
        })
    }

    /// The own observer's output of the latest tick, at time `t`.
    pub fn observe(&mut self, t: f64, own: &RobotDiagnosis) {
        for j in 0..self.n {
            let (lo, hi) = self.bands[j];
            if own.r[j] < lo || own.r[j] > hi {
                self.outside_at[j] = Some(t);
            }
        }
    }

    /// The fdi's diagnosis `d` at time `t`, with its isolation dropped where the own observer
    /// (`own`, the same tick's) shows no deficit on that joint.
    pub fn check(&mut self, t: f64, d: &RobotDiagnosis, own: &RobotDiagnosis) -> RobotDiagnosis {
        let Some(j) = d.isolated.filter(|_| d.alarm) else {
            return *d;
        };
        let recent = self.outside_at[j].is_some_and(|s| t - s <= self.hold_s + 1e-9);
        let elsewhere = own.alarm && own.isolated.is_some_and(|i| i != j);
        if recent && !elsewhere {
            return *d;
        }
        self.vetoed_ticks += 1;
        self.first_veto.get_or_insert((t, j));
        let mut out = *d;
        out.isolated = None;
        out.alpha_hat = [0.0; MAX_JOINTS];
        out.alpha_fit = [0.0; MAX_JOINTS];
        out
    }

    /// Ticks an isolation was vetoed, and the first veto (time s, 0-based joint).
    pub fn vetoes(&self) -> (u64, Option<(f64, usize)>) {
        (self.vetoed_ticks, self.first_veto)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn diag(isolated: Option<usize>, r: &[f64]) -> RobotDiagnosis {
        let mut d = RobotDiagnosis {
            alarm: isolated.is_some(),
            alarm_s: isolated.map(|_| 1.0),
            isolated,
            ..Default::default()
        };
        d.r[..r.len()].copy_from_slice(r);
        if let Some(j) = isolated {
            d.alpha_hat[j] = 0.5;
            d.alpha_fit[j] = 0.99;
        }
        d
    }

    #[test]
    fn an_isolation_acts_only_while_the_own_residual_of_that_joint_is_out_of_band() {
        let mut c = OwnCheck::new(&[(-1.0, 1.0), (-1.0, 1.0), (-1.0, 1.0)], 0.5).unwrap();
        let fdi_says_2 = diag(Some(2), &[0.0; 3]);
        // Own residual of joint 3 out of band: the fdi's word stands.
        let own = diag(None, &[0.1, 0.2, -4.0]);
        c.observe(1.0, &own);
        assert_eq!(c.check(1.0, &fdi_says_2, &own), fdi_says_2);
        // Back in band (τ through zero) for less than the hold: still stands.
        let quiet = diag(None, &[0.1, 0.2, -0.3]);
        c.observe(1.4, &quiet);
        assert_eq!(c.check(1.4, &fdi_says_2, &quiet), fdi_says_2);
        // In band for longer than the hold: vetoed, α̂ and fit with it.
        c.observe(1.6, &quiet);
        let v = c.check(1.6, &fdi_says_2, &quiet);
        assert_eq!(
            (v.isolated, v.alarm, v.alpha_hat[2], v.alpha_fit[2]),
            (None, true, 0.0, 0.0)
        );
        assert_eq!(c.vetoes(), (1, Some((1.6, 2))));
    }

    #[test]
    fn a_wrong_joint_is_vetoed_when_the_own_observer_isolated_another() {
        let mut c = OwnCheck::new(&[(-1.0, 1.0); 7], 0.5).unwrap();
        // A loss on joint 4 (index 3) moves joint 5's residual out of band too (coupling), but
        // the own observer isolated joint 4: the liar's joint 5 does not act, the truth does.
        let own = diag(Some(3), &[0.0, 0.0, 0.0, -9.0, 1.5, 0.0, 0.0]);
        c.observe(3.2, &own);
        assert_eq!(c.check(3.2, &diag(Some(4), &[0.0; 7]), &own).isolated, None);
        let truth = diag(Some(3), &[0.0; 7]);
        assert_eq!(c.check(3.2, &truth, &own), truth);
        // Nothing isolated, nothing to check.
        let healthy = diag(None, &[0.0; 7]);
        assert_eq!(c.check(3.3, &healthy, &own), healthy);
        assert_eq!(c.vetoes().0, 1);
    }

    #[test]
    fn bad_settings_are_refused() {
        assert!(OwnCheck::new(&[], 0.5).is_err());
        assert!(OwnCheck::new(&[(-1.0, 1.0)], f64::NAN).is_err());
    }
}
