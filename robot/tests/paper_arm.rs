//! The paper's arm loaded from robots/paper-2link.urdf equals arm::ArmParams's closed forms of
//! eq. (6): M, V (= h − g) and G, over 10 000 random states.

use arm::ArmParams;
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use robot::{Options, Robot, Workspace};

fn rel(a: f64, b: f64) -> f64 {
    // Relative to the value's size, absolute below 1 (the closed forms' entries are O(1..30)).
    (a - b).abs() / b.abs().max(1.0)
}

#[test]
fn urdf_path_equals_the_closed_forms() {
    let r = Robot::shipped("paper-2link", &Options::default()).unwrap();
    assert_eq!(r.dof(), 2);
    let p = ArmParams::default();
    let mut ws = Workspace::new();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
    let (mut worst_m, mut worst_v, mut worst_g) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..10_000 {
        let q = [rng.random_range(-4.0..4.0), rng.random_range(-4.0..4.0)];
        let qd = [rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0)];
        let (qv, qdv) = (Vector2::from(q), Vector2::from(qd));
        let mut m = [0.0; 4];
        r.mass_matrix(&mut ws, &q, &mut m);
        let mc = p.mass(&qv);
        for i in 0..2 {
            for j in 0..2 {
                worst_m = worst_m.max(rel(m[i * 2 + j], mc[(i, j)]));
            }
        }
        let (mut g, mut h) = ([0.0; 2], [0.0; 2]);
        r.gravity_torque(&mut ws, &q, &mut g);
        r.bias(&mut ws, &q, &qd, &mut h);
        let (gc, vc) = (p.gravity(&qv), p.coriolis(&qv, &qdv));
        for i in 0..2 {
            worst_g = worst_g.max(rel(g[i], gc[i]));
            worst_v = worst_v.max(rel(h[i] - g[i], vc[i]));
        }
    }
    eprintln!("paper arm, URDF vs closed forms: max rel M {worst_m:.3e}, V {worst_v:.3e}, G {worst_g:.3e}");
    // Measured 2.2e-16 (M), 1.0e-14 (V), 3.6e-15 (G): the bound 1e-12 holds with
    // 100× to spare.
    assert!(worst_m <= 1e-12, "M {worst_m:e}");
    assert!(worst_v <= 1e-12, "V {worst_v:e}");
    assert!(worst_g <= 1e-12, "G {worst_g:e}");
}

/// What switching the plant to the URDF path would change: q̈ from `forward_dynamics` against
/// `ArmParams::forward` (the plant's eq. 6 with k = 1), and how many entries are bit-equal.
#[test]
fn forward_dynamics_equal_the_plants_closed_form() {
    let r = Robot::shipped("paper-2link", &Options::default()).unwrap();
    let p = ArmParams::default();
    let mut ws = Workspace::new();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(24);
    let (mut worst_aba, mut worst_chol, mut same, mut total) = (0.0f64, 0.0f64, 0usize, 0usize);
    for _ in 0..10_000 {
        let q = [rng.random_range(-4.0..4.0), rng.random_range(-4.0..4.0)];
        let qd = [rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0)];
        let tau = [rng.random_range(-60.0..60.0), rng.random_range(-30.0..30.0)];
        let want = p.forward(
            &Vector2::from(q),
            &Vector2::from(qd),
            &Vector2::from(tau),
            &[1.0; 3],
        );
        let (mut a, mut c) = ([0.0; 2], [0.0; 2]);
        r.forward_dynamics(&mut ws, &q, &qd, &tau, &mut a);
        r.forward_dynamics_cholesky(&mut ws, &q, &qd, &tau, &mut c);
        for i in 0..2 {
            worst_aba = worst_aba.max(rel(a[i], want[i]));
            worst_chol = worst_chol.max(rel(c[i], want[i]));
            same += (a[i] == want[i]) as usize;
            total += 1;
        }
    }
    eprintln!(
        "paper arm q̈, URDF vs ArmParams::forward: max rel ABA {worst_aba:.3e}, Cholesky \
         {worst_chol:.3e}; ABA bit-equal in {same} of {total} entries"
    );
    // Measured 1.7e-14 (ABA) and 2.5e-14 (Cholesky): the recursions and the closed form's
    // 2×2 inverse round differently, so 29 % of the entries are bit-equal. Bound: 40×.
    assert!(
        worst_aba <= 1e-12 && worst_chol <= 1e-12,
        "{worst_aba:e} {worst_chol:e}"
    );
}

#[test]
fn tip_is_at_the_end_of_the_second_link() {
    let r = Robot::shipped("paper-2link", &Options::default()).unwrap();
    let mut ws = Workspace::new();
    let (q1, q2) = (0.3, -1.1);
    let pose = r.tip_pose(&mut ws, &[q1, q2]);
    let x = q1.cos() + (q1 + q2).cos();
    let z = q1.sin() + (q1 + q2).sin();
    let t = pose.translation;
    assert!(
        (t[0] - x).abs() < 1e-15 && t[1].abs() < 1e-15 && (t[2] - z).abs() < 1e-15,
        "{t:?}"
    );
}
