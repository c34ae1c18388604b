//! Properties that need no oracle, on every shipped robot: M symmetric positive definite,
//! RNEA(q, q̇, FD(q, q̇, τ)) = τ for both forward dynamics, energy conservation of the unforced
//! undamped arm under RK4, 2π-periodic dynamics of continuous joints.

use rand::{Rng, SeedableRng};
use robot::shipped::SHIPPED;
use robot::{JointKind, Options, Robot, Workspace, MAX_JOINTS};

fn robots() -> Vec<Robot> {
    SHIPPED
        .iter()
        .map(|s| Robot::shipped(s.name, &Options::default()).unwrap())
        .collect()
}

/// A random q within the limits (±π where there are none), q̇ and τ of a realistic size.
fn state(
    r: &Robot,
    rng: &mut impl Rng,
) -> ([f64; MAX_JOINTS], [f64; MAX_JOINTS], [f64; MAX_JOINTS]) {
    let (mut q, mut qd, mut tau) = ([0.0; MAX_JOINTS], [0.0; MAX_JOINTS], [0.0; MAX_JOINTS]);
    for (i, j) in r.joints().iter().enumerate() {
        let (lo, hi) = if j.lower.is_finite() {
            (j.lower, j.upper)
        } else {
            (-std::f64::consts::PI, std::f64::consts::PI)
        };
        q[i] = rng.random_range(lo..=hi);
        qd[i] = rng.random_range(-2.0..2.0);
        tau[i] = rng.random_range(-20.0..20.0);
    }
    (q, qd, tau)
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut ws = Workspace::new();
    for r in robots() {
        let n = r.dof();
        for _ in 0..1000 {
            let (q, _, _) = state(&r, &mut rng);
            let mut m = [0.0; MAX_JOINTS * MAX_JOINTS];
            r.mass_matrix(&mut ws, &q[..n], &mut m[..n * n]);
            let mm = nalgebra::DMatrix::from_row_slice(n, n, &m[..n * n]);
            assert_eq!(mm, mm.transpose(), "{} M not symmetric", r.name());
            let eig = mm.symmetric_eigenvalues();
            assert!(eig.min() > 0.0, "{}: eigenvalues {eig}", r.name());
        }
    }
}

#[test]
fn inverse_dynamics_inverts_both_forward_dynamics() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let mut ws = Workspace::new();
    for r in robots() {
        let n = r.dof();
        let mut worst = [0.0f64; 2];
        for _ in 0..2000 {
            let (q, qd, tau) = state(&r, &mut rng);
            for (k, worst) in worst.iter_mut().enumerate() {
                let mut qdd = [0.0; MAX_JOINTS];
                if k == 0 {
                    r.forward_dynamics(&mut ws, &q[..n], &qd[..n], &tau[..n], &mut qdd[..n]);
                } else {
                    r.forward_dynamics_cholesky(
                        &mut ws,
                        &q[..n],
                        &qd[..n],
                        &tau[..n],
                        &mut qdd[..n],
                    );
                }
                let mut back = [0.0; MAX_JOINTS];
                r.inverse_dynamics(&mut ws, &q[..n], &qd[..n], &qdd[..n], &mut back[..n]);
                for i in 0..n {
                    *worst = worst.max((back[i] - tau[i]).abs() / tau[i].abs().max(1.0));
                }
            }
        }
        eprintln!(
            "{}: RNEA(FD(τ)) vs τ, max rel: ABA {:.2e}, Cholesky {:.2e}",
            r.name(),
            worst[0],
            worst[1]
        );
        // Measured at most 2.0e-13 (the Panda, Cholesky); the bound is 50× that: room for
        // other compilers' rounding, far below what a wrong term gives (O(1)).
        assert!(
            worst[0] < 1e-11 && worst[1] < 1e-11,
            "{}: {worst:?}",
            r.name()
        );
    }
}

fn energy(r: &Robot, ws: &mut Workspace, q: &[f64], qd: &[f64]) -> f64 {
    let n = r.dof();
    let mut m = [0.0; MAX_JOINTS * MAX_JOINTS];
    r.mass_matrix(ws, q, &mut m[..n * n]);
    let mut ke = 0.0;
    for i in 0..n {
        for j in 0..n {
            ke += 0.5 * qd[i] * m[i * n + j] * qd[j];
        }
    }
    let (c, mass) = r.center_of_mass(ws, q);
    let g = r.gravity();
    ke - mass * (g[0] * c[0] + g[1] * c[1] + g[2] * c[2])
}

/// The classical RK4 step of the plant (arm/src/rk4.rs), for n joints.
fn rk4(r: &Robot, ws: &mut Workspace, h: f64, q: &mut [f64], qd: &mut [f64]) {
    let n = r.dof();
    let zero = [0.0; MAX_JOINTS];
    let acc = |ws: &mut Workspace, q: &[f64], qd: &[f64]| {
        let mut a = [0.0; MAX_JOINTS];
        r.forward_dynamics(ws, q, qd, &zero[..n], &mut a[..n]);
        a
    };
    let (q0, qd0) = (q.to_vec(), qd.to_vec());
    let mut kq = [[0.0; MAX_JOINTS]; 4];
    let mut kv = [[0.0; MAX_JOINTS]; 4];
    let mut qs = q0.clone();
    let mut qds = qd0.clone();
    for s in 0..4 {
        kq[s][..n].copy_from_slice(&qds);
        kv[s] = acc(ws, &qs, &qds);
        let w = if s < 2 { h / 2.0 } else { h };
        for i in 0..n {
            qs[i] = q0[i] + kq[s][i] * w;
            qds[i] = qd0[i] + kv[s][i] * w;
        }
    }
    for i in 0..n {
        q[i] = q0[i] + (kq[0][i] + 2.0 * kq[1][i] + 2.0 * kq[2][i] + kq[3][i]) * h / 6.0;
        qd[i] = qd0[i] + (kv[0][i] + 2.0 * kv[1][i] + 2.0 * kv[2][i] + kv[3][i]) * h / 6.0;
    }
}

#[test]
fn unforced_undamped_arm_conserves_energy_under_rk4() {
    let mut ws = Workspace::new();
    for r in robots() {
        let n = r.dof();
        // From rest at a pose away from the limits' middle: the arm falls and swings.
        let mut q: Vec<f64> = r
            .joints()
            .iter()
            .map(|j| {
                if j.lower.is_finite() {
                    0.5 * (j.lower + j.upper) + 0.3
                } else {
                    0.3
                }
            })
            .collect();
        let mut qd = vec![0.5; n];
        let e0 = energy(&r, &mut ws, &q, &qd);
        let h = 1e-3;
        let mut worst = 0.0f64;
        // The energy scale the drift is relative to: the potential swing of the moving mass
        // over a metre, m·|g|·1 m, so that a start at E ≈ 0 does not inflate the figure.
        let scale = r.moving_mass() * 9.81;
        for _ in 0..10_000 {
            rk4(&r, &mut ws, h, &mut q, &mut qd);
            worst = worst.max((energy(&r, &mut ws, &q, &qd) - e0).abs() / scale);
        }
        eprintln!(
            "{}: 10 s of RK4 at 1 ms, max |E − E0| / (m·g·1 m) = {worst:.2e}",
            r.name()
        );
        assert!(q.iter().chain(&qd).all(|x| x.is_finite()));
        // Measured 4.0e-9 (paper arm), 3.0e-7 (Panda), 6.3e-10 (UR5): RK4's own O(h⁴)
        // error. The bound is 3× the Panda's; a missing Coriolis term drifts by O(1).
        assert!(worst < 1e-6, "{}: energy drift {worst:e}", r.name());
    }
}

#[test]
fn continuous_joint_dynamics_are_two_pi_periodic() {
    let r = Robot::shipped("paper-2link", &Options::default()).unwrap();
    assert!(r.joints().iter().all(|j| j.kind == JointKind::Continuous));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut ws = Workspace::new();
    for _ in 0..1000 {
        let (q, qd, tau) = state(&r, &mut rng);
        let k = rng.random_range(-3i32..=3) as f64;
        let j = rng.random_range(0..2usize);
        let mut q2 = q;
        q2[j] += 2.0 * std::f64::consts::PI * k;
        let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
        r.forward_dynamics(&mut ws, &q[..2], &qd[..2], &tau[..2], &mut a);
        r.forward_dynamics(&mut ws, &q2[..2], &qd[..2], &tau[..2], &mut b);
        for i in 0..2 {
            // A shift by 2πk changes q's last bits only: ≤ 1e-12 relative.
            assert!(
                (a[i] - b[i]).abs() <= 1e-11 * a[i].abs().max(1.0),
                "{a:?} vs {b:?}"
            );
        }
    }
}

/// One dynamics call on a workspace: the bits it computed.
type Call<'a> = dyn Fn(&mut Workspace) -> Vec<u64> + 'a;

/// One workspace for every call, robot and pose gives the bits a fresh workspace gives: the
/// placements it keeps between calls at one q are never those of another q or of another
/// robot's kinematics (the same q on another arm, a payload variant that shares them).
#[test]
fn a_shared_workspace_gives_the_bits_of_a_fresh_one() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut arms = robots();
    let loaded = arms[1].with_tip_payload(2.0, [0.0, 0.0, 0.05]).unwrap();
    arms.push(loaded);
    let mut ws = Workspace::new();
    let (mut q, mut qd, mut tau) = state(&arms[0], &mut rng);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for step in 0..4000 {
        let r = &arms[rng.random_range(0..arms.len())];
        let n = r.dof();
        // Mostly a new pose, often the last one again (on this or another arm), and now and
        // then the last one with a single joint moved by one ulp.
        match rng.random_range(0..4) {
            0 | 1 => (q, qd, tau) = state(r, &mut rng),
            2 => {}
            _ => {
                let j = rng.random_range(0..n);
                q[j] = f64::from_bits(q[j].to_bits() + 1);
            }
        }
        let calls: [&Call; 5] = [
            &|ws| {
                let mut out = [0.0; MAX_JOINTS];
                r.inverse_dynamics(ws, &q[..n], &qd[..n], &tau[..n], &mut out[..n]);
                bits(&out[..n])
            },
            &|ws| {
                let mut out = [0.0; MAX_JOINTS];
                r.bias(ws, &q[..n], &qd[..n], &mut out[..n]);
                bits(&out[..n])
            },
            &|ws| {
                let mut out = [0.0; MAX_JOINTS];
                r.gravity_torque(ws, &q[..n], &mut out[..n]);
                bits(&out[..n])
            },
            &|ws| {
                let mut out = [0.0; MAX_JOINTS];
                r.forward_dynamics(ws, &q[..n], &qd[..n], &tau[..n], &mut out[..n]);
                bits(&out[..n])
            },
            &|ws| {
                let mut m = [0.0; MAX_JOINTS * MAX_JOINTS];
                r.mass_matrix(ws, &q[..n], &mut m[..n * n]);
                bits(&m[..n * n])
            },
        ];
        for (c, call) in calls.iter().enumerate() {
            assert_eq!(
                call(&mut ws),
                call(&mut Workspace::new()),
                "step {step}, {}, call {c}",
                r.name()
            );
        }
    }
}
