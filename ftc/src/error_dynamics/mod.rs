//! Why a rule helps or hurts, in the small: the tracking-error dynamics of eq. (3)'s
//! computed-torque PID linearized around a pose of the reference, with a loss of effectiveness α
//! on one joint and what an FTC rule does about it.
//!
//! Plant (the true arm, friction included): M_t(q)·q̈ + V_t + G_t + F(q̇) = Λ·τ, with
//! Λ = diag(1 − α on the faulty joint, 1). Controller (the nominal arm):
//! τ = C·(M̂(q)·(q̈_d + Kv·ė + Kp·e + Ki·∫e) + V̂ + Ĝ), e = q_d − q. The rule sets Kp, Ki, Kv
//! and C: `none` the base gains and C = I; `gs` eq. (5)'s K·(1 + α) on the faulty joint (where
//! `gs`, `gs-sudden` and `gs-iso` all end); `comp` C = 1/(1 − α) on the faulty joint.
//!
//! The state is x = (e₁, e₂, ė₁, ė₂, z₁, z₂) with z = ∫e. The reference is frozen at the pose
//! (q_d, q̇_d, q̈_d), and the system is linearized around its equilibrium there: e = ė = 0 and
//! the integral z* that carries the torque the model mismatch and the fault leave missing.
//! Two 6×6 matrices come out:
//! - `continuous`: ẋ = A·x, the textbook view (stable iff every eigenvalue has Re < 0);
//! - `sampled`: the controller as it runs, at the tick dt with the torque held over the tick
//!   (x_{k+1} = A_d·x_k on (e_k, ė_k, z_{k−1}); the integrator adds e_k·dt before the torque, as
//!   `controller::law` does; stable iff every eigenvalue has |λ| < 1).
//!
//! Left out, because they are not linear: the drive's torque limit (saturation), encoder
//! quantization and noise, the velocity estimate's filter, eq. (8)'s ±5 % drift, and the
//! integrator's clamp. The Jacobians are central differences of the exact nonlinear model, so
//! the pose's gravity gradient, Coriolis terms and the friction's slope are in them.
//!
//! The pieces: this module holds the cases and the results (the rule's remedy, the pose, the
//! true arm, the error system and its spectrum); [`linearize`](mod@linearize) builds the two
//! matrices and the loop gain; [`stability`] asks them whether a fault is survived, and up to
//! which α.

use arm::ArmParams;
use nalgebra::{Complex, Matrix6};
use plant::friction::FrictionSpec;
use plant::profile::MismatchSpec;

mod linearize;
mod stability;

#[cfg(test)]
mod tests;

pub use linearize::{linearize, loop_gain};
pub use stability::{alpha_limit, stable_at_all, View};

/// What the FTC rule has done once it acted on an exact α̂ = α.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Remedy {
    /// The base gains, no compensation (`none`).
    None,
    /// Eq. (5): Kp, Ki and Kv of the faulty joint times (1 + α) (`gs`, `gs-sudden`, `gs-iso`
    /// once their ramp has run out).
    Gs,
    /// The faulty joint's torque divided by (1 − α) (`comp`).
    Comp,
}

impl Remedy {
    pub const ALL: [Remedy; 3] = [Remedy::None, Remedy::Gs, Remedy::Comp];

    pub fn name(self) -> &'static str {
        match self {
            Remedy::None => "none",
            Remedy::Gs => "gs",
            Remedy::Comp => "comp",
        }
    }
}

/// A frozen point of the reference: q_d, q̇_d, q̈_d.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub name: &'static str,
    pub q: [f64; 2],
    pub qd: [f64; 2],
    pub qdd: [f64; 2],
}

impl Pose {
    pub const fn at_rest(name: &'static str, q: [f64; 2]) -> Self {
        Self {
            name,
            q,
            qd: [0.0; 2],
            qdd: [0.0; 2],
        }
    }

    /// Where the arm's dynamics differ most over the evaluated references: stretched out
    /// horizontally (the largest gravity load, the strongest inertial coupling), a bent arm at
    /// rest, eq. (10)'s two turning points (q_d1 = 0.8·cos(t/2), q_d2 = 0.8·sin(t/2) at t = 0
    /// and t = π), and the fastest point of protocol v2's family (|A|·ω ≤ 1 rad/s per joint)
    /// through the stretched pose.
    pub fn representative() -> [Pose; 5] {
        [
            Pose::at_rest("(0, 0) at rest", [0.0, 0.0]),
            Pose::at_rest(
                "(pi/4, pi/2) at rest",
                [0.25 * std::f64::consts::PI, 0.5 * std::f64::consts::PI],
            ),
            Pose {
                name: "eq. (10) at t = 0",
                q: [0.8, 0.0],
                qd: [0.0, 0.4],
                qdd: [-0.2, 0.0],
            },
            Pose {
                name: "eq. (10) at t = pi",
                q: [0.0, 0.8],
                qd: [-0.4, 0.0],
                qdd: [0.0, -0.2],
            },
            Pose {
                name: "(0, 0) at 1 rad/s",
                q: [0.0, 0.0],
                qd: [1.0, 1.0],
                qdd: [0.0, 0.0],
            },
        ]
    }
}

/// The true arm the controller's nominal model stands for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruePlant {
    pub arm: ArmParams,
    pub friction: FrictionSpec,
}

impl TruePlant {
    /// The ideal profile: the nominal arm itself, no friction.
    pub fn ideal(nominal: &ArmParams) -> Self {
        Self {
            arm: *nominal,
            friction: FrictionSpec::default(),
        }
    }

    /// The realistic profile's mismatch and friction (docs/PLANT-PROFILES.md).
    pub fn realistic(nominal: &ArmParams) -> Self {
        Self {
            arm: MismatchSpec::realistic().true_arm(nominal),
            friction: FrictionSpec::realistic(),
        }
    }
}

/// The loss of effectiveness and the rule's answer to it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultCase {
    /// The faulty joint, 0 or 1.
    pub joint: usize,
    pub alpha: f64,
    pub remedy: Remedy,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinearizeError {
    #[error("alpha = {0} must be in [0, 1): a joint without torque has no equilibrium")]
    Alpha(f64),
    #[error("joint {0} does not exist (0 or 1)")]
    Joint(usize),
    #[error(
        "gains must be finite and non-negative, with Ki > 0 (the equilibrium needs the integral)"
    )]
    Gains,
    #[error("dt = {0} must be a positive number of seconds")]
    Dt(f64),
}

/// The two views of the linearized error system (module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorSystem {
    pub continuous: Matrix6<f64>,
    pub sampled: Matrix6<f64>,
    /// The equilibrium integral z* (rad·s).
    pub z_star: [f64; 2],
}

/// Eigenvalues of both views.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spectrum {
    pub continuous: [Complex<f64>; 6],
    pub sampled: [Complex<f64>; 6],
}

impl Spectrum {
    pub fn of(sys: &ErrorSystem) -> Self {
        let c = sys.continuous.complex_eigenvalues();
        let s = sys.sampled.complex_eigenvalues();
        Self {
            continuous: std::array::from_fn(|i| c[i]),
            sampled: std::array::from_fn(|i| s[i]),
        }
    }

    /// The continuous eigenvalue with the largest real part (the slowest or unstable mode).
    pub fn least_stable(&self) -> Complex<f64> {
        self.continuous
            .iter()
            .copied()
            .max_by(|a, b| {
                a.re.total_cmp(&b.re)
                    .then(a.im.abs().total_cmp(&b.im.abs()))
            })
            .unwrap_or_default()
    }

    /// Largest |λ| of the sampled system.
    pub fn spectral_radius(&self) -> f64 {
        self.sampled.iter().map(|z| z.norm()).fold(0.0, f64::max)
    }
}
