//! `fdi-lab anfis fit` / `anfis predict`: a single ANFIS on the named columns of CSV files,
//! like MATLAB's anfis / evalfis.

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use fdi::anfis_file::AnfisFile;
use fdi_lab::anfis_train::{self, Dataset, RidgeToward, TrainOptions};
use fdi_lab::dataset::Table;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args)]
pub(crate) struct FitArgs {
    #[arg(long)]
    data: PathBuf,
    /// Comma-separated input columns.
    #[arg(long)]
    inputs: String,
    #[arg(long)]
    target: String,
    /// Membership functions per input.
    #[arg(long, default_value_t = 2)]
    mfs: usize,
    #[arg(long, default_value_t = 10)]
    epochs: usize,
    /// Checking data (MATLAB anfis's chkData): a CSV with the same input and target columns. Its
    /// RMSE is evaluated after every epoch and the model of the epoch with the lowest checking
    /// error is written (without it: the lowest training error's).
    #[arg(long)]
    check: Option<PathBuf>,
    /// Initial MF centres per input: grid (evenly over the input's range, MATLAB genfis1),
    /// quantile (at the input's quantiles) or kmeans (1-D k-means clusters).
    #[arg(long, default_value = "grid")]
    init: String,
    /// λ of the consequents' least squares: auto (with --check: at every epoch the one of lowest
    /// checking error of λ = s·tr(AᵀA)/P, s = 1e-8, 1e-7, …, 1e2; without: 1e-6, MATLAB's
    /// anfis) or a fixed λ ≥ 0.
    #[arg(long, default_value = "auto")]
    ridge: String,
    /// What the ridge pulls the consequents toward: linear (every rule the affine least-squares
    /// fit; the default with --ridge auto and --check) or zero (MATLAB's anfis; the default
    /// otherwise).
    #[arg(long, value_parser = ["zero", "linear"])]
    ridge_toward: Option<String>,
    /// With --check: write the linear fit (as an ANFIS whose every rule has its affine
    /// consequent) when it checks better than the ANFIS (yes), or the ANFIS anyway (no).
    #[arg(long, value_parser = ["yes", "no"], default_value = "yes")]
    fallback: String,
    /// z-score the inputs inside the model (yes) or fit on the raw inputs as MATLAB's anfis (no).
    #[arg(long, value_parser = ["yes", "no"], default_value = "yes")]
    normalize: String,
    #[arg(long)]
    out: PathBuf,
}

#[derive(Subcommand)]
pub(crate) enum AnfisCmd {
    /// Train an ANFIS (grid partition, gbell MFs, hybrid learning) on CSV columns.
    Fit(Box<FitArgs>),
    /// Apply an ANFIS model to CSV data: RMSE if the target column is present, else predictions.
    Predict {
        #[arg(long)]
        model: PathBuf,
        #[arg(long)]
        data: PathBuf,
    },
}

pub(crate) fn split_cols(s: &str) -> Vec<String> {
    s.split(',')
        .map(|c| c.trim().to_string())
        .filter(|c| !c.is_empty())
        .collect()
}

/// The named columns of a CSV file as a data set; `what` names the option in errors.
pub(crate) fn read_dataset(
    path: &std::path::Path,
    cols: &[String],
    target: &str,
    what: &str,
) -> Result<Dataset> {
    let name = path.display().to_string();
    let load = || -> Result<Dataset> {
        let table = Table::read(path)?;
        let x = table.select(cols, &name)?;
        let y = table.select(&[target.to_string()], &name)?;
        Ok(Dataset::new(x, cols.len(), y)?)
    };
    load().with_context(|| format!("{what} {name}"))
}

pub(crate) fn cmd_fit(a: FitArgs) -> Result<()> {
    let cols = split_cols(&a.inputs);
    if cols.is_empty() {
        bail!("--inputs names no column");
    }
    let init = anfis_train::Init::parse(&a.init).map_err(anyhow::Error::msg)?;
    let d = read_dataset(&a.data, &cols, &a.target, "--data")?;
    let check = a
        .check
        .as_deref()
        .map(|p| read_dataset(p, &cols, &a.target, "--check"))
        .transpose()?;
    let auto = a.ridge == "auto";
    let ridge = if auto {
        TrainOptions::default().ridge
    } else {
        match a.ridge.parse::<f64>() {
            Ok(v) if v.is_finite() && v >= 0.0 => v,
            _ => bail!(
                "--ridge '{}' is neither auto nor a finite number ≥ 0",
                a.ridge
            ),
        }
    };
    let select = auto && check.is_some();
    let toward = match &a.ridge_toward {
        Some(t) => RidgeToward::parse(t).map_err(anyhow::Error::msg)?,
        None if select => RidgeToward::Linear,
        None => RidgeToward::Zero,
    };
    let opts = TrainOptions {
        mfs: a.mfs,
        epochs: a.epochs,
        init,
        ridge,
        ridge_grid: if select {
            anfis_train::RIDGE_GRID.to_vec()
        } else {
            Vec::new()
        },
        ridge_toward: toward,
        normalize: a.normalize == "yes",
        ..TrainOptions::default()
    };
    let start = Instant::now();
    let (trained, report) = anfis_train::train(&d, check.as_ref(), &opts, &mut |e, r| {
        eprintln!("epoch {:>3}: rmse {r:.6e}", e + 1);
    })?;
    let secs = start.elapsed().as_secs_f64();
    let epoch = report.chosen_epoch();
    let model = report.chosen_model(&trained).clone();
    let mut train_rmse = report.epoch_rmse[epoch];

    println!("epoch  training RMSE  checking RMSE");
    for (e, tr) in report.epoch_rmse.iter().enumerate() {
        let ck = report
            .check_rmse
            .get(e)
            .map_or_else(|| "-".to_string(), |c| format!("{c:.6e}"));
        let mark = if e == epoch { "  <- chosen" } else { "" };
        let lambda = report
            .ridge_scales
            .get(e)
            .map_or_else(String::new, |s| format!("  ridge s {s:.0e}"));
        println!("{:>5}  {tr:>13.6e}  {ck:>13}{lambda}{mark}", e + 1);
    }
    let curve = |v: &[f64]| {
        let (imin, min) = v
            .iter()
            .copied()
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |b, (i, x)| if x < b.1 { (i, x) } else { b },
            );
        format!(
            "first {:.6e}, lowest {min:.6e} (epoch {}), last {:.6e}",
            v[0],
            imin + 1,
            v[v.len() - 1]
        )
    };
    println!("training RMSE: {}", curve(&report.epoch_rmse));
    if check.is_some() {
        println!("checking RMSE: {}", curve(&report.check_rmse));
    }
    let rule = if check.is_some() {
        "lowest checking error"
    } else {
        "lowest training error"
    };
    println!(
        "chosen epoch {} ({rule}); least squares: {}",
        epoch + 1,
        match (report.ridge_scales.get(epoch), report.ridges.get(epoch)) {
            (Some(s), Some(l)) => format!(
                "ridge λ = {s:.0e}·tr(AᵀA)/P = {l:.3e} toward {} (s of 1e-8 … 1e2 chosen on the \
                 checking data)",
                toward.name()
            ),
            _ => format!("ridge λ = {ridge:.1e} toward {}", toward.name()),
        }
    );

    // The affine baseline on the same data the choice was made on.
    let linear = anfis_train::LinearFit::fit(&d)?;
    let (on, eval) = match &check {
        Some(c) => ("checking", c),
        None => ("training", &d),
    };
    let anfis_rmse = anfis_train::rmse(&model, eval)?;
    let linear_rmse = linear.rmse(eval)?;
    println!(
        "{on} data, {} rows: ANFIS RMSE {anfis_rmse:.6e}, linear least squares (y = w·x + b) RMSE \
         {linear_rmse:.6e}{}",
        eval.len(),
        if anfis_rmse > linear_rmse {
            " — the ANFIS is worse than the linear fit"
        } else {
            ""
        }
    );

    // With checking data the file gets whichever of the ANFIS and the linear fit checks better,
    // so that what is written never checks worse than the baseline printed above.
    let mut model = model;
    if let (Some(c), true) = (&check, a.fallback == "yes") {
        let (chosen, v) = anfis_train::against_linear(&model, &linear, c)?;
        if v.linear_chosen {
            train_rmse = anfis_train::rmse(&chosen, &d)?;
            println!(
                "written: the linear fit (every rule y = w·x + b): checking RMSE {:.6e} against \
                 the ANFIS's {:.6e}, which is worse",
                v.linear_rmse, v.anfis_rmse
            );
        } else {
            println!(
                "written: the ANFIS of epoch {}: checking RMSE {:.6e}, not worse than the linear \
                 fit's {:.6e}",
                epoch + 1,
                v.anfis_rmse,
                v.linear_rmse
            );
        }
        model = chosen;
    }

    let file = AnfisFile {
        inputs: cols,
        target: a.target,
        model,
        epochs: a.epochs,
        train_rmse,
        rows: d.len() as u64,
    };
    file.save(&a.out)?;
    println!(
        "fitted {} rules on {} rows in {secs:.2} s ({} MFs per input, init {}): training RMSE \
         {train_rmse:.6e} at epoch {}; wrote {}",
        file.model.n_rules(),
        d.len(),
        a.mfs,
        init.name(),
        epoch + 1,
        a.out.display()
    );
    Ok(())
}

pub(crate) fn cmd_predict(model: PathBuf, data: PathBuf) -> Result<()> {
    let f = AnfisFile::load(&model)?;
    let name = data.display().to_string();
    let table = Table::read(&data)?;
    let x = table.select(&f.inputs, &name)?;
    let n = f.inputs.len();
    let mut pred = vec![0.0; x.len() / n];
    f.model.predict_batch(&x, &mut pred)?;
    if let Some(bad) = pred.iter().position(|p| !p.is_finite()) {
        bail!(
            "{name} row {}: no rule fires (the inputs are far outside the model's training range)",
            bad + 1
        );
    }
    if table.column_index(&f.target, &name).is_ok() {
        let y = table.select(std::slice::from_ref(&f.target), &name)?;
        let sse: f64 = y.iter().zip(&pred).map(|(a, b)| (a - b) * (a - b)).sum();
        println!(
            "rmse {:.6e} over {} rows (target {})",
            (sse / y.len() as f64).sqrt(),
            y.len(),
            f.target
        );
    } else {
        let mut out = std::io::BufWriter::new(std::io::stdout().lock());
        writeln!(out, "{}", f.target)?;
        for p in pred {
            writeln!(out, "{p:?}")?;
        }
    }
    Ok(())
}
