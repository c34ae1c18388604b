//! Checks every receiver applies before trusting a sample: a peer of another layout version, a
//! non-finite or absurd value, a repeated or out-of-order tick. A rejected sample is counted by the
//! receiver and never used.

use crate::{
    guard, FdiSample, GainsSample, GuardEventSample, Header, StateSample, TorqueSample, JOINTS,
    LAYOUT_VERSION,
};

/// Why a sample was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SampleError {
    #[error("peer speaks layout version {got}, this process speaks {LAYOUT_VERSION}")]
    LayoutVersion { got: u32 },
    #[error("field '{field}' is not finite ({value})")]
    NotFinite { field: &'static str, value: f64 },
    #[error("field '{field}' = {value} is outside the plausible range ±{limit}")]
    Absurd {
        field: &'static str,
        value: f64,
        limit: f64,
    },
    #[error("tick {got} repeats or precedes the last accepted tick {last}")]
    OutOfOrder { got: u64, last: u64 },
    #[error("field '{field}' = {value} is invalid")]
    Invalid { field: &'static str, value: u64 },
}

/// Plausibility limits: far beyond anything the 1 kg / 1 m arm does under control, but small enough
/// to catch garbage and unit mistakes.
pub const MAX_ANGLE: f64 = 1e3;
pub const MAX_RATE: f64 = 1e4;
pub const MAX_TORQUE: f64 = 1e6;
pub const MAX_GAIN: f64 = 1e7;

fn header(h: &Header) -> Result<(), SampleError> {
    if h.layout_version != LAYOUT_VERSION {
        return Err(SampleError::LayoutVersion {
            got: h.layout_version,
        });
    }
    Ok(())
}

fn finite(field: &'static str, v: &[f64], limit: f64) -> Result<(), SampleError> {
    for &x in v {
        if !x.is_finite() {
            return Err(SampleError::NotFinite { field, value: x });
        }
        if x.abs() > limit {
            return Err(SampleError::Absurd {
                field,
                value: x,
                limit,
            });
        }
    }
    Ok(())
}

pub fn state(s: &StateSample) -> Result<(), SampleError> {
    header(&s.header)?;
    finite("t", &[s.t], 1e9)?;
    finite("q", &s.q, MAX_ANGLE)?;
    finite("qd", &s.qd, MAX_RATE)?;
    finite("tau_cmd_prev", &s.tau_cmd_prev, MAX_TORQUE)?;
    finite("tau_applied_prev", &s.tau_applied_prev, MAX_TORQUE)?;
    finite("fault_alpha", &s.fault_alpha, 1.0)?;
    finite("q_true", &s.q_true, MAX_ANGLE)?;
    finite("qd_true", &s.qd_true, MAX_RATE)?;
    Ok(())
}

pub fn torque(s: &TorqueSample) -> Result<(), SampleError> {
    header(&s.header)?;
    finite("tau", &s.tau, MAX_TORQUE)?;
    finite("q_ref", &s.q_ref, MAX_ANGLE)?;
    finite("qd_ref", &s.qd_ref, MAX_RATE)?;
    Ok(())
}

pub fn fdi(s: &FdiSample) -> Result<(), SampleError> {
    header(&s.header)?;
    finite("r_q", &s.r_q, MAX_ANGLE)?;
    finite("r_qd", &s.r_qd, MAX_RATE)?;
    finite("r_q_dot", &s.r_q_dot, MAX_RATE)?;
    finite("f_hat", &s.f_hat, MAX_TORQUE)?;
    finite("alpha_hat", &s.alpha_hat, 10.0)?;
    if s.isolated_joint > 2 {
        return Err(SampleError::Invalid {
            field: "isolated_joint",
            value: s.isolated_joint as u64,
        });
    }
    Ok(())
}

pub fn gains(s: &GainsSample) -> Result<(), SampleError> {
    header(&s.header)?;
    finite("kp", &s.kp, MAX_GAIN)?;
    finite("ki", &s.ki, MAX_GAIN)?;
    finite("kv", &s.kv, MAX_GAIN)?;
    finite("comp", &s.comp, 100.0)?;
    for &c in &s.comp {
        if c < 1.0 {
            return Err(SampleError::Absurd {
                field: "comp",
                value: c,
                limit: 1.0,
            });
        }
    }
    Ok(())
}

/// Plausibility limit of a guard decision's figure (an α̂, a deficit, an error in rad or a
/// compensation factor: all small numbers).
pub const MAX_GUARD_VALUE: f64 = 1e6;

/// A decision of the safety monitor: a joint of the arm, a known verdict with a reason that goes
/// with it (and the joint whose error grew, for that reason only), a finite time and a figure
/// that is finite or NaN (no figure). Several decisions may share a tick (one per joint), so
/// receivers order them by `seq`, not by a [`TickOrder`].
pub fn guard_event(s: &GuardEventSample) -> Result<(), SampleError> {
    header(&s.header)?;
    finite("t", &[s.t], 1e9)?;
    if !(1..=JOINTS as u32).contains(&s.joint) {
        return Err(SampleError::Invalid {
            field: "joint",
            value: s.joint as u64,
        });
    }
    if !guard::VERDICTS.iter().any(|(v, _)| *v == s.verdict) {
        return Err(SampleError::Invalid {
            field: "verdict",
            value: s.verdict as u64,
        });
    }
    if !guard::reason_fits(s.verdict, s.reason) {
        return Err(SampleError::Invalid {
            field: "reason",
            value: s.reason as u64,
        });
    }
    let joint_ok = if s.reason == guard::ERROR_GREW {
        (1..=JOINTS as u32).contains(&s.reason_joint)
    } else {
        s.reason_joint == 0
    };
    if !joint_ok {
        return Err(SampleError::Invalid {
            field: "reason_joint",
            value: s.reason_joint as u64,
        });
    }
    if !s.value.is_nan() {
        finite("value", &[s.value], MAX_GUARD_VALUE)?;
    }
    Ok(())
}

/// Tracks the last accepted tick of one stream and refuses repeats and reordering.
#[derive(Debug, Clone, Copy, Default)]
pub struct TickOrder {
    last: Option<u64>,
}

impl TickOrder {
    pub fn accept(&mut self, tick: u64) -> Result<(), SampleError> {
        if let Some(last) = self.last {
            if tick <= last {
                return Err(SampleError::OutOfOrder { got: tick, last });
            }
        }
        self.last = Some(tick);
        Ok(())
    }

    /// Forgets the stream's history (its producer restarted).
    pub fn reset(&mut self) {
        self.last = None;
    }

    pub fn last(&self) -> Option<u64> {
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_nan_inf_absurd_and_other_versions() {
        let mut s = StateSample {
            header: Header::new(3, 0),
            ..Default::default()
        };
        assert!(state(&s).is_ok());
        s.q[1] = f64::NAN;
        assert!(matches!(
            state(&s),
            Err(SampleError::NotFinite { field: "q", .. })
        ));
        s.q[1] = 1e9;
        assert!(matches!(
            state(&s),
            Err(SampleError::Absurd { field: "q", .. })
        ));
        s.q[1] = 0.0;
        s.qd[0] = f64::INFINITY;
        assert!(state(&s).is_err());
        s.qd[0] = 0.0;
        // The ground truth rides along into the recording, so it is checked too.
        s.qd_true[1] = f64::NAN;
        assert!(matches!(
            state(&s),
            Err(SampleError::NotFinite {
                field: "qd_true",
                ..
            })
        ));
        s.qd_true[1] = 0.0;
        s.header.layout_version = 99;
        let e = state(&s).unwrap_err();
        assert!(e.to_string().contains("layout version 99"));
    }

    #[test]
    fn refuses_repeated_and_reordered_ticks() {
        let mut o = TickOrder::default();
        assert!(o.accept(1).is_ok());
        assert!(o.accept(2).is_ok());
        assert!(matches!(o.accept(2), Err(SampleError::OutOfOrder { .. })));
        assert!(o.accept(1).is_err());
        assert!(o.accept(5).is_ok());
    }

    #[test]
    fn gains_compensation_below_one_is_refused() {
        let g = GainsSample {
            header: Header::new(0, 0),
            comp: [0.5, 1.0],
            ..Default::default()
        };
        assert!(gains(&g).is_err());
    }

    #[test]
    fn torque_and_fdi_samples_are_checked_field_by_field() {
        let t = TorqueSample {
            header: Header::new(1, 0),
            tau: [MAX_TORQUE, -MAX_TORQUE],
            ..Default::default()
        };
        // The limit itself is plausible: only beyond it is absurd.
        assert_eq!(torque(&t), Ok(()));
        let bad = TorqueSample {
            tau: [0.0, f64::NEG_INFINITY],
            ..t
        };
        assert!(matches!(
            torque(&bad),
            Err(SampleError::NotFinite { field: "tau", .. })
        ));
        let other = TorqueSample {
            header: Header {
                layout_version: LAYOUT_VERSION + 1,
                ..t.header
            },
            ..t
        };
        assert!(matches!(
            torque(&other),
            Err(SampleError::LayoutVersion { .. })
        ));

        let f = FdiSample {
            header: Header::new(1, 0),
            alpha_hat: [10.0, -10.0],
            isolated_joint: 2,
            ..Default::default()
        };
        assert_eq!(fdi(&f), Ok(()));
        for joint in [0, 1] {
            assert_eq!(
                fdi(&FdiSample {
                    isolated_joint: joint,
                    ..f
                }),
                Ok(())
            );
        }
        assert_eq!(
            fdi(&FdiSample {
                isolated_joint: 3,
                ..f
            }),
            Err(SampleError::Invalid {
                field: "isolated_joint",
                value: 3
            })
        );
        assert!(matches!(
            fdi(&FdiSample {
                alpha_hat: [10.5, 0.0],
                ..f
            }),
            Err(SampleError::Absurd {
                field: "alpha_hat",
                ..
            })
        ));
    }

    #[test]
    fn gains_at_the_limits_are_accepted() {
        let g = GainsSample {
            header: Header::new(0, 0),
            kp: [MAX_GAIN; 2],
            comp: [1.0, 100.0],
            ..Default::default()
        };
        assert_eq!(gains(&g), Ok(()));
        assert!(gains(&GainsSample {
            kp: [MAX_GAIN * 1.01, 0.0],
            ..g
        })
        .is_err());
    }

    #[test]
    fn a_reset_stream_accepts_any_tick_again() {
        let mut o = TickOrder::default();
        assert_eq!(o.last(), None);
        o.accept(7).unwrap();
        assert_eq!(o.last(), Some(7));
        assert!(o.accept(3).is_err());
        // The refused tick is not remembered.
        assert_eq!(o.last(), Some(7));
        o.reset();
        assert_eq!(o.last(), None);
        assert_eq!(o.accept(0), Ok(()));
        assert_eq!(o.last(), Some(0));
    }

    /// One field's check, driven directly: each element at ±limit is accepted, one ulp beyond
    /// is `Absurd` and NaN / ±∞ are `NotFinite`, every error naming this field (in the variant
    /// and in its message), so a dropped check, a wrong limit or a swapped name fails here.
    fn field_is_checked<S: Copy>(
        base: S,
        check: fn(&S) -> Result<(), SampleError>,
        field: &'static str,
        limit: f64,
        set: fn(&mut S, usize, f64),
    ) {
        assert_eq!(check(&base), Ok(()), "{field}: the base sample is valid");
        let beyond = |x: f64| f64::from_bits(x.to_bits() + 1); // one ulp further from 0
        for i in 0..2 {
            for v in [limit, -limit, 0.0] {
                let mut s = base;
                set(&mut s, i, v);
                assert_eq!(check(&s), Ok(()), "{field}[{i}] = {v} is in range");
            }
            for v in [beyond(limit), beyond(-limit)] {
                let mut s = base;
                set(&mut s, i, v);
                let e = check(&s).unwrap_err();
                assert_eq!(
                    e,
                    SampleError::Absurd {
                        field,
                        value: v,
                        limit
                    },
                    "{field}[{i}] = {v}"
                );
                assert!(e.to_string().contains(&format!("'{field}'")), "{e}");
            }
            for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut s = base;
                set(&mut s, i, v);
                let e = check(&s).unwrap_err();
                assert!(
                    matches!(e, SampleError::NotFinite { field: f, .. } if f == field),
                    "{field}[{i}] = {v}: {e:?}"
                );
                assert!(e.to_string().contains(&format!("'{field}'")), "{e}");
            }
        }
    }

    #[test]
    fn every_state_field_is_checked_against_its_own_limit_and_named() {
        let base = StateSample {
            header: Header::new(1, 0),
            ..Default::default()
        };
        let c = state;
        field_is_checked(base, c, "t", 1e9, |s, _, v| s.t = v);
        field_is_checked(base, c, "q", MAX_ANGLE, |s, i, v| s.q[i] = v);
        field_is_checked(base, c, "qd", MAX_RATE, |s, i, v| s.qd[i] = v);
        field_is_checked(base, c, "tau_cmd_prev", MAX_TORQUE, |s, i, v| {
            s.tau_cmd_prev[i] = v
        });
        field_is_checked(base, c, "tau_applied_prev", MAX_TORQUE, |s, i, v| {
            s.tau_applied_prev[i] = v
        });
        field_is_checked(base, c, "fault_alpha", 1.0, |s, i, v| s.fault_alpha[i] = v);
        field_is_checked(base, c, "q_true", MAX_ANGLE, |s, i, v| s.q_true[i] = v);
        field_is_checked(base, c, "qd_true", MAX_RATE, |s, i, v| s.qd_true[i] = v);
    }

    #[test]
    fn every_torque_field_is_checked_against_its_own_limit_and_named() {
        let base = TorqueSample {
            header: Header::new(1, 0),
            ..Default::default()
        };
        let c = torque;
        field_is_checked(base, c, "tau", MAX_TORQUE, |s, i, v| s.tau[i] = v);
        field_is_checked(base, c, "q_ref", MAX_ANGLE, |s, i, v| s.q_ref[i] = v);
        field_is_checked(base, c, "qd_ref", MAX_RATE, |s, i, v| s.qd_ref[i] = v);
    }

    #[test]
    fn every_fdi_field_is_checked_against_its_own_limit_and_named() {
        let base = FdiSample {
            header: Header::new(1, 0),
            ..Default::default()
        };
        let c = fdi;
        field_is_checked(base, c, "r_q", MAX_ANGLE, |s, i, v| s.r_q[i] = v);
        field_is_checked(base, c, "r_qd", MAX_RATE, |s, i, v| s.r_qd[i] = v);
        field_is_checked(base, c, "r_q_dot", MAX_RATE, |s, i, v| s.r_q_dot[i] = v);
        field_is_checked(base, c, "f_hat", MAX_TORQUE, |s, i, v| s.f_hat[i] = v);
        field_is_checked(base, c, "alpha_hat", 10.0, |s, i, v| s.alpha_hat[i] = v);
    }

    #[test]
    fn every_gains_field_is_checked_against_its_own_limit_and_named() {
        // comp is also bounded below by 1 (no compensation weakens a joint), so its base is 1
        // and its negative side is covered by `gains_compensation_below_one_is_refused`.
        let base = GainsSample {
            header: Header::new(1, 0),
            comp: [1.0; 2],
            ..Default::default()
        };
        let c = gains;
        field_is_checked(base, c, "kp", MAX_GAIN, |s, i, v| s.kp[i] = v);
        field_is_checked(base, c, "ki", MAX_GAIN, |s, i, v| s.ki[i] = v);
        field_is_checked(base, c, "kv", MAX_GAIN, |s, i, v| s.kv[i] = v);
        for i in 0..2 {
            let mut s = base;
            s.comp[i] = 100.0;
            assert_eq!(gains(&s), Ok(()));
            s.comp[i] = f64::from_bits(100f64.to_bits() + 1);
            assert!(
                matches!(gains(&s), Err(SampleError::Absurd { field: "comp", limit, .. }) if limit == 100.0)
            );
            s.comp[i] = f64::NAN;
            assert!(matches!(
                gains(&s),
                Err(SampleError::NotFinite { field: "comp", .. })
            ));
            s.comp[i] = f64::from_bits(1f64.to_bits() - 1);
            let e = gains(&s).unwrap_err();
            assert!(
                matches!(e, SampleError::Absurd { field: "comp", limit, .. } if limit == 1.0),
                "{e:?}"
            );
            assert!(e.to_string().contains("'comp'"), "{e}");
        }
    }

    fn a_guard_event() -> GuardEventSample {
        GuardEventSample {
            header: Header::new(771, 0),
            state_stamp_ns: 5,
            t: 7.71,
            joint: 1,
            verdict: guard::ALLOWED,
            reason: guard::PLAUSIBLE,
            reason_joint: 0,
            value: 0.49,
            seq: 2,
        }
    }

    #[test]
    fn every_verdict_reason_pair_the_monitor_gives_is_accepted_and_no_other() {
        let base = a_guard_event();
        assert_eq!(guard_event(&base), Ok(()));
        for (v, _) in guard::VERDICTS {
            for r in 0..=guard::REASONS.len() as u32 + 1 {
                let s = GuardEventSample {
                    verdict: v,
                    reason: r,
                    reason_joint: u32::from(r == guard::ERROR_GREW) * 2,
                    ..base
                };
                let want = if guard::reason_fits(v, r) {
                    Ok(())
                } else {
                    Err(SampleError::Invalid {
                        field: "reason",
                        value: r as u64,
                    })
                };
                assert_eq!(guard_event(&s), want, "verdict {v}, reason {r}");
            }
        }
        for v in [0, 6, u32::MAX] {
            assert_eq!(
                guard_event(&GuardEventSample { verdict: v, ..base }),
                Err(SampleError::Invalid {
                    field: "verdict",
                    value: v as u64
                })
            );
        }
        // An all-zero sample (a peer that forgot to fill it) names its first bad field.
        let zero = GuardEventSample {
            header: Header::new(0, 0),
            ..Default::default()
        };
        let e = guard_event(&zero).unwrap_err();
        assert_eq!(
            e,
            SampleError::Invalid {
                field: "joint",
                value: 0
            }
        );
        assert!(e.to_string().contains("'joint'"), "{e}");
    }

    #[test]
    fn a_guard_events_joints_time_and_figure_are_checked() {
        let base = a_guard_event();
        for j in [0, 3] {
            assert_eq!(
                guard_event(&GuardEventSample { joint: j, ..base }),
                Err(SampleError::Invalid {
                    field: "joint",
                    value: j as u64
                })
            );
        }
        assert_eq!(guard_event(&GuardEventSample { joint: 2, ..base }), Ok(()));
        // The joint whose error grew: 1 or 2 with that reason, 0 with any other.
        let grew = GuardEventSample {
            verdict: guard::REVERTED,
            reason: guard::ERROR_GREW,
            reason_joint: 2,
            ..base
        };
        assert_eq!(guard_event(&grew), Ok(()));
        for rj in [0, 3] {
            assert_eq!(
                guard_event(&GuardEventSample {
                    reason_joint: rj,
                    ..grew
                }),
                Err(SampleError::Invalid {
                    field: "reason_joint",
                    value: rj as u64
                })
            );
        }
        assert_eq!(
            guard_event(&GuardEventSample {
                reason_joint: 1,
                ..base
            }),
            Err(SampleError::Invalid {
                field: "reason_joint",
                value: 1
            })
        );
        // NaN is "no figure" (a veto without torque enough to estimate α̂); ±∞ and absurd
        // figures are refused, the limit itself is not.
        assert_eq!(
            guard_event(&GuardEventSample {
                value: f64::NAN,
                ..base
            }),
            Ok(())
        );
        for v in [MAX_GUARD_VALUE, -MAX_GUARD_VALUE] {
            assert_eq!(guard_event(&GuardEventSample { value: v, ..base }), Ok(()));
        }
        for v in [f64::INFINITY, f64::NEG_INFINITY] {
            assert!(matches!(
                guard_event(&GuardEventSample { value: v, ..base }),
                Err(SampleError::NotFinite { field: "value", .. })
            ));
        }
        assert!(matches!(
            guard_event(&GuardEventSample {
                value: MAX_GUARD_VALUE * 2.0,
                ..base
            }),
            Err(SampleError::Absurd { field: "value", .. })
        ));
        for t in [f64::NAN, f64::INFINITY] {
            assert!(matches!(
                guard_event(&GuardEventSample { t, ..base }),
                Err(SampleError::NotFinite { field: "t", .. })
            ));
        }
        assert!(matches!(
            guard_event(&GuardEventSample { t: 2e9, ..base }),
            Err(SampleError::Absurd { field: "t", .. })
        ));
        let other = GuardEventSample {
            header: Header {
                layout_version: LAYOUT_VERSION + 1,
                ..base.header
            },
            ..base
        };
        assert!(matches!(
            guard_event(&other),
            Err(SampleError::LayoutVersion { .. })
        ));
    }
}
