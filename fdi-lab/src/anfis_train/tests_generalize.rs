//! Unit tests of what keeps an ANFIS from checking worse than its linear baseline: the ridge
//! chosen on checking data, the ridge toward the linear fit, and the fallback to that fit.

use super::tests::{dataset, grid, overfitting_case};
use super::*;

#[test]
fn the_ridge_grid_keeps_the_consequents_of_lowest_checking_error() {
    let (data, check) = overfitting_case();
    let grid = [1e-8, 1e-4, 1e-2, 1e0, 1e2];
    let one_epoch = |ridge_grid: Vec<f64>, ridge_toward| {
        let opts = TrainOptions {
            mfs: 4,
            epochs: 1,
            ridge_grid,
            ridge_toward,
            ..TrainOptions::default()
        };
        train(&data, Some(&check), &opts, &mut |_, _| {}).unwrap().1
    };
    for toward in RidgeToward::ALL {
        // Each ridge alone, on the same (initial) premises.
        let alone: Vec<f64> = grid
            .iter()
            .map(|&s| one_epoch(vec![s], toward).check_rmse[0])
            .collect();
        let all = one_epoch(grid.to_vec(), toward);
        let (i, min) = alone
            .iter()
            .copied()
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |b, (i, e)| if e < b.1 { (i, e) } else { b },
            );
        assert_eq!(all.check_rmse[0], min, "{toward:?}: {alone:?}");
        assert_eq!(all.ridge_scales, vec![grid[i]], "{toward:?}: {alone:?}");
        // On these 40 noisy rows for 48 consequents the weakest ridge checks far worse.
        assert!(i > 0 && min < 0.5 * alone[0], "{toward:?}: {alone:?}");
        assert!(all.ridges[0] > 0.0);
    }
    // Without checking data the grid is not used: MATLAB's fixed λ.
    let opts = TrainOptions {
        mfs: 4,
        epochs: 3,
        ridge_grid: grid.to_vec(),
        ..TrainOptions::default()
    };
    let (_, rep) = train(&data, None, &opts, &mut |_, _| {}).unwrap();
    assert_eq!(rep.ridges, vec![1e-6; 3]);
    assert!(rep.ridge_scales.is_empty());
}

#[test]
fn a_strong_ridge_toward_the_linear_fit_is_the_linear_fit() {
    let (data, check) = overfitting_case();
    let lin = LinearFit::fit(&data).unwrap();
    let opts = TrainOptions {
        mfs: 4,
        epochs: 1,
        ridge: 1e12,
        ridge_toward: RidgeToward::Linear,
        ..TrainOptions::default()
    };
    let (model, _) = train(&data, None, &opts, &mut |_, _| {}).unwrap();
    for (x, _) in check.rows() {
        let (a, b) = (model.predict(x), lin.predict(x));
        assert!((a - b).abs() < 1e-9, "{x:?}: {a} vs {b}");
    }
    // Toward zero, the same λ leaves almost nothing.
    let (zero, _) = train(
        &data,
        None,
        &TrainOptions {
            ridge_toward: RidgeToward::Zero,
            ..opts
        },
        &mut |_, _| {},
    )
    .unwrap();
    assert!(zero.consequents.iter().all(|c| c.abs() < 1e-9));
}

#[test]
fn the_linear_fit_as_an_anfis_is_that_fit_and_wins_only_when_it_checks_better() {
    let (data, check) = overfitting_case();
    let lin = LinearFit::fit(&data).unwrap();
    // MATLAB's least squares on 40 noisy rows for 48 consequents: the last epoch checks worse
    // than the linear fit, which then replaces it.
    let opts = TrainOptions {
        mfs: 4,
        epochs: 40,
        ..TrainOptions::default()
    };
    let (overfit, _) = train(&data, None, &opts, &mut |_, _| {}).unwrap();
    let (chosen, v) = against_linear(&overfit, &lin, &check).unwrap();
    assert!(v.linear_chosen, "{v:?}");
    assert!(v.anfis_rmse > v.linear_rmse);
    assert!((v.linear_rmse - lin.rmse(&check).unwrap()).abs() < 1e-12 * v.linear_rmse);
    assert!((v.anfis_rmse - rmse(&overfit, &check).unwrap()).abs() == 0.0);
    assert_eq!(chosen.mfs, overfit.mfs);
    for (x, _) in check.rows() {
        assert!((chosen.predict(x) - lin.predict(x)).abs() < 1e-12);
    }
    // On raw inputs too (identity normalizer).
    let raw = without_normalizer(initial_model(&data, 2).unwrap()).unwrap();
    let flat = lin.as_anfis(&raw).unwrap();
    for (x, _) in check.rows() {
        assert!((flat.predict(x) - lin.predict(x)).abs() < 1e-12);
    }
    // A nonlinear target the ANFIS fits far better: it stays.
    let f = |x1: f64, x2: f64| x1.sin() * x2.cos();
    let (train_grid, check_grid) = (grid(21, -2.5, 2.5, f), grid(10, -2.3, 2.3, f));
    let (good, _) = train(&train_grid, None, &TrainOptions::default(), &mut |_, _| {}).unwrap();
    let lin = LinearFit::fit(&train_grid).unwrap();
    let (kept, v) = against_linear(&good, &lin, &check_grid).unwrap();
    assert!(!v.linear_chosen && v.anfis_rmse < v.linear_rmse, "{v:?}");
    assert_eq!(kept, good);
    // Another width is an error, not a panic.
    let other = dataset(5, 3, 1, |x| x[0]);
    assert!(matches!(
        against_linear(&good, &lin, &other),
        Err(AnfisError::InputCount { .. })
    ));
    assert!(matches!(
        LinearFit::fit(&other).unwrap().as_anfis(&good),
        Err(AnfisError::InputCount { .. })
    ));
}

#[test]
fn a_bad_ridge_grid_is_an_error() {
    let data = dataset(20, 2, 2, |x| x[0]);
    for s in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let opts = TrainOptions {
            ridge_grid: vec![1e-3, s],
            ..TrainOptions::default()
        };
        assert!(matches!(
            train(&data, Some(&data), &opts, &mut |_, _| {}),
            Err(AnfisError::InvalidOption {
                name: "ridge_grid",
                ..
            })
        ));
    }
    assert_eq!(RidgeToward::parse("linear"), Ok(RidgeToward::Linear));
    assert!(RidgeToward::parse("one")
        .unwrap_err()
        .contains("zero, linear"));
}
