//! Unit tests of the hybrid learning, the initialisations and the linear baseline.

use nalgebra::{DMatrix, DVector};

use fdi::anfis::{Bell, Normalizer};

use super::hybrid::{premise_step, Workspace};
use super::*;

/// Deterministic uniform numbers in [0, 1) (SplitMix64).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

pub(super) fn dataset(rows: usize, n: usize, seed: u64, f: impl Fn(&[f64]) -> f64) -> Dataset {
    let mut rng = Rng(seed);
    let inputs: Vec<f64> = (0..rows * n).map(|_| rng.range(-2.0, 3.0)).collect();
    let targets = inputs.chunks_exact(n).map(&f).collect();
    Dataset::new(inputs, n, targets).unwrap()
}

fn sse(model: &Anfis, data: &Dataset) -> f64 {
    data.rows()
        .map(|(x, y)| (y - model.predict(x)).powi(2))
        .sum()
}

fn set_premise(model: &mut Anfis, i: usize, v: f64) {
    let mf = &mut model.mfs.iter_mut().flatten().nth(i / 3).unwrap();
    match i % 3 {
        0 => mf.a = v,
        1 => mf.b = v,
        _ => mf.c = v,
    }
}

fn get_premise(model: &Anfis, i: usize) -> f64 {
    let mf = model.mfs.iter().flatten().nth(i / 3).unwrap();
    [mf.a, mf.b, mf.c][i % 3]
}

#[test]
fn initial_model_follows_genfis1() {
    // Column 0: 0, 1, 2, 3, 4 → mean 2, std √2.5, z range ±2/√2.5.
    // Column 1 constant → z = 0, widened to [−1, 1].
    let rows: Vec<[f64; 2]> = (0..5).map(|i| [i as f64, 7.0]).collect();
    let data = Dataset::from_rows(&rows, &[0.0; 5]).unwrap();
    let m = initial_model(&data, 3).unwrap();
    let hi = 2.0 / 2.5f64.sqrt();
    assert!((m.normalizer.std[0] - 2.5f64.sqrt()).abs() < 1e-15);
    assert_eq!(m.n_rules(), 9);
    assert_eq!(m.consequents, vec![0.0; 27]);
    for (k, mf) in m.mfs[0].iter().enumerate() {
        assert!((mf.a - 2.0 * hi / 4.0).abs() < 1e-15);
        assert_eq!(mf.b, 2.0);
        assert!((mf.c - (-hi + hi * k as f64)).abs() < 1e-15);
    }
    let cs: Vec<f64> = m.mfs[1].iter().map(|mf| mf.c).collect();
    assert_eq!(cs, vec![-1.0, 0.0, 1.0]);
    assert!(m.mfs[1].iter().all(|mf| mf.a == 0.5));
}

#[test]
fn without_normalization_the_initial_mfs_sit_on_the_raw_ranges_as_in_genfis1() {
    // Column 0 spans [10, 50], column 1 [−0.5, 0.5]: genfis1 on the raw data puts the two
    // bells at the ends of each range with a = half the range.
    let rows: Vec<[f64; 2]> = (0..=4)
        .map(|i| [10.0 + 10.0 * i as f64, -0.5 + 0.25 * i as f64])
        .collect();
    let data = Dataset::from_rows(&rows, &[0.0; 5]).unwrap();
    let z = initial_model(&data, 2).unwrap();
    let raw = without_normalizer(z.clone()).unwrap();
    assert_eq!(raw.normalizer, Normalizer::identity(2));
    for (j, (lo, hi)) in [(10.0, 50.0), (-0.5, 0.5)].into_iter().enumerate() {
        let (c0, c1) = (raw.mfs[j][0].c, raw.mfs[j][1].c);
        assert!(
            (c0 - lo).abs() < 1e-12 && (c1 - hi).abs() < 1e-12,
            "{j}: {c0} {c1}"
        );
        assert!(raw.mfs[j]
            .iter()
            .all(|m| (m.a - (hi - lo) / 2.0).abs() < 1e-12));
        assert!(raw.mfs[j].iter().all(|m| m.b == 2.0));
    }
    // The same memberships at any input.
    for x in [[12.0, 0.1], [49.0, -0.4], [30.0, 0.0]] {
        for j in 0..2 {
            let zj = z.normalizer.apply_one(j, x[j]);
            for (mz, mr) in z.mfs[j].iter().zip(&raw.mfs[j]) {
                let (a, b) = (mz.eval(zj), mr.eval(x[j]));
                assert!((a - b).abs() < 1e-12, "{x:?} input {j}: {a} vs {b}");
            }
        }
    }
    // A trained model's consequents act on z: it cannot drop its normalizer.
    let mut trained = z;
    trained.consequents[0] = 1.0;
    assert!(without_normalizer(trained).is_err());
}

#[test]
fn training_without_normalization_keeps_the_raw_inputs_and_still_fits() {
    // A target with very different input scales, as the estimators' τ (tens of N·m) and
    // q̇ (rad/s).
    let rows: Vec<[f64; 2]> = (0..200)
        .map(|i| {
            let t = i as f64 / 200.0;
            [40.0 * (7.0 * t).sin(), 0.8 * (3.0 * t).cos()]
        })
        .collect();
    let y: Vec<f64> = rows.iter().map(|r| 0.01 * r[0] + r[1] * r[1]).collect();
    let data = Dataset::from_rows(&rows, &y).unwrap();
    let run = |normalize| {
        let opts = TrainOptions {
            epochs: 5,
            normalize,
            ..TrainOptions::default()
        };
        train(&data, None, &opts, &mut |_, _| {}).unwrap()
    };
    let (raw, raw_report) = run(false);
    let (z, _) = run(true);
    assert_eq!(raw.normalizer, Normalizer::identity(2));
    assert_ne!(z.normalizer, Normalizer::identity(2));
    // 4 rules of first order reproduce this smooth target closely either way.
    assert!(
        raw_report.epoch_rmse[0] < 0.05,
        "{:?}",
        raw_report.epoch_rmse
    );
    assert!(rmse(&raw, &data).unwrap() < 0.05);
}

#[test]
fn premise_gradient_matches_finite_differences() {
    let mut rng = Rng(7);
    // 3 inputs with 2, 3, 2 MFs: mixed radix, 12 rules, 21 parameters.
    let data = dataset(40, 3, 11, |x| (x[0] * x[1]).sin() + 0.3 * x[2]);
    let mut model = initial_model(&data, 2).unwrap();
    model.mfs[1] = vec![
        Bell::new(0.8, 2.0, -1.2),
        Bell::new(0.9, 1.7, 0.1),
        Bell::new(0.7, 2.5, 1.3),
    ];
    for mf in model.mfs.iter_mut().flatten() {
        mf.a *= rng.range(0.8, 1.2);
        mf.b *= rng.range(0.8, 1.2);
        mf.c += rng.range(-0.2, 0.2);
    }
    model.consequents = (0..12 * 4).map(|_| rng.range(-2.0, 2.0)).collect();
    model.validate().unwrap();

    let mut ws = Workspace::new(&model).unwrap();
    let mut grad = vec![0.0; model.n_premise_params()];
    assert_eq!(grad.len(), 21);
    let e = ws.error_and_gradient(&model, &data, &mut grad).unwrap();
    assert!((e - sse(&model, &data)).abs() < 1e-10 * e);

    let gmax = grad.iter().fold(0.0f64, |m, g| m.max(g.abs()));
    for (i, &g) in grad.iter().enumerate() {
        let theta = get_premise(&model, i);
        let h = 1e-5 * theta.abs().max(1.0);
        let mut m = model.clone();
        set_premise(&mut m, i, theta + h);
        let ep = sse(&m, &data);
        set_premise(&mut m, i, theta - h);
        let em = sse(&m, &data);
        let fd = (ep - em) / (2.0 * h);
        let rel = (g - fd).abs() / fd.abs().max(g.abs()).max(1e-3 * gmax);
        assert!(
            rel < 1e-5,
            "param {i}: analytic {g}, numeric {fd}, rel {rel}"
        );
    }
}

#[test]
fn lse_alone_fits_a_linear_target_exactly() {
    // Every rule can represent the plane, so only the ridge bias remains;
    // it is ∝ λ/N (≈ 2e-8 for λ = 1e-6 on 5000 rows, 3.5e-7 on 300).
    let target = |x: &[f64]| 2.0 * x[0] - 3.0 * x[1] + 1.0;
    let data = dataset(5000, 2, 3, target);
    let mut model = initial_model(&data, 2).unwrap();
    fit_consequents(&mut model, &data, TrainOptions::default().ridge).unwrap();
    let e = rmse(&model, &data).unwrap();
    assert!(e < 5e-8, "rmse {e}");
    // Off the training points too: every rule learned the same plane.
    assert!((model.predict(&[0.25, -1.5]) - target(&[0.25, -1.5])).abs() < 1e-7);
    fit_consequents(&mut model, &data, 1e-12).unwrap();
    let e = rmse(&model, &data).unwrap();
    assert!(e < 1e-11, "rmse {e}");
}

#[test]
fn lse_recovers_a_same_structure_sugeno_model() {
    // Targets produced by a 3-input, 2-MF model with random consequents;
    // the LSE with the same premises must reproduce them.
    let mut rng = Rng(5);
    let base = dataset(400, 3, 9, |_| 0.0);
    let mut truth = initial_model(&base, 2).unwrap();
    truth.consequents = (0..8 * 4).map(|_| rng.range(-1.0, 1.0)).collect();
    let targets = base.rows().map(|(x, _)| truth.predict(x)).collect();
    let data = Dataset::new(base.inputs().to_vec(), 3, targets).unwrap();
    let mut model = initial_model(&data, 2).unwrap();
    fit_consequents(&mut model, &data, 1e-6).unwrap();
    let e = rmse(&model, &data).unwrap();
    assert!(e < 1e-6, "rmse {e}");
    let mut exact = model.clone();
    fit_consequents(&mut exact, &data, 0.0).unwrap();
    assert!(rmse(&exact, &data).unwrap() < 1e-9);
}

pub(super) fn grid(n: usize, lo: f64, hi: f64, f: impl Fn(f64, f64) -> f64) -> Dataset {
    let mut rows = Vec::new();
    let mut y = Vec::new();
    for i in 0..n {
        for k in 0..n {
            let x1 = lo + (hi - lo) * i as f64 / (n - 1) as f64;
            let x2 = lo + (hi - lo) * k as f64 / (n - 1) as f64;
            rows.push([x1, x2]);
            y.push(f(x1, x2));
        }
    }
    Dataset::from_rows(&rows, &y).unwrap()
}

fn linear_fit_rmse(data: &Dataset) -> f64 {
    let n = data.n_inputs();
    let a = DMatrix::from_fn(data.len(), n + 1, |i, j| {
        if j < n {
            data.row(i).unwrap()[j]
        } else {
            1.0
        }
    });
    let y = DVector::from_column_slice(data.targets());
    let theta = a.clone().svd(true, true).solve(&y, 1e-12).unwrap();
    ((a * theta - y).norm_squared() / data.len() as f64).sqrt()
}

#[test]
fn training_improves_on_a_nonlinear_function() {
    let f = |x1: f64, x2: f64| x1.sin() * x2.cos();
    let data = grid(21, -2.5, 2.5, f);
    let check = grid(10, -2.3, 2.3, f);
    let opts = TrainOptions {
        mfs: 3,
        epochs: 40,
        ..TrainOptions::default()
    };
    let mut seen = Vec::new();
    let (model, rep) = train(&data, Some(&check), &opts, &mut |e, r| seen.push((e, r))).unwrap();
    assert_eq!(rep.epoch_rmse.len(), 40);
    assert_eq!(rep.step_sizes.len(), 40);
    assert_eq!(rep.check_rmse.len(), 40);
    assert_eq!(seen.len(), 40);
    assert!(seen.iter().zip(&rep.epoch_rmse).all(|((_, a), b)| a == b));
    assert_eq!(rep.stop, StopReason::Epochs);

    let first = rep.epoch_rmse[0];
    let min = rep.epoch_rmse.iter().copied().fold(f64::INFINITY, f64::min);
    let last = *rep.epoch_rmse.last().unwrap();
    assert!(last < 0.7 * first, "first {first}, last {last}");
    let decreases = rep.epoch_rmse.windows(2).filter(|w| w[1] < w[0]).count();
    assert!(decreases >= 30, "only {decreases} of 39 epochs improved");

    // The returned model is the best epoch's.
    assert_eq!(rep.epoch_rmse[rep.best_epoch], min);
    let e = rmse(&model, &data).unwrap();
    assert!((e - min).abs() < 1e-12 * min.max(1.0), "{e} vs {min}");

    // Far better than a linear fit (≈ 0.4 here: the target is odd in x1).
    let lin = linear_fit_rmse(&data);
    assert!(min < 0.3 * lin, "anfis {min}, linear {lin}");

    let ce = rep.best_check_epoch.unwrap();
    let cmin = rep.check_rmse.iter().copied().fold(f64::INFINITY, f64::min);
    assert_eq!(rep.check_rmse[ce], cmin);
    let cm = rep.best_check_model.as_ref().unwrap();
    assert!((rmse(cm, &check).unwrap() - cmin).abs() < 1e-12);

    // Step sizes follow the rule: start at 0.01, only ×0.9 / ×1.1 moves.
    assert_eq!(rep.step_sizes[0], 0.01);
    for w in rep.step_sizes.windows(2) {
        let q = w[1] / w[0];
        assert!((q - 1.0).abs() < 1e-12 || (q - 0.9).abs() < 1e-12 || (q - 1.1).abs() < 1e-12);
    }
    assert!(rep.step_sizes.iter().any(|&s| s != 0.01));
}

#[test]
fn returned_model_is_the_best_epoch_not_the_last() {
    // A long initial step makes the error oscillate after epoch 8; the
    // step-size rule then shrinks the step, and the model of the lowest
    // error (not the last one) must come back.
    let data = grid(21, -2.5, 2.5, |a, b| a.sin() * b.cos());
    let opts = TrainOptions {
        epochs: 40,
        initial_step: 0.2,
        ..TrainOptions::default()
    };
    let (model, rep) = train(&data, None, &opts, &mut |_, _| {}).unwrap();
    let min = rep.epoch_rmse.iter().copied().fold(f64::INFINITY, f64::min);
    let last = *rep.epoch_rmse.last().unwrap();
    assert!(
        rep.best_epoch < 39 && last > 1.2 * min,
        "{:?}",
        rep.epoch_rmse
    );
    assert_eq!(rep.epoch_rmse[rep.best_epoch], min);
    assert!((rmse(&model, &data).unwrap() - min).abs() < 1e-12);
    let s = &rep.step_sizes;
    assert!(s.windows(2).any(|w| (w[1] / w[0] - 0.9).abs() < 1e-12));
}

#[test]
fn premise_step_has_length_ss_along_minus_gradient() {
    let data = dataset(50, 2, 4, |x| x[0] * x[1]);
    let mut model = initial_model(&data, 2).unwrap();
    fit_consequents(&mut model, &data, 1e-6).unwrap();
    let mut ws = Workspace::new(&model).unwrap();
    let mut g = vec![0.0; model.n_premise_params()];
    ws.error_and_gradient(&model, &data, &mut g).unwrap();
    let gn = g.iter().map(|v| v * v).sum::<f64>().sqrt();
    let mut stepped = model.clone();
    premise_step(&mut stepped, &g, 0.05);
    let d: Vec<f64> = (0..g.len())
        .map(|i| get_premise(&stepped, i) - get_premise(&model, i))
        .collect();
    let dn = d.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!((dn - 0.05).abs() < 1e-12, "step length {dn}");
    for (di, gi) in d.iter().zip(&g) {
        assert!((di + 0.05 * gi / gn).abs() < 1e-12);
    }
    // A huge step cannot make a width negative.
    premise_step(&mut stepped, &[1e9, 0.0, 0.0], 1e6);
    assert_eq!(stepped.mfs[0][0].a, A_FLOOR);
}

#[test]
fn error_goal_stops_training() {
    let data = dataset(200, 2, 1, |x| x[0] - x[1]);
    let opts = TrainOptions {
        error_goal: 1e-6,
        ..TrainOptions::default()
    };
    let (_, rep) = train(&data, None, &opts, &mut |_, _| {}).unwrap();
    assert_eq!(rep.stop, StopReason::ErrorGoal);
    assert_eq!(rep.epoch_rmse.len(), 1);
}

#[test]
fn step_size_rule() {
    use StepChange::*;
    // Four consecutive decreases → increase.
    assert_eq!(step_size_change(&[5.0, 4.0, 3.0, 2.0, 1.0], 0), Increase);
    // Down-up-down-up (e[i] < e[i−1] > e[i−2] < e[i−3] > e[i−4]) → decrease.
    assert_eq!(
        step_size_change(&[3.0, 1.0, 2.0, 1.0, 2.0, 1.0], 0),
        Decrease
    );
    assert_eq!(step_size_change(&[1.0, 2.0, 1.0, 2.0, 1.0, 2.0], 0), Keep);
    // Fewer than five errors: nothing.
    assert_eq!(step_size_change(&[4.0, 3.0, 2.0, 1.0], 0), Keep);
    assert_eq!(step_size_change(&[], 0), Keep);
    // Mixed history: nothing.
    assert_eq!(step_size_change(&[5.0, 4.0, 4.5, 2.0, 1.0], 0), Keep);
    // Ties are not decreases.
    assert_eq!(step_size_change(&[5.0, 4.0, 4.0, 2.0, 1.0], 0), Keep);
    // At most one change per 4 epochs: i − last_change must be ≥ 4.
    let dec = [9.0, 8.0, 7.0, 6.0, 5.0, 4.0, 3.0, 2.0];
    assert_eq!(step_size_change(&dec, 3), Increase);
    assert_eq!(step_size_change(&dec, 4), Keep);
    assert_eq!(step_size_change(&dec[..6], 4), Keep);
    let osc = [1.0, 2.0, 1.0, 2.0, 1.0, 2.0, 1.0];
    assert_eq!(step_size_change(&osc, 2), Decrease);
    assert_eq!(step_size_change(&osc, 3), Keep);
}

#[test]
fn step_size_rule_applied_in_training() {
    // A smooth target keeps the error falling: the step must grow by 1.1
    // at epoch 4 (first possible) and again 4 epochs later, not between.
    let data = grid(15, -1.0, 1.0, |a, b| (a + 0.5 * b).tanh());
    let opts = TrainOptions {
        epochs: 12,
        ..TrainOptions::default()
    };
    let (_, rep) = train(&data, None, &opts, &mut |_, _| {}).unwrap();
    let e = &rep.epoch_rmse;
    assert!(e.windows(2).all(|w| w[1] < w[0]), "not monotone: {e:?}");
    let s = &rep.step_sizes;
    for (i, &si) in s.iter().enumerate() {
        let expected = 0.01 * 1.1f64.powi(((i >= 5) as i32) + ((i >= 9) as i32));
        assert!(
            (si - expected).abs() < 1e-15,
            "epoch {i}: {si} vs {expected}"
        );
    }
}

#[test]
fn bad_data_is_an_error_not_a_panic() {
    use AnfisError::*;
    assert_eq!(
        Dataset::from_rows(&[[1.0, 2.0]], &[f64::NAN]),
        Err(NonFiniteTarget { row: 0 })
    );
    assert_eq!(
        Dataset::from_rows(&[vec![1.0, 2.0], vec![1.0]], &[0.0, 1.0]),
        Err(RowLength {
            row: 1,
            expected: 2,
            found: 1
        })
    );
    let empty: [[f64; 2]; 0] = [];
    assert_eq!(Dataset::from_rows(&empty, &[]), Err(EmptyData));
    assert_eq!(Dataset::new(vec![], 2, vec![]), Err(EmptyData));
    assert_eq!(
        Dataset::from_rows(&[[1.0], [2.0]], &[0.0]),
        Err(TargetCount {
            rows: 2,
            targets: 1
        })
    );
    assert_eq!(
        Dataset::new(vec![1.0, 2.0, 3.0], 2, vec![0.0, 1.0]),
        Err(FlatLength {
            len: 3,
            n_inputs: 2,
            targets: 2
        })
    );
    assert_eq!(
        Dataset::new(vec![1.0, f64::INFINITY, 3.0, 4.0], 2, vec![0.0, 1.0]),
        Err(NonFiniteInput { row: 0, col: 1 })
    );
    assert_eq!(Dataset::new(vec![], 0, vec![1.0]), Err(NoInputs));

    let data = dataset(20, 2, 2, |x| x[0]);
    let run = |o: TrainOptions| train(&data, None, &o, &mut |_, _| {}).map(|_| ());
    let d = TrainOptions::default;
    assert_eq!(
        run(TrainOptions { mfs: 1, ..d() }),
        Err(MfCount { mfs: 1, max: 4 })
    );
    assert_eq!(
        run(TrainOptions { mfs: 5, ..d() }),
        Err(MfCount { mfs: 5, max: 4 })
    );
    assert!(matches!(
        run(TrainOptions { epochs: 0, ..d() }),
        Err(InvalidOption { name: "epochs", .. })
    ));
    assert!(matches!(
        run(TrainOptions {
            ridge: f64::NAN,
            ..d()
        }),
        Err(InvalidOption { name: "ridge", .. })
    ));
    assert!(matches!(
        run(TrainOptions {
            initial_step: -1.0,
            ..d()
        }),
        Err(InvalidOption { .. })
    ));

    let wide = dataset(10, 9, 2, |x| x[0]);
    assert_eq!(
        train(&wide, None, &d(), &mut |_, _| {}).map(|_| ()),
        Err(TooManyInputs {
            n_inputs: 9,
            max: MAX_INPUTS
        })
    );
    // 4⁶ rules × 7 = 28672 unknowns: refused before allocating.
    let six = dataset(10, 6, 2, |x| x[0]);
    assert!(matches!(
        train(&six, None, &TrainOptions { mfs: 4, ..d() }, &mut |_, _| {}),
        Err(TooManyRules { rules: 4096, .. })
    ));

    // Check data with the wrong width.
    let other = dataset(10, 3, 2, |x| x[0]);
    assert_eq!(
        train(&data, Some(&other), &d(), &mut |_, _| {}).map(|_| ()),
        Err(InputCount {
            expected: 2,
            found: 3
        })
    );

    // Singular system without ridge: a constant input normalizes to 0,
    // so every slope column of A is zero; the ridge makes it solvable.
    let flat = Dataset::new(vec![4.0; 3], 1, vec![1.0, 1.0, 2.0]).unwrap();
    let mut m = initial_model(&flat, 2).unwrap();
    assert_eq!(fit_consequents(&mut m, &flat, 0.0), Err(Singular));
    assert_eq!(fit_consequents(&mut m, &flat, 1e-6), Ok(()));
    assert!(matches!(
        fit_consequents(&mut m, &flat, -1.0),
        Err(InvalidOption { .. })
    ));

    // Corrupt starting model.
    let mut bad = initial_model(&data, 2).unwrap();
    bad.mfs[0][0].a = f64::NAN;
    assert!(matches!(
        train_from(bad, &data, None, &d(), &mut |_, _| {}),
        Err(InvalidModel(_))
    ));
}

/// 40 noisy rows of sin(x1) + x2/2 for 4 MFs per input (48 consequents): the premise steps
/// keep lowering the training error while the model drifts away from the function between
/// the rows.
pub(super) fn overfitting_case() -> (Dataset, Dataset) {
    let mut rng = Rng(0x1234);
    let f = |a: f64, b: f64| a.sin() + 0.5 * b;
    let mut draw = |n: usize, noise: f64| {
        let mut xs = Vec::new();
        let mut ys = Vec::new();
        for _ in 0..n {
            let a = rng.range(-2.0, 2.0);
            let b = rng.range(-2.0, 2.0);
            xs.push([a, b]);
            ys.push(f(a, b) + noise * rng.range(-1.73, 1.73));
        }
        Dataset::from_rows(&xs, &ys).unwrap()
    };
    let train = draw(40, 0.3);
    let check = draw(400, 0.0);
    (train, check)
}

#[test]
fn checking_data_picks_the_epoch_of_lowest_checking_error() {
    let (data, check) = overfitting_case();
    let opts = TrainOptions {
        mfs: 4,
        epochs: 40,
        ..TrainOptions::default()
    };
    let (model, rep) = train(&data, Some(&check), &opts, &mut |_, _| {}).unwrap();
    let tr = &rep.epoch_rmse;
    let ck = &rep.check_rmse;
    // Training error falls at every epoch, so training-error selection takes the last one.
    assert!(tr.windows(2).all(|w| w[1] < w[0]), "{tr:?}");
    assert_eq!(rep.best_epoch, 39);
    // The checking error falls, then rises: its minimum is well inside the run.
    let e = rep.best_check_epoch.unwrap();
    let cmin = ck.iter().copied().fold(f64::INFINITY, f64::min);
    assert_eq!(ck[e], cmin);
    assert!((10..35).contains(&e), "chosen epoch {e}: {ck:?}");
    assert!(ck[39] > 1.3 * cmin, "{ck:?}");
    assert!(ck[0] > 1.3 * cmin, "{ck:?}");
    // The chosen model is that epoch's: its checking error is the minimum, and it is not
    // the training-error choice.
    let chosen = rep.chosen_model(&model);
    assert!((rmse(chosen, &check).unwrap() - cmin).abs() < 1e-12);
    assert!((rmse(chosen, &data).unwrap() - tr[e]).abs() < 1e-12);
    assert!(rmse(&model, &check).unwrap() > 1.3 * cmin);
    assert_eq!(rep.chosen_epoch(), e);
    // Without checking data the choice is the training error's.
    let (m2, r2) = train(&data, None, &opts, &mut |_, _| {}).unwrap();
    assert_eq!(r2.chosen_epoch(), 39);
    assert_eq!(r2.chosen_model(&m2), &m2);
}

#[test]
fn linear_fit_equals_the_hand_computed_least_squares_line() {
    // (0, 1), (1, 3), (2, 4): x̄ = 1, ȳ = 8/3, Sxy = 3, Sxx = 2, so w = 3/2, b = 7/6; the
    // residuals are −1/6, 1/3, −1/6 and the RMSE √(1/18).
    let d = Dataset::from_rows(&[[0.0], [1.0], [2.0]], &[1.0, 3.0, 4.0]).unwrap();
    let l = LinearFit::fit(&d).unwrap();
    assert!((l.weights[0] - 1.5).abs() < 1e-12, "{l:?}");
    assert!((l.bias - 7.0 / 6.0).abs() < 1e-12, "{l:?}");
    assert!((l.rmse(&d).unwrap() - (1.0f64 / 18.0).sqrt()).abs() < 1e-12);
    // An exact plane over inputs of very different scale, with a constant third input: the
    // plane comes back and the constant input gets no weight.
    let rows: Vec<[f64; 3]> = (0..7)
        .map(|i| [i as f64 * 1e3, ((i * 3) % 5) as f64 * 1e-3, 2.0])
        .collect();
    let y: Vec<f64> = rows
        .iter()
        .map(|r| 2e-3 * r[0] - 500.0 * r[1] + 4.0)
        .collect();
    let d = Dataset::from_rows(&rows, &y).unwrap();
    let l = LinearFit::fit(&d).unwrap();
    assert!((l.weights[0] - 2e-3).abs() < 1e-12, "{l:?}");
    assert!((l.weights[1] + 500.0).abs() < 1e-8, "{l:?}");
    assert!(l.weights[2].abs() < 1e-12, "{l:?}");
    assert!((l.bias - 4.0).abs() < 1e-9, "{l:?}");
    assert!(l.rmse(&d).unwrap() < 1e-9);
    // On data of another width it is an error.
    let other = dataset(5, 2, 1, |x| x[0]);
    assert!(matches!(l.rmse(&other), Err(AnfisError::InputCount { .. })));
}

#[test]
fn mf_initialisations_place_the_centres_as_documented() {
    // Skewed input: 90 rows in [0, 1), 10 rows at 10 — two clusters.
    let rows: Vec<[f64; 1]> = (0..100)
        .map(|i| [if i < 90 { i as f64 / 90.0 } else { 10.0 }])
        .collect();
    let y = vec![0.0; 100];
    let d = Dataset::from_rows(&rows, &y).unwrap();
    let grid = initial_model_with(&d, 2, Init::Grid).unwrap();
    assert_eq!(grid, initial_model(&d, 2).unwrap());
    let norm = &grid.normalizer;
    let raw = |m: &Anfis, k: usize| m.mfs[0][k].c * norm.std[0] + norm.mean[0];
    // Grid: the range's ends.
    assert!((raw(&grid, 0) - 0.0).abs() < 1e-9 && (raw(&grid, 1) - 10.0).abs() < 1e-9);
    // Quantile: the 25 % and 75 % points of the rows, both in the dense part.
    let q = initial_model_with(&d, 2, Init::Quantile).unwrap();
    assert!((raw(&q, 0) - 24.75 / 90.0).abs() < 1e-9, "{}", raw(&q, 0));
    assert!((raw(&q, 1) - 74.25 / 90.0).abs() < 1e-9, "{}", raw(&q, 1));
    // k-means: the two clusters' means.
    let k = initial_model_with(&d, 2, Init::Kmeans).unwrap();
    assert!(
        (raw(&k, 0) - 0.5 - (-0.5 / 90.0)).abs() < 1e-9,
        "{}",
        raw(&k, 0)
    );
    assert!((raw(&k, 1) - 10.0).abs() < 1e-9, "{}", raw(&k, 1));
    // Widths: half the gap, so that the two MFs cross at membership ½.
    let gap = k.mfs[0][1].c - k.mfs[0][0].c;
    assert!((k.mfs[0][0].a - gap / 2.0).abs() < 1e-12);
    let mid = (k.mfs[0][0].c + k.mfs[0][1].c) / 2.0;
    assert!((k.mfs[0][0].eval(mid) - 0.5).abs() < 1e-12);
    // An input with fewer distinct values than MFs keeps the grid.
    let two = Dataset::from_rows(&[[0.0], [0.0], [1.0], [1.0]], &[0.0; 4]).unwrap();
    assert_eq!(
        initial_model_with(&two, 4, Init::Quantile).unwrap(),
        initial_model(&two, 4).unwrap()
    );
    assert_eq!(Init::parse("kmeans"), Ok(Init::Kmeans));
    assert!(Init::parse("fcm")
        .unwrap_err()
        .contains("grid, quantile, kmeans"));
}
