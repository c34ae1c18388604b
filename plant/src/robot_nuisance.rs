//! Events on the n-joint arm that are not actuator faults (issue 25): an encoder outlier, a
//! contact force at the tip, friction that drifts as the joints warm up. Each is off unless
//! configured, so a run without them is the plain plant's to the bit.
//!
//! - An [`EncoderSpike`] corrupts one sample of one joint's measured position: the arm does not
//!   move, the controller and the diagnosis read a wrong angle for one tick.
//! - A [`TipContact`] is a force at the tip frame's origin (root frame) acting on the true arm
//!   through the tip's linear Jacobian, τ_ext = J_v(q)ᵀF, at every RK4 stage's q.
//! - A [`FrictionDrift`] scales the URDF's viscous and Coulomb friction by
//!   1 + change·s(t/over_s), s the smoothstep 3x² − 2x³ clamped to [0, 1]: a warm-up that starts
//!   and ends without a jump in friction or in its rate.

/// One sample of joint `joint`'s measured position off by `rad`, at the tick whose time is
/// `at_s` (rounded to the nearest tick).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncoderSpike {
    /// 0-based joint index along the chain.
    pub joint: usize,
    pub rad: f64,
    pub at_s: f64,
}

/// A force (N, root frame) at the tip frame's origin over [start_s, start_s + duration_s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipContact {
    pub force: [f64; 3],
    pub start_s: f64,
    pub duration_s: f64,
}

/// The friction's relative change reached at `over_s` (−0.3: 30 % less), smoothly from 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionDrift {
    pub change: f64,
    pub over_s: f64,
}

/// Every nuisance of a run (all empty: none).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Nuisances {
    pub spikes: Vec<EncoderSpike>,
    pub contacts: Vec<TipContact>,
    pub friction_drift: Option<FrictionDrift>,
}

fn num(s: &str, what: &str, bad: &dyn Fn() -> String) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| bad())?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("{}: {what} {v} is not finite", bad()))
    }
}

impl EncoderSpike {
    /// `JOINT:MRAD@T`, the joint 1-based and the size in mrad (e.g. `2:3.5@6`).
    pub fn parse(s: &str) -> Result<Self, String> {
        let bad = || format!("encoder spike '{s}' is not JOINT:MRAD@T (e.g. 2:3.5@6)");
        let (jm, t) = s.split_once('@').ok_or_else(bad)?;
        let (j, m) = jm.split_once(':').ok_or_else(bad)?;
        let joint: usize = j.parse().ok().filter(|j| *j >= 1).ok_or_else(bad)?;
        Ok(Self {
            joint: joint - 1,
            rad: num(m, "size", &bad)? * 1e-3,
            at_s: num(t, "time", &bad)?,
        })
    }

    /// The inverse of [`Self::parse`].
    pub fn to_arg(&self) -> String {
        format!("{}:{:?}@{:?}", self.joint + 1, self.rad * 1e3, self.at_s)
    }
}

impl TipContact {
    /// `FX,FY,FZ@T:DUR` in N and s (e.g. `0,0,-20@6:0.2`).
    pub fn parse(s: &str) -> Result<Self, String> {
        let bad = || format!("contact '{s}' is not FX,FY,FZ@T:DUR_S (e.g. 0,0,-20@6:0.2)");
        let (f, td) = s.split_once('@').ok_or_else(bad)?;
        let (t, d) = td.split_once(':').ok_or_else(bad)?;
        let parts: Vec<&str> = f.split(',').collect();
        if parts.len() != 3 {
            return Err(bad());
        }
        let mut force = [0.0; 3];
        for (o, p) in force.iter_mut().zip(parts) {
            *o = num(p, "force", &bad)?;
        }
        Ok(Self {
            force,
            start_s: num(t, "start", &bad)?,
            duration_s: num(d, "duration", &bad)?,
        })
    }

    pub fn to_arg(&self) -> String {
        let [x, y, z] = self.force;
        format!("{x:?},{y:?},{z:?}@{:?}:{:?}", self.start_s, self.duration_s)
    }
}

impl FrictionDrift {
    /// `CHANGE@OVER_S` (e.g. `-0.3@12`: 30 % less friction 12 s in).
    pub fn parse(s: &str) -> Result<Self, String> {
        let bad = || format!("friction drift '{s}' is not CHANGE@OVER_S (e.g. -0.3@12)");
        let (c, t) = s.split_once('@').ok_or_else(bad)?;
        Ok(Self {
            change: num(c, "change", &bad)?,
            over_s: num(t, "time", &bad)?,
        })
    }

    pub fn to_arg(&self) -> String {
        format!("{:?}@{:?}", self.change, self.over_s)
    }

    /// The friction's factor at time t.
    #[inline]
    pub fn scale(&self, t: f64) -> f64 {
        let x = (t / self.over_s).clamp(0.0, 1.0);
        1.0 + self.change * x * x * (3.0 - 2.0 * x)
    }
}

impl Nuisances {
    pub fn is_empty(&self) -> bool {
        self.spikes.is_empty() && self.contacts.is_empty() && self.friction_drift.is_none()
    }

    /// Refuses what no arm could do: a joint the robot does not have, a non-finite value, a
    /// negative time, a contact of no duration, friction drifting below zero.
    pub fn check(&self, n: usize, robot: &str) -> Result<(), String> {
        let time = |t: f64| t.is_finite() && t >= 0.0;
        for s in &self.spikes {
            if s.joint >= n {
                return Err(format!(
                    "encoder spike on joint {}: the robot '{robot}' has joints 1..={n}",
                    s.joint + 1
                ));
            }
            if !s.rad.is_finite() || !time(s.at_s) {
                return Err(format!(
                    "encoder spike on joint {}: {} rad at {} s is not a finite size at a time ≥ 0",
                    s.joint + 1,
                    s.rad,
                    s.at_s
                ));
            }
        }
        for c in &self.contacts {
            if !c.force.iter().all(|f| f.is_finite()) {
                return Err(format!(
                    "contact at {} s: force {:?} N is not finite",
                    c.start_s, c.force
                ));
            }
            if !time(c.start_s) {
                return Err(format!(
                    "contact: start {} s is not a finite time ≥ 0",
                    c.start_s
                ));
            }
            if !(c.duration_s.is_finite() && c.duration_s > 0.0) {
                return Err(format!(
                    "contact at {} s: duration {} s is not a positive time",
                    c.start_s, c.duration_s
                ));
            }
        }
        if let Some(d) = self.friction_drift {
            if !(d.change.is_finite() && d.change > -1.0) {
                return Err(format!(
                    "friction drift: change {} is not finite and above −1 (friction cannot \
                     become negative)",
                    d.change
                ));
            }
            if !(d.over_s.is_finite() && d.over_s > 0.0) {
                return Err(format!(
                    "friction drift: {} s is not a positive time",
                    d.over_s
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_arguments_parse_and_print_back() {
        let s = EncoderSpike::parse("2:3.5@6").unwrap();
        assert_eq!((s.joint, s.at_s), (1, 6.0));
        assert!((s.rad - 3.5e-3).abs() < 1e-18);
        let c = TipContact::parse("0,-1.5,20@6:0.2").unwrap();
        assert_eq!(c.force, [0.0, -1.5, 20.0]);
        assert_eq!(TipContact::parse(&c.to_arg()).unwrap(), c);
        let d = FrictionDrift::parse("-0.3@12").unwrap();
        assert_eq!(FrictionDrift::parse(&d.to_arg()).unwrap(), d);
        assert_eq!(d.scale(0.0), 1.0);
        assert!((d.scale(6.0) - 0.85).abs() < 1e-15);
        assert!((d.scale(20.0) - 0.7).abs() < 1e-15);
        for bad in ["2:3.5", "0:1@1", "x:1@1", "2:nan@1", "2:1@inf"] {
            assert!(EncoderSpike::parse(bad).is_err(), "{bad}");
        }
        for bad in ["0,0@1:1", "0,0,1@1", "0,0,nan@1:0.1", "a,0,0@1:0.1"] {
            assert!(TipContact::parse(bad).is_err(), "{bad}");
        }
        let e = EncoderSpike::parse("2:nan@1").unwrap_err();
        assert!(e.contains("not finite"), "{e}");
    }

    #[test]
    fn what_no_arm_could_do_is_refused_naming_it() {
        let n = |spikes, contacts, friction_drift| Nuisances {
            spikes,
            contacts,
            friction_drift,
        };
        let spike = |joint, rad, at_s| vec![EncoderSpike { joint, rad, at_s }];
        let e = n(spike(7, 1e-3, 1.0), vec![], None)
            .check(7, "panda")
            .unwrap_err();
        assert!(e.contains("joint 8") && e.contains("1..=7"), "{e}");
        assert!(n(spike(1, 1e-3, -1.0), vec![], None)
            .check(7, "panda")
            .is_err());
        let contact = |duration_s| {
            vec![TipContact {
                force: [0.0, 0.0, 10.0],
                start_s: 1.0,
                duration_s,
            }]
        };
        let e = n(vec![], contact(-0.1), None)
            .check(7, "panda")
            .unwrap_err();
        assert!(e.contains("duration -0.1"), "{e}");
        assert!(n(vec![], contact(0.0), None).check(7, "panda").is_err());
        let drift = |change, over_s| Some(FrictionDrift { change, over_s });
        assert!(n(vec![], vec![], drift(-1.0, 10.0))
            .check(7, "panda")
            .is_err());
        assert!(n(vec![], vec![], drift(-0.3, 0.0))
            .check(7, "panda")
            .is_err());
        assert!(n(vec![], vec![], drift(f64::NAN, 1.0))
            .check(7, "panda")
            .is_err());
        assert!(n(spike(6, 5e-3, 2.0), contact(0.5), drift(-0.3, 12.0))
            .check(7, "panda")
            .is_ok());
    }
}
