//! Reference trajectories: each joint q_d,j(t) = A_j·sin or cos(ω_j·t + φ_j).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    Sin,
    Cos,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JointRef {
    pub shape: Shape,
    /// Amplitude (rad).
    pub amp: f64,
    /// Angular frequency (rad/s).
    pub omega: f64,
    /// Phase (rad).
    #[serde(default)]
    pub phase: f64,
}

impl JointRef {
    /// (q_d, q̇_d, q̈_d) at time t.
    #[inline]
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        let x = self.omega * t + self.phase;
        let (s, c) = x.sin_cos();
        let w = self.omega;
        match self.shape {
            Shape::Sin => (self.amp * s, self.amp * w * c, -self.amp * w * w * s),
            Shape::Cos => (self.amp * c, -self.amp * w * s, -self.amp * w * w * c),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    pub joints: [JointRef; 2],
}

/// Reference values of both joints at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reference {
    pub q: [f64; 2],
    pub qd: [f64; 2],
    pub qdd: [f64; 2],
}

/// The smallest |A| of [`Trajectory::family`] (rad): every trajectory moves the arm.
pub const FAMILY_MIN_AMPLITUDE: f64 = 0.3;

impl Trajectory {
    /// Eq. (10): q_d1 = 0.8·cos(t/2), q_d2 = 0.8·sin(t/2).
    pub fn eq10() -> Self {
        Self {
            joints: [
                JointRef {
                    shape: Shape::Cos,
                    amp: 0.8,
                    omega: 0.5,
                    phase: 0.0,
                },
                JointRef {
                    shape: Shape::Sin,
                    amp: 0.8,
                    omega: 0.5,
                    phase: 0.0,
                },
            ],
        }
    }

    #[inline]
    pub fn at(&self, t: f64) -> Reference {
        let (a, b) = (self.joints[0].eval(t), self.joints[1].eval(t));
        Reference {
            q: [a.0, b.0],
            qd: [a.1, b.1],
            qdd: [a.2, b.2],
        }
    }

    /// The protocol's seeded family (docs/FDI.md): |A| ≤ 1 rad (drawn in [0.3, 1] with a random sign,
    /// so that every trajectory moves the arm), ω in [0.2, 1.0] rad/s, φ in [0, 2π), sin or cos.
    pub fn family(seed: u64, count: usize) -> Vec<Trajectory> {
        Self::family_with_min_amplitude(seed, count, FAMILY_MIN_AMPLITUDE)
    }

    /// [`Trajectory::family`] with |A| drawn in [`min_amp`, 1] instead (0: the paper's text,
    /// "amplitudes between ±1"). The draws are the same in number and order, so the shapes,
    /// signs, ω and φ of trajectory i are those of `family`'s; only |A| is rescaled.
    pub fn family_with_min_amplitude(seed: u64, count: usize, min_amp: f64) -> Vec<Trajectory> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..count)
            .map(|_| Trajectory {
                joints: std::array::from_fn(|_| {
                    let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                    JointRef {
                        shape: if rng.random_bool(0.5) {
                            Shape::Sin
                        } else {
                            Shape::Cos
                        },
                        amp: sign * rng.random_range(min_amp..=1.0),
                        omega: rng.random_range(0.2..=1.0),
                        phase: rng.random_range(0.0..std::f64::consts::TAU),
                    }
                }),
            })
            .collect()
    }

    /// Parses "cos:0.8:0.5:0,sin:0.8:0.5:0" (shape:amp:omega[:phase] per joint).
    pub fn parse(s: &str) -> Result<Self, String> {
        let parts: Vec<&str> = s.split(',').collect();
        if parts.len() != 2 {
            return Err(format!(
                "trajectory '{s}' must name two joints, e.g. cos:0.8:0.5:0,sin:0.8:0.5:0"
            ));
        }
        let mut joints = [Self::eq10().joints[0]; 2];
        for (j, p) in parts.iter().enumerate() {
            let f: Vec<&str> = p.split(':').collect();
            if f.len() < 3 || f.len() > 4 {
                return Err(format!(
                    "joint {} reference '{p}' must be shape:amp:omega[:phase]",
                    j + 1
                ));
            }
            let shape = match f[0] {
                "sin" => Shape::Sin,
                "cos" => Shape::Cos,
                other => return Err(format!("unknown shape '{other}' (sin or cos)")),
            };
            let num = |x: &str, what: &str| {
                x.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| format!("{what} '{x}' of joint {} is not a number", j + 1))
            };
            joints[j] = JointRef {
                shape,
                amp: num(f[1], "amplitude")?,
                omega: num(f[2], "omega")?,
                phase: if f.len() == 4 {
                    num(f[3], "phase")?
                } else {
                    0.0
                },
            };
        }
        Ok(Self { joints })
    }

    /// The inverse of [`Trajectory::parse`], exact for f64 (shortest round-trip form).
    pub fn to_arg(&self) -> String {
        let j = |r: &JointRef| {
            let s = match r.shape {
                Shape::Sin => "sin",
                Shape::Cos => "cos",
            };
            format!("{s}:{:?}:{:?}:{:?}", r.amp, r.omega, r.phase)
        };
        format!("{},{}", j(&self.joints[0]), j(&self.joints[1]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq10_values_and_derivatives() {
        let r = Trajectory::eq10().at(2.0);
        assert!((r.q[0] - 0.8 * 1f64.cos()).abs() < 1e-15);
        assert!((r.q[1] - 0.8 * 1f64.sin()).abs() < 1e-15);
        // Derivatives against central differences.
        let h = 1e-5;
        let tr = Trajectory::eq10();
        for j in 0..2 {
            let fd = (tr.at(2.0 + h).q[j] - tr.at(2.0 - h).q[j]) / (2.0 * h);
            assert!((fd - r.qd[j]).abs() < 1e-8);
            let fdd = (tr.at(2.0 + h).qd[j] - tr.at(2.0 - h).qd[j]) / (2.0 * h);
            assert!((fdd - r.qdd[j]).abs() < 1e-8);
        }
    }

    #[test]
    fn family_is_seeded_and_within_the_protocol_ranges() {
        let a = Trajectory::family(7, 146);
        assert_eq!(a, Trajectory::family(7, 146));
        assert_ne!(a, Trajectory::family(8, 146));
        for t in &a {
            for j in &t.joints {
                assert!(j.amp.abs() <= 1.0 && j.amp.abs() >= 0.3);
                assert!((0.2..=1.0).contains(&j.omega));
                assert!((0.0..std::f64::consts::TAU).contains(&j.phase));
            }
        }
    }

    #[test]
    fn the_literal_family_differs_from_ours_in_the_amplitudes_only() {
        let ours = Trajectory::family(2024, 146);
        let lit = Trajectory::family_with_min_amplitude(2024, 146, 0.0);
        let mut below = 0;
        for (a, b) in ours.iter().zip(&lit) {
            for (x, y) in a.joints.iter().zip(&b.joints) {
                assert_eq!((x.shape, x.omega, x.phase), (y.shape, y.omega, y.phase));
                assert_eq!(x.amp.signum(), y.amp.signum());
                // The same uniform draw, mapped from [0.3, 1] onto [0, 1].
                let u = (x.amp.abs() - FAMILY_MIN_AMPLITUDE) / (1.0 - FAMILY_MIN_AMPLITUDE);
                assert!((y.amp.abs() - u).abs() < 1e-12, "{} vs {u}", y.amp);
                below += usize::from(y.amp.abs() < FAMILY_MIN_AMPLITUDE);
            }
        }
        // About 30 % of the 292 amplitudes fall below ours' floor.
        assert!((60..120).contains(&below), "{below}");
    }

    #[test]
    fn parse_round_trips_and_names_errors() {
        let t = Trajectory::family(3, 1)[0];
        assert_eq!(Trajectory::parse(&t.to_arg()).unwrap(), t);
        assert_eq!(
            Trajectory::parse("cos:0.8:0.5,sin:0.8:0.5").unwrap(),
            Trajectory::eq10()
        );
        assert!(Trajectory::parse("tan:1:1,sin:1:1")
            .unwrap_err()
            .contains("tan"));
        assert!(Trajectory::parse("cos:x:1,sin:1:1")
            .unwrap_err()
            .contains("amplitude"));
    }
}
