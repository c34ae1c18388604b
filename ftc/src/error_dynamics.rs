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

use arm::ArmParams;
use controller::Gains;
use nalgebra::{Complex, Matrix2, Matrix2x4, Matrix4, Matrix4x2, Matrix6, Vector2};
use plant::friction::FrictionSpec;
use plant::profile::MismatchSpec;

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

/// The gains and compensation in force once `fault.remedy` acted on an exact α̂.
fn scheduled(gains: &Gains, fault: &FaultCase) -> (Gains, [f64; 2]) {
    let mut g = *gains;
    let mut comp = [1.0; 2];
    let j = fault.joint;
    match fault.remedy {
        Remedy::None => {}
        Remedy::Gs => {
            let k = 1.0 + fault.alpha;
            g.kp[j] *= k;
            g.ki[j] *= k;
            g.kv[j] *= k;
        }
        Remedy::Comp => comp[j] = 1.0 / (1.0 - fault.alpha),
    }
    (g, comp)
}

/// The closed loop's pieces at one pose: the plant's error acceleration and the controller's
/// torque, both as functions of the error state.
struct Loop<'a> {
    nominal: &'a ArmParams,
    plant: &'a TruePlant,
    gains: Gains,
    comp: [f64; 2],
    lambda: [f64; 2],
    pose: &'a Pose,
}

impl Loop<'_> {
    fn q(&self, e: &Vector2<f64>, ed: &Vector2<f64>) -> (Vector2<f64>, Vector2<f64>) {
        let p = self.pose;
        (
            Vector2::new(p.q[0] - e[0], p.q[1] - e[1]),
            Vector2::new(p.qd[0] - ed[0], p.qd[1] - ed[1]),
        )
    }

    /// ë = q̈_d − q̈ under the commanded torque `tau`.
    fn error_acc(&self, e: &Vector2<f64>, ed: &Vector2<f64>, tau: &Vector2<f64>) -> Vector2<f64> {
        let (q, qd) = self.q(e, ed);
        let applied = Vector2::new(self.lambda[0] * tau[0], self.lambda[1] * tau[1])
            - self.plant.friction.torque(&qd);
        let qdd = self.plant.arm.forward(&q, &qd, &applied, &[1.0; 3]);
        Vector2::new(self.pose.qdd[0] - qdd[0], self.pose.qdd[1] - qdd[1])
    }

    /// Eq. (3) with the compensation.
    fn torque(&self, e: &Vector2<f64>, ed: &Vector2<f64>, z: &Vector2<f64>) -> Vector2<f64> {
        let (q, qd) = self.q(e, ed);
        let g = &self.gains;
        let u = Vector2::from_fn(|j, _| {
            self.pose.qdd[j] + g.kv[j] * ed[j] + g.kp[j] * e[j] + g.ki[j] * z[j]
        });
        let tau = self.nominal.inverse(&q, &qd, &u);
        Vector2::new(self.comp[0] * tau[0], self.comp[1] * tau[1])
    }

    /// The integral that holds e = ė = 0: the torque the true arm needs on the reference,
    /// divided by what reaches it, fed through the nominal model backwards.
    fn z_star(&self) -> Vector2<f64> {
        let zero = Vector2::zeros();
        let (q, qd) = self.q(&zero, &zero);
        let qdd = Vector2::new(self.pose.qdd[0], self.pose.qdd[1]);
        let need = self.plant.arm.inverse(&q, &qd, &qdd) + self.plant.friction.torque(&qd);
        let cmd = Vector2::new(
            need[0] / (self.lambda[0] * self.comp[0]),
            need[1] / (self.lambda[1] * self.comp[1]),
        );
        let rest = cmd - self.nominal.coriolis(&q, &qd) - self.nominal.gravity(&q);
        // M̂ is positive definite (arm::dynamics tests), so its inverse exists.
        let u = self
            .nominal
            .mass(&q)
            .try_inverse()
            .unwrap_or_else(Matrix2::identity)
            * rest;
        Vector2::from_fn(|j, _| (u[j] - self.pose.qdd[j]) / self.gains.ki[j])
    }
}

/// Central difference of a vector function of one scalar, step `h`.
fn diff(h: f64, f: impl Fn(f64) -> Vector2<f64>) -> Vector2<f64> {
    (f(h) - f(-h)) / (2.0 * h)
}

/// The linearized error system of `fault` at `pose` (module documentation), for a controller
/// with the nominal model `nominal` and base `gains` ticking every `dt` seconds.
pub fn linearize(
    nominal: &ArmParams,
    plant: &TruePlant,
    gains: &Gains,
    fault: &FaultCase,
    pose: &Pose,
    dt: f64,
) -> Result<ErrorSystem, LinearizeError> {
    if !(0.0..1.0).contains(&fault.alpha) {
        return Err(LinearizeError::Alpha(fault.alpha));
    }
    if fault.joint > 1 {
        return Err(LinearizeError::Joint(fault.joint));
    }
    if !gains.is_valid() || gains.ki.iter().any(|&k| k <= 0.0) {
        return Err(LinearizeError::Gains);
    }
    if !(dt.is_finite() && dt > 0.0) {
        return Err(LinearizeError::Dt(dt));
    }
    let (g, comp) = scheduled(gains, fault);
    let mut lambda = [1.0; 2];
    lambda[fault.joint] = 1.0 - fault.alpha;
    let lp = Loop {
        nominal,
        plant,
        gains: g,
        comp,
        lambda,
        pose,
    };
    let zs = lp.z_star();
    let zero = Vector2::zeros();
    let tau_star = lp.torque(&zero, &zero, &zs);
    let unit = |i: usize, h: f64| {
        let mut v = Vector2::zeros();
        v[i] = h;
        v
    };
    // Steps: the state is O(1 rad), the torque O(10 N·m); relative truncation ≈ h², rounding
    // ≈ 1e-16 / h, both far below the digits printed.
    let (hx, ht) = (1e-6, 1e-4);
    // Plant: ë against e, ė (torque held) and against the torque.
    let mut fp = Matrix2x4::zeros();
    let mut gp = Matrix2::zeros();
    // Controller: τ against e, ė and z.
    let mut kx = Matrix2x4::zeros();
    let mut kz = Matrix2::zeros();
    for i in 0..2 {
        fp.set_column(
            i,
            &diff(hx, |h| lp.error_acc(&unit(i, h), &zero, &tau_star)),
        );
        fp.set_column(
            2 + i,
            &diff(hx, |h| lp.error_acc(&zero, &unit(i, h), &tau_star)),
        );
        gp.set_column(
            i,
            &diff(ht, |h| lp.error_acc(&zero, &zero, &(tau_star + unit(i, h)))),
        );
        kx.set_column(i, &diff(hx, |h| lp.torque(&unit(i, h), &zero, &zs)));
        kx.set_column(2 + i, &diff(hx, |h| lp.torque(&zero, &unit(i, h), &zs)));
        kz.set_column(
            i,
            &diff(hx, |h| lp.torque(&zero, &zero, &(zs + unit(i, h)))),
        );
    }
    // ξ = (e, ė): ξ̇ = F·ξ + G·τ.
    let mut f = Matrix4::zeros();
    f.fixed_view_mut::<2, 2>(0, 2)
        .copy_from(&Matrix2::identity());
    f.fixed_view_mut::<2, 4>(2, 0).copy_from(&fp);
    let mut gm = Matrix4x2::zeros();
    gm.fixed_view_mut::<2, 2>(2, 0).copy_from(&gp);
    // E picks e out of ξ.
    let mut e_of = Matrix2x4::zeros();
    e_of.fixed_view_mut::<2, 2>(0, 0)
        .copy_from(&Matrix2::identity());

    let mut continuous = Matrix6::zeros();
    continuous
        .fixed_view_mut::<4, 4>(0, 0)
        .copy_from(&(f + gm * kx));
    continuous
        .fixed_view_mut::<4, 2>(0, 4)
        .copy_from(&(gm * kz));
    continuous.fixed_view_mut::<2, 4>(4, 0).copy_from(&e_of);

    // Zero-order hold over dt: exp([[F, G], [0, 0]]·dt) = [[Φ, Γ], [0, I]].
    let mut aug = Matrix6::zeros();
    aug.fixed_view_mut::<4, 4>(0, 0).copy_from(&(f * dt));
    aug.fixed_view_mut::<4, 2>(0, 4).copy_from(&(gm * dt));
    let held = aug.exp();
    let phi: Matrix4<f64> = held.fixed_view::<4, 4>(0, 0).into_owned();
    let gamma: Matrix4x2<f64> = held.fixed_view::<4, 2>(0, 4).into_owned();
    // z_k = z_{k−1} + dt·e_k, τ_k = Kx·ξ_k + Kz·z_k, ξ_{k+1} = Φ·ξ_k + Γ·τ_k.
    let mut sampled = Matrix6::zeros();
    sampled
        .fixed_view_mut::<4, 4>(0, 0)
        .copy_from(&(phi + gamma * (kx + kz * e_of * dt)));
    sampled
        .fixed_view_mut::<4, 2>(0, 4)
        .copy_from(&(gamma * kz));
    sampled.fixed_view_mut::<2, 4>(4, 0).copy_from(&(e_of * dt));
    sampled
        .fixed_view_mut::<2, 2>(4, 4)
        .copy_from(&Matrix2::identity());
    Ok(ErrorSystem {
        continuous,
        sampled,
        z_star: [zs[0], zs[1]],
    })
}

/// The eigenvalues μ of the loop gain M_t(q)⁻¹·Λ·C·M̂(q)·D at the pose, D = diag of the
/// scheduled gains over the base gains: what multiplies the PID's acceleration command on its
/// way to the joints. Without mismatch and friction and at rest, each μ turns one mode into
/// s³ + μ·(kv·s² + kp·s + ki) (uniform gains): stable iff μ is real with μ·kv·kp > ki, and a
/// complex μ with Re μ < 0 drives it unstable. `none` has μ = (1 − α, 1), the eigenvalues of
/// Λ, whatever M̂; `comp` has μ = (1, 1); `gs` has det = 1 − α² but, because D scales the
/// command *before* M̂ and the fault acts on the torque *after* it, the μ of a strongly coupled
/// M (the stretched arm) turn complex and can leave the right half-plane.
pub fn loop_gain(
    nominal: &ArmParams,
    plant: &TruePlant,
    gains: &Gains,
    fault: &FaultCase,
    pose: &Pose,
) -> Result<[Complex<f64>; 2], LinearizeError> {
    if !(0.0..1.0).contains(&fault.alpha) {
        return Err(LinearizeError::Alpha(fault.alpha));
    }
    if fault.joint > 1 {
        return Err(LinearizeError::Joint(fault.joint));
    }
    let (g, comp) = scheduled(gains, fault);
    let d = Matrix2::from_diagonal(&Vector2::from_fn(|j, _| {
        if gains.kp[j] > 0.0 {
            g.kp[j] / gains.kp[j]
        } else {
            1.0
        }
    }));
    let mut lc = comp;
    lc[fault.joint] *= 1.0 - fault.alpha;
    let q = Vector2::new(pose.q[0], pose.q[1]);
    let m_true_inv = plant
        .arm
        .mass(&q)
        .try_inverse()
        .unwrap_or_else(Matrix2::identity);
    let k = m_true_inv * Matrix2::from_diagonal(&Vector2::new(lc[0], lc[1])) * nominal.mass(&q) * d;
    let mu = k.complex_eigenvalues();
    Ok([mu[0], mu[1]])
}

/// Which view a stability question is asked of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    Continuous,
    Sampled,
}

/// True when the `view` of the error system at every pose of `poses` is stable (continuous:
/// every Re λ < 0; sampled: every |λ| < 1).
pub fn stable_at_all(
    nominal: &ArmParams,
    plant: &TruePlant,
    gains: &Gains,
    fault: &FaultCase,
    poses: &[Pose],
    dt: f64,
    view: View,
) -> Result<bool, LinearizeError> {
    for p in poses {
        let s = Spectrum::of(&linearize(nominal, plant, gains, fault, p, dt)?);
        let ok = match view {
            View::Continuous => s.least_stable().re < 0.0,
            View::Sampled => s.spectral_radius() < 1.0,
        };
        if !ok {
            return Ok(false);
        }
    }
    Ok(true)
}

/// The smallest α on a grid of `step` in [0, `max`] at which the error system loses stability
/// at some pose of `poses` (None: stable on the whole grid).
#[allow(clippy::too_many_arguments)]
pub fn alpha_limit(
    nominal: &ArmParams,
    plant: &TruePlant,
    gains: &Gains,
    joint: usize,
    remedy: Remedy,
    poses: &[Pose],
    dt: f64,
    view: View,
    step: f64,
    max: f64,
) -> Result<Option<f64>, LinearizeError> {
    let n = (max / step).floor() as usize;
    for i in 0..=n {
        let alpha = i as f64 * step;
        let fault = FaultCase {
            joint,
            alpha,
            remedy,
        };
        if !stable_at_all(nominal, plant, gains, &fault, poses, dt, view)? {
            return Ok(Some(alpha));
        }
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.01;

    /// |z³ + a·z² + b·z + c|: zero at a root of the polynomial worked out by hand.
    fn cubic_residual(z: Complex<f64>, a: f64, b: f64, c: f64) -> f64 {
        (z * z * z + z * z * a + z * b + c).norm()
    }

    fn no_gravity() -> ArmParams {
        ArmParams {
            g: 0.0,
            ..ArmParams::default()
        }
    }

    /// q2 = π folds link 2 back onto link 1: M = diag(1, 1) for the paper's arm, so the joints
    /// decouple; without gravity and at rest the linear error system of each joint is exactly
    /// s³ + λ·(kv·s² + kp·s + ki) with λ = what reaches the joint of the scheduled gains.
    fn folded() -> Pose {
        Pose::at_rest("folded", [0.3, std::f64::consts::PI])
    }

    #[test]
    fn a_healthy_ideal_arm_has_the_textbook_pid_poles_on_each_joint() {
        // The decoupled 1-DOF PID: s³ + kv·s² + kp·s + ki; docs/CONTROL.md's poles.
        let arm = ArmParams::default();
        for (gains, doc) in [
            (Gains::damped(), [(-15.66, 0.0), (-2.17, 5.22)]),
            (Gains::paper_literal(), [(-99.8, 0.0), (-0.075, 2.24)]),
        ] {
            let fault = FaultCase {
                joint: 0,
                alpha: 0.0,
                remedy: Remedy::None,
            };
            for pose in Pose::representative() {
                let sys =
                    linearize(&arm, &TruePlant::ideal(&arm), &gains, &fault, &pose, DT).unwrap();
                let s = Spectrum::of(&sys);
                for z in s.continuous {
                    let r = cubic_residual(z, gains.kv[0], gains.kp[0], gains.ki[0]);
                    assert!(r < 1e-4 * gains.ki[0], "{}: {z} residual {r}", pose.name);
                }
                for (re, im) in doc {
                    let n = s
                        .continuous
                        .iter()
                        .filter(|z| (z.re - re).abs() < 0.05 && (z.im.abs() - im).abs() < 0.05)
                        .count();
                    assert_eq!(
                        n,
                        if im == 0.0 { 2 } else { 4 },
                        "{}: {:?}",
                        pose.name,
                        s.continuous
                    );
                }
                // Nothing is missing on the reference: the integral holds nothing but what the
                // feed-forward does not supply (here: nothing).
                assert!(
                    sys.z_star.iter().all(|z| z.abs() < 1e-12),
                    "{:?}",
                    sys.z_star
                );
            }
        }
    }

    #[test]
    fn a_fault_scales_the_decoupled_polynomial_and_gs_scales_it_back_by_one_plus_alpha() {
        let arm = no_gravity();
        let g = Gains::damped();
        for (remedy, alpha, scale) in [
            (Remedy::None, 0.5, 0.5),
            (Remedy::Gs, 0.5, 0.75),
            (Remedy::Comp, 0.5, 1.0),
            (Remedy::None, 0.2, 0.8),
            (Remedy::Gs, 0.7, 0.51),
        ] {
            let fault = FaultCase {
                joint: 0,
                alpha,
                remedy,
            };
            let s = Spectrum::of(
                &linearize(&arm, &TruePlant::ideal(&arm), &g, &fault, &folded(), DT).unwrap(),
            );
            // Joint 1: s³ + scale·(kv s² + kp s + ki); joint 2: the healthy polynomial.
            let faulty = s
                .continuous
                .iter()
                .filter(|z| cubic_residual(**z, scale * 20.0, scale * 100.0, scale * 500.0) < 1e-6)
                .count();
            let healthy = s
                .continuous
                .iter()
                .filter(|z| cubic_residual(**z, 20.0, 100.0, 500.0) < 1e-6)
                .count();
            let want = if scale == 1.0 { (6, 6) } else { (3, 3) };
            assert_eq!(
                (faulty, healthy),
                want,
                "{remedy:?} {alpha}: {:?}",
                s.continuous
            );
        }
    }

    #[test]
    fn gs_on_the_stretched_arm_turns_the_loop_gain_complex_and_the_error_unstable() {
        // Worked out by hand at q = (0, 0), no gravity, at rest: M = [[5, 2], [2, 1]],
        // M⁻¹ = [[1, −2], [−2, 5]]. α = 0.7 on joint 1, Λ = diag(0.3, 1):
        // M⁻¹ΛM = [[−2.5, −1.4], [7, 3.8]] (none: μ = 0.3 and 1);
        // gs, D = diag(1.7, 1): M⁻¹ΛMD = [[−4.25, −1.4], [11.9, 3.8]], trace −0.45, det 0.51,
        // μ = −0.225 ± 0.6778j.
        let arm = no_gravity();
        let plant = TruePlant::ideal(&arm);
        let pose = Pose::at_rest("stretched", [0.0, 0.0]);
        let g = Gains::damped();
        let fault = |remedy| FaultCase {
            joint: 0,
            alpha: 0.7,
            remedy,
        };
        let mut none = loop_gain(&arm, &plant, &g, &fault(Remedy::None), &pose).unwrap();
        none.sort_by(|a, b| a.re.total_cmp(&b.re));
        assert!((none[0] - Complex::new(0.3, 0.0)).norm() < 1e-9, "{none:?}");
        assert!((none[1] - Complex::new(1.0, 0.0)).norm() < 1e-9, "{none:?}");
        let gs_mu = loop_gain(&arm, &plant, &g, &fault(Remedy::Gs), &pose).unwrap();
        let want = Complex::new(-0.225, 1.8375f64.sqrt() / 2.0);
        for m in gs_mu {
            assert!(
                (m - want).norm() < 1e-9 || (m - want.conj()).norm() < 1e-9,
                "{gs_mu:?}"
            );
        }
        let comp = loop_gain(&arm, &plant, &g, &fault(Remedy::Comp), &pose).unwrap();
        assert!(comp
            .iter()
            .all(|m| (m - Complex::new(1.0, 0.0)).norm() < 1e-9));
        // The error system's eigenvalues are the roots of s³ + μ·(kv s² + kp s + ki) for each
        // μ, and gs has one with Re > 0 where none has none.
        let spectrum =
            |remedy| Spectrum::of(&linearize(&arm, &plant, &g, &fault(remedy), &pose, DT).unwrap());
        let s = spectrum(Remedy::Gs);
        for z in s.continuous {
            let r = gs_mu
                .iter()
                .map(|m| (z * z * z + *m * (z * z * 20.0 + z * 100.0 + 500.0)).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(r < 1e-6, "{z}: residual {r}");
        }
        assert!(s.least_stable().re > 1.0, "{:?}", s.continuous);
        assert!(s.spectral_radius() > 1.0);
        let n = spectrum(Remedy::None);
        assert!(
            n.least_stable().re < 0.0 && n.spectral_radius() < 1.0,
            "{:?}",
            n.continuous
        );
    }

    #[test]
    fn the_decoupled_stability_limit_is_routh_hurwitz() {
        // s³ + λ(kv s² + kp s + ki) is stable iff λ·kv·kp > ki: λ > 500/2000 = 1/4 for both gain
        // sets. none: λ = 1 − α, unstable from α = 3/4; gs: λ = 1 − α², from α = √3/2 = 0.866;
        // comp: λ = 1, never.
        let arm = no_gravity();
        let plant = TruePlant::ideal(&arm);
        let poses = [folded()];
        for gains in [Gains::damped(), Gains::paper_literal()] {
            let limit = |remedy| {
                alpha_limit(
                    &arm,
                    &plant,
                    &gains,
                    0,
                    remedy,
                    &poses,
                    DT,
                    View::Continuous,
                    0.001,
                    0.99,
                )
                .unwrap()
            };
            let none = limit(Remedy::None).unwrap();
            assert!((none - 0.75).abs() <= 0.0015, "{none}");
            let gs = limit(Remedy::Gs).unwrap();
            assert!((gs - 0.75f64.sqrt()).abs() <= 0.0015, "{gs}");
            assert_eq!(limit(Remedy::Comp), None);
        }
    }

    #[test]
    fn the_sampled_view_is_the_zero_order_hold_of_a_double_integrator() {
        // Without the integral (Ki → 0 contributes nothing) one joint is ë = −u_k held over the
        // tick, u_k = kp·e_k + kv·ė_k: the map [[1 − kp T²/2, T − kv T²/2], [−kp T, 1 − kv T]],
        // trace 2 − kv T − kp T²/2, determinant 1 − kv T + kp T²/2 (worked out by hand); its
        // integrator state adds an eigenvalue 1.
        let arm = no_gravity();
        let (kp, kv, t) = (100.0, 20.0, DT);
        let gains = Gains::uniform(kp, 1e-12, kv);
        let fault = FaultCase {
            joint: 0,
            alpha: 0.0,
            remedy: Remedy::None,
        };
        let s = Spectrum::of(
            &linearize(&arm, &TruePlant::ideal(&arm), &gains, &fault, &folded(), t).unwrap(),
        );
        let (tr, det) = (
            2.0 - kv * t - kp * t * t / 2.0,
            1.0 - kv * t + kp * t * t / 2.0,
        );
        let quad = |z: Complex<f64>| (z * z - z * tr + det).norm();
        assert_eq!(
            s.sampled.iter().filter(|z| quad(**z) < 1e-6).count(),
            4,
            "{:?}",
            s.sampled
        );
        assert_eq!(
            s.sampled
                .iter()
                .filter(|z| (**z - Complex::new(1.0, 0.0)).norm() < 1e-6)
                .count(),
            2
        );
        // And for small ticks it approaches the continuous system: z ≈ e^{λ·dt}.
        let fine = Spectrum::of(
            &linearize(
                &arm,
                &TruePlant::ideal(&arm),
                &Gains::damped(),
                &fault,
                &folded(),
                1e-4,
            )
            .unwrap(),
        );
        for l in fine.continuous {
            assert!(
                fine.sampled
                    .iter()
                    .any(|z| (z.ln() / 1e-4 - l).norm() < 0.01 * l.norm()),
                "{l}: {:?}",
                fine.sampled
            );
        }
    }

    #[test]
    fn the_mismatch_puts_the_missing_torque_in_the_integral() {
        // The realistic arm is heavier at the tip (payload): at the stretched pose the
        // integral must hold gravity torque the nominal model does not supply, and more of it
        // when a fault takes some torque away (none) than when comp gives it back.
        let arm = ArmParams::default();
        let plant = TruePlant::realistic(&arm);
        let pose = Pose::at_rest("h", [0.0, 0.0]);
        let z = |alpha, remedy| {
            let f = FaultCase {
                joint: 0,
                alpha,
                remedy,
            };
            linearize(&arm, &plant, &Gains::damped(), &f, &pose, DT)
                .unwrap()
                .z_star
        };
        let healthy = z(0.0, Remedy::None);
        assert!(
            healthy[0].abs() > 1e-3 && healthy[1].abs() > 1e-3,
            "{healthy:?}"
        );
        assert!(z(0.5, Remedy::None)[0].abs() > 2.0 * healthy[0].abs());
        let comp = z(0.5, Remedy::Comp);
        assert!((comp[0] - healthy[0]).abs() < 1e-9 && (comp[1] - healthy[1]).abs() < 1e-9);
        // Torque check: what the controller commands at z* is what the true arm needs there.
        let f = FaultCase {
            joint: 0,
            alpha: 0.5,
            remedy: Remedy::None,
        };
        let sys = linearize(&arm, &plant, &Gains::damped(), &f, &pose, DT).unwrap();
        let need = plant.arm.gravity(&Vector2::zeros());
        let u = Vector2::new(500.0 * sys.z_star[0], 500.0 * sys.z_star[1]);
        let tau = arm.inverse(&Vector2::zeros(), &Vector2::zeros(), &u);
        assert!((0.5 * tau[0] - need[0]).abs() < 1e-9 && (tau[1] - need[1]).abs() < 1e-9);
    }

    /// The figures docs/FTC.md quotes from `cargo run --release -p ftc --example
    /// error_eigenvalues` (docs/results/error-eigenvalues.txt): the least stable eigenvalue
    /// over the representative poses on the realistic arm with the damped gains, and the α at
    /// which each rule loses stability at some pose (sampled view). The model is deterministic;
    /// the bounds are the printed digits (±0.005 on Re λ) and one grid step (±0.005) on α.
    #[test]
    fn the_documented_table_holds() {
        let arm = ArmParams::default();
        let plant = TruePlant::realistic(&arm);
        let poses = Pose::representative();
        let worst = |gains: &Gains, joint, alpha, remedy| {
            let f = FaultCase {
                joint,
                alpha,
                remedy,
            };
            poses
                .iter()
                .map(|p| {
                    Spectrum::of(&linearize(&arm, &plant, gains, &f, p, DT).unwrap())
                        .least_stable()
                        .re
                })
                .fold(f64::NEG_INFINITY, f64::max)
        };
        let d = Gains::damped();
        for (joint, alpha, remedy, doc) in [
            (0, 0.0, Remedy::None, -1.438),
            (0, 0.5, Remedy::None, -0.703),
            (0, 0.5, Remedy::Gs, -1.491),
            (0, 0.7, Remedy::None, 0.160),
            (0, 0.7, Remedy::Gs, 8.443),
            (0, 0.7, Remedy::Comp, -1.438),
            (1, 0.5, Remedy::None, -0.519),
            (1, 0.5, Remedy::Gs, -1.145),
            (1, 0.7, Remedy::None, 0.312),
            (1, 0.7, Remedy::Gs, 9.365),
        ] {
            let got = worst(&d, joint, alpha, remedy);
            assert!(
                (got - doc).abs() < 0.005,
                "joint {} alpha {alpha} {remedy:?}: {got}, documented {doc}",
                joint + 1
            );
        }
        for (gains, joint, none, gs) in [
            (Gains::damped(), 0, 0.670, 0.515),
            (Gains::damped(), 1, 0.645, 0.505),
            (Gains::paper_literal(), 0, 0.520, 0.525),
            (Gains::paper_literal(), 1, 0.315, 0.510),
        ] {
            let limit = |remedy| {
                alpha_limit(
                    &arm,
                    &plant,
                    &gains,
                    joint,
                    remedy,
                    &poses,
                    DT,
                    View::Sampled,
                    0.005,
                    0.99,
                )
                .unwrap()
            };
            for (remedy, doc) in [(Remedy::None, none), (Remedy::Gs, gs)] {
                let got = limit(remedy).unwrap();
                assert!(
                    (got - doc).abs() < 0.0051,
                    "{gains:?} joint {joint} {remedy:?}: {got}"
                );
            }
            assert_eq!(limit(Remedy::Comp), None);
        }
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let arm = ArmParams::default();
        let plant = TruePlant::ideal(&arm);
        let pose = Pose::at_rest("p", [0.0, 0.0]);
        let f = |joint, alpha| FaultCase {
            joint,
            alpha,
            remedy: Remedy::Gs,
        };
        let g = Gains::damped();
        assert_eq!(
            linearize(&arm, &plant, &g, &f(0, 1.0), &pose, DT),
            Err(LinearizeError::Alpha(1.0))
        );
        assert_eq!(
            linearize(&arm, &plant, &g, &f(2, 0.1), &pose, DT),
            Err(LinearizeError::Joint(2))
        );
        assert_eq!(
            linearize(
                &arm,
                &plant,
                &Gains::uniform(1.0, 0.0, 1.0),
                &f(0, 0.1),
                &pose,
                DT
            ),
            Err(LinearizeError::Gains)
        );
        assert_eq!(
            linearize(&arm, &plant, &g, &f(0, 0.1), &pose, 0.0),
            Err(LinearizeError::Dt(0.0))
        );
    }
}
