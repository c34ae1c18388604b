//! The checks every receiver of a v3 sample applies: the v2 rules (layout version, finite and
//! plausible values) plus the joint count, which must be the receiver's and leave the unused
//! entries zero (a peer configured for another robot fails here by name, not by tracking
//! garbage).

use crate::samples_v3::{
    FdiSampleV3, GainsSampleV3, StateSampleV3, TorqueSampleV3, LAYOUT_VERSION_V3, MAX_JOINTS,
};
use crate::validate::{MAX_ANGLE, MAX_GAIN, MAX_RATE, MAX_TORQUE};
use crate::Header;

/// Why a v3 sample was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SampleErrorV3 {
    #[error("peer speaks layout version {got}, this process speaks {LAYOUT_VERSION_V3}")]
    LayoutVersion { got: u32 },
    #[error("sample has {got} joints, this process drives {want}")]
    Joints { got: u64, want: usize },
    #[error("field '{field}' of joint {joint} is not finite ({value})")]
    NotFinite {
        field: &'static str,
        joint: usize,
        value: f64,
    },
    #[error("field '{field}' of joint {joint} = {value} is outside the plausible range ±{limit}")]
    Absurd {
        field: &'static str,
        joint: usize,
        value: f64,
        limit: f64,
    },
    #[error("field '{field}' has {value} in unused entry {joint} (of a {joints}-joint sample)")]
    Unused {
        field: &'static str,
        joint: usize,
        joints: u64,
        value: f64,
    },
    #[error("rate {got} Hz, this process runs at {want} Hz")]
    Rate { got: f64, want: f64 },
}

fn header(h: &Header) -> Result<(), SampleErrorV3> {
    if h.layout_version != LAYOUT_VERSION_V3 {
        return Err(SampleErrorV3::LayoutVersion {
            got: h.layout_version,
        });
    }
    Ok(())
}

fn joints(got: u64, want: usize) -> Result<usize, SampleErrorV3> {
    if got as usize != want || want == 0 || want > MAX_JOINTS {
        return Err(SampleErrorV3::Joints { got, want });
    }
    Ok(want)
}

/// Joints 1..=n (1-based in errors, as a user names them) finite and within ±limit; the
/// entries after n zero.
fn array(
    field: &'static str,
    v: &[f64; MAX_JOINTS],
    n: usize,
    limit: f64,
) -> Result<(), SampleErrorV3> {
    for (j, &x) in v.iter().enumerate() {
        if j >= n {
            if x != 0.0 {
                return Err(SampleErrorV3::Unused {
                    field,
                    joint: j + 1,
                    joints: n as u64,
                    value: x,
                });
            }
            continue;
        }
        if !x.is_finite() {
            return Err(SampleErrorV3::NotFinite {
                field,
                joint: j + 1,
                value: x,
            });
        }
        if x.abs() > limit {
            return Err(SampleErrorV3::Absurd {
                field,
                joint: j + 1,
                value: x,
                limit,
            });
        }
    }
    Ok(())
}

/// A state sample for a receiver that drives `n` joints at `rate_hz`.
pub fn state(s: &StateSampleV3, n: usize, rate_hz: f64) -> Result<(), SampleErrorV3> {
    header(&s.header)?;
    let n = joints(s.joints, n)?;
    if s.rate_hz != rate_hz {
        return Err(SampleErrorV3::Rate {
            got: s.rate_hz,
            want: rate_hz,
        });
    }
    if !(s.t.is_finite() && s.t.abs() <= 1e9) {
        return Err(SampleErrorV3::NotFinite {
            field: "t",
            joint: 0,
            value: s.t,
        });
    }
    array("q", &s.q, n, MAX_ANGLE)?;
    array("qd", &s.qd, n, MAX_RATE)?;
    array("tau_cmd_prev", &s.tau_cmd_prev, n, MAX_TORQUE)?;
    array("tau_applied_prev", &s.tau_applied_prev, n, MAX_TORQUE)?;
    array("fault_alpha", &s.fault_alpha, n, 1.0)?;
    if s.safety_mode > 2 {
        return Err(SampleErrorV3::Absurd {
            field: "safety_mode",
            joint: 0,
            value: s.safety_mode as f64,
            limit: 2.0,
        });
    }
    Ok(())
}

pub fn torque(s: &TorqueSampleV3, n: usize) -> Result<(), SampleErrorV3> {
    header(&s.header)?;
    let n = joints(s.joints, n)?;
    array("tau", &s.tau, n, MAX_TORQUE)?;
    array("q_ref", &s.q_ref, n, MAX_ANGLE)?;
    Ok(())
}

pub fn gains(s: &GainsSampleV3, n: usize) -> Result<(), SampleErrorV3> {
    header(&s.header)?;
    let n = joints(s.joints, n)?;
    array("kp", &s.kp, n, MAX_GAIN)?;
    array("ki", &s.ki, n, MAX_GAIN)?;
    array("kv", &s.kv, n, MAX_GAIN)?;
    array("comp", &s.comp, n, 10.0)?;
    if !(0.0..=1.0).contains(&s.effort_margin) {
        return Err(SampleErrorV3::Absurd {
            field: "effort_margin",
            joint: 0,
            value: s.effort_margin,
            limit: 1.0,
        });
    }
    if let Some(j) = s.kp[..n]
        .iter()
        .chain(&s.ki[..n])
        .chain(&s.kv[..n])
        .position(|g| *g < 0.0)
    {
        return Err(SampleErrorV3::Absurd {
            field: ["kp", "ki", "kv"][j / n],
            joint: j % n + 1,
            value: [s.kp, s.ki, s.kv][j / n][j % n],
            limit: MAX_GAIN,
        });
    }
    if let Some(j) = s.comp[..n].iter().position(|c| *c < 1.0) {
        return Err(SampleErrorV3::Absurd {
            field: "comp",
            joint: j + 1,
            value: s.comp[j],
            limit: 10.0,
        });
    }
    Ok(())
}

pub fn fdi(s: &FdiSampleV3, n: usize) -> Result<(), SampleErrorV3> {
    header(&s.header)?;
    let n = joints(s.joints, n)?;
    array("r", &s.r, n, MAX_TORQUE)?;
    array("alpha_hat", &s.alpha_hat, n, 1.0)?;
    array("alpha_fit", &s.alpha_fit, n, 1.0)?;
    for (field, v, limit) in [
        ("payload_kg", s.payload_kg, 1e4),
        ("alarm_s", s.alarm_s, 1e9),
        ("payload_change_s", s.payload_change_s, 1e9),
    ] {
        if !v.is_finite() {
            return Err(SampleErrorV3::NotFinite {
                field,
                joint: 0,
                value: v,
            });
        }
        if v.abs() > limit {
            return Err(SampleErrorV3::Absurd {
                field,
                joint: 0,
                value: v,
                limit,
            });
        }
    }
    if s.isolated_joint as usize > n || s.alarm > 1 {
        return Err(SampleErrorV3::Absurd {
            field: if s.alarm > 1 {
                "alarm"
            } else {
                "isolated_joint"
            },
            joint: 0,
            value: f64::from(s.isolated_joint.max(s.alarm)),
            limit: n as f64,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samples_v3::header_v3;

    fn state7() -> StateSampleV3 {
        let mut s = StateSampleV3 {
            header: header_v3(3),
            rate_hz: 1000.0,
            joints: 7,
            t: 0.003,
            ..Default::default()
        };
        s.q[..7].copy_from_slice(&[0.1, -0.2, 0.3, -1.5, 0.0, 1.8, 0.7]);
        s
    }

    #[test]
    fn a_sane_state_passes() {
        assert_eq!(state(&state7(), 7, 1000.0), Ok(()));
    }

    #[test]
    fn another_robot_or_rate_or_version_is_refused_by_name() {
        let s = state7();
        assert_eq!(
            state(&s, 6, 1000.0).unwrap_err().to_string(),
            "sample has 7 joints, this process drives 6"
        );
        assert_eq!(
            state(&s, 7, 500.0).unwrap_err().to_string(),
            "rate 1000 Hz, this process runs at 500 Hz"
        );
        let mut v2 = s;
        v2.header.layout_version = 2;
        assert_eq!(
            state(&v2, 7, 1000.0),
            Err(SampleErrorV3::LayoutVersion { got: 2 })
        );
        let mut brake = s;
        brake.safety_mode = 3;
        assert!(matches!(
            state(&brake, 7, 1000.0),
            Err(SampleErrorV3::Absurd {
                field: "safety_mode",
                ..
            })
        ));
        let mut nine = s;
        nine.joints = 9;
        assert!(matches!(
            state(&nine, 9, 1000.0),
            Err(SampleErrorV3::Joints { got: 9, want: 9 })
        ));
    }

    #[test]
    fn each_array_field_is_checked_on_its_own() {
        type Field = fn(&mut StateSampleV3) -> &mut [f64; MAX_JOINTS];
        let fields: [(&str, Field); 5] = [
            ("q", |s| &mut s.q),
            ("qd", |s| &mut s.qd),
            ("tau_cmd_prev", |s| &mut s.tau_cmd_prev),
            ("tau_applied_prev", |s| &mut s.tau_applied_prev),
            ("fault_alpha", |s| &mut s.fault_alpha),
        ];
        for (name, f) in fields {
            let mut s = state7();
            f(&mut s)[6] = f64::NAN;
            let e = state(&s, 7, 1000.0).unwrap_err();
            assert!(
                matches!(e, SampleErrorV3::NotFinite { field, joint: 7, .. } if field == name),
                "{name}: {e}"
            );
            let mut s = state7();
            f(&mut s)[7] = 0.5;
            let e = state(&s, 7, 1000.0).unwrap_err();
            assert!(
                matches!(e, SampleErrorV3::Unused { field, joint: 8, .. } if field == name),
                "{name}: {e}"
            );
            let mut s = state7();
            f(&mut s)[0] = 2e6;
            assert!(
                matches!(state(&s, 7, 1000.0), Err(SampleErrorV3::Absurd { field, joint: 1, .. }) if field == name),
                "{name}"
            );
        }
    }

    #[test]
    fn torque_and_gains_checks() {
        let mut t = TorqueSampleV3 {
            header: header_v3(0),
            joints: 6,
            ..Default::default()
        };
        t.tau[5] = 12.0;
        assert_eq!(torque(&t, 6), Ok(()));
        t.q_ref[2] = f64::INFINITY;
        assert!(matches!(
            torque(&t, 6),
            Err(SampleErrorV3::NotFinite {
                field: "q_ref",
                joint: 3,
                ..
            })
        ));
        let mut g = GainsSampleV3 {
            header: header_v3(0),
            joints: 2,
            ..Default::default()
        };
        g.kp[..2].copy_from_slice(&[100.0, 100.0]);
        g.comp[..2].copy_from_slice(&[1.0, 1.0]);
        assert_eq!(gains(&g, 2), Ok(()));
        g.kv[1] = -1.0;
        assert_eq!(
            gains(&g, 2).unwrap_err().to_string(),
            "field 'kv' of joint 2 = -1 is outside the plausible range ±10000000"
        );
        g.kv[1] = 20.0;
        g.effort_margin = f64::NAN;
        assert!(gains(&g, 2).is_err());
        g.effort_margin = 0.9;
        g.comp[0] = 0.5;
        assert!(matches!(
            gains(&g, 2),
            Err(SampleErrorV3::Absurd {
                field: "comp",
                joint: 1,
                ..
            })
        ));
    }

    #[test]
    fn an_fdi_sample_names_a_joint_it_has() {
        let mut f = FdiSampleV3 {
            header: header_v3(5),
            joints: 7,
            alarm: 1,
            isolated_joint: 4,
            alarm_s: 5.009,
            payload_change_s: -1.0,
            ..Default::default()
        };
        f.alpha_hat[3] = 0.5;
        assert_eq!(fdi(&f, 7), Ok(()));
        f.isolated_joint = 8;
        assert!(matches!(
            fdi(&f, 7),
            Err(SampleErrorV3::Absurd {
                field: "isolated_joint",
                ..
            })
        ));
        f.isolated_joint = 4;
        f.alpha_hat[3] = 1.5;
        assert!(fdi(&f, 7).is_err());
        f.alpha_hat[3] = 0.5;
        f.alarm_s = f64::NAN;
        assert!(matches!(
            fdi(&f, 7),
            Err(SampleErrorV3::NotFinite {
                field: "alarm_s",
                ..
            })
        ));
    }
}
