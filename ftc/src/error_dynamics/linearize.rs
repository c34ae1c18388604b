//! The linearization itself: the gains and compensation the rule leaves in force, the closed
//! loop's error acceleration and torque at a frozen pose, their central-difference Jacobians
//! assembled into the continuous and the sampled (zero-order-hold) error system, and the loop
//! gain whose eigenvalues say why `gs` can destabilize a strongly coupled arm.

use super::{ErrorSystem, FaultCase, LinearizeError, Pose, Remedy, TruePlant};
use arm::ArmParams;
use controller::Gains;
use nalgebra::{Complex, Matrix2, Matrix2x4, Matrix4, Matrix4x2, Matrix6, Vector2};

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
