//! Eq. (3) for any serial arm: computed-torque PID on the nominal robot model,
//! τ = M(q)(q̈_d + Kv·ė + Kp·e + Ki·∫e) + h(q, q̇), evaluated as one RNEA call (RNEA(q, q̇, a) is
//! exactly M(q)a + h(q, q̇)), with per-joint gains and a per-joint reference
//! q_d,j(t) = home_j + A_j·sin or cos(ω_j·t + φ_j).
//!
//! Pure and allocation-free after construction, like the two-link law in [`crate::law`].

// The loops index several per-joint arrays by joint number.
#![allow(clippy::needless_range_loop)]

use crate::law::Gains;
use crate::trajectory::{JointRef, Shape};
use robot::{JointKind, Robot, Workspace, MAX_JOINTS};

/// Bound on |∫e| (rad·s), as in the two-link law: it only stops a held arm winding up.
const INTEGRAL_LIMIT: f64 = 5.0;

/// A reference per joint around a home pose.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotTrajectory {
    pub home: Vec<f64>,
    pub joints: Vec<JointRef>,
}

impl RobotTrajectory {
    /// Parses one `shape:amp:omega[:phase]` per joint (`sin:0.3:1.0`, `cos:0.2:0.5:1.57`), or
    /// `hold` for a joint that stays at home.
    pub fn parse(home: &[f64], specs: &[&str]) -> Result<Self, String> {
        if specs.len() != home.len() {
            return Err(format!(
                "{} trajectory entries for {} joints",
                specs.len(),
                home.len()
            ));
        }
        let joints = specs
            .iter()
            .enumerate()
            .map(|(i, s)| parse_joint(s).map_err(|e| format!("joint {}: {e}", i + 1)))
            .collect::<Result<_, _>>()?;
        Ok(Self {
            home: home.to_vec(),
            joints,
        })
    }

    /// Refuses a reference that leaves a joint's limits, naming the joint and the limit.
    pub fn check_limits(&self, robot: &Robot) -> Result<(), String> {
        if self.home.len() != robot.dof() {
            return Err(format!(
                "the trajectory has {} joints, the robot '{}' {}",
                self.home.len(),
                robot.name(),
                robot.dof()
            ));
        }
        for (i, (j, (home, r))) in robot
            .joints()
            .iter()
            .zip(self.home.iter().zip(&self.joints))
            .enumerate()
        {
            if j.kind == JointKind::Continuous {
                continue;
            }
            let (lo, hi) = (home - r.amp.abs(), home + r.amp.abs());
            if lo < j.lower {
                return Err(format!(
                    "joint {} ('{}'): the reference reaches {lo:.4}, below the lower limit {}",
                    i + 1,
                    j.name,
                    j.lower
                ));
            }
            if hi > j.upper {
                return Err(format!(
                    "joint {} ('{}'): the reference reaches {hi:.4}, above the upper limit {}",
                    i + 1,
                    j.name,
                    j.upper
                ));
            }
        }
        Ok(())
    }

    /// (q_d, q̇_d, q̈_d) of joint `j` at time t.
    #[inline]
    pub fn eval(&self, j: usize, t: f64) -> (f64, f64, f64) {
        let (q, qd, qdd) = self.joints[j].eval(t);
        (self.home[j] + q, qd, qdd)
    }
}

fn parse_joint(s: &str) -> Result<JointRef, String> {
    if s == "hold" {
        return Ok(JointRef {
            shape: Shape::Sin,
            amp: 0.0,
            omega: 0.0,
            phase: 0.0,
        });
    }
    let parts: Vec<&str> = s.split(':').collect();
    let shape = match parts.first() {
        Some(&"sin") => Shape::Sin,
        Some(&"cos") => Shape::Cos,
        _ => return Err(format!("'{s}' is not shape:amp:omega[:phase] or hold")),
    };
    if !(3..=4).contains(&parts.len()) {
        return Err(format!("'{s}' is not shape:amp:omega[:phase]"));
    }
    let num = |k: usize, what: &str| -> Result<f64, String> {
        let v: f64 = parts[k]
            .parse()
            .map_err(|_| format!("{what} '{}' in '{s}' is not a number", parts[k]))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(format!("{what} in '{s}' is not finite"))
        }
    };
    Ok(JointRef {
        shape,
        amp: num(1, "amplitude")?,
        omega: num(2, "omega")?,
        phase: if parts.len() == 4 {
            num(3, "phase")?
        } else {
            0.0
        },
    })
}

/// Per-joint gains: the two-link presets apply to every joint (the error dynamics of a
/// computed-torque loop are per joint and the same for any arm).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotGains {
    pub kp: Vec<f64>,
    pub ki: Vec<f64>,
    pub kv: Vec<f64>,
}

impl RobotGains {
    pub fn uniform(n: usize, g: &Gains) -> Self {
        Self {
            kp: vec![g.kp[0]; n],
            ki: vec![g.ki[0]; n],
            kv: vec![g.kv[0]; n],
        }
    }
}

/// The controller's state across ticks.
#[derive(Debug, Clone)]
pub struct RobotCtPid {
    nominal: Robot,
    ws: Workspace,
    n: usize,
    dt: f64,
    trajectory: RobotTrajectory,
    kp: [f64; MAX_JOINTS],
    ki: [f64; MAX_JOINTS],
    kv: [f64; MAX_JOINTS],
    integral: [f64; MAX_JOINTS],
}

impl RobotCtPid {
    pub fn new(
        nominal: Robot,
        rate_hz: f64,
        trajectory: RobotTrajectory,
        gains: &RobotGains,
    ) -> Result<Self, String> {
        let n = nominal.dof();
        trajectory.check_limits(&nominal)?;
        for (name, g) in [("kp", &gains.kp), ("ki", &gains.ki), ("kv", &gains.kv)] {
            if g.len() != n {
                return Err(format!("{name} has {} entries for {n} joints", g.len()));
            }
            if let Some(j) = g.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(format!("{name} of joint {} is {}, not ≥ 0", j + 1, g[j]));
            }
        }
        let arr = |v: &[f64]| {
            let mut a = [0.0; MAX_JOINTS];
            a[..n].copy_from_slice(v);
            a
        };
        Ok(Self {
            nominal,
            ws: Workspace::default(),
            n,
            dt: 1.0 / rate_hz,
            trajectory,
            kp: arr(&gains.kp),
            ki: arr(&gains.ki),
            kv: arr(&gains.kv),
            integral: [0.0; MAX_JOINTS],
        })
    }

    pub fn trajectory(&self) -> &RobotTrajectory {
        &self.trajectory
    }

    /// New gains from the next step on (the supervisor's, checked by the receiver); the
    /// integral carries over, as in the two-joint law's gain schedule.
    pub fn set_gains(&mut self, kp: &[f64], ki: &[f64], kv: &[f64]) {
        let n = self.n;
        self.kp[..n].copy_from_slice(&kp[..n]);
        self.ki[..n].copy_from_slice(&ki[..n]);
        self.kv[..n].copy_from_slice(&kv[..n]);
    }

    /// The torque for the state measured at time t; `q_ref` receives the reference.
    pub fn step(&mut self, t: f64, q: &[f64], qd: &[f64], tau: &mut [f64], q_ref: &mut [f64]) {
        let n = self.n;
        let mut acc = [0.0; MAX_JOINTS];
        for j in 0..n {
            let (r, rd, rdd) = self.trajectory.eval(j, t);
            let (e, ed) = (r - q[j], rd - qd[j]);
            self.integral[j] =
                (self.integral[j] + e * self.dt).clamp(-INTEGRAL_LIMIT, INTEGRAL_LIMIT);
            acc[j] = rdd + self.kv[j] * ed + self.kp[j] * e + self.ki[j] * self.integral[j];
            q_ref[j] = r;
        }
        self.nominal
            .inverse_dynamics(&mut self.ws, q, qd, &acc[..n], tau);
    }
}

/// Multiplies the command by the compensation factors; with `effort_margin` (the compensation's
/// guard), a compensated command stops at that fraction of the joint's effort limit, or at the
/// baseline's own command where that is larger. Returns how many joints it bounded. One rule
/// for the FTC crate's in-process loop and the controller process, which apply the same factors.
pub fn compensate(
    tau: &mut [f64],
    comp: &[f64],
    effort_margin: Option<f64>,
    effort_limit: &[f64],
) -> u64 {
    let mut bounded = 0;
    for j in 0..tau.len() {
        let c = tau[j] * comp[j];
        tau[j] = match effort_margin {
            Some(m) if comp[j] != 1.0 => {
                let cap = (m * effort_limit[j]).max(tau[j].abs());
                if c.abs() > cap {
                    bounded += 1;
                }
                c.clamp(-cap, cap)
            }
            _ => c,
        };
    }
    bounded
}
